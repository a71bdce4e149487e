"""The quasi-static (massless) limit: a rate-independent sweeping process, exact between events.

With m -> 0 every free end is in equilibrium at all times: stuck ends stay put, slipping ends
carry sigma mu_k F_n, and K_FF X_F = k_b,F s - K_FS X_S - sigma mu_k F_n,F. On one affine piece of
the base motion the free ends therefore move affinely in t and every stuck end's required
friction is affine too, so the next event (a stuck end reaching mu_s F_n) is found exactly.
At an event the new stick/slip set is settled by a small active-set iteration: stuck ends at
the limit whose force keeps growing outward slip; slipping ends that would move against their
friction stick. Dashpots play no part (their forces vanish with the rate in this limit).

With mu_s > mu_k a break drops the friction at once and the massless chain jumps to its new
equilibrium (possibly a cascade); that instantaneous jump dissipates more than mu_k F_n |dX|
(what a massive chain would turn into vibration); the excess is booked as friction dissipation
and reported in stats["jump_dissipation"].
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fingertip_model.chain import Chain
from fingertip_model.energy import EnergyBalance, stored_energy
from fingertip_model.result import Result, gross_slip_time
from fingertip_model.scene import Scene
from fingertip_model.solvers import register

__all__ = ["solve_quasistatic"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_MAX_ITER = 200


@dataclass
class _Seg:
    t0: float
    t1: float
    free: BoolArray
    sigma: FloatArray
    x0: FloatArray
    rate: FloatArray
    force0: FloatArray  # friction on every end at t0 (stuck: required; slipping: sigma mu_k Fn)
    force_rate: FloatArray
    energy0: tuple[float, float]  # work, friction dissipation at t0


class _Quasistatic:
    def __init__(self, chain: Chain, scene: Scene) -> None:
        self.chain = chain
        self.motion = scene.base_motion()
        self.duration = scene.duration
        self.k = chain.stiffness_matrix()
        self.kb = chain.bending_stiffness
        self.lim_s = chain.mu_s * chain.normal_force
        self.lim_k = chain.mu_k * chain.normal_force
        self.frictionless = self.lim_s == 0.0
        self.segments: list[_Seg] = []
        self.first_slip = np.full(chain.n, np.nan)
        self.events = {"break": 0, "stick": 0, "knot": 0, "jump": 0}
        self.jump_dissipation = 0.0

    def _base(self, t: float) -> tuple[float, float]:
        t_piece, s_piece, w = self.motion.piece(t)
        return s_piece + w * (t - t_piece), w

    def _equilibrium(self, free: BoolArray, sigma: FloatArray, x: FloatArray, s: float,
                     w: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Positions and rates with `free` in equilibrium; forces (friction) and their rates."""
        f = np.flatnonzero(free)
        st = np.flatnonzero(~free)
        xn = x.copy()
        rate = np.zeros_like(x)
        if f.size:
            kff = self.k[np.ix_(f, f)]
            rhs = self.kb[f] * s - self.k[np.ix_(f, st)] @ x[st] - sigma[f] * self.lim_k[f]
            xn[f] = np.linalg.solve(kff, rhs)
            rate[f] = np.linalg.solve(kff, self.kb[f] * w)
        # Every end's elastic force k_b (s - X) + links equals its friction in equilibrium.
        force = self.kb * s - self.k @ xn
        force_rate = self.kb * w - self.k @ rate
        force[f] = sigma[f] * self.lim_k[f]
        force_rate[f] = 0.0
        return xn, rate, force, force_rate

    def _settle(self, t: float, free: BoolArray, sigma: FloatArray,
                x: FloatArray) -> tuple[BoolArray, FloatArray, FloatArray]:
        """Active-set iteration at an event; returns the consistent set and the (jumped) positions."""
        s, w = self._base(t)
        free, sigma = free.copy(), sigma.copy()
        for _ in range(_MAX_ITER):
            xn, rate, force, force_rate = self._equilibrium(free, sigma, x, s, w)
            tol = 1e-9 * self.lim_s + 1e-15
            over = ~free & (np.abs(force) > self.lim_s + tol)
            at_limit = ~free & ~over & (np.abs(force) >= self.lim_s - tol) & (force * force_rate > 0.0)
            backwards = free & ~self.frictionless & (sigma * rate < 0.0) & (sigma * (xn - x) <= 0.0)
            if backwards.any():
                # A slipping end pushed against its own friction sticks (one at a time: the
                # most backward first, since sticking it changes the others' rates).
                j = int(np.argmin(np.where(backwards, sigma * rate, np.inf)))
                free[j] = False
                sigma[j] = 0.0
                self.events["stick"] += 1
                continue
            grow = over | at_limit
            if grow.any():
                idx = np.flatnonzero(grow)
                free[idx] = True
                sigma[idx] = np.sign(force[idx])
                self.events["break"] += len(idx)
                for i in idx:
                    if math.isnan(self.first_slip[i]):
                        self.first_slip[i] = t
                continue
            if not np.allclose(xn, x, rtol=0.0, atol=0.0):
                moved = np.flatnonzero(free & (xn != x))
                if moved.size and np.max(np.abs(xn - x)) > 1e-15:
                    self.events["jump"] += 1
                    before = self.chain.elastic_energy(x, s)
                    after = self.chain.elastic_energy(xn, s)
                    fr = float(np.sum(sigma * self.lim_k * (xn - x)))
                    self.jump_dissipation += before - after - fr
            return free, sigma, xn
        raise RuntimeError(f"quasistatic solver: no consistent stick/slip set at t = {t!r} s")

    def run(self) -> None:
        n = self.chain.n
        x = np.zeros(n)
        free = self.frictionless.copy()
        sigma = np.zeros(n)
        self.first_slip[free] = 0.0
        t = 0.0
        work, fric = 0.0, 0.0
        knots = [*self.motion.knots(self.duration)[1:], self.duration]
        free, sigma, x = self._settle(t, free, sigma, x)
        while t < self.duration:
            s, w = self._base(t)
            xn, rate, force, force_rate = self._equilibrium(free, sigma, x, s, w)
            seg = _Seg(t0=t, t1=t, free=free.copy(), sigma=sigma.copy(), x0=xn, rate=rate,
                       force0=force, force_rate=force_rate, energy0=(work, fric))
            t_stop = next(k for k in knots if k > t)
            roots = []
            for i in np.flatnonzero(~free):
                f0, fr = force[i], force_rate[i]
                if fr != 0.0:
                    target = math.copysign(self.lim_s[i], fr)
                    tau = (target - f0) / fr
                    if tau > 1e-15:
                        roots.append(tau)
            tau = min([*roots, t_stop - t])
            t_new = min(t + tau, t_stop)
            seg.t1 = t_new
            self.segments.append(seg)
            work, fric = self._energy(seg, t_new - seg.t0)
            x = xn + rate * (t_new - t)
            t = t_new
            if t >= self.duration:
                break
            if t_new == t_stop:
                self.events["knot"] += 1
            free, sigma, x_jump = self._settle(t, free, sigma, x)
            if not np.array_equal(x_jump, x):
                # The base does not move during a jump: all the elastic energy it frees is lost.
                s_now, _ = self._base(t)
                fric += self.chain.elastic_energy(x, s_now) - self.chain.elastic_energy(x_jump, s_now)
                x = x_jump

    def _energy(self, seg: _Seg, h: float) -> tuple[float, float]:
        work, fric = self._energy_at(seg, np.array([h]))
        return float(work[0]), float(fric[0])

    def _energy_at(self, seg: _Seg, h: FloatArray) -> tuple[FloatArray, FloatArray]:
        s0, w = self._base(seg.t0)
        # X is affine in t on a segment, so the power k_b (s - X) s' is too: the trapezoid is exact.
        f_start = float(np.sum(self.kb * (s0 - seg.x0)))
        f_end = f_start + (float(np.sum(self.kb)) * w - float(self.kb @ seg.rate)) * h
        work = seg.energy0[0] + w * 0.5 * (f_start + f_end) * h
        fric = seg.energy0[1] + float(np.sum(seg.sigma * self.lim_k * seg.rate)) * h
        return np.asarray(work, dtype=np.float64), np.asarray(fric, dtype=np.float64)

    def sample(self, times: FloatArray, stats: dict[str, Any]) -> Result:
        n = self.chain.n
        tt = np.asarray(times, dtype=np.float64)
        m = len(tt)
        pos, vel, fr = np.zeros((m, n)), np.zeros((m, n)), np.zeros((m, n))
        stuck = np.ones((m, n), dtype=np.bool_)
        work, fric = np.zeros(m), np.zeros(m)
        starts = np.array([s.t0 for s in self.segments])
        idx = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(starts) - 1)
        for si in np.unique(idx):
            seg = self.segments[si]
            sel = np.flatnonzero(idx == si)
            tau = np.clip(tt[sel] - seg.t0, 0.0, seg.t1 - seg.t0)
            pos[sel] = seg.x0 + np.multiply.outer(tau, seg.rate)
            vel[sel] = seg.rate
            fr[sel] = seg.force0 + np.multiply.outer(tau, seg.force_rate)
            stuck[sel] = ~seg.free
            work[sel], fric[sel] = self._energy_at(seg, tau)
        s = self.motion.position(tt)
        elastic, kinetic = stored_energy(self.chain, s, pos, np.zeros_like(vel))
        energy = EnergyBalance(work=work, elastic=elastic, kinetic=kinetic, friction_dissipation=fric,
                               damping_dissipation=np.zeros(m))
        return Result(solver="quasistatic", chain=self.chain, time=tt, base_position=s,
                      base_velocity=self.motion.velocity(tt), position=pos, velocity=vel, friction=fr,
                      stuck=stuck, first_slip_time=self.first_slip.copy(),
                      gross_slip_time=gross_slip_time(self.first_slip), energy=energy, stats=stats,
                      sampler=lambda ts: self.sample(ts, stats))


@register("quasistatic")
def solve_quasistatic(scene: Scene, /, *, output_step: float = 1e-3) -> Result:
    """Massless limit of the chain (dashpots ignored); exact events; sampled on output_step."""
    if not output_step > 0.0:
        raise ValueError(f"output_step: got {output_step!r}; allowed: > 0 s")
    chain = Chain.from_scene(scene)
    start = _time.perf_counter()
    qs = _Quasistatic(chain, scene)
    qs.run()
    stats: dict[str, Any] = {"segments": len(qs.segments), "solve_seconds": _time.perf_counter() - start,
                             "jump_dissipation": qs.jump_dissipation,
                             **{f"events_{k}": v for k, v in qs.events.items()}}
    steps = math.floor(scene.duration / output_step + 1e-9)
    grid = np.asarray(np.arange(steps + 1) * output_step, dtype=np.float64)
    if grid[-1] < scene.duration:
        grid = np.append(grid, scene.duration)
    return qs.sample(grid, stats)
