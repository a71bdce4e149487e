"""Error measures of one result against a reference result.

Each measure is its own axis of the work-precision report. The first four (first-slip times,
t_A, total friction, energy) are what a user looks at; the last three (events, wrong state,
creep) are there because a scheme that smears stick/slip can still score well on the first
four.

All time-series measures are taken on one fixed grid on which the reference is sampled
exactly (``Result.sample``) and the tested result linearly (its stick/slip state held from the
previous sample), so every solver is judged on the same points.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from fingertip_model.benchmark.records import ErrorFigures
from fingertip_model.result import Result

__all__ = ["Errors", "compare", "default_grid", "stick_slip_events"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# Events of two results closer than this (relative to the run's duration, or a few of the
# tested solver's own steps, whichever is larger) are the same event; the timing error itself
# is measured by the first-slip axis, so this only decides "present or not".
_EVENT_WINDOW = 1e-3
_EVENT_STEPS = 3.0


@dataclass(frozen=True)
class Errors:
    """Errors of one result against the reference (absolute seconds, relative otherwise)."""

    first_slip: float          # max_k |t_fs,k - t_fs,k^ref| over ends that slipped in both [s]
    first_slip_mismatch: int   # ends that slipped in one result and not in the other
    gross_slip: float          # |t_A - t_A^ref| [s]; inf when only one of them has gross slip
    friction_rms: float        # RMS of the total-friction difference / max |F_ref| on the grid
    trajectory: float          # max |X - X_ref| / max |X_ref| over the grid and all ends
    energy_residual: float     # the tested result's own max |residual| / max |work|
    missing_events: int        # reference stick/slip transitions with no partner in the test
    extra_events: int          # transitions of the test with no partner in the reference
    wrong_state: float         # fraction of (grid time, end) pairs in the wrong stick/slip state
    creep: float               # largest peak-to-peak motion of an end while the ref holds it [m]
    slip_order_equal: bool     # the order of first slip (ties within the event window) agrees

    def to_json(self) -> ErrorFigures:
        out: dict[str, Any] = {}
        for key, value in asdict(self).items():
            if isinstance(value, float) and not math.isfinite(value):
                out[key] = None if math.isnan(value) else "inf"
            else:
                out[key] = value
        return cast(ErrorFigures, out)


def default_grid(duration: float, points: int = 3001) -> FloatArray:
    """The fixed comparison grid: ``points`` equally spaced times over [0, duration]."""
    return np.linspace(0.0, duration, points)


def stick_slip_events(time: FloatArray, stuck: BoolArray) -> list[tuple[int, int, float]]:
    """Transitions (end index, +1 stick->slip / -1 slip->stick, time of the first new sample)."""
    events: list[tuple[int, int, float]] = []
    if time.size < 2:
        return events
    change = stuck[1:] != stuck[:-1]
    rows, cols = np.nonzero(change)
    for r, c in zip(rows, cols, strict=True):
        kind = 1 if stuck[r, c] else -1
        events.append((int(c), kind, float(time[r + 1])))
    events.sort(key=lambda e: (e[0], e[2]))
    return events


def _match_events(ref: list[tuple[int, int, float]], test: list[tuple[int, int, float]],
                  window: float) -> tuple[int, int]:
    """Greedy in-order matching per (end, kind); returns (missing, extra)."""
    def by_key(events: list[tuple[int, int, float]]) -> dict[tuple[int, int], list[float]]:
        out: dict[tuple[int, int], list[float]] = {}
        for end, kind, t in events:
            out.setdefault((end, kind), []).append(t)
        return out

    r, t = by_key(ref), by_key(test)
    missing = extra = 0
    for key in set(r) | set(t):
        a, b = sorted(r.get(key, [])), sorted(t.get(key, []))
        i = j = matched = 0
        while i < len(a) and j < len(b):
            if abs(a[i] - b[j]) <= window:
                matched += 1
                i += 1
                j += 1
            elif a[i] < b[j]:
                i += 1
            else:
                j += 1
        missing += len(a) - matched
        extra += len(b) - matched
    return missing, extra


def _slip_order_equal(ref: FloatArray, test: FloatArray, window: float) -> bool:
    """Same set of slipped ends, and no pair ordered one way in ref and the other in test.

    Pairs whose reference times lie within the window are ties (symmetric ends slip at the
    same instant); their order in the test is not judged. A pair is decided in the reference
    when r_j - r_i > window (that difference, rounded, exactly), and then out of order when
    t_i >= t_j. With the ends sorted by reference time the ends that decide against end j are
    a prefix (the rounded difference falls as r_i grows), so it suffices to compare each t_j
    with the largest t_i of its prefix: O(n log n) time and O(n) memory (the pairwise form
    needs n^2: 3 GB at n = 20001).
    """
    if not np.array_equal(np.isfinite(ref), np.isfinite(test)):
        return False
    idx = np.flatnonzero(np.isfinite(ref))
    if idx.size < 2:
        return True
    order = np.argsort(ref[idx], kind="stable")
    r, t = ref[idx][order], test[idx][order]
    # The prefix lengths, first from a search on r - window, then moved to where the rounded
    # difference itself crosses the window (it can differ from the search by a few ends).
    prefix = np.searchsorted(r, r - window, side="left")
    rows = np.arange(r.size)
    while True:
        back = (prefix > 0) & ~(r - r[np.maximum(prefix - 1, 0)] > window)
        ahead = (prefix < r.size) & (r - r[np.minimum(prefix, r.size - 1)] > window)
        if not (back.any() or ahead.any()):
            break
        prefix = prefix - back + ahead
    prefix = np.minimum(prefix, rows)  # an end never decides against itself or a later one
    running_max = np.maximum.accumulate(t)
    has = prefix > 0
    return bool(not np.any(running_max[prefix[has] - 1] >= t[has]))


def _creep(stuck_ref: BoolArray, position: FloatArray) -> float:
    """Peak-to-peak motion of each end over each run of grid points where the ref holds it.

    One grid point at each end of a run is left out: the reference's transition lies between
    grid points, and the tested end may legitimately be moving there. So the points judged are
    those held with both neighbours held; each maximal stretch of them in one column is a group.
    """
    held = np.asarray(stuck_ref, dtype=bool)
    if held.shape[0] < 3:
        return 0.0
    inner = (held[1:-1] & held[:-2] & held[2:]).T  # end-major: each end's points in a row
    if not inner.any():
        return 0.0
    picked = position[1:-1].T[inner]  # the judged values, end by end (only these are copied)
    first = np.zeros(inner.shape, dtype=bool)
    first[:, 0] = inner[:, 0]
    first[:, 1:] = inner[:, 1:] & ~inner[:, :-1]  # a group starts; never across two ends
    starts = np.flatnonzero(first[inner])
    spread = np.maximum.reduceat(picked, starts) - np.minimum.reduceat(picked, starts)
    return float(np.max(spread))


def compare(test: Result, reference: Result, grid: FloatArray | None = None) -> Errors:
    """All error measures of ``test`` against ``reference`` (same chain) on the fixed grid."""
    if test.chain.n != reference.chain.n:
        raise ValueError(f"test has {test.chain.n} cantilevers, reference {reference.chain.n}: "
                         "compare results of the same chain")
    duration = float(reference.time[-1])
    if grid is None:
        grid = default_grid(duration)
    grid = grid[grid <= min(duration, float(test.time[-1])) + 1e-12]
    ref = reference.sample(grid)
    finite_test = bool(np.all(np.isfinite(test.position)) and np.all(np.isfinite(test.friction)))

    steps = np.diff(test.time)
    typical_step = float(np.median(steps)) if steps.size else 0.0
    step_hint = float(test.stats.get("dt", typical_step)) if isinstance(test.stats.get("dt"), float) \
        else typical_step
    window = max(_EVENT_WINDOW * duration, _EVENT_STEPS * step_hint)

    tf, rf = test.first_slip_time, reference.first_slip_time
    both = np.isfinite(tf) & np.isfinite(rf)
    first_slip = float(np.max(np.abs(tf[both] - rf[both]))) if both.any() else math.nan
    mismatch = int(np.count_nonzero(np.isfinite(tf) != np.isfinite(rf)))
    ta, ra = test.gross_slip_time, reference.gross_slip_time
    if math.isfinite(ta) and math.isfinite(ra):
        gross = abs(ta - ra)
    elif math.isfinite(ta) != math.isfinite(ra):
        gross = math.inf
    else:
        gross = 0.0

    # The tested result's own sample(): exact for the event-driven solver, linear between
    # recorded steps (stick state held) for the others. Where a fixed-step run records every
    # step and its step divides the grid's spacing, the grid falls on its steps and these are
    # its own values; a thinned record is interpolated.
    sampled = test.sample(grid)
    if finite_test:
        pos = sampled.position
        fric = sampled.total_friction
        fref = ref.total_friction
        scale_f = float(np.max(np.abs(fref))) or 1.0
        friction_rms = float(np.sqrt(np.mean((fric - fref) ** 2))) / scale_f
        scale_x = float(np.max(np.abs(ref.position))) or 1.0
        trajectory = float(np.max(np.abs(pos - ref.position))) / scale_x
        creep = _creep(ref.stuck, pos)
    else:
        friction_rms = trajectory = creep = math.inf

    held = sampled.stuck
    wrong = float(np.mean(held != ref.stuck))
    missing, extra = _match_events(stick_slip_events(reference.time, reference.stuck),
                                   stick_slip_events(test.time, test.stuck), window)
    residual = test.energy.relative_residual if finite_test else math.inf
    return Errors(first_slip=first_slip, first_slip_mismatch=mismatch, gross_slip=gross,
                  friction_rms=friction_rms, trajectory=trajectory,
                  energy_residual=float(residual) if math.isfinite(residual) else math.inf,
                  missing_events=missing, extra_events=extra, wrong_state=wrong, creep=creep,
                  slip_order_equal=_slip_order_equal(rf, tf, window))
