"""The naive scheme the paper most likely used, kept on purpose as the baseline that fails.

Explicit fixed-step integration (semi-implicit Euler: v += dt a(u, v), then u += dt v) with
Coulomb friction as the paper describes it: an end sticks while the elastic force on it stays
within ``mu_s F_n`` (friction balances it exactly); once the force exceeds the limit the end
has "broken loose" and from then on carries ``mu_k F_n sign(v)``. It never sticks again
(option ``restick=True`` lets an end re-stick when its velocity changes sign with the force
inside the limit, which is what a careful explicit code would add).

What goes wrong, by construction:

* stability: the scheme is explicit, so it is stable only for ``dt < 2 / omega_max`` with
  omega_max^2 the largest eigenvalue of M^-1 K (:func:`stability_limit`). For the paper scene
  omega_max = 8.74e3 rad/s (1.39 kHz), so dt must be below 2.29e-4 s: the 1 kHz rate of the
  online node blows up;
* chatter: a broken-loose end whose velocity should be zero flips ``sign(v)`` every step, so
  its friction jumps between +mu_k F_n and -mu_k F_n (the paper's Fig. 5) at an amplitude that
  does not shrink with dt: these "fluctuations" are the integrator's, not the fingertip's.

A run that diverges stops at the first non-finite or absurd state (|X| above
``_BLOWUP`` times the base travel + l0); the rest of the record is NaN and
``stats["diverged_at"]`` says when.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.linalg import eigh_tridiagonal

from fingertip_model._jit import Backend, kernel_for, resolve_backend
from fingertip_model.chain import Chain
from fingertip_model.energy import energy_from_samples
from fingertip_model.result import Result, gross_slip_time
from fingertip_model.scene import Scene
from fingertip_model.solvers import register

__all__ = ["solve_naive", "stability_limit"]

FloatArray = npt.NDArray[np.float64]

_MAX_SAMPLES = 200_000
_BLOWUP = 1e3


def stability_limit(chain: Chain) -> float:
    """2 / omega_max [s]: the largest stable step of the explicit scheme with every end free.

    Sticking ends only remove degrees of freedom, which cannot raise omega_max (interlacing),
    so this bound holds whatever the stick/slip partition; damping lowers it slightly.
    """
    m = chain.mass
    if np.any(m <= 0.0):
        return 0.0
    # M^-1/2 K M^-1/2 is tridiagonal: only its largest eigenvalue is needed, in O(n), where a
    # dense generalised eigh would be O(n^3) and dominate long chains.
    degree = np.full(chain.n, 2.0)
    degree[0] = degree[-1] = 1.0 if chain.n > 1 else 0.0
    diagonal = (chain.bending_stiffness + chain.link_stiffness * degree) / m
    if chain.n == 1:
        w2_max = float(diagonal[0])
    else:
        off = -chain.link_stiffness / np.sqrt(m[:-1] * m[1:])
        w2_max = float(eigh_tridiagonal(diagonal, off, eigvals_only=True, select="i",
                                        select_range=(chain.n - 1, chain.n - 1))[0])
    return 2.0 / math.sqrt(w2_max) if w2_max > 0.0 else math.inf


def _naive_kernel(  # noqa: PLR0917 - a numba kernel takes its packed arrays positionally
    par: FloatArray, ks: float, dt: float, drive: FloatArray, restick: bool, stride: int,
    rec: FloatArray, limit: float, first: FloatArray,
) -> int:
    """Run all steps; return the number of steps done (fewer than asked if it diverged).

    ``par`` rows: mass, k_b, c_b, link damping (padded), mu_s F_n, mu_k F_n. ``drive`` rows:
    s and s' at the *start* of each step (explicit). ``rec`` (samples, 4, n): displacement,
    velocity, friction, 1.0 where stuck, after every ``stride``-th step. ``first`` gets each
    end's first-slip time (end of the step in which it broke loose).
    """
    n = par.shape[1]
    mass = par[0]
    kb = par[1]
    cb = par[2]
    cl = par[3]
    lim_s = par[4]
    lim_k = par[5]
    u = np.zeros(n)
    v = np.zeros(n)
    f = np.zeros(n)
    force = np.zeros(n)
    broken = np.zeros(n, dtype=np.bool_)
    n_steps = drive.shape[1]
    j = 0
    for k in range(n_steps):
        s = drive[0, k]
        sd = drive[1, k]
        for i in range(n):
            fi = kb[i] * (s - u[i]) + cb[i] * (sd - v[i])
            if i > 0:
                fi += ks * (u[i - 1] - u[i]) + cl[i - 1] * (v[i - 1] - v[i])
            if i < n - 1:
                fi += ks * (u[i + 1] - u[i]) + cl[i] * (v[i + 1] - v[i])
            force[i] = fi
        bad = False
        for i in range(n):
            fi = force[i]
            if not broken[i]:
                if abs(fi) <= lim_s[i]:
                    f[i] = fi
                    v[i] = 0.0
                    continue
                broken[i] = True
                if math.isnan(first[i]):
                    first[i] = (k + 1) * dt
            if v[i] > 0.0:
                f[i] = lim_k[i]
            elif v[i] < 0.0:
                f[i] = -lim_k[i]
            else:
                # At the instant of breaking loose v = 0: friction opposes the pull.
                f[i] = lim_k[i] if fi > 0.0 else -lim_k[i]
            v_old = v[i]
            v[i] += dt * (fi - f[i]) / mass[i]
            if restick and v_old * v[i] < 0.0 and abs(fi) <= lim_s[i]:
                broken[i] = False
                v[i] = 0.0
                f[i] = fi
        for i in range(n):
            u[i] += dt * v[i]
            if not (abs(u[i]) <= limit):
                bad = True
        if (k + 1) % stride == 0:
            for i in range(n):
                rec[j, 0, i] = u[i]
                rec[j, 1, i] = v[i]
                rec[j, 2, i] = f[i]
                rec[j, 3, i] = 0.0 if broken[i] else 1.0
            j += 1
        if bad:
            return int(k + 1)
    return int(n_steps)


@register("naive")
def solve_naive(
    scene: Scene,
    /,
    *,
    dt: float = 1e-5,
    duration: float | None = None,
    restick: bool = False,
    record_every: int | None = None,
    backend: Backend | None = None,
) -> Result:
    """Explicit paper-style solution of a scene. Options: ``dt`` [s] (must be below
    :func:`stability_limit`, else the run diverges and says so), ``duration`` [s],
    ``restick``, ``record_every``, ``backend`` ("numba" or "python"; default numba where it
    imports)."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt = {dt!r} s: must be a finite positive step")
    kernel = kernel_for(_naive_kernel, resolve_backend(backend))
    t_end = scene.duration if duration is None else float(duration)
    if not (math.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"duration = {t_end!r} s: must be finite and > 0")
    chain = Chain.from_scene(scene)
    if np.any(chain.mass <= 0.0):
        raise ValueError("naive: the explicit scheme needs every mass > 0 (use 'stepper' or "
                         "'quasistatic' for the massless limit)")
    n = chain.n
    steps = max(1, math.ceil(t_end / dt - 1e-9))
    stride = record_every if record_every is not None else max(1, math.ceil(steps / _MAX_SAMPLES))
    motion = scene.base_motion()
    t_start = np.arange(steps) * dt
    drive = np.ascontiguousarray(np.stack([motion.position(t_start), motion.velocity(t_start)]))
    par = np.zeros((6, n))
    par[0] = chain.mass
    par[1] = chain.bending_stiffness
    par[2] = chain.bending_damping
    par[3, : n - 1] = chain.link_damping
    par[4] = chain.mu_s * chain.normal_force
    par[5] = chain.mu_k * chain.normal_force
    travel = float(np.max(np.abs(drive[0]))) if steps else 0.0
    limit = _BLOWUP * (travel + scene.l0)
    rec = np.full((steps // stride, 4, n), np.nan)
    first = np.full(n, np.nan)
    done = int(kernel(par, float(chain.link_stiffness), float(dt), drive, bool(restick),
                                int(stride), rec, limit, first))
    diverged = done < steps
    t_rec = (np.arange(rec.shape[0]) + 1) * stride * dt
    time = np.concatenate([[0.0], t_rec])
    base_position = motion.position(time)
    base_velocity = motion.velocity(time)
    zeros = np.zeros((1, n))
    position = np.concatenate([zeros, rec[:, 0, :]])
    velocity = np.concatenate([zeros, rec[:, 1, :]])
    friction = np.concatenate([zeros, rec[:, 2, :]])
    stuck = np.concatenate([np.ones((1, n), dtype=bool), rec[:, 3, :] > 0.5])
    if diverged:
        stuck[time > done * dt] = False
    valid = ~np.isnan(position).any(axis=1)
    energy = energy_from_samples(chain, time[valid], base_position[valid], base_velocity[valid],
                                 position[valid], velocity[valid], friction[valid])
    if not valid.all():
        # After divergence the balance is meaningless; hold its last finite values.
        energy = energy.interpolate(time[valid], time)
    return Result(
        solver="naive", chain=chain, time=time, base_position=base_position,
        base_velocity=base_velocity, position=position, velocity=velocity, friction=friction,
        stuck=stuck, first_slip_time=first, gross_slip_time=gross_slip_time(first), energy=energy,
        stats={"dt": float(dt), "steps": steps, "record_every": stride, "restick": bool(restick),
               "stability_limit": stability_limit(chain),
               "diverged_at": float(done * dt) if diverged else math.nan},
    )
