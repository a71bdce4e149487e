"""The model cue: the cantilever chain of the believed fingertip, run along the measured stage.

Its one unknown is mu. Nothing in a stick phase fixes it (see ``fingertip_model.mu_estimate``),
so the cue stays silent until the sensors have seen one gross slip. Then mu is calibrated so
that the chain, replayed over the whole recorded stage history, lets go exactly when the
contact did (bisection on mu: a larger mu holds longer). Calibrating on the moment of gross
slip rather than on |T|/N makes the prediction carry the believed fingertip's own errors
(a radius or a stiffness off) consistently: it predicts where this chain lets go, matched to
where the real one did. Where the load cell then shows the contact sliding on clearly less
friction than the chain's mu (mu_s > mu_k), mu_k is fixed at the measured |T| / N and mu_s fitted
again.

From then on the chain follows the stage in real time and tells, per stroke: which ends have
slipped, when the centre zone (|x| <= zone_fraction * a) slipped, and, by running a copy of
itself ahead at the current stage velocity, the time left to gross slip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from fingertip_model.chain import Chain, contact_half_width
from fingertip_model.stepper import OnlineStepper

from fingertip_sensors.detection.fingertip import Fingertip

__all__ = ["ModelCue", "StrokeState"]

FloatArray = npt.NDArray[np.float64]


@dataclass
class StrokeState:
    """What the chain says of the current stroke."""

    first_loaded_slip: float = math.nan
    centre_zone_slip: float = math.nan
    gross_slip: float = math.nan
    waiting_for_stick: bool = True


class _Run:
    """One chain, stepped on a fixed grid, with per-stroke bookkeeping."""

    def __init__(self, chain: Chain, dt: float, zone: npt.NDArray[np.bool_], t0: float, s0: float) -> None:
        self.stepper = OnlineStepper(chain, dt, base_position=s0, time=t0)
        self.loaded = chain.normal_force > 0
        self.zone = zone & self.loaded
        self.slipped = np.zeros(chain.n, dtype=bool)
        self.stroke = StrokeState()
        self.dt = dt

    def new_stroke(self) -> None:
        self.stroke = StrokeState()
        self.slipped[:] = False

    def step_to(self, t: float, s_of_t: tuple[float, float, float, float]) -> None:
        """Advance to time t with the base linear between (t_a, s_a) and (t_b, s_b)."""
        ta, sa, tb, sb = s_of_t
        st = self.stepper
        slope = (sb - sa) / (tb - ta) if tb > ta else 0.0
        while st.time + self.dt <= t + 1e-12:
            tn = st.time + self.dt
            st.step(sa + slope * (tn - ta), slope)
            self._book(tn)

    def _book(self, t: float) -> None:
        stroke = self.stroke
        if not stroke.waiting_for_stick and math.isfinite(stroke.gross_slip):
            return  # this stroke has nothing left to record
        stuck = self.stepper.stuck
        if stroke.waiting_for_stick:
            if np.all(stuck[self.loaded]):
                stroke.waiting_for_stick = False
                self.slipped[:] = False
            return
        newly = ~stuck & self.loaded & ~self.slipped
        if not newly.any():
            return
        self.slipped |= newly
        if math.isnan(stroke.first_loaded_slip):
            stroke.first_loaded_slip = t
        if math.isnan(stroke.centre_zone_slip) and np.any(self.slipped & self.zone):
            stroke.centre_zone_slip = t
        if math.isnan(stroke.gross_slip) and np.all(self.slipped[self.loaded]):
            stroke.gross_slip = t


class ModelCue:
    """The chain of ``fingertip`` at the stage's depth; see the module docstring."""

    def __init__(
        self,
        fingertip: Fingertip,
        *,
        zone_fraction: float = 1.0 / 3.0,
        dt: float = 1e-3,
        horizon: float = 10.0,
    ) -> None:
        self.fingertip = fingertip
        self.zone_fraction = zone_fraction
        self.dt = dt
        self.horizon = horizon
        self.depth = math.nan
        self.mu_s = math.nan
        self.mu_k = math.nan
        self._history: list[tuple[float, float]] = []  # stage (t, s) since the contact began
        self._strokes: list[float] = []  # stroke start times
        self._run: _Run | None = None
        self._chain: Chain | None = None
        self.calibration_error = ""
        self._gross_travel = 0.0
        self._warm_up()

    def _warm_up(self) -> None:
        # The stepper's compiled kernel is loaded on its first call (about 2 s here, even from
        # numba's disk cache): paid now, at start-up, and not by the first calibration, which a
        # live node runs in its input callback right after the first gross slip.
        chain = self._chain_for_depth(0.25 * self.fingertip.radius, 0.1, 0.1)
        OnlineStepper(chain, self.dt).advance(np.zeros(2), np.zeros(2))

    @property
    def calibrated(self) -> bool:
        return self._run is not None

    @property
    def stroke(self) -> StrokeState:
        return self._run.stroke if self._run is not None else StrokeState()

    def _chain_for(self, mu_s: float, mu_k: float) -> Chain:
        return self._chain_for_depth(self.depth, mu_s, mu_k)

    def _chain_for_depth(self, depth: float, mu_s: float, mu_k: float) -> Chain:
        return Chain.from_scene(self.fingertip.scene(depth, mu_s, mu_k))

    def _zone(self, chain: Chain) -> npt.NDArray[np.bool_]:
        a = contact_half_width(self.fingertip.radius, self.depth)
        return np.asarray(np.abs(chain.rest_position) <= self.zone_fraction * a + 1e-12)

    def set_depth(self, depth: float, t: float, s: float) -> None:
        """A new contact (first press, or a depth change): forget the history and calibration."""
        self.depth = depth
        self._history = [(t, s)]
        self._strokes = []
        self._run = None
        self.mu_s = self.mu_k = math.nan

    def stage(self, t: float, s: float) -> None:
        """A stage sample; steps the calibrated chain up to it."""
        if self._history and t <= self._history[-1][0]:
            return
        prev = self._history[-1] if self._history else (t, s)
        self._history.append((t, s))
        if self._run is not None:
            self._run.step_to(t, (prev[0], prev[1], t, s))

    def new_stroke(self, t: float) -> None:
        self._strokes.append(t)
        if self._run is not None:
            self._run.stroke = StrokeState()

    def _drive(self, dt: float, until: float = math.inf) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The times, base positions and base velocities of every step of a replay of the stage
        history on a grid of ``dt`` (up to ``until``): the history taken as linear between its
        samples, each step on the segment that ends at or after it (as ``_Run.step_to`` steps it
        live)."""
        h = np.asarray(self._history, dtype=np.float64)
        t0 = h[0, 0]
        steps = math.floor((min(float(h[-1, 0]), until) - t0) / dt + 1e-9)
        times = t0 + dt * np.arange(1, steps + 1)
        positions = np.interp(times, h[:, 0], h[:, 1])
        seg = np.clip(np.searchsorted(h[:, 0], times - 1e-12, side="left"), 1, len(h) - 1)
        velocities = (h[seg, 1] - h[seg - 1, 1]) / (h[seg, 0] - h[seg - 1, 0])
        return times, positions, velocities

    def _replay(
        self, mu_s: float, mu_k: float, dt: float, drive: tuple[FloatArray, FloatArray, FloatArray]
    ) -> _Run:
        """The chain run over the whole stage history in one compiled call, its last stroke's
        state worked out from the recorded stick states (the rule of ``_Run._book``)."""
        chain = self._chain_for(mu_s, mu_k)
        t0, s0 = self._history[0]
        run = _Run(chain, dt, self._zone(chain), t0, s0)
        times, positions, velocities = drive
        if times.size == 0:
            return run
        stuck = run.stepper.advance(positions, velocities).stuck[1:]
        start = self._strokes[-1] if self._strokes else -math.inf
        rows = times > start + 1e-12
        times, stuck = times[rows], stuck[rows]
        held = np.flatnonzero(np.all(stuck[:, run.loaded], axis=1))
        if held.size == 0:
            return run  # still waiting for the contact to stick in this stroke
        after = int(held[0]) + 1
        times, stuck = times[after:], stuck[after:]
        stroke = StrokeState(waiting_for_stick=False)
        run.stroke = stroke
        if times.size == 0:
            return run
        cum = np.logical_or.accumulate(~stuck & run.loaded, axis=0)

        def first(mask: npt.ArrayLike) -> int:
            hit = np.flatnonzero(mask)
            return int(hit[0]) if hit.size else -1

        i = first(cum.any(axis=1))
        if i >= 0:
            stroke.first_loaded_slip = float(times[i])
        i = first((cum & run.zone).any(axis=1))
        if i >= 0:
            stroke.centre_zone_slip = float(times[i])
        i = first(np.all(cum[:, run.loaded], axis=1))
        if i >= 0:
            stroke.gross_slip = float(times[i])
            run.slipped[:] = cum[i]  # the live bookkeeping stops once the stroke has slipped
        else:
            run.slipped[:] = cum[-1]
        return run

    def calibrate(self, gross_slip_time: float, mu_k: float | None = None) -> bool:
        """Fit mu_s so that the chain's gross slip in the current stroke falls at
        ``gross_slip_time``, with mu_k = mu_s, or with mu_k fixed at a measured kinetic level.
        Returns whether a mu_s in [max(mu_k, 0.005), 5] does it."""
        if len(self._history) < 2 or not self._strokes or math.isnan(self.depth):
            self.calibration_error = "no stage history"
            return False
        coarse = max(self.dt, 4e-3)

        def kinetic(mu: float) -> float:
            return mu if mu_k is None else min(mu_k, mu)

        # Only the history up to the target decides whether a mu lets go before it; what came
        # after (one stage sample more or less, by how the topics happened to arrive) must not.
        drive = self._drive(coarse, until=gross_slip_time)

        def gross(mu: float) -> float:
            stroke = self._replay(mu, kinetic(mu), coarse, drive).stroke
            if stroke.waiting_for_stick:  # so little friction that it never held in this stroke
                return -math.inf
            return stroke.gross_slip if math.isfinite(stroke.gross_slip) else math.inf

        lo, hi = math.log(max(0.005, mu_k or 0.0)), math.log(5.0)
        if gross(math.exp(lo)) > gross_slip_time or gross(math.exp(hi)) < gross_slip_time:
            self.calibration_error = "no mu in the range reproduces the observed gross slip"
            return False
        for _ in range(22):
            mid = 0.5 * (lo + hi)
            if gross(math.exp(mid)) < gross_slip_time:
                lo = mid
            else:
                hi = mid
        mu = math.exp(0.5 * (lo + hi))
        self.mu_s, self.mu_k = mu, kinetic(mu)
        self._run = self._replay(self.mu_s, self.mu_k, self.dt, self._drive(self.dt))
        start = self._strokes[-1]
        times = [h[0] for h in self._history]
        positions = [h[1] for h in self._history]
        s_start = float(np.interp(start, times, positions))
        s_gross = float(np.interp(gross_slip_time, times, positions))
        self._gross_travel = abs(s_gross - s_start)
        self.calibration_error = ""
        return True

    def lead_time(self, t: float, velocity: float) -> float:
        """Time from ``t`` to the chain's gross slip if the stage goes on at ``velocity`` [s];
        0 once it has slipped in this stroke, NaN if unknown or beyond the horizon."""
        run = self._run
        if run is None or math.isnan(velocity) or velocity == 0.0:
            return math.nan
        if math.isfinite(run.stroke.gross_slip):
            return 0.0
        st = run.stepper.clone()
        s0 = st.base_position
        # Run ahead no further than a few gross-slip travels of the calibrated stroke.
        reach = 3.0 * self._gross_travel / abs(velocity) if self._gross_travel > 0 else self.horizon
        steps = max(int(min(self.horizon, reach) / run.dt), 1)
        positions = s0 + velocity * run.dt * np.arange(1, steps + 1)
        rec = st.advance(positions, np.full(steps, velocity))
        stuck = rec.stuck[1:]
        loaded = run.loaded
        start = 0
        slipped = run.slipped.copy()
        if run.stroke.waiting_for_stick:
            held = np.flatnonzero(np.all(stuck[:, loaded], axis=1))
            if held.size == 0:
                return math.nan
            start = int(held[0]) + 1
            slipped[:] = False
        cum = np.logical_or.accumulate(~stuck[start:] & loaded, axis=0) | slipped
        done = np.flatnonzero(np.all(cum[:, loaded], axis=1))
        if done.size == 0:
            return math.nan
        return max(run.stepper.time + (start + int(done[0]) + 1) * run.dt - t, 0.0)
