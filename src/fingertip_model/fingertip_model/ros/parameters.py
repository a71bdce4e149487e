"""One convention for every node's parameters: declared with descriptors, refused with a reason.

Each parameter is described once (``ParameterSpec``: SI unit in the description, range,
choices, read-only). ``ParameterSet`` declares them and enforces, at start-up and at run time
alike:

* an integer given for a double is taken as that double (``rate:=2`` means 2.0, as every ROS
  user writes it);
* any other value of the wrong type, out of range, not among the choices or breaking the
  spec's own check is refused with one sentence naming the parameter, the value and what is
  allowed: ``parameter rate=-1.0 refused: allowed is 0.001..1000``;
* an override for a name the node does not declare is refused with the list of those it does
  (a typo such as ``-p rat:=2.0`` must not leave the node running on its default).

At start-up every refusal is collected (``errors``) and the node keeps the default, so that the
entry helper can print them all, one line each, and exit 2. At run time a refusal is the
SetParameters result, in the same words, and the last good value stays; a set of a read-only
parameter or of one the node does not declare is refused in those words too (rclpy's own
reasons name neither the value nor what is allowed, and for an undeclared name not even the name).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from fingertip_model.ros.entry import StartupError

__all__ = ["ParameterSet", "ParameterSpec"]

# ROS integer parameters are int64: the top of an integer range that has no upper bound.
_INT64_MAX = 2**63 - 1
# Parameters rclpy itself declares or reads on every node.
_BUILT_IN = frozenset({"use_sim_time", "start_type_description_service"})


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

    @property
    def type(self) -> Parameter.Type:
        if self.value_type is not None:
            return self.value_type
        return Parameter.Type.from_parameter_value(self.default)

    def coerce(self, value: Any) -> Any:
        """The value as this parameter's type where that loses nothing (an integer for a double)."""
        if self.type == Parameter.Type.DOUBLE and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if self.type == Parameter.Type.DOUBLE_ARRAY and isinstance(value, list | tuple) and all(
                isinstance(v, int) and not isinstance(v, bool) for v in value):
            return [float(v) for v in value]
        return value

    def allowed(self, value: Any) -> str | None:
        """What is allowed, when ``value`` breaks a rule of this parameter; None when it is fine."""
        kind = _type_words(self.type)
        if value is None or not _has_type(value, self.type):
            return kind
        if self.choices and value not in self.choices:
            return f"one of {', '.join(self.choices)}"
        if self.low is not None and self.high is not None:
            # A float outside the range, or not finite (a physical quantity never is inf or nan).
            bad_float = isinstance(value, float) and not math.isfinite(value)
            if bad_float or not self.low <= value <= self.high:
                if self.high != math.inf:
                    return f"{self.low:g}..{self.high:g}"
                if isinstance(self.default, float):
                    return f"a finite number >= {self.low:g}"
                return f">= {self.low:g}"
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
        descriptor = ParameterDescriptor(name=self.name, description=self.description,
                                         read_only=self.read_only)
        if self.choices:
            descriptor.additional_constraints = f"one of: {', '.join(self.choices)}"
        if self.low is not None and self.high is not None and not isinstance(self.default, bool):
            if isinstance(self.default, int):
                high = min(self.high, _INT64_MAX)
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.low), to_value=int(high), step=1)]
            else:
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(self.low), to_value=float(self.high), step=0.0)]
        return descriptor


def _has_type(value: Any, kind: Parameter.Type) -> bool:
    scalar = {
        Parameter.Type.BOOL: lambda v: isinstance(v, bool),
        Parameter.Type.INTEGER: lambda v: isinstance(v, int) and not isinstance(v, bool),
        Parameter.Type.DOUBLE: lambda v: isinstance(v, float),
        Parameter.Type.STRING: lambda v: isinstance(v, str),
    }
    if kind in scalar:
        return bool(scalar[kind](value))
    element = {
        Parameter.Type.BOOL_ARRAY: Parameter.Type.BOOL,
        Parameter.Type.INTEGER_ARRAY: Parameter.Type.INTEGER,
        Parameter.Type.DOUBLE_ARRAY: Parameter.Type.DOUBLE,
        Parameter.Type.STRING_ARRAY: Parameter.Type.STRING,
    }.get(kind)
    if element is None:
        return True
    return isinstance(value, list | tuple) and all(_has_type(v, element) for v in value)


def _type_words(kind: Parameter.Type) -> str:
    return {
        Parameter.Type.BOOL: "true or false",
        Parameter.Type.INTEGER: "an integer",
        Parameter.Type.DOUBLE: "a number",
        Parameter.Type.STRING: "a string",
        Parameter.Type.BOOL_ARRAY: "a list of true/false",
        Parameter.Type.INTEGER_ARRAY: "a list of integers",
        Parameter.Type.DOUBLE_ARRAY: "a list of numbers",
        Parameter.Type.STRING_ARRAY: "a list of strings",
    }.get(kind, str(kind))


class _Refused(Parameter):  # type: ignore[type-arg]
    """A run-time set refused before rclpy's checks: it carries our reason to ``_validate``.

    It stands in for the refused parameter as a no-op set of ``use_sim_time`` (declared on every
    node, dynamic, set to its current value), so that rclpy's read-only, type, range and
    undeclared checks, whose reasons are not ours, pass it on and ``_validate`` refuses it.
    """

    def __init__(self, carrier: Parameter[Any], reason: str) -> None:
        super().__init__(carrier.name, value=carrier.value)
        self.reason = reason


class ParameterSet:
    """The declared parameters of a node and their current (last good) values.

    Start-up refusals raise one ``StartupError`` holding them all, or, with ``collect_errors``,
    are left in ``errors`` for a node that reports them its own way; a refused parameter keeps
    its default in ``values``. ``on_change(name, value)`` is called after each
    accepted run-time change.
    """

    def __init__(self, node: Node, specs: Sequence[ParameterSpec], *, collect_errors: bool = False) -> None:
        self._specs = {spec.name: spec for spec in specs}
        self._node = node
        self.on_change: Callable[[str, Any], None] | None = None
        self.errors: list[str] = []
        overrides: dict[str, Parameter[Any]] = getattr(node, "_parameter_overrides", {})
        for spec in specs:
            if spec.name in overrides:
                value = spec.coerce(overrides[spec.name].value)
                reason = spec.refusal(value)
                if reason is None:
                    overrides[spec.name] = Parameter(spec.name, value=value)
                else:
                    self.errors.append(reason)
                    del overrides[spec.name]
        node.add_pre_set_parameters_callback(self._before_set)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._applied)
        self.values: dict[str, Any] = {}
        for spec in specs:
            default = spec.default if spec.value_type is None else spec.value_type
            value = node.declare_parameter(spec.name, default, spec.descriptor()).value
            if value is None:  # declared by type and not overridden
                value = spec.default
            self.values[spec.name] = list(value) if isinstance(spec.default, list) else value
        unknown = sorted(name for name in overrides
                         if name not in self._specs and name not in _BUILT_IN
                         and not name.startswith("qos_overrides."))
        for name in unknown:
            self.errors.append(self._unknown(name, overrides[name].value))
        if self.errors and not collect_errors:
            raise StartupError(*self.errors)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _before_set(self, parameters: list[Parameter[Any]]) -> list[Parameter[Any]]:
        """Coerce integers for doubles; turn any other refusal into a ``_Refused`` carrying our
        reason, naming the parameter, the value and what is allowed."""
        out: list[Parameter[Any]] = []
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if spec is None:
                if self._node.has_parameter(parameter.name) or parameter.name in _BUILT_IN:
                    out.append(parameter)  # declared by rclpy itself: its rules
                else:
                    out.append(self._refused(parameter, self._unknown(parameter.name, parameter.value)))
                continue
            value = spec.coerce(parameter.value)
            reason = spec.refusal(value)
            if reason is None and spec.read_only:
                reason = (f"parameter {spec.name}={value!r} refused: allowed only at start-up, it is "
                          f"read-only (--ros-args -p {spec.name}:=...)")
            if reason is None:
                out.append(Parameter(spec.name, value=value))
            else:
                out.append(self._refused(parameter, reason))
        return out

    def _refused(self, parameter: Parameter[Any], reason: str) -> Parameter[Any]:
        if self._node.has_parameter("use_sim_time"):
            return _Refused(self._node.get_parameter("use_sim_time"), reason)
        spec = self._specs.get(parameter.name)
        if spec is not None and not spec.read_only:  # a no-op set of the parameter itself
            return _Refused(Parameter(spec.name, value=self.values[spec.name]), reason)
        return parameter  # nothing to carry the reason: rclpy refuses it in its own words

    def _unknown(self, name: str, value: Any) -> str:
        return (f"parameter {name}={value!r} refused: {self._node.get_name()} has no parameter "
                f"{name!r}; it accepts {', '.join(sorted(self._specs))}")

    def _validate(self, parameters: list[Parameter[Any]]) -> SetParametersResult:
        refused = [parameter.reason for parameter in parameters if isinstance(parameter, _Refused)]
        if refused:
            return SetParametersResult(successful=False, reason="; ".join(refused))
        for parameter in parameters:
            if parameter.type_ == Parameter.Type.NOT_SET:  # declared by type, no override
                continue
            spec = self._specs.get(parameter.name)
            reason = None if spec is None else spec.refusal(parameter.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _applied(self, parameters: list[Parameter[Any]]) -> None:
        for parameter in parameters:
            if parameter.name in self._specs:
                self.values[parameter.name] = parameter.value
                if self.on_change is not None:
                    self.on_change(parameter.name, parameter.value)
