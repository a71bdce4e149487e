"""Solver 4: scipy's ``solve_ivp`` (Radau, BDF, LSODA) with events, what a user would reach for.

Between stick/slip switches the partition is fixed: sticking ends are frozen (u' = v' = 0),
slipping ends carry ``mu_k F_n`` against their (fixed) slip direction, and the chain is a
smooth linear ODE, handed to solve_ivp with its exact Jacobian. Terminal events end the
piece:

* a slipping end's velocity reaches zero (direction of the crossing checked);
* a sticking end's required friction |F_i| reaches ``mu_s F_n,i``;
* the base motion's slope changes (a knot of a recorded trajectory).

At an event the ends at rest (the sticking ones and the one that stopped) are decided from
the forces. With a diagonal mass matrix and forces that depend on positions and velocities
only, each end's acceleration depends only on its own friction, so the decision separates
per end: stick if ``|F_i| <= mu_s F_n,i``, else slip along F_i; the end whose stick event
fired always slips (its force is at the limit and rising), and a tie at the limit (within
1e-9 of it) is settled by the force's rate with the resting ends held. Integration restarts
there.
Ends with zero normal force (the contact edge) carry no friction and are always free.

Three extra states integrate the work of the base and the friction and damping dissipation
to the same tolerance as the motion, so the energy residual measures the tolerance.

Limits: a mass of zero makes the ODE a DAE, which solve_ivp cannot take (use ``stepper`` or
``quasistatic``); every restart costs a fresh solver start, so runs with many switches are
slow (``max_events`` stops a Zeno run with an error instead of hanging).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp

from fingertip_model.chain import Chain
from fingertip_model.energy import EnergyBalance, stored_energy
from fingertip_model.result import Result, gross_slip_time
from fingertip_model.scene import Scene
from fingertip_model.solvers import keyword_options, register

__all__ = ["solve_ivp_events"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_TIE = 1e-9  # relative width of the friction limit within which the force's trend decides

_METHODS = {"radau": "Radau", "bdf": "BDF", "lsoda": "LSODA"}


class _System:
    """The chain's ODE for one stick/slip partition ``state`` (-1/+1 slipping, 0 sticking)."""

    def __init__(self, chain: Chain, lim_k: FloatArray, state: IntArray,
                 piece: tuple[float, float, float]) -> None:
        n = chain.n
        self.n = n
        self.chain = chain
        self.k = chain.stiffness_matrix()
        self.c = chain.damping_matrix()
        self.kb = chain.bending_stiffness
        self.cb = chain.bending_damping
        self.cl = chain.link_damping
        self.free = state != 0
        self.fric = lim_k * state  # friction on slipping ends (0 where stuck)
        self.minv = np.where(self.free, 1.0 / chain.mass, 0.0)
        # The base motion's affine piece: (t_start, s(t_start), slope).
        self.t0, self.s0, self.slope = piece
        jac = np.zeros((2 * n + 3, 2 * n + 3))
        fr = np.flatnonzero(self.free)
        jac[fr, n + fr] = 1.0
        jac[n + fr, :n] = -self.minv[fr, None] * self.k[fr]
        jac[n + fr, n:2 * n] = -self.minv[fr, None] * self.c[fr]
        self._jac = jac

    def base(self, t: float) -> tuple[float, float]:
        return self.s0 + self.slope * (t - self.t0), self.slope

    def force(self, t: float, y: FloatArray) -> FloatArray:
        """Every force on each end except friction."""
        s, sd = self.base(t)
        return self.chain.elastic_force(y[: self.n], y[self.n: 2 * self.n], s, sd)

    def rhs(self, t: float, y: FloatArray) -> FloatArray:
        n = self.n
        u, v = y[:n], y[n: 2 * n]
        s, sd = self.base(t)
        force = self.chain.elastic_force(u, v, s, sd)
        out = np.empty(2 * n + 3)
        out[:n] = np.where(self.free, v, 0.0)
        out[n: 2 * n] = self.minv * (force - self.fric)
        rel = sd - v
        out[2 * n] = sd * float(np.sum(self.kb * (s - u) + self.cb * rel))
        out[2 * n + 1] = float(np.sum(self.fric * v))
        out[2 * n + 2] = float(np.sum(self.cb * rel * rel) + np.sum(self.cl * np.diff(v) ** 2))
        return out

    def jac(self, t: float, y: FloatArray) -> FloatArray:
        n = self.n
        v = y[n: 2 * n]
        sd = self.slope
        j = self._jac
        j[2 * n, :n] = -sd * self.kb
        j[2 * n, n: 2 * n] = -sd * self.cb
        j[2 * n + 1, n: 2 * n] = self.fric
        dd = -2.0 * self.cb * (sd - v)
        if n > 1:
            dv = np.diff(v)
            dd[:-1] -= 2.0 * self.cl * dv
            dd[1:] += 2.0 * self.cl * dv
        j[2 * n + 2, n: 2 * n] = dd
        return j


def _events(sys_: _System, state: IntArray,
            lim_s: FloatArray) -> tuple[list[Callable[..., float]], list[tuple[str, int]]]:
    n = sys_.n
    events: list[Callable[..., float]] = []
    meaning: list[tuple[str, int]] = []
    for i in range(n):
        if lim_s[i] <= 0.0:
            continue
        if state[i] != 0:
            def stop(t: float, y: FloatArray, i: int = i) -> float:
                return float(y[n + i])
            stop.terminal = True  # type: ignore[attr-defined]
            stop.direction = -float(state[i])  # type: ignore[attr-defined]
            events.append(stop)
            meaning.append(("stop", i))
        else:
            def limit(t: float, y: FloatArray, i: int = i) -> float:
                return abs(float(sys_.force(t, y)[i])) - float(lim_s[i])
            limit.terminal = True  # type: ignore[attr-defined]
            limit.direction = 1.0  # type: ignore[attr-defined]
            events.append(limit)
            meaning.append(("limit", i))
    return events, meaning


def solve_ivp_events(
    scene: Scene,
    /,
    *,
    method: str = "radau",
    rtol: float = 1e-8,
    atol: float | None = None,
    record_dt: float = 1e-3,
    duration: float | None = None,
    max_events: int = 100_000,
    max_step: float = math.inf,
) -> Result:
    """Solve a scene with ``solve_ivp`` and restarts at every stick/slip event.

    Options: ``method`` ("radau", "bdf", "lsoda"), ``rtol``, ``atol`` (default: rtol l0 on
    displacements, that times the slowest angular frequency on velocities), ``record_dt`` [s]
    (output grid; event times are added to it), ``duration`` [s], ``max_events``, ``max_step``.
    """
    if method not in _METHODS:
        raise ValueError(f"method = {method!r}: allowed {sorted(_METHODS)}")
    if not (rtol > 0.0 and math.isfinite(rtol)):
        raise ValueError(f"rtol = {rtol!r}: must be finite and > 0")
    if not (record_dt > 0.0 and math.isfinite(record_dt)):
        raise ValueError(f"record_dt = {record_dt!r} s: must be finite and > 0")
    t_end = scene.duration if duration is None else float(duration)
    if not (math.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"duration = {t_end!r} s: must be finite and > 0")
    chain = Chain.from_scene(scene)
    if np.any(chain.mass <= 0.0):
        raise ValueError(f"{method}: every mass must be > 0 (the massless chain is a DAE; "
                         "use 'stepper' or 'quasistatic')")
    n = chain.n
    lim_s = chain.mu_s * chain.normal_force
    lim_k = chain.mu_k * chain.normal_force
    if atol is None:
        w2 = np.linalg.eigvalsh(chain.stiffness_matrix() / np.sqrt(np.outer(chain.mass, chain.mass)))
        a_u = rtol * scene.l0
        a_v = a_u * math.sqrt(float(np.min(w2)))
        a_e = rtol * float(np.sum(chain.bending_stiffness)) * scene.l0**2
        atol_arr: FloatArray | float = np.concatenate([np.full(n, a_u), np.full(n, a_v), np.full(3, a_e)])
    else:
        atol_arr = float(atol)
    motion = scene.base_motion()
    knots = sorted({*motion.knots(t_end), t_end})
    grid = [*np.arange(0.0, t_end, record_dt).tolist(), t_end]
    state = np.where(lim_s > 0.0, 0, 1).astype(np.int64)  # frictionless ends are free
    y = np.zeros(2 * n + 3)
    t = 0.0
    first = np.full(n, np.nan)
    first[state != 0] = 0.0
    rec_t: list[float] = [0.0]
    rec_y: list[FloatArray] = [y.copy()]
    rec_state: list[IntArray] = [state.copy()]
    events_done = 0
    rhs_evals = 0
    ki = 0
    while t < t_end:
        while ki < len(knots) and knots[ki] <= t:
            ki += 1
        t_stop = knots[ki] if ki < len(knots) else t_end
        sys_ = _System(chain, lim_k, state, motion.piece(t))
        events, meaning = _events(sys_, state, lim_s)
        # t_stop is always on the output so that the end state of the piece is sol.y[:, -1].
        t_eval = [g for g in grid if t < g < t_stop] + [t_stop]
        sol = solve_ivp(sys_.rhs, (t, t_stop), y, method=_METHODS[method], t_eval=t_eval,
                        events=events or None, rtol=rtol, atol=atol_arr, jac=sys_.jac,
                        max_step=max_step)
        if sol.status < 0:
            raise RuntimeError(f"{method}: solve_ivp failed at t = {t:.9g} s: {sol.message}")
        rhs_evals += int(sol.nfev)
        for j, tj in enumerate(sol.t):
            rec_t.append(float(tj))
            rec_y.append(np.asarray(sol.y[:, j], dtype=np.float64))
            rec_state.append(state.copy())
        if sol.status == 1:
            k_fired = next(k for k, te in enumerate(sol.t_events) if len(te))
            t = float(sol.t_events[k_fired][0])
            y = np.asarray(sol.y_events[k_fired][0], dtype=np.float64).copy()
            events_done += 1
            if events_done > max_events:
                raise RuntimeError(f"{method}: more than max_events = {max_events} stick/slip "
                                   f"events by t = {t:.9g} s")
            kind, i_fired = meaning[k_fired]
            at_rest = state == 0
            if kind == "stop":
                at_rest[i_fired] = True
            y[n: 2 * n][at_rest] = 0.0
            force = sys_.force(t, y)
            # Rate of the force with the ends at rest held (damping's share neglected): decides a
            # tie at the friction limit, e.g. an end that touches zero velocity at the limit.
            rate = chain.elastic_force(y[n: 2 * n], np.zeros(n), sys_.slope, 0.0)
            new = state.copy()
            for i in np.flatnonzero(at_rest):
                excess = abs(force[i]) - lim_s[i]
                tie = abs(excess) <= _TIE * lim_s[i] and force[i] * rate[i] > 0.0
                if (kind == "limit" and i == i_fired) or excess > _TIE * lim_s[i] or tie:
                    new[i] = 1 if force[i] > 0.0 else -1
                else:
                    new[i] = 0
            for i in np.flatnonzero((new != 0) & np.isnan(first)):
                first[i] = t
            state = new
            rec_t.append(t)
            rec_y.append(y.copy())
            rec_state.append(state.copy())
        else:
            t = t_stop
            y = np.asarray(sol.y[:, -1], dtype=np.float64).copy()
    time = np.asarray(rec_t)
    ys = np.stack(rec_y)
    states = np.stack(rec_state)
    position, velocity = ys[:, :n], ys[:, n: 2 * n]
    base_position = motion.position(time)
    base_velocity = motion.velocity(time)
    friction = np.empty_like(position)
    for j in range(time.size):
        f_el = chain.elastic_force(position[j], velocity[j], float(base_position[j]),
                                   float(base_velocity[j]))
        friction[j] = np.where(states[j] == 0, f_el, lim_k * states[j])
    elastic, kinetic = stored_energy(chain, base_position, position, velocity)
    energy = EnergyBalance(work=ys[:, 2 * n], elastic=elastic, kinetic=kinetic,
                           friction_dissipation=ys[:, 2 * n + 1], damping_dissipation=ys[:, 2 * n + 2])
    return Result(
        solver=method, chain=chain, time=time, base_position=base_position,
        base_velocity=base_velocity, position=position, velocity=velocity, friction=friction,
        stuck=states == 0, first_slip_time=first, gross_slip_time=gross_slip_time(first),
        energy=energy,
        stats={"method": method, "rtol": rtol, "events": events_done, "rhs_evaluations": rhs_evals},
    )


# The three registered methods take every option of solve_ivp_events but the method itself.
_IVP_OPTIONS = keyword_options(solve_ivp_events, exclude=("method",))


@register("radau", options=_IVP_OPTIONS)
def solve_radau(scene: Scene, /, **options: Any) -> Result:
    return solve_ivp_events(scene, method="radau", **options)


@register("bdf", options=_IVP_OPTIONS)
def solve_bdf(scene: Scene, /, **options: Any) -> Result:
    return solve_ivp_events(scene, method="bdf", **options)


@register("lsoda", options=_IVP_OPTIONS)
def solve_lsoda(scene: Scene, /, **options: Any) -> Result:
    return solve_ivp_events(scene, method="lsoda", **options)
