"""Solver registry: name -> callable(scene, **options) -> Result.

A solver module registers itself with ``@register("name")``; :func:`fingertip_model.simulate`
looks the name up here. Modules listed in ``_MODULES`` are imported lazily on first use, so a
missing optional module (one still being written) costs nothing until someone asks for it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Protocol

from fingertip_model.result import Result
from fingertip_model.scene import Scene

__all__ = ["SOLVERS", "Solver", "available", "get_solver", "register"]


class Solver(Protocol):
    def __call__(self, scene: Scene, /, **options: Any) -> Result: ...


SOLVERS: dict[str, Solver] = {}

# Solver name -> module that registers it (imported on demand).
_MODULES: dict[str, str] = {
    "event": "fingertip_model.solvers.event",
    "quasistatic": "fingertip_model.solvers.quasistatic",
    "stepper": "fingertip_model.solvers.stepper",
    "naive": "fingertip_model.solvers.naive",
    "radau": "fingertip_model.solvers.ivp",
    "bdf": "fingertip_model.solvers.ivp",
    "lsoda": "fingertip_model.solvers.ivp",
}


def register(name: str) -> Callable[[Solver], Solver]:
    """Decorator: make a solver callable available to simulate(scene, solver=name)."""

    def deco(fn: Solver) -> Solver:
        SOLVERS[name] = fn
        return fn

    return deco


def _load(name: str) -> None:
    module = _MODULES.get(name)
    if module is None or name in SOLVERS:
        return
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise


def get_solver(name: str) -> Solver:
    _load(name)
    if name not in SOLVERS:
        raise ValueError(f"solver: got {name!r}; allowed: {available()}")
    return SOLVERS[name]


def available() -> list[str]:
    """Names of the solvers whose modules are present."""
    for name in _MODULES:
        _load(name)
    return sorted(SOLVERS)
