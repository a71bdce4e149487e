"""Parameter declaration shared by the bag nodes: one descriptor per parameter, one validator each.

A validator returns None for a good value or the reason a value is refused; the reason names the
parameter, the value and what is allowed, and the node keeps its last good value.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

Validator = Callable[[Any], str | None]


@dataclass(frozen=True)
class ParamSpec:
    """A declared parameter: default, description (with its SI unit), range and whether it is fixed."""

    name: str
    default: Any
    description: str
    read_only: bool = True
    validate: Validator | None = None
    float_range: tuple[float, float] | None = None


def declare_all(node: Node, specs: list[ParamSpec]) -> tuple[dict[str, Any], list[str]]:
    """Declare ``specs`` on ``node``; return the values and the reasons for any bad start-up value.

    Run-time changes of writable parameters are refused by the same validators.
    """
    values: dict[str, Any] = {}
    errors: list[str] = []
    by_name = {s.name: s for s in specs}
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
        if spec.float_range is not None:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=spec.float_range[0], to_value=spec.float_range[1], step=0.0)
            ]
        # An empty list carries no element type; declare string arrays by type so that overrides parse.
        default = Parameter.Type.STRING_ARRAY if isinstance(spec.default, list) else spec.default
        try:
            value = node.declare_parameter(spec.name, default, descriptor).value
        except Exception as err:  # rclpy raises per-cause types (range, type) with a usable message
            errors.append(f"parameter {spec.name}: {err}")
            value = spec.default
        if value is None:
            value = spec.default
        elif isinstance(spec.default, list):
            value = list(value)
        reason = spec.validate(value) if spec.validate else None
        if reason:
            errors.append(reason)
        values[spec.name] = value

    def _on_set(params: list[Parameter[Any]]) -> SetParametersResult:
        for param in params:
            spec = by_name.get(param.name)
            if spec is not None and spec.validate is not None and (reason := spec.validate(param.value)):
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(_on_set)
    return values, errors


def positive(name: str, unit: str, upper: float = float("inf")) -> Validator:
    """Validator for a finite float in (0, upper]."""

    def check(value: Any) -> str | None:
        if not isinstance(value, float) or not 0 < value <= upper:
            return f"parameter {name} is {value!r} {unit}; expected a number > 0 and <= {upper} {unit}"
        return None

    return check


def non_negative(name: str, unit: str) -> Validator:
    """Validator for a finite float >= 0."""

    def check(value: Any) -> str | None:
        if not isinstance(value, float) or not 0 <= value < float("inf"):
            return f"parameter {name} is {value!r} {unit}; expected a finite number >= 0 {unit}"
        return None

    return check


def one_of(name: str, allowed: tuple[str, ...]) -> Validator:
    """Validator for a string from a fixed set."""

    def check(value: Any) -> str | None:
        if value not in allowed:
            return f"parameter {name} is {value!r}; expected one of {list(allowed)}"
        return None

    return check
