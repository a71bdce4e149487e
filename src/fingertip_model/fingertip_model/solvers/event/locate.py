"""Where a segment ends: the first time one of its constraints reaches zero.

Everything an event depends on (each free end's velocity, each stuck end's required friction)
is a sum of exponentials plus an affine term on the segment. The sweep (``sweep``)
samples those at 1/16 of the shortest free period over one mode of each conjugate pair and
polishes a crossing by safeguarded Newton to ~1e-13 s. It skips what provably cannot reach
zero: a constraint whose affine part stays above the sum of its modal amplitudes is not
sampled until that bound fails, and a dip between two samples is ruled out by a Taylor or
Hermite bound with the modes' derivative bounds.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fingertip_model.solvers.event import sweep
from fingertip_model.solvers.event.closed_form import Segment, stuck_force_affine
from fingertip_model.solvers.event.system import ComplexArray, FloatArray, IntArray, Stats

__all__ = ["Constraints", "constraints", "first_zero"]

# Samples per batch of the sweep. Rows join the sweep at a batch's start once their safe time
# falls inside it, so a batch is how early a row may be sampled before it needs to be: the
# first is small, later ones double up to the grid tables' reach (sweep.TABLE ** 2).
_BATCH_FIRST = 64
_BATCH = 1024
_TIME_TOL = 1e-13  # event location [s]

# a0, a1, Z, end index, kind (0 velocity, 1 force upper, 2 force lower), tolerance.
Constraints = tuple[FloatArray, FloatArray, ComplexArray, IntArray, IntArray, FloatArray]


def constraints(seg: Segment) -> Constraints:
    """g(tau) = a0 + a1 tau + Re(Z exp(lam_h tau)) >= 0 for every constraint, plus labels.

    Rows: sigma_j V_j for free ends with friction; mu_s Fn_i -+ F_i for stuck ends. Z is over
    the sweep's modes ``spec.half`` with their weights. Returns a0, a1, Z, end index, kind
    (0 velocity, 1 force upper, 2 force lower), tol.
    """
    mode, spec, lay = seg.mode, seg.spec, seg.mode.layout
    nf = len(mode.free)
    g0, g1 = stuck_force_affine(seg)
    obs0 = mode.obs @ seg.p0
    obs0[nf:] += g0
    obs1 = mode.obs @ seg.p1
    obs1[nf:] += g1
    sign = lay.sign.copy()
    sign[:lay.n_fric] = seg.sigma[lay.fric_rows]
    a0 = sign * obs0[lay.rows] + lay.cst
    a1 = sign * obs1[lay.rows]
    z = (sign[:, None] * spec.obs_rows_half) * seg.c_half[None, :]
    return a0, a1, z, lay.ends, lay.kind, lay.tol


def first_zero(seg: Segment, horizon: float, rows: Constraints, stats: Stats, *,
               skip_bound: bool = True) -> tuple[float, NDArray[np.bool_]] | None:
    """First tau in (0, horizon] at which a constraint reaches zero, and which are at zero.

    ``skip_bound`` false samples every row from the start (what is found is the same).
    """
    a0, a1, z, _ends, _kind, tol = rows
    if a0.size == 0:
        return None
    step = seg.mode.step
    if not math.isfinite(step):
        # No free ends: every constraint is affine in tau.
        armed = a0 > tol
        with np.errstate(divide="ignore", invalid="ignore"):
            roots = np.where(armed & (a1 < 0.0), -a0 / a1, np.inf)
        tau = float(np.min(roots)) if roots.size else math.inf
        if tau > horizon:
            return None
        return tau, _at_zero(a0 + a1 * tau, a1, tol)
    # Each g_i is bounded below by its affine part less the modes' amplitudes, so a row
    # cannot reach zero before that bound does: it is sampled only from then on, and
    # stretches with no such row are skipped. On the paper scene most rows stay far
    # from zero for most of a segment (a ramping force well inside its cone, a slipping
    # end well above zero velocity).
    counts = np.zeros(2, dtype=np.int64)
    at_zero = np.zeros(a0.size, dtype=np.bool_)
    spec = seg.spec
    hit = float(sweep.kernel()(
        a0, a1, z, spec.lam_half, tol, step, horizon, spec.grid_lo,
        spec.grid_hi, _BATCH_FIRST, _BATCH, _TIME_TOL, skip_bound, at_zero, counts))
    stats.samples += int(counts[0])
    stats.events["fallback"] += int(counts[1])
    if hit < 0.0:
        return None
    return hit, at_zero


def _at_zero(gv: FloatArray, dv: FloatArray, tol: FloatArray) -> NDArray[np.bool_]:
    return np.asarray((gv <= tol) | (gv <= np.abs(dv) * 1e-12), dtype=np.bool_)
