"""Independent confirmation of the event-driven reference.

The reference solver propagates each segment (fixed stick/slip partition) in closed form
through a first-order eigendecomposition, and locates events by sampling plus Newton. This
check re-integrates the whole run with a different method and only takes the solver's
discrete decisions (which ends are free on each segment, their slip directions, and the
segment end times):

* propagation: the matrix exponential of the augmented linear system (Pade scaling and
  squaring, scipy.linalg.expm), chained from its own state from t = 0, so errors would
  accumulate rather than be reset at every event;
* decisions: on a grid of an eighth of the shortest free period, every stuck end's required
  friction must stay within mu_s F_n and every free end must move in its slip direction
  (a violation means an event was missed); at each segment end the condition that ended it
  must hold (a free end that sticks has zero velocity, an end that breaks loose is at its
  friction limit).

The figures are the largest deviation from the reference's own samples, relative to the
largest displacement, and the largest violation of each condition, relative to its scale.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import cast

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from fingertip_model.benchmark.records import CheckFigures
from fingertip_model.chain import Chain
from fingertip_model.scene import Scene
from fingertip_model.solvers.event import EventSolver

__all__ = ["ReferenceCheck", "check_reference"]

FloatArray = NDArray[np.float64]

_PER_PERIOD = 8
_MAX_SUBSTEPS = 200_000


@dataclass(frozen=True)
class ReferenceCheck:
    segments: int
    samples: int
    max_position_deviation: float      # max |X_expm - X_event| / max |X_event|
    max_velocity_deviation: float      # max |V_expm - V_event| / (v + max |V_event|)
    max_stuck_excess: float            # max (|f_stuck| - mu_s F_n) / max(mu_s F_n), > 0 is a violation
    max_direction_violation: float     # max (-sigma v) / v_drag over free ends, > 0 is a violation
    max_event_residual: float          # worst residual of the condition that ended a segment
    max_event_time_error: float        # that residual over its rate: an event-time error [s]
    cpu_s: float

    def to_json(self) -> CheckFigures:
        return cast(CheckFigures, asdict(self))


def _time_error(residual: float, series: FloatArray, dtau: float) -> float:
    """residual / |rate| at the segment end, the rate from the last two samples."""
    if series.size < 2 or dtau <= 0.0:
        return 0.0
    rate = abs(float(series[-1] - series[-2])) / dtau
    return residual / rate if rate > 0.0 else 0.0


def check_reference(scene: Scene) -> ReferenceCheck:
    """Run the event solver on ``scene`` and re-integrate its schedule independently."""
    t_start = time.process_time()
    chain = Chain.from_scene(scene)
    motion = scene.base_motion()
    solver = EventSolver(chain, motion, scene.duration)
    solver.run()
    k_mat = chain.stiffness_matrix()
    c_mat = chain.damping_matrix()
    n = chain.n
    lim_s = chain.mu_s * chain.normal_force
    lim_k = chain.mu_k * chain.normal_force
    v_scale = max(abs(float(motion.velocity(np.array([0.5 * scene.duration]))[0])), 1e-12)
    f_scale = max(float(np.max(lim_s)), 1e-300)

    x = np.zeros(n)
    v = np.zeros(n)
    times: list[FloatArray] = []
    xs: list[FloatArray] = []
    vs: list[FloatArray] = []
    stuck_excess = -math.inf
    direction = -math.inf
    event_residual = 0.0
    event_time_error = 0.0
    segments = solver.segments
    for si, seg in enumerate(segments):
        free = np.asarray(seg.mode.free, dtype=np.int64)
        stuck = np.asarray(seg.mode.stuck, dtype=np.int64)
        sigma = np.asarray(seg.sigma, dtype=np.float64)
        h = float(seg.t1 - seg.t0)
        nf = free.size
        s0 = float(motion.position(np.array([seg.t0]))[0])
        w = float(motion.velocity(np.array([seg.t0]))[0])
        if nf:
            m_f = chain.mass[free]
            k_ff = k_mat[np.ix_(free, free)]
            c_ff = c_mat[np.ix_(free, free)]
            # Forcing on the free ends, affine in tau: g0 + g1 tau (stuck ends held at x).
            g0 = (-k_mat[np.ix_(free, stuck)] @ x[stuck] + chain.bending_stiffness[free] * s0
                  + chain.bending_damping[free] * w - sigma * lim_k[free])
            g1 = chain.bending_stiffness[free] * w
            dim = 2 * nf + 2
            a = np.zeros((dim, dim))
            a[:nf, nf:2 * nf] = np.eye(nf)
            a[nf:2 * nf, :nf] = -k_ff / m_f[:, None]
            a[nf:2 * nf, nf:2 * nf] = -c_ff / m_f[:, None]
            a[nf:2 * nf, 2 * nf] = g0 / m_f
            a[nf:2 * nf, 2 * nf + 1] = g1 / m_f
            a[2 * nf + 1, 2 * nf] = 1.0  # d(tau)/dt = 1 on the constant state
            omega = float(np.max(np.abs(np.linalg.eigvals(a[:2 * nf, :2 * nf]))))
            period = 2.0 * math.pi / omega if omega > 0.0 else h
            sub = min(_MAX_SUBSTEPS, max(1, math.ceil(h * _PER_PERIOD / max(period, 1e-300))))
        else:
            sub = max(1, min(64, _MAX_SUBSTEPS))
        dtau = h / sub if h > 0 else 0.0
        z = np.concatenate([x[free], v[free], [1.0, 0.0]]) if nf else np.zeros(2)
        prop = expm(a * dtau) if nf and dtau > 0 else None
        seg_t = np.asarray(seg.t0 + dtau * np.arange(sub + 1), dtype=np.float64)
        seg_x = np.repeat(x[None, :], sub + 1, axis=0)
        seg_v = np.zeros((sub + 1, n))
        if nf:
            zz = np.empty((sub + 1, z.size))
            zz[0] = z
            for j in range(sub):
                zz[j + 1] = prop @ zz[j] if prop is not None else zz[j]
            seg_x[:, free] = zz[:, :nf]
            seg_v[:, free] = zz[:, nf:2 * nf]
        s = motion.position(seg_t)
        sd = motion.velocity(seg_t)
        forces = np.stack([chain.elastic_force(seg_x[j], seg_v[j], float(s[j]), float(sd[j]))
                           for j in range(sub + 1)])
        if stuck.size:
            excess = np.abs(forces[:, stuck]) - lim_s[stuck]
            stuck_excess = max(stuck_excess, float(np.max(excess)) / f_scale)
        moving = free[sigma != 0.0] if nf else free
        if moving.size:
            sg = sigma[sigma != 0.0]
            direction = max(direction, float(np.max(-sg * seg_v[1:, moving])) / v_scale)
        # What ended the segment: an end that changes partition at t1 must meet its condition.
        if si + 1 < len(segments):
            nxt = segments[si + 1]
            now_free = set(int(i) for i in nxt.mode.free)
            was_free = set(int(i) for i in free)
            for i in was_free - now_free:
                g = abs(float(seg_v[-1, i]))
                event_residual = max(event_residual, g / v_scale)
                event_time_error = max(event_time_error, _time_error(g, seg_v[:, i], dtau))
            for i in now_free - was_free:
                if lim_s[i] > 0.0:
                    g = abs(abs(float(forces[-1, i])) - lim_s[i])
                    event_residual = max(event_residual, g / f_scale)
                    event_time_error = max(event_time_error,
                                           _time_error(g, np.abs(forces[:, i]), dtau))
        times.append(seg_t[:-1] if si + 1 < len(segments) else seg_t)
        xs.append(seg_x[:-1] if si + 1 < len(segments) else seg_x)
        vs.append(seg_v[:-1] if si + 1 < len(segments) else seg_v)
        x, v = seg_x[-1].copy(), seg_v[-1].copy()
        if si + 1 < len(segments):
            # Ends held on the next segment are at rest there (their velocity is ~0 at t1).
            held = np.ones(n, dtype=bool)
            held[np.asarray(segments[si + 1].mode.free, dtype=np.int64)] = False
            v[held] = 0.0

    t_all = np.concatenate(times)
    x_all = np.concatenate(xs)
    v_all = np.concatenate(vs)
    # Keep the check's own grid but sample the reference there exactly, in chunks.
    ref = solver.sample(t_all)
    x_scale = float(np.max(np.abs(ref.position))) or 1.0
    vel_scale = v_scale + float(np.max(np.abs(ref.velocity)))
    return ReferenceCheck(
        segments=len(segments), samples=int(t_all.size),
        max_position_deviation=float(np.max(np.abs(x_all - ref.position))) / x_scale,
        max_velocity_deviation=float(np.max(np.abs(v_all - ref.velocity))) / vel_scale,
        max_stuck_excess=stuck_excess if math.isfinite(stuck_excess) else 0.0,
        max_direction_violation=direction if math.isfinite(direction) else 0.0,
        max_event_residual=event_residual,
        max_event_time_error=event_time_error,
        cpu_s=time.process_time() - t_start,
    )
