"""Solver registry: name -> callable(scene, **options) -> Result.

A solver module registers itself with ``@register("name")``; :func:`fingertip_model.simulate`
looks the name up here. Modules listed in ``_MODULES`` are imported lazily on first use, so a
missing optional module (one still being written) costs nothing until someone asks for it.

The registry also checks every call's options, in one place for every solver: a solver
accepts its keyword-only parameters (or the names it declares, ``register(name,
options=...)``, when it forwards ``**options``), and an unknown one is refused with a message
that names it, its value and the accepted names (:func:`solver_options` lists them).
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Protocol, TypeVar, cast

from fingertip_model.result import Result
from fingertip_model.scene import Scene

__all__ = ["SOLVERS", "Solver", "available", "check_options", "get_solver", "keyword_options", "register",
           "solver_options"]


class Solver(Protocol):
    def __call__(self, scene: Scene, /, **options: Any) -> Result: ...


F = TypeVar("F", bound=Callable[..., Result])

SOLVERS: dict[str, Solver] = {}
# Solver name -> the option names it accepts, in the order of its signature.
_OPTIONS: dict[str, tuple[str, ...]] = {}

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


def keyword_options(fn: Callable[..., Any], *, exclude: Iterable[str] = ()) -> tuple[str, ...]:
    """The keyword-only parameters of ``fn`` (its options), less ``exclude``."""
    params = inspect.signature(fn).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        raise TypeError(f"{fn.__name__} takes **options: its accepted names must be declared")
    skip = set(exclude)
    return tuple(p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY and p.name not in skip)


def check_options(solver: str, given: Mapping[str, object], accepted: Iterable[str]) -> None:
    """Refuse options not in ``accepted``: the message names each, its value and the accepted ones."""
    allowed = tuple(accepted)
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        what = ", ".join(f"{key!r} = {given[key]!r}" for key in unknown)
        raise ValueError(f"{solver} solver: unknown option{'s' if len(unknown) > 1 else ''} {what}; "
                         f"allowed: {', '.join(allowed) if allowed else 'none'}")


def register(name: str, *, options: Iterable[str] | None = None) -> Callable[[F], F]:
    """Decorator: make a solver callable available to simulate(scene, solver=name).

    Its options are its keyword-only parameters, or ``options`` where given (a solver that
    forwards ``**options`` must give them). The registered callable, and the one the decorator
    returns, refuse any other option before the solver runs.
    """

    def deco(fn: F) -> F:
        accepted = tuple(options) if options is not None else keyword_options(fn)

        @functools.wraps(fn)
        def checked(scene: Scene, /, **opts: Any) -> Result:
            check_options(name, opts, accepted)
            return fn(scene, **opts)

        SOLVERS[name] = checked
        _OPTIONS[name] = accepted
        return cast(F, checked)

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


def solver_options(name: str) -> tuple[str, ...]:
    """The options the named solver accepts (an unknown solver is refused as in get_solver)."""
    get_solver(name)
    return _OPTIONS[name]


def available() -> list[str]:
    """Names of the solvers whose modules are present."""
    for name in _MODULES:
        _load(name)
    return sorted(SOLVERS)
