"""The fingertip as the user believes it is: a YAML file of seven keys, nothing about friction.

Keys: ``name``, ``radius``, ``dr``, ``dr0``, ``l0``, ``youngs_modulus``, ``density`` (numbers in
SI or strings with units, as scene files take them). The pressing depth comes from the stage;
mu is never asked for.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from fingertip_model.scene import Scene, SceneError, scene_from_mapping

__all__ = ["FINGERTIP_KEYS", "Fingertip", "FingertipError", "load_fingertip"]

FINGERTIP_KEYS = ("name", "radius", "dr", "dr0", "l0", "youngs_modulus", "density")


class FingertipError(ValueError):
    """A fingertip file is unreadable or holds a key or value it may not."""


@dataclass(frozen=True)
class Fingertip:
    """The believed fingertip; ``scene(depth, mu)`` is the model scene it gives at a depth."""

    name: str
    radius: float
    dr: float
    dr0: float
    l0: float
    youngs_modulus: float
    density: float

    def scene(self, depth: float, mu_s: float = 1.0, mu_k: float | None = None) -> Scene:
        return Scene(
            radius=self.radius,
            depth=depth,
            dr=self.dr,
            dr0=self.dr0,
            l0=self.l0,
            youngs_modulus=self.youngs_modulus,
            density=self.density,
            mu_s=mu_s,
            mu_k=mu_s if mu_k is None else mu_k,
            name=self.name,
        )


def fingertip_from_mapping(data: Mapping[str, Any], *, source: str = "<fingertip>") -> Fingertip:
    if not isinstance(data, Mapping):
        raise FingertipError(
            f"{source}: got {type(data).__name__}; allowed: a mapping of {list(FINGERTIP_KEYS)}"
        )
    unknown = sorted(str(k) for k in data if k not in FINGERTIP_KEYS)
    if unknown:
        raise FingertipError(
            f"{source}: key {unknown[0]!r} = {data[unknown[0]]!r} is not a fingertip key; "
            f"allowed: {', '.join(FINGERTIP_KEYS)} (never mu: the detector estimates it)"
        )
    missing = [k for k in FINGERTIP_KEYS[1:] if k not in data]
    if missing:
        raise FingertipError(
            f"{source}: missing {', '.join(missing)}; a fingertip file gives all of "
            f"{', '.join(FINGERTIP_KEYS[1:])}"
        )
    values = {k: data[k] for k in FINGERTIP_KEYS[1:]}
    try:
        # The scene parser converts units and validates; the depth (from the stage later) only
        # has to satisfy its checks here.
        scene = scene_from_mapping({**values, "depth": 1e-9}, name=str(data.get("name", "fingertip")))
    except SceneError as error:
        raise FingertipError(f"{source}: {error}") from error
    return Fingertip(
        name=scene.name,
        radius=scene.radius,
        dr=scene.dr,
        dr0=scene.dr0,
        l0=scene.l0,
        youngs_modulus=scene.youngs_modulus,
        density=scene.density,
    )


def load_fingertip(path: str | Path) -> Fingertip:
    """Read a fingertip file; every error names the file, the key and what is allowed."""
    p = Path(path)
    if not p.is_file():
        raise FingertipError(f"fingertip file {str(p)!r}: not an existing file")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise FingertipError(f"fingertip file {str(p)!r}: not valid YAML{where}") from error
    return fingertip_from_mapping(data if data is not None else {}, source=f"fingertip file {str(p)!r}")
