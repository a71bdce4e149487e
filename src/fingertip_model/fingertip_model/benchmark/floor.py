"""The cost floor: one explicit step of the chain in compiled code, timed per cantilever.

Semi-implicit Euler with friction ``-mu F_n sign(v)``: the least work any step of this chain
can do. One pass over the ends: each end's new velocity from the old displacements (its own
and its neighbours', carried in registers, so the update in place reads no new one), then its
new displacement, with dt / m formed once outside the loop. One pass, because a force loop
followed by a position loop reads every displacement twice; dt / m beforehand, because a
division is the dearest operation of the step. A floor that did more than it must would
flatter the stepper, whose cost per cantilever per step is compared with it.
Compiled with numba (``cache=True``) when numba imports; without numba the floor is not
measured (a Python loop is not a floor).
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from fingertip_model._jit import NUMBA_AVAILABLE, compiled
from fingertip_model.benchmark.records import FloorTiming

__all__ = ["explicit_floor_ns"]

FloatArray = NDArray[np.float64]


def _explicit_steps(  # noqa: PLR0917 - a numba kernel takes its arrays positionally
        u: FloatArray, v: FloatArray, dt_m: FloatArray, kb: FloatArray, ks: float,
        lim: FloatArray, dt: float, s0: float, sd: float, steps: int) -> float:
    n = u.shape[0]
    s = s0
    if n == 0:
        return s
    for _ in range(steps):
        s += dt * sd
        u_left = 0.0  # the old displacement of end i - 1
        ui = u[0]
        for i in range(n):
            f = kb[i] * (s - ui)
            if i > 0:
                f += ks * (u_left - ui)
            u_right = 0.0
            if i < n - 1:
                u_right = u[i + 1]
                f += ks * (u_right - ui)
            vi = v[i]
            if vi > 0.0:
                f -= lim[i]
            elif vi < 0.0:
                f += lim[i]
            vi += f * dt_m[i]
            v[i] = vi
            u[i] = ui + dt * vi
            u_left = ui
            ui = u_right
    return s


def explicit_floor_ns(n: int, steps: int, *, repeats: int = 5) -> FloorTiming | None:
    """Median CPU nanoseconds per cantilever per explicit step at ``n`` ends (None w/o numba)."""
    if not NUMBA_AVAILABLE:
        return None
    t0 = time.process_time()
    kernel = compiled(_explicit_steps)
    dt = 1e-7
    u = np.zeros(n)
    v = np.zeros(n)
    dt_m = np.full(n, dt / 3e-5)
    kb = np.full(n, 2.0)
    lim = np.full(n, 1e-2)
    kernel(u, v, dt_m, kb, 600.0, lim, dt, 0.0, 2e-3, 1)
    compile_s = time.process_time() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.process_time()
        kernel(u, v, dt_m, kb, 600.0, lim, dt, 0.0, 2e-3, steps)
        runs.append(time.process_time() - t0)
    med = float(np.median(runs))
    return {"n": n, "steps": steps, "median_s": med, "ns_per_cantilever_step": med / (n * steps) * 1e9,
            "first_call_s": compile_s}
