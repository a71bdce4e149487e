"""Declaring ROS parameters with full descriptors and refusing bad values with a reason.

Shared by the driver and emulator nodes: each parameter is described once (unit, range, choices,
read-only), and one on-set callback enforces choices and ranges with a message that names the
parameter, the value and what is allowed, so the node keeps its last good value.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter


@dataclass(frozen=True)
class ParameterSpec:
    name: str
    default: Any
    description: str
    read_only: bool = True
    low: float | None = None
    high: float | None = None
    choices: Sequence[str] = ()
    check: Callable[[Any], str | None] | None = None
    """Extra rule: returns what is allowed when the value breaks it, None when the value is fine."""

    def refusal(self, value: Any) -> str | None:
        allowed: str | None = None
        if self.choices and value not in self.choices:
            allowed = f"one of {', '.join(self.choices)}"
        elif self.low is not None and self.high is not None and not self.low <= value <= self.high:
            allowed = f"{self.low:g}..{self.high:g}"
        elif self.check is not None:
            allowed = self.check(value)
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
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)
                ]
            else:
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(self.low), to_value=float(self.high), step=0.0)
                ]
        return descriptor


class ParameterSet:
    """The declared parameters of a node and their current (last good) values."""

    def __init__(self, node: Node, specs: Sequence[ParameterSpec]) -> None:
        self._specs = {spec.name: spec for spec in specs}
        self._node = node
        self.on_change: Callable[[str, Any], None] | None = None
        # Registered before declaring, so overrides given at start-up pass the same checks.
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._applied)
        self.values: dict[str, Any] = {}
        for spec in specs:
            value = node.declare_parameter(spec.name, spec.default, spec.descriptor()).value
            self.values[spec.name] = value

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _validate(self, parameters: list[Parameter[Any]]) -> SetParametersResult:
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if spec is None:
                continue
            reason = spec.refusal(parameter.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _applied(self, parameters: list[Parameter[Any]]) -> None:
        for parameter in parameters:
            if parameter.name in self._specs:
                self.values[parameter.name] = parameter.value
                if self.on_change is not None:
                    self.on_change(parameter.name, parameter.value)
