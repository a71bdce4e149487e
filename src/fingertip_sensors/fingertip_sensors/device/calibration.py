"""Counts to SI: a sensor's calibration file (matrix or per-axis scale, offset, temperature terms).

The YAML format is documented in the package README. In short::

    sensor: free text
    channels: 3                     # A/D channels per sample
    outputs: [force.x, force.z, torque.y]
    matrix: [[...], [...], [...]]   # SI per count, outputs x channels   (or)
    scale: [...]                    # SI per count, one per channel, outputs == channels
    offset: [...]                   # counts, subtracted before the matrix
    rated: [...]                    # |value| in SI beyond which a sample is flagged
    adc_range: [-32768, 32767]      # counts at which the A/D clips
    temperature:                    # optional: only for sensors that report it
      scale: 0.01                   # degC per count
      offset: 0.0                   # degC at 0 counts
      reference: 25.0               # degC at which matrix and offset hold
      zero_drift: [...]             # SI per K, per output
      span_drift: [...]             # 1/K, per output
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import reduce
from operator import add, gt, mul, sub
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fingertip_sensors.device.frame import TEMPERATURE_COUNTS, FrameLayout

WRENCH_FIELDS: tuple[str, ...] = ("force.x", "force.y", "force.z", "torque.x", "torque.y", "torque.z")


class CalibrationError(ValueError):
    """A calibration file that cannot be used; the message names the file, the key and the rule."""


@dataclass(frozen=True)
class TemperatureModel:
    scale: float
    offset: float
    reference: float
    zero_drift: tuple[float, ...]
    span_drift: tuple[float, ...]

    def celsius(self, counts: int) -> float:
        return self.scale * counts + self.offset


class Calibration:
    """A validated calibration; ``to_si`` is the hot path and uses plain Python for small sizes."""

    def __init__(
        self,
        *,
        sensor: str,
        outputs: Sequence[str],
        matrix: Sequence[Sequence[float]],
        offset: Sequence[float],
        rated: Sequence[float],
        adc_range: tuple[int, int],
        temperature: TemperatureModel | None = None,
        source: str = "<memory>",
    ) -> None:
        self.sensor = sensor
        self.source = source
        self.outputs: tuple[str, ...] = tuple(outputs)
        self.matrix: tuple[tuple[float, ...], ...] = tuple(tuple(float(v) for v in row) for row in matrix)
        self.offset: tuple[float, ...] = tuple(float(v) for v in offset)
        self.rated: tuple[float, ...] = tuple(float(v) for v in rated)
        self.adc_range = (int(adc_range[0]), int(adc_range[1]))
        self.temperature = temperature
        self._check()
        channels = len(self.offset)
        self.layout = FrameLayout(len(self.offset), with_temperature=temperature is not None)
        self._pinv = np.linalg.pinv(np.array(self.matrix, dtype=float))
        diagonal = len(self.matrix) == channels and all(
            v == 0.0 for i, row in enumerate(self.matrix) for j, v in enumerate(row) if i != j
        )
        # A diagonal matrix (a ``scale`` file) is one multiplication per channel in ``to_si``.
        self._scale: tuple[float, ...] | None = (
            tuple(row[i] for i, row in enumerate(self.matrix)) if diagonal else None
        )
        self._converter: Converter | None = None

    def _fail(self, key: str, problem: str) -> CalibrationError:
        return CalibrationError(f"calibration {self.source}: {key}: {problem}")

    def _check(self) -> None:
        channels = len(self.offset)
        if not 1 <= channels <= 16:
            raise self._fail("offset", f"has {channels} entries; 1..16 channels are allowed")
        unknown = [o for o in self.outputs if o not in WRENCH_FIELDS]
        if unknown or not self.outputs or len(set(self.outputs)) != len(self.outputs):
            raise self._fail("outputs", f"{list(self.outputs)} must be distinct names from {WRENCH_FIELDS}")
        if len(self.matrix) != len(self.outputs) or any(len(r) != channels for r in self.matrix):
            raise self._fail("matrix", f"must be {len(self.outputs)} rows (outputs) x {channels} columns")
        if len(self.rated) != len(self.outputs) or not all(r > 0 and math.isfinite(r) for r in self.rated):
            raise self._fail("rated", f"{list(self.rated)} must be {len(self.outputs)} positive, finite")
        if self.adc_range[0] >= self.adc_range[1]:
            raise self._fail("adc_range", f"{list(self.adc_range)} must be [low, high] with low < high")
        finite = [v for row in self.matrix for v in row] + list(self.offset)
        if not all(math.isfinite(v) for v in finite):
            raise self._fail("matrix/offset", "must be finite numbers")
        if self.temperature is not None:
            t = self.temperature
            for key, values in (("zero_drift", t.zero_drift), ("span_drift", t.span_drift)):
                if len(values) != len(self.outputs) or not all(math.isfinite(v) for v in values):
                    raise self._fail(f"temperature.{key}", f"must be {len(self.outputs)} finite values")
            # Compensation divides by 1 + s (T - T_ref): it must stay positive for every reading
            # a codec can deliver, or one odd temperature sample would divide by zero (or flip
            # the sign of the force) in the reader thread.
            lo, hi = sorted(t.celsius(c) for c in TEMPERATURE_COUNTS)
            for i, s in enumerate(t.span_drift):
                worst = min(1.0 + s * (lo - t.reference), 1.0 + s * (hi - t.reference))
                if not worst > 0.0:
                    at = lo if 1.0 + s * (lo - t.reference) == worst else hi
                    raise self._fail(
                        f"temperature.span_drift[{i}]",
                        f"{s!r} 1/K makes the span factor 1 + s (T - {t.reference:g} degC) = {worst:.3g} "
                        f"at T = {at:.4g} degC, inside the readable range [{lo:.4g}, {hi:.4g}] degC; "
                        "allowed: > 0 over that range")

    def celsius(self, temperature_counts: int | None) -> float | None:
        if self.temperature is None or temperature_counts is None:
            return None
        return self.temperature.celsius(temperature_counts)

    def to_si(self, counts: Sequence[int], temperature_counts: int | None = None) -> tuple[float, ...]:
        """SI values of ``outputs`` for one sample (temperature-compensated when the sensor has it).

        The per-sample hot path: plain floats through ``map`` (numpy costs microseconds per call
        on vectors of three).
        """
        if len(counts) != len(self.offset):
            wanted = len(self.offset)
            raise ValueError(f"sample has {len(counts)} channels, calibration {self.source} wants {wanted}")
        if self._scale is not None:
            values = list(map(mul, map(sub, counts, self.offset), self._scale))
        else:
            centred = tuple(map(sub, counts, self.offset))
            # Left to right (not sum(), which compensates float rounding from Python 3.12 on): the
            # same arithmetic as ``converter``.
            values = [reduce(add, map(mul, row, centred), 0.0) for row in self.matrix]
        t = self.temperature
        if t is not None and temperature_counts is not None:
            delta = t.celsius(temperature_counts) - t.reference
            values = [
                (v - z * delta) / (1.0 + s * delta)
                for v, z, s in zip(values, t.zero_drift, t.span_drift, strict=True)
            ]
        return tuple(values)

    def to_counts(
        self, values: Sequence[float], celsius: float | None = None
    ) -> tuple[tuple[int, ...], int | None]:
        """The counts (rounded, clipped to the A/D range) a sensor at ``celsius`` would send for ``values``.

        The emulator uses this inverse; with more channels than outputs it is the least-squares one.
        """
        v = np.asarray(values, dtype=float)
        temperature_counts: int | None = None
        t = self.temperature
        if t is not None:
            actual = t.reference if celsius is None else celsius
            delta = actual - t.reference
            v = v * (1.0 + np.asarray(t.span_drift) * delta) + np.asarray(t.zero_drift) * delta
            temperature_counts = round((actual - t.offset) / t.scale)
        raw = self._pinv @ v + np.asarray(self.offset)
        low, high = self.adc_range
        counts = tuple(int(min(max(round(float(c)), low), high)) for c in raw)
        return counts, temperature_counts

    def converter(self) -> Converter:
        """``to_si`` and ``saturated`` fused into one function for this calibration's numbers.

        The driver's per-sample hot path: ``convert(counts, temperature_counts)`` returns
        ``(values, saturated)`` equal to ``(to_si(counts, t), saturated(counts, to_si(counts, t)))``
        (same operations in the same order, so the same floats). It is generated source, as
        ``collections.namedtuple`` does: the matrix, offsets and limits become literals and the
        channels plain locals, so a sample takes a dozen arithmetic steps in one call instead of
        several calls, ``map`` objects and temporary tuples; at 1 kHz, after each wake-up the
        interpreter runs with cold caches and every such step costs several times its hot price.
        ``counts`` must have one entry per channel (a decoder of this layout guarantees it).
        """
        if self._converter is None:
            self._converter = _compile_converter(self)
        return self._converter

    def saturated(self, counts: Sequence[int], values: Sequence[float]) -> bool:
        """True when the A/D clipped or any output lies beyond its rated range."""
        low, high = self.adc_range
        if min(counts) <= low or max(counts) >= high:
            return True
        return any(map(gt, map(abs, values), self.rated))

    def quantum(self) -> tuple[float, ...]:
        """The SI change one count on each channel can make in each output (for tolerances)."""
        return tuple(sum(abs(m) for m in row) for row in self.matrix)


Converter = Callable[[Sequence[int], "int | None"], tuple[tuple[float, ...], bool]]
"""``(counts, temperature_counts) -> (SI values, saturated)``: see ``Calibration.converter``."""


def _compile_converter(calibration: Calibration) -> Converter:
    # Every number is written with repr(), which round-trips a float exactly; validation made them
    # all finite, so no inf/nan literal can appear. Terms that cannot change the result are left
    # out: a zero offset (c - 0.0 is c as a float, and float * int converts the int exactly) and a
    # zero matrix entry (adding +-0.0 to a sum changes at most the sign of a zero result).
    cal = calibration
    channels = len(cal.offset)
    names = [f"c{j}" for j in range(channels)]
    lines = ["def convert(counts, temperature_counts):", f"    {', '.join(names)}, = counts"]
    low, high = cal.adc_range
    clipped = " or ".join(f"{c} <= {low} or {c} >= {high}" for c in names)
    # The A/D clips on the raw counts, before the offset is taken off them.
    lines.append(f"    clipped = {clipped}")
    for j, o in enumerate(cal.offset):
        if o != 0.0:
            lines.append(f"    c{j} = c{j} - {o!r}")
    for i, row in enumerate(cal.matrix):
        if cal._scale is not None:  # diagonal: as to_si, (c - offset) * scale
            terms = [f"c{i} * {row[i]!r}"]
        else:
            terms = [f"{m!r} * c{j}" for j, m in enumerate(row) if m != 0.0] or ["0.0"]
        lines.append(f"    v{i} = {' + '.join(terms)}")
    t = cal.temperature
    if t is not None:
        lines.append("    if temperature_counts is not None:")
        lines.append(f"        delta = {t.scale!r} * temperature_counts + {t.offset!r} - {t.reference!r}")
        for i, (z, s) in enumerate(zip(t.zero_drift, t.span_drift, strict=True)):
            lines.append(f"        v{i} = (v{i} - {z!r} * delta) / (1.0 + {s!r} * delta)")
    values = [f"v{i}" for i in range(len(cal.outputs))]
    # abs(v) > rated, written as two comparisons (a NaN compares False either way, as abs does).
    beyond = " or ".join(f"{v} > {r!r} or {v} < {-r!r}" for v, r in zip(values, cal.rated, strict=True))
    lines.append(f"    return ({', '.join(values)},), bool(clipped or {beyond})")
    namespace: dict[str, Any] = {}
    exec("\n".join(lines), namespace)  # source built above from validated floats only
    convert: Converter = namespace["convert"]
    convert.__doc__ = f"counts to (SI, saturated) for calibration {cal.source}"
    return convert


def shipped_calibration(name: str) -> str:
    """Path of a calibration file shipped in the package's share/config (e.g. ``"pd3.yaml"``)."""
    try:
        from ament_index_python.packages import (  # noqa: PLC0415  # optional outside a ROS install
            PackageNotFoundError,
            get_package_share_directory,
        )

        return str(Path(get_package_share_directory("fingertip_sensors")) / "config" / name)
    except (ImportError, PackageNotFoundError):
        # A source tree without the overlay: the file beside the package.
        return str(Path(__file__).resolve().parents[1] / "config" / name)


def _floats(doc: dict[str, Any], key: str, source: str) -> list[float]:
    value = doc.get(key)
    if not isinstance(value, list) or not all(isinstance(v, int | float) for v in value):
        raise CalibrationError(f"calibration {source}: {key}: {value!r} must be a list of numbers")
    return [float(v) for v in value]


def _where(mark: Any) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}"


def _yaml_problem(error: yaml.YAMLError) -> str:
    """A YAML syntax error in one line: where it is, what is wrong, and what it was inside."""
    if not isinstance(error, yaml.MarkedYAMLError) or error.problem_mark is None:
        return f"not valid YAML: {' '.join(str(error).split())}"
    problem = f"not valid YAML at {_where(error.problem_mark)}: {error.problem}"
    if error.context:
        begun = f" begun at {_where(error.context_mark)}" if error.context_mark is not None else ""
        problem += f" ({error.context}{begun})"
    return problem


def load_calibration(path: str | Path) -> Calibration:
    """Read and validate a calibration YAML file."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise CalibrationError(f"calibration {source}: cannot be read: {error.strerror or error}") from error
    except UnicodeDecodeError as error:
        raise CalibrationError(f"calibration {source}: cannot be read: not UTF-8 text ({error.reason} "
                               f"at byte {error.start})") from error
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise CalibrationError(f"calibration {source}: {_yaml_problem(error)}") from error
    if not isinstance(doc, dict):
        raise CalibrationError(f"calibration {source}: must be a mapping, got {type(doc).__name__}")
    return calibration_from_dict(doc, source)


def calibration_from_dict(doc: dict[str, Any], source: str = "<memory>") -> Calibration:
    """Build a calibration from the parsed YAML mapping."""
    outputs = doc.get("outputs")
    if not isinstance(outputs, list) or not all(isinstance(o, str) for o in outputs):
        raise CalibrationError(f"calibration {source}: outputs: {outputs!r} must be a list of field names")
    offset = _floats(doc, "offset", source)
    channels = doc.get("channels", len(offset))
    if channels != len(offset):
        raise CalibrationError(f"calibration {source}: channels: {channels!r} but offset has {len(offset)}")
    if ("matrix" in doc) == ("scale" in doc):
        raise CalibrationError(f"calibration {source}: give exactly one of 'matrix' or 'scale'")
    if "scale" in doc:
        scale = _floats(doc, "scale", source)
        if len(scale) != len(offset) or len(outputs) != len(offset):
            raise CalibrationError(
                f"calibration {source}: scale: needs one entry per channel and outputs == channels"
            )
        matrix = [[s if i == j else 0.0 for j in range(len(scale))] for i, s in enumerate(scale)]
    else:
        rows = doc["matrix"]
        if not isinstance(rows, list) or not all(
            isinstance(r, list) and all(isinstance(v, int | float) for v in r) for r in rows
        ):
            raise CalibrationError(f"calibration {source}: matrix: must be a list of rows of numbers")
        matrix = [[float(v) for v in r] for r in rows]
    adc = doc.get("adc_range", [-32768, 32767])
    if not isinstance(adc, list) or len(adc) != 2 or not all(isinstance(v, int) for v in adc):
        raise CalibrationError(f"calibration {source}: adc_range: {adc!r} must be [low, high] integers")
    temperature = None
    tdoc = doc.get("temperature")
    if tdoc is not None:
        if not isinstance(tdoc, dict):
            raise CalibrationError(f"calibration {source}: temperature: must be a mapping")
        try:
            t_scale = float(tdoc["scale"])
            temperature = TemperatureModel(
                scale=t_scale,
                offset=float(tdoc.get("offset", 0.0)),
                reference=float(tdoc.get("reference", 25.0)),
                zero_drift=tuple(_floats(tdoc, "zero_drift", source)),
                span_drift=tuple(_floats(tdoc, "span_drift", source)),
            )
        except (KeyError, TypeError, ValueError) as error:
            raise CalibrationError(f"calibration {source}: temperature: {error}") from error
        if t_scale == 0.0 or not math.isfinite(t_scale):
            raise CalibrationError(f"calibration {source}: temperature.scale: {t_scale} must be finite, != 0")
    return Calibration(
        sensor=str(doc.get("sensor", "")),
        outputs=outputs,
        matrix=matrix,
        offset=offset,
        rated=_floats(doc, "rated", source),
        adc_range=(adc[0], adc[1]),
        temperature=temperature,
        source=source,
    )
