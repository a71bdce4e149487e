"""Declaring ROS parameters with full descriptors and refusing bad values with a reason.

Shared by every node of the package (drivers, emulator, bag replay and record): each parameter is
described once (unit, range, choices, read-only), and one on-set callback enforces choices, ranges
and extra checks with a message that names the parameter, the value and what is allowed, so the
node keeps its last good value.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

# ROS integer parameters are int64: the top of an integer range that has no upper bound.
_INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter. ``high=math.inf`` means no upper bound (``low`` still applies)."""

    name: str
    default: Any
    description: str
    read_only: bool = True
    low: float | None = None
    high: float | None = None
    choices: Sequence[str] = ()
    check: Callable[[Any], str | None] | None = None
    """Extra rule: returns what is allowed when the value breaks it, None when the value is fine."""
    value_type: Parameter.Type | None = None
    """Declare by type instead of by default: an empty list default carries no element type, so
    without it an override such as ``topics:=[/a]`` could not be parsed."""

    def allowed(self, value: Any) -> str | None:
        """What is allowed, when ``value`` breaks a rule of this parameter; None when it is fine."""
        if self.choices and value not in self.choices:
            return f"one of {', '.join(self.choices)}"
        if self.low is not None and self.high is not None:
            # A float outside the range, or not finite (a physical quantity never is inf or nan).
            bad_float = isinstance(value, float) and not math.isfinite(value)
            if bad_float or not self.low <= value <= self.high:
                if self.high != math.inf:
                    return f"{self.low:g}..{self.high:g}"
                return (
                    f"a finite number >= {self.low:g}"
                    if isinstance(self.default, float)
                    else f">= {self.low:g}"
                )
        if self.check is not None:
            return self.check(value)
        return None

    def refusal(self, value: Any) -> str | None:
        """The reason a new value is refused, or None when it is accepted."""
        allowed = self.allowed(value)
        if allowed is None:
            return None
        return f"parameter {self.name}={value!r} refused: allowed is {allowed}"

    def descriptor(self) -> ParameterDescriptor:
        descriptor = ParameterDescriptor(
            name=self.name, description=self.description, read_only=self.read_only
        )
        if self.choices:
            descriptor.additional_constraints = f"one of: {', '.join(self.choices)}"
        if self.low is not None and self.high is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                high = min(self.high, _INT64_MAX)
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.low), to_value=int(high), step=1)
                ]
            else:
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(self.low), to_value=float(self.high), step=0.0)
                ]
        return descriptor


class ParameterSet:
    """The declared parameters of a node and their current (last good) values.

    By default a bad start-up value raises (rclpy's ParameterException) at declaration. With
    ``collect_errors`` the declaration goes on: a refused parameter stays undeclared with its
    default in ``values``, and ``errors`` says why each was refused, so that a node can report
    all of them before it exits.
    """

    def __init__(self, node: Node, specs: Sequence[ParameterSpec], *, collect_errors: bool = False) -> None:
        self._specs = {spec.name: spec for spec in specs}
        self._node = node
        self._collecting = False
        self.on_change: Callable[[str, Any], None] | None = None
        self.errors: list[str] = []
        # Registered before declaring, so overrides given at start-up pass the same checks.
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._applied)
        self.values: dict[str, Any] = {}
        for spec in specs:
            self.values[spec.name] = self._declare(spec, collect_errors)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _declare(self, spec: ParameterSpec, collect_errors: bool) -> Any:
        default = spec.default if spec.value_type is None else spec.value_type
        errors_before = len(self.errors)
        self._collecting = collect_errors
        try:
            value = self._node.declare_parameter(spec.name, default, spec.descriptor()).value
        except ParameterException as error:
            if not collect_errors:
                raise
            if len(self.errors) == errors_before:  # refused by rclpy itself (type, descriptor range)
                self.errors.append(f"parameter {spec.name}: {error}")
            return spec.default
        finally:
            self._collecting = False
        if value is None:  # declared by type and not overridden
            return spec.default
        return list(value) if isinstance(spec.default, list) else value

    def _validate(self, parameters: list[Parameter[Any]]) -> SetParametersResult:
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if spec is None:
                continue
            reason = spec.refusal(parameter.value)
            if reason is None:
                continue
            if self._collecting:
                self.errors.append(reason)
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _applied(self, parameters: list[Parameter[Any]]) -> None:
        for parameter in parameters:
            if parameter.name in self._specs:
                self.values[parameter.name] = parameter.value
                if self.on_change is not None:
                    self.on_change(parameter.name, parameter.value)
