"""Optional numba, decided in one place: which backends exist, and how a kernel is compiled.

Every compiled loop of the package (the stepper's kernel, the event solver's sweep, the naive
scheme, the benchmark's explicit floor) is written once as plain Python and runs either as it is
(``backend="python"``) or compiled by numba (``backend="numba"``). The rules are the same for all:

* ``backend=None`` picks numba when it imports, else Python; asking for ``"numba"`` where it
  does not import is an error, never a silent fallback;
* a kernel is compiled on first use with ``cache=True`` (loaded from numba's on-disk cache
  after the first time) and ``nogil=True``; never ``fastmath``, which would reorder sums and let
  results depend on the backend;
* a helper that kernels call is marked :func:`jitable`: compiled into its caller there, and
  still a Python function when called from Python.

numba's cache is invalidated only by a change to the file that defines the compiled function,
and it freezes the module globals the kernel reads: a kernel, the helpers it calls and the
constants it indexes with therefore live in one file.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Final, Literal, TypeVar

__all__ = ["NUMBA_AVAILABLE", "Backend", "compiled", "jitable", "kernel_for", "resolve_backend"]

Backend = Literal["numba", "python"]
F = TypeVar("F", bound=Callable[..., Any])

_numba: Any
_register_jitable: Any
try:  # numba is optional: without it every kernel runs as plain Python.
    import numba as _numba
    from numba.extending import register_jitable as _register_jitable
except ImportError:  # pragma: no cover - numba is in the lock file
    _numba = None
    _register_jitable = None

NUMBA_AVAILABLE: Final[bool] = _numba is not None

# Compiled kernels by their Python function, built on first use.
_COMPILED: dict[Callable[..., Any], Any] = {}


def jitable(fn: F) -> F:
    """Mark a helper of compiled kernels; it stays the same Python function for Python callers."""
    if _register_jitable is not None:
        _register_jitable(fn)
    return fn


def compiled(fn: F) -> F:
    """``fn`` compiled by numba with the package's options (cached; needs numba)."""
    kernel = _COMPILED.get(fn)
    if kernel is None:
        if _numba is None:
            raise RuntimeError(f"{fn.__name__}: numba is not importable here; use backend='python'")
        kernel = _numba.njit(cache=True, nogil=True)(fn)
        _COMPILED[fn] = kernel
    return kernel  # type: ignore[no-any-return]


def resolve_backend(backend: str | None) -> Backend:
    """The backend a run uses: numba when available for ``None``; a bad or missing one refused."""
    if backend is None:
        return "numba" if NUMBA_AVAILABLE else "python"
    if backend not in ("numba", "python"):
        raise ValueError(f"backend = {backend!r}: must be 'numba' or 'python'")
    if backend == "numba" and not NUMBA_AVAILABLE:
        raise ValueError("backend = 'numba': numba is not importable here; use 'python'")
    return "numba" if backend == "numba" else "python"


def kernel_for(fn: F, backend: Backend) -> F:
    """``fn`` itself for the Python backend, compiled for numba."""
    return compiled(fn) if backend == "numba" else fn
