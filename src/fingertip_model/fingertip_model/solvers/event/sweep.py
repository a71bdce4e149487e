"""The event solver's sweep: the first time any constraint of one segment reaches zero.

Every constraint of a segment is g_i(tau) = a0_i + a1_i tau + Re(sum_m z_im exp(lam_m tau)).
The sweep samples the rows that can reach zero (those whose lower bound has failed by then,
``t_safe``) at a fixed step, a fraction of the shortest free period, in batches that start
small and double; between two samples it looks for

* a crossing: an armed row (one that has been above its tolerance) at or below zero;
* a dip: the row falls and rises again in the interval, and neither a Taylor bound from the
  left sample (max |g''| given) nor a cubic Hermite fit less its error bound (max |g''''|
  given) keeps it above its tolerance;
* an inconsistency: an unarmed row clearly below zero (counted as a fallback).

Candidates of the first interval that has any are polished by safeguarded Newton to
``time_tol`` and the earliest root is the event.

The same loops run compiled by numba (``cache=True``) when it imports, and as plain Python
otherwise (correct, about a thousand times slower). They are compiled because the work is
control flow over small arrays, not arithmetic (the paper scene needs 5e6 complex
multiply-adds in all): as numpy calls it would be a few dozen calls per batch.

``exp(lam tau)`` on the sampling grid is ``exp(lam start) * hi[k // 32] * lo[k % 32]``: two
tables of 33 exact exponentials per free set replace one per sample, at two roundings of
error per value. Roots are polished with exact exponentials.
"""

from __future__ import annotations

import cmath
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fingertip_model._jit import jitable, kernel_for, resolve_backend

__all__ = ["TABLE", "first_event", "grid_tables", "kernel", "safe_times"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

TABLE = 32  # entries of the fine table; the coarse one steps TABLE samples at a time
_TABLE_SHIFT = 5
_HERMITE_POINTS = 9
_NEWTON_ITERATIONS = 100


def grid_tables(lam: ComplexArray, step: float) -> tuple[ComplexArray, ComplexArray]:
    """(lo, hi): exp(lam k step) and exp(lam TABLE k step) for k = 0..TABLE, shape (TABLE + 1, m)."""
    k = np.arange(TABLE + 1, dtype=np.float64)
    lo = np.exp(np.multiply.outer(step * k, lam))
    hi = np.exp(np.multiply.outer(TABLE * step * k, lam))
    return np.ascontiguousarray(lo, dtype=np.complex128), np.ascontiguousarray(hi, dtype=np.complex128)


@jitable
def safe_times(a0: FloatArray, a1: FloatArray, z: ComplexArray, lam: ComplexArray,  # noqa: PLR0917
               tol: FloatArray, horizon: float) -> FloatArray:
    """For each row, a time before which it provably stays above ``tol`` (inf: never below).

    g(tau) >= a0 + a1 tau - sum_m |z_m| max(1, exp(Re(lam_m) horizon)) on [0, horizon]; the
    row is safe until that affine bound reaches tol. Rows starting near zero get 0.
    """
    out = np.empty(a0.shape[0])
    for i in range(a0.shape[0]):
        amp = 0.0
        for m in range(lam.shape[0]):
            amp += abs(z[i, m]) * math.exp(max(lam[m].real, 0.0) * horizon)
        margin = a0[i] - amp - tol[i]
        if margin <= 0.0:
            out[i] = 0.0
        elif a1[i] < 0.0:
            out[i] = margin / -a1[i]
        else:
            out[i] = math.inf
    return out


@jitable
def _value(q: ComplexArray, c0: float, c1: float, lam: ComplexArray, tau: float) -> tuple[float, float]:
    """f(tau) = c0 + c1 tau + Re(q . exp(lam tau)) and its derivative."""
    s = 0.0
    d = 0.0
    for m in range(lam.shape[0]):
        e = q[m] * cmath.exp(lam[m] * tau)
        s += e.real
        d += (e * lam[m]).real
    return c0 + c1 * tau + s, c1 + d


@jitable
def _find_root(q: ComplexArray, c0: float, c1: float, lam: ComplexArray,  # noqa: PLR0917
               lo: float, hi: float, time_tol: float) -> float:
    """Where f falls to zero in [lo, hi] (f(lo) > 0 >= f(hi) assumed): safeguarded Newton.

    Returns the end of the final bracket at which f <= 0, so the constraint has been reached.
    """
    g_lo = _value(q, c0, c1, lam, lo)[0]
    g_hi = _value(q, c0, c1, lam, hi)[0]
    if g_lo <= 0.0:
        return lo
    if g_hi > 0.0:
        # A tangency sampled on both sides: the minimum is the event.
        return hi
    tau = lo + (hi - lo) * g_lo / (g_lo - g_hi)
    for _ in range(_NEWTON_ITERATIONS):
        val, der = _value(q, c0, c1, lam, tau)
        if val > 0.0:
            lo = tau
        else:
            hi = tau
        if hi - lo < time_tol:
            break
        nxt = tau - val / der if der != 0.0 else 0.5 * (lo + hi)
        if abs(nxt - tau) < 0.5 * time_tol:
            # Newton has converged from one side, which never moves the other end of the
            # bracket: step just past the root so the next value closes it.
            nxt += math.copysign(0.5 * time_tol, nxt - tau)
        tau = nxt if lo < nxt < hi else 0.5 * (lo + hi)
    return hi


@jitable
def _dip_survives(g0: float, d0: float, g1: float, d1: float, h: float,  # noqa: PLR0917
                  m2: float, m4: float, tol: float) -> bool:
    """Whether a dip between two samples may reach ``tol``: neither bound rules it out."""
    # g >= g0 + g0' t - max|g''| t^2 / 2, decreasing on the interval since g0' < 0.
    if g0 + d0 * h - 0.5 * m2 * h * h > tol:
        return False
    lowest = math.inf
    for p in range(_HERMITE_POINTS):
        u = p / (_HERMITE_POINTS - 1)
        u2 = u * u
        u3 = u2 * u
        herm = ((2.0 * u3 - 3.0 * u2 + 1.0) * g0 + (u3 - 2.0 * u2 + u) * h * d0
                + (-2.0 * u3 + 3.0 * u2) * g1 + (u3 - u2) * h * d1)
        lowest = min(lowest, herm)
    return lowest - m4 * h**4 / 384.0 <= tol


@jitable
def _row_at(a0: FloatArray, a1: FloatArray, z: ComplexArray, zl: ComplexArray,  # noqa: PLR0917
            e: ComplexArray, i: int, tau: float) -> tuple[float, float]:
    """Row i and its slope at tau, given e = exp(lam tau)."""
    s = 0.0
    d = 0.0
    for m in range(e.shape[0]):
        s += (z[i, m] * e[m]).real
        d += (zl[i, m] * e[m]).real
    return a0[i] + a1[i] * tau + s, a1[i] + d


@jitable
def _mark_at_zero(a0: FloatArray, a1: FloatArray, z: ComplexArray, zl: ComplexArray,  # noqa: PLR0917
                  lam: ComplexArray, tol: FloatArray, tau: float, at_zero: BoolArray) -> None:
    """The rows at zero at tau: within tolerance, or zero to the rounding of their slope."""
    e = np.empty(lam.shape[0], dtype=np.complex128)
    for m in range(lam.shape[0]):
        e[m] = cmath.exp(lam[m] * tau)
    for i in range(a0.shape[0]):
        g, slope = _row_at(a0, a1, z, zl, e, i, tau)
        at_zero[i] = g <= tol[i] or g <= abs(slope) * 1e-12


@jitable
def _row_root(z: ComplexArray, zl: ComplexArray, scratch: ComplexArray, i: int,  # noqa: PLR0917
              a0: float, a1: float, lam: ComplexArray, lo: float, hi: float, dip: bool,
              tol: float, time_tol: float) -> float:
    """Root of row i in [lo, hi] (a crossing), or of its dip; inf when the dip stays above tol."""
    if not dip:
        return _find_root(z[i], a0, a1, lam, lo, hi, time_tol)
    # The minimum: g' rises through zero there, i.e. -g' falls through zero.
    for m in range(lam.shape[0]):
        scratch[m] = -zl[i, m]
    tm = _find_root(scratch, -a1, 0.0, lam, lo, hi, time_tol)
    gm = _value(z[i], a0, a1, lam, tm)[0]
    if gm > tol:
        return math.inf
    return _find_root(z[i], a0, a1, lam, lo, tm, time_tol) if gm < 0.0 else tm


def first_event(  # noqa: PLR0917 - one compiled loop
        a0: FloatArray, a1: FloatArray, z: ComplexArray, lam: ComplexArray, tol: FloatArray,
        step: float, horizon: float, lo_tab: ComplexArray, hi_tab: ComplexArray,
        batch_first: int, batch_max: int, time_tol: float, skip_bound: bool,
        at_zero: BoolArray, counts: IntArray) -> float:
    """First tau in (0, horizon] at which a row reaches zero, or -1.0 when none does.

    A row joins the sweep at the start of the first batch that reaches its safe time (at
    once when ``skip_bound`` is false); within a batch each interval is checked as soon as its
    right sample is known, so nothing is sampled past the event. At the event, ``at_zero``
    marks the rows at zero. ``counts[0]`` gains the samples taken, ``counts[1]`` the
    inconsistent rows met. ``batch_max`` must not exceed TABLE**2.
    """
    n_g, n_m = z.shape
    zl = np.empty((n_g, n_m), dtype=np.complex128)
    armed = np.empty(n_g, dtype=np.bool_)
    # Bounds of |g''| and |g''''| on [0, horizon], for ruling out dips between samples.
    m2 = np.zeros(n_g)
    m4 = np.zeros(n_g)
    for i in range(n_g):
        g0 = a0[i]
        for m in range(n_m):
            zl[i, m] = z[i, m] * lam[m]
            g0 += z[i, m].real
            growth = math.exp(max(lam[m].real, 0.0) * horizon)
            mag2 = abs(lam[m]) ** 2
            m2[i] += abs(z[i, m]) * mag2 * growth
            m4[i] += abs(z[i, m]) * mag2 * mag2 * growth
        # A row counts from the first sample above its tolerance on.
        armed[i] = g0 > tol[i]
    t_safe = safe_times(a0, a1, z, lam, tol, horizon) if skip_bound else np.zeros(n_g)
    g_prev = np.empty(n_g)
    d_prev = np.empty(n_g)
    active = np.empty(n_g, dtype=np.int64)
    w = np.empty(n_m, dtype=np.complex128)
    coarse = np.empty(n_m, dtype=np.complex128)
    e = np.empty(n_m, dtype=np.complex128)
    scratch = np.empty(n_m, dtype=np.complex128)
    start = math.inf
    for i in range(n_g):
        start = min(start, t_safe[i])
    batch = batch_first
    while start < horizon:
        count = min(batch, math.ceil((horizon - start) / step))
        batch = min(2 * batch, batch_max)
        full_last = start + step * count
        t_last = min(full_last, horizon)
        n_a = 0
        for i in range(n_g):
            if t_safe[i] <= t_last:
                active[n_a] = i
                n_a += 1
        if n_a == 0:
            start = math.inf
            for i in range(n_g):
                start = min(start, t_safe[i])
            continue
        for m in range(n_m):
            w[m] = cmath.exp(lam[m] * start)
        for a in range(n_a):
            g_prev[a], d_prev[a] = _row_at(a0, a1, z, zl, w, active[a], start)
        lo = start
        best = math.inf
        for k in range(1, count + 1):
            hi = t_last if k == count else start + step * k
            if k == count and t_last != full_last:
                # The last sample cut short at the horizon.
                for m in range(n_m):
                    e[m] = w[m] * cmath.exp(lam[m] * (t_last - start))
            else:
                if k == 1 or k & (TABLE - 1) == 0:
                    for m in range(n_m):
                        coarse[m] = w[m] * hi_tab[k >> _TABLE_SHIFT, m]
                for m in range(n_m):
                    e[m] = coarse[m] * lo_tab[k & (TABLE - 1), m]
            counts[0] += 1
            for a in range(n_a):
                i = active[a]
                right, d_right = _row_at(a0, a1, z, zl, e, i, hi)
                left = g_prev[a]
                d_left = d_prev[a]
                g_prev[a] = right
                d_prev[a] = d_right
                # Armed from the first sample above tolerance on.
                if not armed[i] and left > tol[i]:
                    armed[i] = True
                if armed[i]:
                    if right <= 0.0:
                        root = _row_root(z, zl, scratch, i, a0[i], a1[i], lam, lo, hi, False,
                                         tol[i], time_tol)
                    elif d_left < 0.0 < d_right and _dip_survives(
                            left, d_left, right, d_right, hi - lo, m2[i], m4[i], tol[i]):
                        root = _row_root(z, zl, scratch, i, a0[i], a1[i], lam, lo, hi, True,
                                         tol[i], time_tol)
                    else:
                        continue
                elif right < -tol[i]:
                    # Unarmed and clearly negative: an inconsistency of the last decision, caught
                    # as an event so that nothing passes a constraint silently.
                    counts[1] += 1
                    root = _row_root(z, zl, scratch, i, a0[i], a1[i], lam, lo, hi, False,
                                     tol[i], time_tol)
                else:
                    continue
                best = min(best, root)
            if best < math.inf:
                _mark_at_zero(a0, a1, z, zl, lam, tol, best, at_zero)
                return best
            lo = hi
        for a in range(n_a):
            i = active[a]
            if not armed[i] and g_prev[a] > tol[i]:
                armed[i] = True
        start = t_last
        if t_last >= horizon:
            break
    return -1.0


def kernel() -> Any:
    """``first_event`` compiled where numba imports (loaded from its on-disk cache after the first
    time), else the Python function."""
    return kernel_for(first_event, resolve_backend(None))
