"""Modal analysis of the free sets: each set's closed form y = Vm exp(Lambda tau) c + affine part.

A free set (bit i of its mask: end i slides) fixes which ends move; the rest stick. Its
structure (the blocks of K and C, the constraint rows, the sampling step) is cheap and built
when a segment runs in it or a tie tries it; its spectral part only when a segment needs it.
Undamped, the modes come from the symmetric problem M^-1/2 K_FF M^-1/2 (exactly imaginary
eigenvalues, explicit inverse); damped, from the first-order eigendecomposition, so
non-proportional dashpots are exact too. A free set only tried in a tie, undamped, needs just
its frequency scale (:meth:`Modes.step_of`), bounded by the whole chain's (Cauchy interlacing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fingertip_model.solvers.event import sweep
from fingertip_model.solvers.event.system import (
    ChainSystem,
    ComplexArray,
    FloatArray,
    IntArray,
    Stats,
    mask_array,
)

__all__ = ["SAMPLES_PER_PERIOD", "Mode", "Modes", "Rows", "Spectral", "conjugate_half"]

SAMPLES_PER_PERIOD = 16


@dataclass
class Spectral:
    """The modal closed form of one free set: y = Vm exp(Lambda tau) c + affine part."""

    lam: ComplexArray
    vec: ComplexArray
    vinv: ComplexArray
    k_inv: FloatArray  # K_FF^-1: the particular solution's stiffness solve
    # A real signal's modal sum over conjugate pairs is twice the real part over one of each:
    # the sweep evaluates only the modes ``half``, each weighted (2 for a pair, 1 for a real
    # eigenvalue), which halves its work.
    half: IntArray
    weight: FloatArray
    lam_half: ComplexArray
    vec_half: ComplexArray
    obs_rows_half: ComplexArray  # obs @ vec at the layout's rows, over the modes half
    # exp(lam k step) and exp(lam TABLE k step) for k = 0..TABLE, over the modes ``half``:
    # the sweep's sampling grid.
    grid_lo: ComplexArray
    grid_hi: ComplexArray
    # Closed-form pieces for the energy integrals.
    vel_modal: ComplexArray  # velocity rows of vec (nF, 2nF)
    q_vel_modal: ComplexArray  # W^T C_FF W (2nF, 2nF), only used with damping
    kb_modal: ComplexArray  # (position rows of vec)' k_b,F: the modes' share of k_b . X_F


@dataclass(frozen=True)
class Rows:
    """Which constraint rows a free set has; only their signs depend on the state."""

    rows: IntArray  # row of obs each constraint reads
    fric_rows: IntArray  # free ends with friction (their velocity rows)
    n_fric: int
    sign: FloatArray  # -1 / +1 for the stuck ends' upper / lower rows (slip rows set per segment)
    cst: FloatArray  # mu_s Fn of the stuck rows
    ends: IntArray
    kind: IntArray  # 0 velocity, 1 force upper, 2 force lower
    tol: FloatArray


@dataclass
class Mode:
    """Everything about one free set that does not depend on the state: built once, cached."""

    free: IntArray
    stuck: IntArray
    a_mat: FloatArray
    k_ff: FloatArray
    obs: FloatArray  # (nF + nS, 2 nF): [V_F; F_S] = obs @ y + affine part
    k_fs: FloatArray
    k_ss: FloatArray
    minv_f: FloatArray
    step: float  # sampling step, a fraction of the shortest free period
    c_ff: FloatArray
    sym: tuple[FloatArray, FloatArray] | None  # undamped: (squared frequencies, Q)
    layout: Rows
    # The chain's per-end constants at the free (_f) and stuck (_s) ends.
    kb_f: FloatArray
    cb_f: FloatArray
    limk_f: FloatArray
    kb_s: FloatArray
    cb_s: FloatArray
    spec: Spectral | None = None


class Modes:
    """The free sets of one chain, each built once, on first use (``stats.modes_built`` counts
    the spectral parts)."""

    def __init__(self, system: ChainSystem, stats: Stats) -> None:
        self._sys = system
        self._stats = stats
        self._steps: dict[int, float] = {}
        self._modes: dict[int, Mode] = {}
        self.omega_bound = self._frequency_bound()

    def step_of(self, free_mask: int) -> float:
        """The sweep step of a free set, without building its mode when that can be avoided."""
        mode = self._modes.get(free_mask)
        if mode is not None:
            return mode.step
        step = self._steps.get(free_mask)
        if step is None:
            if self._sys.damped:
                return self.mode(free_mask).step
            free = np.flatnonzero(mask_array(free_mask, self._sys.n))
            if not len(free):
                return math.inf
            top = float(np.max(np.linalg.eigvalsh(self._sys.scaled_k[np.ix_(free, free)])))
            step = 2.0 * math.pi / (SAMPLES_PER_PERIOD * math.sqrt(top))
            self._steps[free_mask] = step
        return step

    def _frequency_bound(self) -> float:
        """An upper bound of every free set's 1 / step (inf when damped: none is known)."""
        if self._sys.damped or self._sys.n == 0:
            return math.inf
        top = float(np.max(np.linalg.eigvalsh(self._sys.scaled_k)))
        # 1e-9 of slack covers the rounding of the two eigenvalue computations.
        return max(1.0, SAMPLES_PER_PERIOD * math.sqrt(max(top, 0.0)) / (2.0 * math.pi) * (1 + 1e-9))

    def mode(self, free_mask: int) -> Mode:
        """The free set's structure (cheap); its spectral part is built on first use."""
        mode = self._modes.get(free_mask)
        if mode is not None:
            return mode
        sys_ = self._sys
        n = sys_.n
        bits = (free_mask >> np.arange(n)) & 1 if n < 63 else np.array(
            [free_mask >> i & 1 for i in range(n)])
        free = np.flatnonzero(bits).astype(np.int64)
        stuck = np.flatnonzero(bits == 0).astype(np.int64)
        nf = len(free)
        minv = 1.0 / sys_.m[free]
        k_ff = sys_.k[np.ix_(free, free)]
        c_ff = sys_.c[np.ix_(free, free)]
        a_mat = np.zeros((2 * nf, 2 * nf))
        a_mat[:nf, nf:] = np.eye(nf)
        a_mat[nf:, :nf] = -minv[:, None] * k_ff
        a_mat[nf:, nf:] = -minv[:, None] * c_ff
        undamped = not np.any(c_ff)
        sym: tuple[FloatArray, FloatArray] | None = None
        if not nf:
            step = math.inf
        elif undamped:
            # M^-1/2 K M^-1/2 is symmetric: its eigenvalues are the squared frequencies, found
            # in a fraction of the time of the general eigenproblem, and exactly real.
            root_minv = np.sqrt(minv)
            omega2, q = np.linalg.eigh(root_minv[:, None] * k_ff * root_minv[None, :])
            sym = (np.asarray(omega2, dtype=np.float64), np.asarray(q, dtype=np.float64))
            step = 2.0 * math.pi / (SAMPLES_PER_PERIOD * math.sqrt(float(np.max(omega2))))
        else:
            step = 2.0 * math.pi / (SAMPLES_PER_PERIOD * float(np.max(np.abs(np.linalg.eigvals(a_mat)))))
        ns = len(stuck)
        obs = np.zeros((nf + ns, 2 * nf))
        obs[:nf, nf:] = np.eye(nf)
        obs[nf:, :nf] = -sys_.k[np.ix_(stuck, free)]
        obs[nf:, nf:] = -sys_.c[np.ix_(stuck, free)]
        mode = Mode(free=free, stuck=stuck, a_mat=a_mat, k_ff=k_ff, obs=obs,
                    k_fs=sys_.k[np.ix_(free, stuck)], k_ss=sys_.k[np.ix_(stuck, stuck)],
                    minv_f=minv, step=step, c_ff=c_ff, sym=sym, layout=self._rows(free, stuck),
                    kb_f=sys_.kb[free], cb_f=sys_.cb[free], limk_f=sys_.limit_k[free],
                    kb_s=sys_.kb[stuck], cb_s=sys_.cb[stuck])
        self._modes[free_mask] = mode
        return mode

    def _rows(self, free: IntArray, stuck: IntArray) -> Rows:
        sys_ = self._sys
        nf, ns = len(free), len(stuck)
        fric_rows = np.flatnonzero(~sys_.frictionless[free]).astype(np.int64)
        nfr = len(fric_rows)
        lim = sys_.limit_s[stuck]
        return Rows(
            rows=np.concatenate([fric_rows, nf + np.arange(ns), nf + np.arange(ns)]).astype(np.int64),
            fric_rows=fric_rows, n_fric=nfr,
            sign=np.concatenate([np.zeros(nfr), -np.ones(ns), np.ones(ns)]),
            cst=np.concatenate([np.zeros(nfr), lim, lim]),
            ends=np.concatenate([free[fric_rows], stuck, stuck]).astype(np.int64),
            kind=np.concatenate([np.zeros(nfr), np.ones(ns), 2 * np.ones(ns)]).astype(np.int64),
            tol=np.concatenate([np.full(nfr, 1e-12 * sys_.v_scale), 1e-10 * lim + 1e-300,
                                1e-10 * lim + 1e-300]))

    def spectral(self, mode: Mode) -> Spectral:
        """The modal closed form of a free set: built once, when a segment first needs it.

        Undamped, the modes come from the symmetric problem: with M^-1/2 K M^-1/2 = Q W^2 Q'
        and Phi = M^-1/2 Q, the first-order eigenvectors are [Phi; +-i W Phi] and the inverse
        is explicit. Damped, the general first-order eigenproblem is solved.
        """
        if mode.spec is not None:
            return mode.spec
        nf = len(mode.free)
        if not nf:
            empty = np.zeros((0, 0), dtype=np.complex128)
            mode.spec = Spectral(lam=np.zeros(0, dtype=np.complex128), vec=empty, vinv=empty,
                                 k_inv=np.zeros((0, 0)),
                                 half=np.zeros(0, dtype=np.int64), weight=np.zeros(0),
                                 lam_half=np.zeros(0, dtype=np.complex128), vec_half=empty,
                                 obs_rows_half=np.zeros((len(mode.layout.rows), 0),
                                                        dtype=np.complex128),
                                 grid_lo=empty, grid_hi=empty, vel_modal=empty,
                                 q_vel_modal=empty, kb_modal=np.zeros(0, dtype=np.complex128))
            self._stats.modes_built += 1
            return mode.spec
        index = self._sys.chain.index
        if mode.sym is not None:
            omega2, q = mode.sym
            if not np.all(omega2 > 0.0):
                raise RuntimeError(
                    f"event solver: the free subsystem {list(index[mode.free])} has a "
                    f"zero-frequency mode (smallest squared frequency {float(np.min(omega2)):.3g} "
                    "rad^2/s^2): no end of it is held by a spring")
            omega = np.sqrt(omega2)
            mass = 1.0 / mode.minv_f
            phi = np.sqrt(mode.minv_f)[:, None] * q
            phi_t_m = (q * np.sqrt(mass)[:, None]).T  # Phi' M = Phi^-1
            lam = np.concatenate([1j * omega, -1j * omega])
            vec = np.block([[phi, phi], [phi * (1j * omega)[None, :], phi * (-1j * omega)[None, :]]])
            half_v = (-0.5j / omega)[:, None] * phi_t_m
            vinv = np.block([[0.5 * phi_t_m, half_v], [0.5 * phi_t_m, -half_v]])
        else:
            lam, vec = np.linalg.eig(mode.a_mat)
            vec = vec.astype(np.complex128)
            cond = np.linalg.cond(vec)
            if not np.isfinite(cond) or cond > 1e10:
                raise RuntimeError(
                    f"event solver: the free subsystem {list(index[mode.free])} is "
                    f"(nearly) defective (eigenvector condition {cond:.3g}); a damping ratio that "
                    "makes two modes critically damped at once is not supported by the modal "
                    "closed form")
            vinv = np.linalg.inv(vec)
        lam = np.asarray(lam, dtype=np.complex128)
        vec = np.asarray(vec, dtype=np.complex128)
        half, weight = conjugate_half(lam)
        lo, hi = sweep.grid_tables(lam[half], mode.step)
        vel = vec[nf:, :]
        obs_modal = np.asarray(mode.obs @ vec, dtype=np.complex128)
        mode.spec = Spectral(
            lam=lam, vec=vec, vinv=np.asarray(vinv, dtype=np.complex128),
            k_inv=np.asarray(np.linalg.inv(mode.k_ff), dtype=np.float64),
            half=half, weight=weight, lam_half=lam[half],
            vec_half=np.ascontiguousarray(vec[:, half]),
            obs_rows_half=np.ascontiguousarray(obs_modal[mode.layout.rows][:, half]),
            grid_lo=lo, grid_hi=hi,
            vel_modal=vel,
            q_vel_modal=np.asarray(vel.T @ mode.c_ff @ vel, dtype=np.complex128),
            kb_modal=np.asarray(vec[:nf, :].T @ mode.kb_f, dtype=np.complex128))
        self._stats.modes_built += 1
        return mode.spec


def conjugate_half(lam: ComplexArray) -> tuple[IntArray, FloatArray]:
    """One mode of each exactly conjugate pair (weight 2) and the real ones (weight 1).

    LAPACK returns the eigenvalues of a real matrix as exact conjugate pairs, and the
    symmetric path builds them so; anything else keeps every mode at weight 1.
    """
    upper = np.flatnonzero(lam.imag > 0.0)
    lower = np.flatnonzero(lam.imag < 0.0)
    real = np.flatnonzero(lam.imag == 0.0)
    if len(upper) == len(lower) and np.array_equal(np.sort_complex(lam[upper]),
                                                   np.sort_complex(np.conj(lam[lower]))):
        half = np.concatenate([upper, real]).astype(np.int64)
        return half, np.concatenate([np.full(len(upper), 2.0), np.ones(len(real))])
    return np.arange(len(lam), dtype=np.int64), np.ones(len(lam))
