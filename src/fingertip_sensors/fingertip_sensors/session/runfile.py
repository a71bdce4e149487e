"""The run file: one YAML file that says what a session is (doc/sessions.md is the user's reference).

A session is the fingertip (a model scene), the motion, one data source (a bag, the emulated
rig, live hardware, or none: the model alone) and the outputs wanted (detector, model,
recording, live view). ``load_run_file`` reads and checks the file's shape and values; every
refusal is a ``RunFileError`` whose message names the key (dotted, ``source.rate``), the value and
what is allowed. What needs the machine (does the bag exist, is the port free) is checked by
``session.checks``, before any node starts as well.

Relative paths are taken from the working directory, as the nodes' own path parameters are.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from fingertip_sensors.detection.core import CUES

__all__ = [
    "SENSORS",
    "SOURCE_KINDS",
    "DetectorOutput",
    "HardwareSensor",
    "LiveView",
    "ModelOutput",
    "Record",
    "RunFile",
    "RunFileError",
    "Source",
    "load_run_file",
    "parse_run_file",
]

SENSORS = ("micro_sensor", "load_cell")
SOURCE_KINDS = ("bag", "emulator", "hardware", "none")
_TOP_KEYS = ("session", "fingertip", "motion", "duration", "source", "sensors", "outputs", "output")
_OUTPUT_KEYS = ("detector", "model", "record", "live_view")
_SOURCE_KEYS: dict[str, tuple[str, ...]] = {
    "bag": ("kind", "bag", "rate"),
    "emulator": ("kind",),
    "hardware": ("kind", *SENSORS),
    "none": ("kind",),
}
_HARDWARE_KEYS = ("port", "codec", "calibration", "baud_rate")
_CODECS = ("dle", "hexline", "csv")
_DEFAULT_CODEC = {"micro_sensor": "hexline", "load_cell": "dle"}
_DEFAULT_BAUD = {"micro_sensor": 921600, "load_cell": 460800}
_DETECTOR_KEYS = ("fingertip", "threshold", "cues")
_MODEL_KEYS = ("mu", "dt")
_RECORD_KEYS = ("path", "topics")
_LIVE_VIEW_KEYS = ("host", "port", "topics")


class RunFileError(ValueError):
    """A run file that cannot describe a session; the message names the key, value and what is allowed."""


@dataclass(frozen=True)
class HardwareSensor:
    """One sensor's serial link on live hardware (the driver's parameters of the same names)."""

    port: str
    codec: str
    calibration: str  # "" : the calibration file shipped in share/fingertip_sensors/config
    baud_rate: int


@dataclass(frozen=True)
class Source:
    kind: Literal["bag", "emulator", "hardware", "none"]
    bag: Path | None = None
    rate: float = 1.0
    hardware: Mapping[str, HardwareSensor] = field(default_factory=dict)


@dataclass(frozen=True)
class DetectorOutput:
    fingertip: Path | None = None  # the believed fingertip; None: derived from the run file's scene
    threshold: float | None = None
    cues: tuple[str, ...] | None = None


@dataclass(frozen=True)
class ModelOutput:
    mu: str = "auto"  # auto, scene, or a number as text (the model node's parameter)
    """Not given: auto (estimated from the load cell) where the session has the load cell and
    follows the stage, else scene (the scene's mu_s, mu_k)."""
    dt: float | None = None


@dataclass(frozen=True)
class Record:
    path: Path | None = None  # None: <output>/record
    topics: tuple[str, ...] = ()  # (): what the session itself produces


@dataclass(frozen=True)
class LiveView:
    host: str = "127.0.0.1"
    port: int = 8765
    topics: tuple[str, ...] = ()  # (): the suite's topics


@dataclass(frozen=True)
class RunFile:
    """A checked run file. ``path`` is where it was read from (None for a mapping)."""

    session: str
    fingertip: str
    motion: Literal["stage", "scene"]
    duration: float  # [s]; 0: until the source ends (bag), the scene's drag (model only) or a signal
    source: Source
    sensors: tuple[str, ...]
    detector: DetectorOutput | None
    model: ModelOutput | None
    record: Record | None
    live_view: LiveView | None
    output: Path | None
    path: Path | None = None


def _fail(key: str, value: Any, allowed: str) -> RunFileError:
    return RunFileError(f"key {key!r} = {value!r}: {allowed}")


def _mapping(key: str, value: Any, allowed_keys: Sequence[str]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(key, value, f"must be a mapping with keys {', '.join(allowed_keys)}")
    for k in value:
        if k not in allowed_keys:
            name = f"{key}.{k}" if key else str(k)
            where = f"keys of {key}" if key else "top-level keys"
            raise _fail(name, value[k], f"not a run-file key; allowed {where}: {', '.join(allowed_keys)}")
    return value


def _text(key: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _fail(key, value, "must be a non-empty string")
    return value


def _number(key: str, value: Any, low: float, high: float, *, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(key, value, f"must be a number in {low:g}..{high:g} [{unit}]")
    if not low <= value <= high:
        raise _fail(key, value, f"must be in {low:g}..{high:g} [{unit}]")
    return float(value)


def _integer(key: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise _fail(key, value, f"must be an integer in {low}..{high}")
    return value


def _topics(key: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(t, str) and t for t in value):
        raise _fail(key, value, "must be a list of topic names")
    return tuple(value)


def _switch(key: str, value: Any, keys: Sequence[str]) -> Mapping[str, Any] | None:
    """An output is false/absent (off), true (on, defaults) or a mapping of settings (on)."""
    if value is None or value is False:
        return None
    if value is True:
        return {}
    return _mapping(key, value, keys)


def _source(data: Any) -> Source:
    if isinstance(data, str):
        data = {"kind": data}
    if not isinstance(data, Mapping):
        raise _fail("source", data, f"must be a mapping with a kind from {', '.join(SOURCE_KINDS)}")
    kind = data.get("kind")
    if kind not in SOURCE_KINDS:
        raise _fail("source.kind", kind, f"allowed: {', '.join(SOURCE_KINDS)}")
    _mapping("source", data, _SOURCE_KEYS[kind])
    if kind == "bag":
        if "bag" not in data:
            raise _fail("source.bag", None, "a bag session names its bag (a rosbag2 folder or .mcap file)")
        rate = _number("source.rate", data.get("rate", 1.0), 0.001, 1000.0, unit="-")
        return Source("bag", bag=Path(_text("source.bag", data["bag"])).expanduser(), rate=rate)
    if kind == "hardware":
        links = {}
        for sensor in SENSORS:
            if sensor in data:
                links[sensor] = _hardware(f"source.{sensor}", sensor, data[sensor])
        return Source("hardware", hardware=links)
    return Source(kind)


def _hardware(key: str, sensor: str, data: Any) -> HardwareSensor:
    m = _mapping(key, data, _HARDWARE_KEYS)
    if "port" not in m:
        raise _fail(f"{key}.port", None, "live hardware names each sensor's serial port (e.g. /dev/ttyUSB0)")
    codec = m.get("codec", _DEFAULT_CODEC[sensor])
    if codec not in _CODECS:
        raise _fail(f"{key}.codec", codec, f"allowed: {', '.join(_CODECS)}")
    calibration = m.get("calibration", "")
    if calibration is None:
        calibration = ""
    if not isinstance(calibration, str):
        raise _fail(
            f"{key}.calibration", calibration, "must be a calibration file path (empty: the shipped one)"
        )
    baud = _integer(f"{key}.baud_rate", m.get("baud_rate", _DEFAULT_BAUD[sensor]), 50, 12_000_000)
    return HardwareSensor(_text(f"{key}.port", m["port"]), str(codec), calibration, baud)


def _sensors(data: Any, source: Source) -> tuple[str, ...]:
    if source.kind == "hardware":
        default: Any = list(source.hardware)
    elif source.kind == "none":
        default = []
    else:
        default = list(SENSORS)
    value = data if data is not None else default
    if not isinstance(value, list) or any(s not in SENSORS for s in value) or len(set(value)) != len(value):
        raise _fail("sensors", value, f"must be a list of distinct sensors from {', '.join(SENSORS)}")
    if source.kind == "none" and value:
        raise _fail("sensors", value, "source.kind none has no sensors: leave sensors out or empty")
    if source.kind == "hardware":
        for sensor in value:
            if sensor not in source.hardware:
                raise _fail(
                    f"source.{sensor}", None, f"sensors lists {sensor}: give its port under source.{sensor}"
                )
        for sensor in source.hardware:
            if sensor not in value:
                raise _fail(
                    f"source.{sensor}",
                    dict(source.hardware[sensor].__dict__),
                    f"sensors = {value} does not list {sensor}: add it or remove source.{sensor}",
                )
    return tuple(s for s in SENSORS if s in value)


def _detector(value: Any) -> DetectorOutput | None:
    m = _switch("outputs.detector", value, _DETECTOR_KEYS)
    if m is None:
        return None
    tip = Path(_text("outputs.detector.fingertip", m["fingertip"])).expanduser() if "fingertip" in m else None
    threshold = (
        _number("outputs.detector.threshold", m["threshold"], 2.0, 50.0, unit="sigma")
        if "threshold" in m
        else None
    )
    cues = None
    if "cues" in m:
        cues = m["cues"]
        if not isinstance(cues, list) or not cues or any(c not in CUES for c in cues):
            raise _fail("outputs.detector.cues", cues, f"must be a non-empty list from {', '.join(CUES)}")
        cues = tuple(cues)
    return DetectorOutput(tip, threshold, cues)


def _model(value: Any) -> ModelOutput | None:
    m = _switch("outputs.model", value, _MODEL_KEYS)
    if m is None:
        return None
    if "mu" not in m:
        mu: Any = None
    else:
        mu = m["mu"]
    if mu is None:
        pass
    elif isinstance(mu, bool) or not (mu in ("auto", "scene") or isinstance(mu, int | float)):
        raise _fail("outputs.model.mu", mu, "allowed: auto, scene or a number 0..10")
    elif isinstance(mu, int | float):
        mu = repr(_number("outputs.model.mu", mu, 0.0, 10.0, unit="-"))
    dt = _number("outputs.model.dt", m["dt"], 1e-6, 0.1, unit="s") if "dt" in m else None
    return ModelOutput("" if mu is None else str(mu), dt)


def _record(value: Any) -> Record | None:
    if isinstance(value, str):
        value = {"path": value}
    m = _switch("outputs.record", value, _RECORD_KEYS)
    if m is None:
        return None
    path = Path(_text("outputs.record.path", m["path"])).expanduser() if "path" in m else None
    return Record(path, _topics("outputs.record.topics", m["topics"]) if "topics" in m else ())


def _live_view(value: Any) -> LiveView | None:
    m = _switch("outputs.live_view", value, _LIVE_VIEW_KEYS)
    if m is None:
        return None
    host = _text("outputs.live_view.host", m.get("host", "127.0.0.1"))
    port = _integer("outputs.live_view.port", m.get("port", 8765), 1, 65535)
    view_topics = _topics("outputs.live_view.topics", m["topics"]) if "topics" in m else ()
    return LiveView(host, port, view_topics)


def parse_run_file(data: Any, *, name: str = "session", path: Path | None = None) -> RunFile:
    """Check a run file's content (a mapping, as YAML gives it); see the module docstring."""
    top = _mapping("", data, _TOP_KEYS)
    if "fingertip" not in top:
        raise _fail(
            "fingertip", None, "a run file names its fingertip: a model scene (shipped name or YAML path)"
        )
    if "source" not in top:
        raise _fail(
            "source", None, f"a run file names its data source, kind one of {', '.join(SOURCE_KINDS)}"
        )
    source = _source(top["source"])
    motion_default = "scene" if source.kind == "none" else "stage"
    motion = top.get("motion", motion_default)
    if motion not in ("stage", "scene"):
        raise _fail(
            "motion", motion, "allowed: stage (follow fingertip/stage/position), scene (the scene's drag)"
        )
    outputs = _mapping("outputs", top.get("outputs", {}), _OUTPUT_KEYS)
    detector = _detector(outputs.get("detector"))
    model = _model(outputs.get("model"))
    record = _record(outputs.get("record"))
    live_view = _live_view(outputs.get("live_view"))
    sensors = _sensors(top.get("sensors"), source)
    if model is not None and not model.mu:
        auto = motion == "stage" and "load_cell" in sensors
        model = ModelOutput("auto" if auto else "scene", model.dt)
    if detector is not None and not sensors:
        raise _fail(
            "outputs.detector",
            outputs.get("detector"),
            f"the detector has no force input (sensors = [] with source.kind {source.kind}); "
            "it needs the micro sensor or the load cell",
        )
    if source.kind == "none" and model is not None and motion == "stage":
        raise _fail("motion", motion, "source.kind none publishes no stage: use motion: scene")
    if model is not None and model.mu == "auto" and motion == "stage" and "load_cell" not in sensors:
        raise _fail(
            "outputs.model.mu",
            "auto",
            "mu auto is estimated from the load cell, which sensors "
            f"= {list(sensors)} leaves out: give mu: scene or a number",
        )
    if detector is None and model is None and record is None and live_view is None:
        raise _fail(
            "outputs", dict(outputs), "a session wants at least one of detector, model, record, live_view"
        )
    if source.kind == "none" and model is None:
        raise _fail(
            "outputs.model", outputs.get("model"), "source.kind none is the model alone: set model: true"
        )
    duration = _number("duration", top.get("duration", 0.0), 0.0, 1e6, unit="s")
    session = _text("session", top.get("session", name))
    output = Path(_text("output", top["output"])).expanduser() if "output" in top else None
    return RunFile(
        session,
        _text("fingertip", top["fingertip"]),
        motion,
        duration,
        source,
        sensors,
        detector,
        model,
        record,
        live_view,
        output,
        path,
    )


def load_run_file(path: str | Path) -> RunFile:
    """Read and check a run file; ``RunFileError`` names the file, the key and the value."""
    file = Path(path)
    try:
        data = yaml.safe_load(file.read_text(encoding="utf-8"))
    except OSError as error:
        raise RunFileError(f"run file {str(path)!r}: cannot be read ({error.strerror})") from error
    except yaml.YAMLError as error:
        raise RunFileError(f"run file {str(path)!r}: not valid YAML ({error})") from error
    try:
        return parse_run_file(data if data is not None else {}, name=file.stem, path=file)
    except RunFileError as error:
        raise RunFileError(f"run file {str(path)!r}: {error}") from error
