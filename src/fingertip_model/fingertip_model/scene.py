"""Scenes: the validated inputs of one simulation (geometry, material, friction, base motion).

A scene is read from YAML. Every value is SI when given as a number; a string may carry a unit
("10 mm", "0.2032 MPa", "2 mm/s"), converted here once so nothing downstream sees units.
Everything is validated before anything runs, and every error names the key, the value and
what is allowed.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from fingertip_model.base_motion import BaseMotion

__all__ = ["INERTIA_CONVENTIONS", "Scene", "SceneError", "load_scene", "scene_from_mapping"]

INERTIA_CONVENTIONS = ("paper", "circular")


class SceneError(ValueError):
    """A scene value is invalid; the message names the key, the value and what is allowed."""

    def __init__(self, key: str, value: object, allowed: str) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        super().__init__(f"scene key {key!r}: got {value!r}; allowed: {allowed}")


# Unit factors to SI, per physical dimension. Only what a scene can sensibly use.
_UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6},
    "pressure": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9, "N/m^2": 1.0, "N/mm^2": 1e6},
    "density": {"kg/m^3": 1.0, "g/cm^3": 1e3, "kg/m3": 1.0, "g/cm3": 1e3},
    "velocity": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3, "um/s": 1e-6},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6},
    "dimensionless": {"": 1.0},
}

_NUMBER_WITH_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S*)\s*$")


@dataclass(frozen=True)
class _Key:
    dimension: str
    description: str


_SCALAR_KEYS: dict[str, _Key] = {
    "radius": _Key("length", "fingertip radius r > 0 [m]"),
    "depth": _Key("length", "pressing depth d_n in (0, radius] [m]"),
    "dr": _Key("length", "cantilever cross-section radius dr > 0 [m]"),
    "dr0": _Key("length", "link-spring cross-section radius dr0 >= 0 [m] (0: no link springs)"),
    "l0": _Key("length", "cantilever spacing l0 > 0 [m]"),
    "youngs_modulus": _Key("pressure", "Young's modulus E > 0 [Pa]"),
    "density": _Key("density", "density rho > 0 [kg/m^3]"),
    "mu_s": _Key("dimensionless", "static friction coefficient mu_s >= mu_k"),
    "mu_k": _Key("dimensionless", "kinetic friction coefficient mu_k >= 0"),
    "damping_ratio": _Key("dimensionless", "damping ratio zeta >= 0"),
    "velocity": _Key("velocity", "drag velocity v of the ramp s = v t [m/s], finite"),
    "duration": _Key("time", "simulated time after the press > 0 [s]"),
}
_OTHER_KEYS = {"name": "a string", "inertia": "one of 'paper', 'circular'",
               "mu": "a shorthand setting mu_s = mu_k", "base_motion": "a recorded trajectory"}
_ALLOWED_KEYS = sorted([*_SCALAR_KEYS, *_OTHER_KEYS])


def _to_si(key: str, value: object) -> float:
    dim = _SCALAR_KEYS[key].dimension
    units = _UNITS[dim]
    allowed = _SCALAR_KEYS[key].description
    if isinstance(value, bool):
        raise SceneError(key, value, f"a number ({allowed})")
    if isinstance(value, int | float):
        number = float(value)
    elif isinstance(value, str):
        match = _NUMBER_WITH_UNIT.match(value)
        if match is None:
            if value.strip().lower() in ("nan", "inf", "-inf", "+inf", "infinity", ".nan", ".inf"):
                raise SceneError(key, value, f"a finite number ({allowed})")
            raise SceneError(key, value, f"a number, optionally with a unit of {dim} "
                             f"({', '.join(u for u in units if u) or 'none'}); {allowed}")
        unit = match.group(2)
        if unit == "":
            units = {"": 1.0}  # a bare number in a string (YAML reads 1e-3 as text) is SI
        if unit not in units:
            raise SceneError(key, value, f"a unit of {dim}: "
                             f"{', '.join(repr(u) for u in units) if dim != 'dimensionless' else 'no unit'}")
        number = float(match.group(1)) * units[unit]
    else:
        raise SceneError(key, value, f"a number ({allowed})")
    if not math.isfinite(number):
        raise SceneError(key, value, f"a finite number ({allowed})")
    return number


@dataclass(frozen=True)
class Scene:
    """One validated scene, in SI units. Build it with :func:`load_scene` or ``Scene(...)``."""

    radius: float = 0.010
    depth: float = 0.002
    dr: float = 0.001
    dr0: float = 0.001
    l0: float = 0.001
    youngs_modulus: float = 0.2032e6
    density: float = 1100.0
    mu_s: float = 0.5
    mu_k: float = 0.5
    damping_ratio: float = 0.0
    inertia: str = "paper"
    velocity: float = 0.002
    duration: float = 3.0
    # A recorded base trajectory (times [s], positions [m]); empty means the ramp s = v t.
    trajectory_times: tuple[float, ...] = field(default=())
    trajectory_positions: tuple[float, ...] = field(default=())
    name: str = "custom"

    def __post_init__(self) -> None:
        _validate(self)

    def replace(self, **changes: Any) -> Scene:
        """A copy with some values changed, validated again."""
        if "mu" in changes:
            mu = changes.pop("mu")
            changes.setdefault("mu_s", mu)
            changes.setdefault("mu_k", mu)
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise SceneError(unknown[0], changes[unknown[0]], f"one of {_ALLOWED_KEYS}")
        return dataclasses.replace(self, **changes)

    def base_motion(self) -> BaseMotion:
        """The base position s(t) and velocity s'(t); the ramp unless a trajectory is given."""
        if self.trajectory_times:
            return BaseMotion.recorded(self.trajectory_times, self.trajectory_positions)
        return BaseMotion.ramp(self.velocity)

    def to_mapping(self) -> dict[str, Any]:
        """The scene as a YAML-ready mapping (SI numbers), accepted back by scene_from_mapping."""
        out: dict[str, Any] = {"name": self.name}
        for key in _SCALAR_KEYS:
            out[key] = getattr(self, key)
        out["inertia"] = self.inertia
        if self.trajectory_times:
            out["base_motion"] = {"times": list(self.trajectory_times),
                                  "positions": list(self.trajectory_positions)}
        return out


def _validate(scene: Scene) -> None:
    for key, spec in _SCALAR_KEYS.items():
        value = getattr(scene, key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise SceneError(key, value, f"a finite number ({spec.description})")
    positive = ("radius", "dr", "l0", "youngs_modulus", "density", "duration")
    for key in positive:
        if getattr(scene, key) <= 0.0:
            raise SceneError(key, getattr(scene, key), _SCALAR_KEYS[key].description)
    if not 0.0 < scene.depth <= scene.radius:
        raise SceneError("depth", scene.depth, f"0 < depth <= radius = {scene.radius!r} m")
    for key in ("dr0", "mu_k", "damping_ratio"):
        if getattr(scene, key) < 0.0:
            raise SceneError(key, getattr(scene, key), _SCALAR_KEYS[key].description)
    if scene.mu_s < scene.mu_k:
        raise SceneError("mu_s", scene.mu_s, f"mu_s >= mu_k = {scene.mu_k!r}")
    if scene.inertia not in INERTIA_CONVENTIONS:
        raise SceneError("inertia", scene.inertia, f"one of {list(INERTIA_CONVENTIONS)}")
    if not isinstance(scene.name, str):
        raise SceneError("name", scene.name, "a string")
    if scene.trajectory_times or scene.trajectory_positions:
        _validate_trajectory(scene.trajectory_times, scene.trajectory_positions)


def _validate_trajectory(times: Sequence[float], positions: Sequence[float]) -> None:
    if len(times) != len(positions) or len(times) < 2:
        raise SceneError("base_motion", {"times": len(times), "positions": len(positions)},
                         "'times' and 'positions' lists of equal length >= 2")
    for name, values in (("base_motion.times", times), ("base_motion.positions", positions)):
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise SceneError(name, v, "finite numbers in SI units (s, m)")
    if times[0] != 0.0:
        raise SceneError("base_motion.times", times[0], "a first time of 0 s (the end of the press)")
    for a, b in itertools.pairwise(times):
        if not b > a:
            raise SceneError("base_motion.times", b, f"strictly increasing times (after {a!r})")


def scene_from_mapping(data: Mapping[str, Any], *, name: str = "custom") -> Scene:
    """A scene from a parsed YAML mapping; unknown keys and bad values raise SceneError."""
    if not isinstance(data, Mapping):
        raise SceneError("<scene>", data, "a mapping of scene keys to values")
    unknown = sorted(str(k) for k in data if k not in _SCALAR_KEYS and k not in _OTHER_KEYS)
    if unknown:
        raise SceneError(unknown[0], data[unknown[0]], f"one of {_ALLOWED_KEYS}")
    values: dict[str, Any] = {"name": str(data.get("name", name))}
    if "mu" in data:
        if "mu_s" in data or "mu_k" in data:
            raise SceneError("mu", data["mu"], "either 'mu' or 'mu_s'/'mu_k', not both")
        mu = _to_si("mu_k", data["mu"])
        values["mu_s"] = values["mu_k"] = mu
    for key in _SCALAR_KEYS:
        if key in data:
            values[key] = _to_si(key, data[key])
    if "mu_s" in data and "mu_k" not in data:
        values["mu_k"] = values["mu_s"]
    if "mu_k" in data and "mu_s" not in data:
        values["mu_s"] = values["mu_k"]
    if "inertia" in data:
        values["inertia"] = data["inertia"]
        if data["inertia"] not in INERTIA_CONVENTIONS:
            raise SceneError("inertia", data["inertia"], f"one of {list(INERTIA_CONVENTIONS)}")
    if "base_motion" in data:
        bm = data["base_motion"]
        if not isinstance(bm, Mapping) or set(bm) != {"times", "positions"}:
            raise SceneError("base_motion", bm, "a mapping with exactly 'times' [s] and 'positions' [m]")
        times, positions = bm["times"], bm["positions"]
        if not isinstance(times, list) or not isinstance(positions, list):
            raise SceneError("base_motion", bm, "'times' and 'positions' as lists of numbers")
        _validate_trajectory(times, positions)
        values["trajectory_times"] = tuple(float(t) for t in times)
        values["trajectory_positions"] = tuple(float(p) for p in positions)
    return Scene(**values)


def load_scene(source: str | Path) -> Scene:
    """A scene by shipped name (e.g. ``"paper"``) or from a YAML file path."""
    text: str
    name: str
    path = Path(source)
    if isinstance(source, str) and not path.suffix and not path.exists():
        shipped = resources.files("fingertip_model") / "scenes" / f"{source}.yaml"
        if not shipped.is_file():
            available = sorted(p.name[:-5] for p in (resources.files("fingertip_model") / "scenes").iterdir()
                               if p.name.endswith(".yaml"))
            raise SceneError("<scene>", source, f"a YAML file path or a shipped scene: {available}")
        text, name = shipped.read_text(encoding="utf-8"), source
    else:
        if not path.is_file():
            raise SceneError("<scene>", str(source), "an existing YAML file")
        text, name = path.read_text(encoding="utf-8"), path.stem
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SceneError("<scene>", str(source), f"valid YAML ({exc})") from exc
    return scene_from_mapping(data if data is not None else {}, name=name)
