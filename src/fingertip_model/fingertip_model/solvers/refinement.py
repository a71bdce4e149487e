"""Step-refinement study: are the rising friction curve's fluctuations physical or artefact?

``refinement_study(scene)`` runs the naive scheme and the stepper at dt = 1e-3 .. 1e-6 and the
event solver once, and reports per run: the fluctuation amplitude of the total friction on
the rising part (RMS of its deviation from a 50 ms moving average on [0.1, 0.9] t_A of the
reference, sampled every 0.1 ms), its max deviation from the event solver there, t_A and
whether the run diverged. A correct solver's numbers must settle as dt shrinks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from fingertip_model import simulate
from fingertip_model.result import Result
from fingertip_model.scene import Scene

__all__ = ["refinement_study"]


def _fluctuation(r: Result, grid: np.ndarray, window: int) -> float:
    f = r.sample(grid).total_friction
    smooth = np.convolve(f, np.ones(window) / window, mode="same")
    core = slice(window, len(f) - window)
    return float(np.sqrt(np.mean((f[core] - smooth[core]) ** 2)))


def refinement_study(scene: Scene, dts: Sequence[float] = (1e-3, 1e-4, 1e-5, 1e-6),
                     solvers: Sequence[str] = ("naive", "stepper")) -> list[dict[str, Any]]:
    """One row per (solver, dt) plus the event solver's row; see the module docstring."""
    ref = simulate(scene, solver="event")
    t_a = ref.gross_slip_time if math.isfinite(ref.gross_slip_time) else scene.duration
    grid = np.arange(0.1 * t_a, 0.9 * t_a, 1e-4)
    window = 500
    f_ref = ref.sample(grid).total_friction
    rows = [{"solver": "event", "dt": math.nan, "fluctuation": _fluctuation(ref, grid, window),
             "max_dev_from_event": 0.0, "t_A": ref.gross_slip_time, "diverged": False}]
    for name in solvers:
        for dt in dts:
            r = simulate(scene, solver=name, dt=dt, **({"theta": 0.5} if name == "stepper" else {}))
            diverged = math.isfinite(float(r.stats.get("diverged_at", math.nan)))
            f = r.sample(grid).total_friction
            rows.append({"solver": name, "dt": dt,
                         "fluctuation": math.nan if diverged else _fluctuation(r, grid, window),
                         "max_dev_from_event": float(np.max(np.abs(f - f_ref))) if not diverged else math.nan,
                         "t_A": r.gross_slip_time, "diverged": diverged})
    return rows
