"""The event solver's time loop and bookkeeping, its sampling, and its registry entry."""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from typing import Any

import numpy as np

from fingertip_model.base_motion import BaseMotion
from fingertip_model.chain import Chain
from fingertip_model.energy import EnergyBalance, stored_energy
from fingertip_model.result import Result, gross_slip_time
from fingertip_model.scene import Scene
from fingertip_model.solvers import register
from fingertip_model.solvers.event.closed_form import (
    Segment,
    energy_at,
    modal,
    open_segment,
    state_at_end,
    stuck_force_affine,
)
from fingertip_model.solvers.event.decide import Decider
from fingertip_model.solvers.event.locate import constraints, first_zero
from fingertip_model.solvers.event.modes import Modes
from fingertip_model.solvers.event.system import ChainSystem, FloatArray, Stats, mask_array

__all__ = ["EventSolver", "solve_event"]


class EventSolver:
    """The event-driven solution of one chain under one base motion, evaluable at any time."""

    # The sweep's skip bound changes what is sampled, never what is found (a test turns it
    # off to check that).
    _skip_bound = True

    def __init__(self, chain: Chain, motion: BaseMotion, duration: float,
                 progress: Callable[[float], None] | None = None) -> None:
        self.chain = chain
        self.motion = motion
        self.duration = float(duration)
        self._progress = progress
        self.system = ChainSystem(chain, motion)
        self.stats = Stats()
        self.modes = Modes(self.system, self.stats)
        self._decider = Decider(self.system, self.modes, motion, self.stats)
        self.segments: list[Segment] = []
        self.first_slip = np.full(chain.n, np.nan)
        self.all_slipping_time = math.nan

    # ------------------------------------------------------------------ run
    def run(self) -> None:
        n = self.chain.n
        frictionless = self.system.frictionless
        decide = self._decider.decide
        x = np.zeros(n)
        v = np.zeros(n)
        sigma = np.zeros(n)
        free_mask = sum(1 << i for i in range(n) if frictionless[i])
        t = 0.0
        knots = [*self.motion.knots(self.duration)[1:], self.duration]
        rest = ~frictionless.copy()
        free_mask, sigma = decide(t, x, v, free_mask, sigma, rest)
        self._note_slips(t, free_mask)
        next_report = 0.0
        while t < self.duration:
            t_stop = next(k for k in knots if k > t)
            mode = self.modes.mode(free_mask)
            sig_f = np.where(frictionless[mode.free], 0.0, sigma[mode.free])
            seg = open_segment(self.motion, t, mode, self.modes.spectral(mode), sig_f, x, v)
            rows = constraints(seg)
            hit = first_zero(seg, t_stop - t, rows, self.stats, skip_bound=self._skip_bound)
            tau = hit[0] if hit is not None else t_stop - t
            t_new = t + tau if hit is not None else t_stop
            seg.t1 = t_new
            seg.h = tau
            self.segments.append(seg)
            self.stats.segments += 1
            x, v = state_at_end(seg, tau, n)
            t = t_new
            if self._progress is not None and t >= next_report:
                self._progress(t / self.duration)
                next_report = t + self.duration / 200.0
            if t >= self.duration:
                break
            if hit is None:
                # A knot of the base motion: the dashpots' share of the stuck forces may jump.
                self.stats.events["knot"] += 1
                rest = ~mask_array(free_mask, n) & ~frictionless
                free_mask, sigma = decide(t, x, v, free_mask, sigma, rest)
                self._note_slips(t, free_mask)
                continue
            at_zero = hit[1]
            _a0, _a1, _z, ends, kind, _tol = rows
            rest = ~mask_array(free_mask, n) & ~frictionless
            rest[ends[at_zero & (kind == 0)]] = True
            old_mask, old_sigma = free_mask, sigma.copy()
            free_mask, sigma = decide(t, x, v, free_mask, sigma, rest)
            self._count_event(old_mask, old_sigma, free_mask, sigma)
            self._note_slips(t, free_mask)
        if self._progress is not None:
            self._progress(1.0)

    def _count_event(self, old_mask: int, old_sigma: FloatArray, mask: int, sigma: FloatArray) -> None:
        ev = self.stats.events
        if mask == old_mask and np.array_equal(np.sign(old_sigma), np.sign(sigma)):
            ev["touch"] += 1
            return
        for i in range(self.chain.n):
            was, now = bool(old_mask >> i & 1), bool(mask >> i & 1)
            if not was and now:
                ev["break"] += 1
            elif was and not now:
                ev["stick"] += 1
            elif was and now and old_sigma[i] != sigma[i]:
                ev["reversal"] += 1

    def _note_slips(self, t: float, mask: int) -> None:
        for i in range(self.chain.n):
            if mask >> i & 1 and math.isnan(self.first_slip[i]):
                self.first_slip[i] = t
        if math.isnan(self.all_slipping_time) and mask == (1 << self.chain.n) - 1:
            self.all_slipping_time = t

    # ------------------------------------------------------------- sampling
    def sample(self, times: FloatArray, solver_name: str = "event",
               stats: dict[str, Any] | None = None) -> Result:
        n = self.chain.n
        tt = np.asarray(times, dtype=np.float64)
        m = len(tt)
        pos = np.zeros((m, n))
        vel = np.zeros((m, n))
        fr = np.zeros((m, n))
        stuck = np.ones((m, n), dtype=np.bool_)
        work = np.zeros(m)
        fric = np.zeros(m)
        damp = np.zeros(m)
        starts = np.array([s.t0 for s in self.segments])
        idx = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(starts) - 1)
        # The energies are integrated segment by segment, each from where the last one ended;
        # the run leaves that to the first sample, which walks every segment once and gets
        # each segment's end in the same vectorised call as its samples.
        chained = self.segments[0].energy0 is None
        end_energy = (0.0, 0.0, 0.0)
        for si in range(len(self.segments)) if chained else (int(i) for i in np.unique(idx)):
            seg = self.segments[si]
            sel = np.flatnonzero(idx == si)
            if chained:
                seg.energy0 = end_energy
            if not sel.size:
                w_, f_, d_ = energy_at(self.system, seg, np.array([seg.h]), *seg.end)
                end_energy = (float(w_[-1]), float(f_[-1]), float(d_[-1]))
                continue
            tau = np.clip(tt[sel] - seg.t0, 0.0, seg.h)
            mode = seg.mode
            nf = len(mode.free)
            e, y = modal(seg, tau)
            if chained:
                # The end's state as the run computed it, not as one more row of this product:
                # BLAS may round a product differently with one more row, and a sample must
                # not depend on whether it was the first.
                e_end, y_end = seg.end
                w_, f_, d_ = energy_at(self.system, seg, np.append(tau, seg.h),
                                       np.concatenate([e, e_end]), np.concatenate([y, y_end]))
                end_energy = (float(w_[-1]), float(f_[-1]), float(d_[-1]))
                w_, f_, d_ = w_[:-1], f_[:-1], d_[:-1]
            else:
                w_, f_, d_ = energy_at(self.system, seg, tau, e, y)
            # Sorted times give each segment a contiguous run of rows: a slice, not np.ix_.
            rows = slice(int(sel[0]), int(sel[-1]) + 1) if sel[-1] - sel[0] + 1 == sel.size else sel
            cols_f, cols_s = mode.free, mode.stuck
            block = np.empty((sel.size, n))
            block[:, cols_s] = seg.x0[cols_s]
            block[:, cols_f] = y[:, :nf]
            pos[rows] = block
            block = np.zeros((sel.size, n))
            block[:, cols_f] = y[:, nf:]
            vel[rows] = block
            in_set = np.ones((sel.size, n), dtype=np.bool_)
            in_set[:, cols_f] = False
            stuck[rows] = in_set
            g0, g1 = stuck_force_affine(seg)
            block = np.empty((sel.size, n))
            block[:, cols_f] = seg.sigma * mode.limk_f
            block[:, cols_s] = y @ mode.obs[nf:].T + g0 + np.multiply.outer(tau, g1)
            fr[rows] = block
            work[rows], fric[rows], damp[rows] = w_, f_, d_
        s = self.motion.position(tt)
        sd = self.motion.velocity(tt)
        elastic, kinetic = stored_energy(self.chain, s, pos, vel)
        energy = EnergyBalance(work=work, elastic=elastic, kinetic=kinetic,
                               friction_dissipation=fric, damping_dissipation=damp)
        return Result(solver=solver_name, chain=self.chain, time=tt, base_position=s, base_velocity=sd,
                      position=pos, velocity=vel, friction=fr, stuck=stuck,
                      first_slip_time=self.first_slip.copy(),
                      gross_slip_time=gross_slip_time(self.first_slip), energy=energy,
                      stats=dict(stats or {}), sampler=lambda ts: self.sample(ts, solver_name, stats))

    def event_times(self) -> FloatArray:
        return np.array([s.t0 for s in self.segments[1:]] + [self.duration])


@register("event")
def solve_event(scene: Scene, /, *, output_step: float = 1e-3,
                progress: Callable[[float], None] | None = None) -> Result:
    """Event-driven reference solver; the result is sampled on a uniform grid of output_step
    (plus exact sample() at any other times)."""
    if not output_step > 0.0:
        raise ValueError(f"output_step: got {output_step!r}; allowed: > 0 s")
    chain = Chain.from_scene(scene)
    start = _time.perf_counter()
    solver = EventSolver(chain, scene.base_motion(), scene.duration, progress)
    solver.run()
    elapsed = _time.perf_counter() - start
    stats: dict[str, Any] = {
        "segments": solver.stats.segments, "modes_built": solver.stats.modes_built,
        "samples": solver.stats.samples, "solve_seconds": elapsed,
        "all_slipping_time": solver.all_slipping_time,
        **{f"events_{k}": v for k, v in solver.stats.events.items()},
    }
    steps = math.floor(scene.duration / output_step + 1e-9)
    grid = np.append(np.arange(steps + 1) * output_step, [])
    if grid[-1] < scene.duration:
        grid = np.append(grid, scene.duration)
    return solver.sample(grid, "event", stats)
