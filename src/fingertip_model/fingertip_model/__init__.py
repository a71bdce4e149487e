"""Cantilever-chain model of a soft fingertip (pure Python core; imports no rclpy).

``simulate(scene, solver="event")`` runs one scene with a registered solver; see
``fingertip_model.solvers`` for the registry and docs/MODEL_API.md for the contract.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fingertip_model.result import Result
from fingertip_model.scene import Scene, SceneError, load_scene

__all__ = ["Result", "Scene", "SceneError", "load_scene", "simulate"]


def simulate(scene: Scene | str | Path, solver: str = "event", **options: Any) -> Result:
    """Simulate a scene (a Scene, a shipped scene name or a YAML path) with the named solver."""
    # Imported here: solver modules import this package, so the registry loads after it.
    from fingertip_model.solvers import get_solver  # noqa: PLC0415

    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    return get_solver(solver)(scene, **options)
