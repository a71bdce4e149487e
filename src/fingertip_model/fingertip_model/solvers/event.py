"""Solver 1, the reference: event-driven, exact between stick/slip events.

Between events the set of slipping ("free") ends and their slip directions are fixed, the stuck
ends do not move, and the base moves on one affine piece s = s0 + w tau. The free ends then obey
a linear ODE with affine forcing, y' = A y + b0 + b1 tau (y = [X_F, V_F]), solved in closed
form: y = p0 + p1 tau + Vm exp(Lambda tau) c. Undamped, the modes come from the symmetric
problem M^-1/2 K_FF M^-1/2 (exactly imaginary eigenvalues, explicit inverse); damped, from the
first-order eigendecomposition (so non-proportional dashpots are exact too). The affine
particular solution p0 + p1 tau is solved from K_FF alone. Everything an event depends on (each
free end's velocity, each stuck end's required friction) is then a sum of exponentials plus an
affine term, swept at 1/16 of the shortest free period by a compiled loop
(``solvers/event_sweep.py``) over one mode of each conjugate pair, with a safeguarded Newton
polish to ~1e-13 s. The sweep skips what provably cannot reach zero: a constraint whose affine
part stays above the sum of its modal amplitudes is not sampled until that bound fails, and a
dip between two samples is ruled out by a Taylor or Hermite bound with the modes' derivative
bounds. Energies are integrated in closed form over each segment, chained by the first sample.

At an event the ends at rest (stuck ones and those whose velocity just reached zero) are
decided from the forces: strictly inside the friction cone -> stick, strictly outside -> slip
along the force; a tie at the cone boundary is settled by enumerating stick/slip over the tied
ends and keeping the first assignment whose constraints hold for small tau > 0 (lexicographic
sign of the first three derivatives, all assignments evaluated at once), i.e. a small
complementarity problem. A free set's modes are built only when a segment runs in it; a tie
needs only its frequency scale, bounded by the whole chain's (Cauchy interlacing).
"""

from __future__ import annotations

import itertools
import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fingertip_model.base_motion import BaseMotion
from fingertip_model.chain import Chain
from fingertip_model.energy import EnergyBalance, stored_energy
from fingertip_model.result import Result, gross_slip_time
from fingertip_model.scene import Scene
from fingertip_model.solvers import event_sweep, register

__all__ = ["EventSolver", "solve_event"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]

_SAMPLES_PER_PERIOD = 16
# Samples per batch of the sweep. Rows join the sweep at a batch's start once their safe time
# falls inside it, so a batch is how early a row may be sampled before it needs to be: the
# first is small, later ones double up to the grid tables' reach (event_sweep.TABLE ** 2).
_BATCH_FIRST = 64
_BATCH = 1024
_TIME_TOL = 1e-13  # event location [s]
_MAX_TIE_ENUMERATION = 8


@dataclass
class _Spectral:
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
class _Rows:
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
class _Mode:
    """Everything about one free set that does not depend on the state: built once, cached.

    Built for the free sets that segments run in (and, damped, for those tried in a tie); the
    spectral part only when a segment needs it. A free set only tried in a tie, undamped,
    needs just its frequency scale (``EventSolver._step_of``).
    """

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
    layout: _Rows
    # The chain's per-end constants at the free (_f) and stuck (_s) ends.
    kb_f: FloatArray
    cb_f: FloatArray
    limk_f: FloatArray
    kb_s: FloatArray
    cb_s: FloatArray
    spec: _Spectral | None = None


@dataclass
class _Segment:
    t0: float
    t1: float
    mode: _Mode
    spec: _Spectral
    sigma: FloatArray  # slip direction of each free end (0 for frictionless ends)
    x0: FloatArray  # full positions at t0 (stuck ends stay there)
    s0: float
    w: float
    p0: FloatArray
    p1: FloatArray
    c: ComplexArray
    c_half: ComplexArray  # c over spec.half, times the weights
    h: float = 0.0  # the segment's length [s], set when its end is found
    # (exp(lam_half h), y(h)) at the end, kept for the energy integration.
    end: tuple[ComplexArray, FloatArray] = (np.zeros((1, 0), dtype=np.complex128), np.zeros((1, 0)))
    # Work, friction and damping dissipation at t0: chained from the first segment on by the
    # first sample() (the run does not need them).
    energy0: tuple[float, float, float] | None = None


@dataclass
class _Stats:
    segments: int = 0
    events: dict[str, int] = field(default_factory=lambda: {
        "break": 0, "stick": 0, "reversal": 0, "touch": 0, "knot": 0, "tie_enumerations": 0,
        "fallback": 0})
    modes_built: int = 0
    samples: int = 0


def _phi1(lam: ComplexArray, h: FloatArray) -> ComplexArray:
    """int_0^h exp(lam tau) dtau for every h (rows) and lam (columns), stable for small lam h."""
    z = np.multiply.outer(h, lam)
    hh = np.broadcast_to(np.asarray(h, dtype=np.float64)[..., None], z.shape)
    small = np.abs(z) < 1e-6
    safe = np.where(small, 1.0, z)
    out = np.where(small, hh * (1.0 + z / 2.0 + z * z / 6.0), hh * np.expm1(z) / safe)
    return np.asarray(out, dtype=np.complex128)


def _phi1_from(lam: ComplexArray, h: FloatArray, e: ComplexArray) -> ComplexArray:
    """int_0^h exp(lam tau) dtau from e = exp(lam h) (rows h, columns lam).

    (e - 1) / lam loses eps / |lam h| of relative accuracy to cancellation, so below
    |lam h| = 1e-2 the Taylor series (to the term in z^5, truncation under 2e-16) is used.
    """
    z = np.multiply.outer(h, lam)
    small = np.abs(z) < 1e-2
    out = np.asarray((e - 1.0) / np.where(lam == 0.0, 1.0, lam), dtype=np.complex128)
    if np.any(small):
        zs = z[small]
        hs = np.broadcast_to(h[:, None], z.shape)[small]
        out[small] = hs * (1.0 + zs * (1 / 2 + zs * (1 / 6 + zs * (1 / 24 + zs * (1 / 120 + zs / 720)))))
    return out


def _real_product(a: ComplexArray, b: ComplexArray) -> FloatArray:
    """Re(a @ b) as two real products: BLAS's real kernels, several times numpy's complex ones."""
    return np.asarray(a.real @ b.real - a.imag @ b.imag, dtype=np.float64)


def _phi2(lam: ComplexArray, h: FloatArray) -> ComplexArray:
    """int_0^h tau exp(lam tau) dtau for every h (rows) and lam (columns)."""
    z = np.multiply.outer(h, lam)
    hh = np.broadcast_to(np.asarray(h, dtype=np.float64)[..., None], z.shape)
    small = np.abs(z) < 1e-3
    safe = np.where(small, 1.0, z)
    big = hh * hh * (np.exp(z) * (z - 1.0) + 1.0) / (safe * safe)
    ser = hh * hh * (0.5 + z / 3.0 + z * z / 8.0 + z**3 / 30.0 + z**4 / 144.0)
    return np.asarray(np.where(small, ser, big), dtype=np.complex128)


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
        n = chain.n
        self._k = chain.stiffness_matrix()
        self._c = chain.damping_matrix()
        self._damped = bool(np.any(self._c != 0.0))
        self._kb = chain.bending_stiffness
        self._cb = chain.bending_damping
        self._m = chain.mass
        self._kb_sum = float(np.sum(chain.bending_stiffness))
        self._cb_sum = float(np.sum(chain.bending_damping))
        self._minv = 1.0 / chain.mass
        self._limit_s = chain.mu_s * chain.normal_force
        self._limit_k = chain.mu_k * chain.normal_force
        # Ends with no friction at all cannot stick: they are free throughout.
        self._frictionless = self._limit_s == 0.0
        root_minv = np.sqrt(self._minv)
        # M^-1/2 K M^-1/2: its principal submatrices give each free set's squared frequencies.
        self._scaled_k = root_minv[:, None] * self._k * root_minv[None, :]
        self._steps: dict[int, float] = {}
        self._omega_bound = self._frequency_bound()
        self._modes: dict[int, _Mode] = {}
        self.segments: list[_Segment] = []
        self.stats = _Stats()
        self.first_slip = np.full(n, np.nan)
        self.all_slipping_time = math.nan
        slopes = [abs(motion.tail_velocity)]
        if len(motion.times) > 1:
            slopes += list(np.abs(np.diff(motion.positions) / np.diff(motion.times)))
        self._v_scale = max(*slopes, 1e-12)

    # ------------------------------------------------------------------ modes
    def _step_of(self, free_mask: int) -> float:
        """The sweep step of a free set, without building its mode when that can be avoided."""
        mode = self._modes.get(free_mask)
        if mode is not None:
            return mode.step
        step = self._steps.get(free_mask)
        if step is None:
            if self._damped:
                return self._mode(free_mask).step
            free = np.flatnonzero(_mask_array(free_mask, self.chain.n))
            if not len(free):
                return math.inf
            top = float(np.max(np.linalg.eigvalsh(self._scaled_k[np.ix_(free, free)])))
            step = 2.0 * math.pi / (_SAMPLES_PER_PERIOD * math.sqrt(top))
            self._steps[free_mask] = step
        return step

    def _frequency_bound(self) -> float:
        """An upper bound of every free set's 1 / step (inf when damped: none is known)."""
        if self._damped or self.chain.n == 0:
            return math.inf
        top = float(np.max(np.linalg.eigvalsh(self._scaled_k)))
        # 1e-9 of slack covers the rounding of the two eigenvalue computations.
        return max(1.0, _SAMPLES_PER_PERIOD * math.sqrt(max(top, 0.0)) / (2.0 * math.pi) * (1 + 1e-9))

    def _mode(self, free_mask: int) -> _Mode:
        """The free set's structure (cheap); its spectral part is built on first use."""
        mode = self._modes.get(free_mask)
        if mode is not None:
            return mode
        n = self.chain.n
        bits = (free_mask >> np.arange(n)) & 1 if n < 63 else np.array(
            [free_mask >> i & 1 for i in range(n)])
        free = np.flatnonzero(bits).astype(np.int64)
        stuck = np.flatnonzero(bits == 0).astype(np.int64)
        nf = len(free)
        minv = 1.0 / self._m[free]
        k_ff = self._k[np.ix_(free, free)]
        c_ff = self._c[np.ix_(free, free)]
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
            step = 2.0 * math.pi / (_SAMPLES_PER_PERIOD * math.sqrt(float(np.max(omega2))))
        else:
            step = 2.0 * math.pi / (_SAMPLES_PER_PERIOD * float(np.max(np.abs(np.linalg.eigvals(a_mat)))))
        ns = len(stuck)
        obs = np.zeros((nf + ns, 2 * nf))
        obs[:nf, nf:] = np.eye(nf)
        obs[nf:, :nf] = -self._k[np.ix_(stuck, free)]
        obs[nf:, nf:] = -self._c[np.ix_(stuck, free)]
        mode = _Mode(free=free, stuck=stuck, a_mat=a_mat, k_ff=k_ff, obs=obs,
                     k_fs=self._k[np.ix_(free, stuck)], k_ss=self._k[np.ix_(stuck, stuck)],
                     minv_f=minv, step=step, c_ff=c_ff, sym=sym, layout=self._rows(free, stuck),
                     kb_f=self._kb[free], cb_f=self._cb[free], limk_f=self._limit_k[free],
                     kb_s=self._kb[stuck], cb_s=self._cb[stuck])
        self._modes[free_mask] = mode
        return mode

    def _rows(self, free: IntArray, stuck: IntArray) -> _Rows:
        nf, ns = len(free), len(stuck)
        fric_rows = np.flatnonzero(~self._frictionless[free]).astype(np.int64)
        nfr = len(fric_rows)
        lim = self._limit_s[stuck]
        return _Rows(
            rows=np.concatenate([fric_rows, nf + np.arange(ns), nf + np.arange(ns)]).astype(np.int64),
            fric_rows=fric_rows, n_fric=nfr,
            sign=np.concatenate([np.zeros(nfr), -np.ones(ns), np.ones(ns)]),
            cst=np.concatenate([np.zeros(nfr), lim, lim]),
            ends=np.concatenate([free[fric_rows], stuck, stuck]).astype(np.int64),
            kind=np.concatenate([np.zeros(nfr), np.ones(ns), 2 * np.ones(ns)]).astype(np.int64),
            tol=np.concatenate([np.full(nfr, 1e-12 * self._v_scale), 1e-10 * lim + 1e-300,
                                1e-10 * lim + 1e-300]))

    def _spectral(self, mode: _Mode) -> _Spectral:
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
            mode.spec = _Spectral(lam=np.zeros(0, dtype=np.complex128), vec=empty, vinv=empty,
                                  k_inv=np.zeros((0, 0)),
                                  half=np.zeros(0, dtype=np.int64), weight=np.zeros(0),
                                  lam_half=np.zeros(0, dtype=np.complex128), vec_half=empty,
                                  obs_rows_half=np.zeros((len(mode.layout.rows), 0),
                                                         dtype=np.complex128),
                                  grid_lo=empty, grid_hi=empty, vel_modal=empty,
                                  q_vel_modal=empty, kb_modal=np.zeros(0, dtype=np.complex128))
            self.stats.modes_built += 1
            return mode.spec
        if mode.sym is not None:
            omega2, q = mode.sym
            if not np.all(omega2 > 0.0):
                raise RuntimeError(
                    f"event solver: the free subsystem {list(self.chain.index[mode.free])} has a "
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
                    f"event solver: the free subsystem {list(self.chain.index[mode.free])} is "
                    f"(nearly) defective (eigenvector condition {cond:.3g}); a damping ratio that "
                    "makes two modes critically damped at once is not supported by the modal "
                    "closed form")
            vinv = np.linalg.inv(vec)
        lam = np.asarray(lam, dtype=np.complex128)
        vec = np.asarray(vec, dtype=np.complex128)
        half, weight = _conjugate_half(lam)
        lo, hi = event_sweep.grid_tables(lam[half], mode.step)
        vel = vec[nf:, :]
        obs_modal = np.asarray(mode.obs @ vec, dtype=np.complex128)
        mode.spec = _Spectral(
            lam=lam, vec=vec, vinv=np.asarray(vinv, dtype=np.complex128),
            k_inv=np.asarray(np.linalg.inv(mode.k_ff), dtype=np.float64),
            half=half, weight=weight, lam_half=lam[half],
            vec_half=np.ascontiguousarray(vec[:, half]),
            obs_rows_half=np.ascontiguousarray(obs_modal[mode.layout.rows][:, half]),
            grid_lo=lo, grid_hi=hi,
            vel_modal=vel,
            q_vel_modal=np.asarray(vel.T @ mode.c_ff @ vel, dtype=np.complex128),
            kb_modal=np.asarray(vec[:nf, :].T @ mode.kb_f, dtype=np.complex128))
        self.stats.modes_built += 1
        return mode.spec

    # --------------------------------------------------------------- segments
    def _forcing(self, mode: _Mode, sigma: FloatArray, x: FloatArray, s0: float,
                 w: float) -> tuple[FloatArray, FloatArray]:
        f, st = mode.free, mode.stuck
        nf = len(f)
        acc0 = mode.minv_f * (-mode.k_fs @ x[st] + mode.kb_f * s0 + mode.cb_f * w
                              - sigma * mode.limk_f)
        acc1 = mode.minv_f * mode.kb_f * w
        b0 = np.concatenate([np.zeros(nf), acc0])
        b1 = np.concatenate([np.zeros(nf), acc1])
        return b0, b1

    def _segment(self, t0: float, mode: _Mode, sigma: FloatArray, x: FloatArray,
                 v: FloatArray) -> _Segment:
        t_piece, s_piece, w = self.motion.piece(t0)
        s0 = s_piece + w * (t0 - t_piece)
        spec = self._spectral(mode)
        b0, b1 = self._forcing(mode, sigma, x, s0, w)
        # The affine particular solution p0 + p1 tau, from K_FF alone: with y = [X; V],
        # K p1_X = M b1_V, p1_V = 0, p0_V = p1_X and K p0_X = M b0_V - C p1_X. (A^-1 of the
        # first-order matrix mixes blocks scaled 1 and K / M, ~1e7 apart on the paper chain, and
        # lost enough of p1 to leave an energy residual growing as t^2 where the ends follow the
        # base for seconds.)
        nf = len(mode.free)
        mass = 1.0 / mode.minv_f
        p1x = spec.k_inv @ (mass * b1[nf:])
        p0x = spec.k_inv @ (mass * b0[nf:] - mode.c_ff @ p1x)
        p1 = np.concatenate([p1x, np.zeros(nf)])
        p0 = np.concatenate([p0x, p1x])
        y0 = np.concatenate([x[mode.free], v[mode.free]])
        c = spec.vinv @ (y0 - p0)
        return _Segment(t0=t0, t1=t0, mode=mode, spec=spec, sigma=sigma, x0=x.copy(), s0=s0, w=w,
                        p0=p0, p1=p1, c=c.astype(np.complex128),
                        c_half=np.asarray(c[spec.half] * spec.weight, dtype=np.complex128))

    def _stuck_force_affine(self, seg: _Segment) -> tuple[FloatArray, FloatArray]:
        st = seg.mode.stuck
        g0 = -seg.mode.k_ss @ seg.x0[st] + seg.mode.kb_s * seg.s0 + seg.mode.cb_s * seg.w
        g1 = seg.mode.kb_s * seg.w
        return g0, g1

    # ------------------------------------------------------------ event fns
    def _event_functions(self, seg: _Segment) -> tuple[FloatArray, FloatArray, ComplexArray,
                                                         IntArray, IntArray, FloatArray]:
        """g(tau) = a0 + a1 tau + Re(Z exp(lam_h tau)) >= 0 for every constraint, plus labels.

        Rows: sigma_j V_j for free ends with friction; mu_s Fn_i -+ F_i for stuck ends. Z is over
        the sweep's modes ``spec.half`` with their weights. Returns a0, a1, Z, end index, kind
        (0 velocity, 1 force upper, 2 force lower), tol.
        """
        mode, spec, lay = seg.mode, seg.spec, seg.mode.layout
        nf = len(mode.free)
        g0, g1 = self._stuck_force_affine(seg)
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

    def _scan(self, seg: _Segment, horizon: float,
              rows: tuple[FloatArray, FloatArray, ComplexArray, IntArray, IntArray, FloatArray]
              ) -> tuple[float, NDArray[np.bool_]] | None:
        """First tau in (0, horizon] at which a constraint reaches zero, and which are at zero."""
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
            return tau, self._at_zero(a0 + a1 * tau, a1, tol)
        # Each g_i is bounded below by its affine part less the modes' amplitudes, so a row
        # cannot reach zero before that bound does: it is sampled only from then on, and
        # stretches with no such row are skipped. On the paper scene most rows stay far
        # from zero for most of a segment (a ramping force well inside its cone, a slipping
        # end well above zero velocity), which is where the sweep spent its time.
        counts = np.zeros(2, dtype=np.int64)
        at_zero = np.zeros(a0.size, dtype=np.bool_)
        spec = seg.spec
        hit = float(event_sweep.kernel()(
            a0, a1, z, spec.lam_half, tol, step, horizon, spec.grid_lo,
            spec.grid_hi, _BATCH_FIRST, _BATCH, _TIME_TOL, self._skip_bound, at_zero, counts))
        self.stats.samples += int(counts[0])
        self.stats.events["fallback"] += int(counts[1])
        if hit < 0.0:
            return None
        return hit, at_zero

    @staticmethod
    def _at_zero(gv: FloatArray, dv: FloatArray, tol: FloatArray) -> NDArray[np.bool_]:
        return np.asarray((gv <= tol) | (gv <= np.abs(dv) * 1e-12), dtype=np.bool_)

    # --------------------------------------------------------------- decide
    def _forces(self, x: FloatArray, v: FloatArray, s: float, w: float) -> FloatArray:
        f = self._kb * (s - x) - self._k @ x + self._kb * x  # k_b(s - X) + link forces
        f = f + self._cb * w - self._c @ v
        return np.asarray(f, dtype=np.float64)

    def _decide(  # noqa: PLR0917
            self, t: float, x: FloatArray, v: FloatArray, free_mask: int, sigma_full: FloatArray,
            rest: NDArray[np.bool_]) -> tuple[int, FloatArray]:
        """New free set and slip directions for the ends at rest; v is zeroed there in place."""
        t_piece, s_piece, w = self.motion.piece(t)
        s = s_piece + w * (t - t_piece)
        v[rest] = 0.0
        force = self._forces(x, v, s, w)
        lim = self._limit_s
        band = 1e-9 * lim
        new_mask = free_mask
        new_sigma = sigma_full.copy()
        ties: list[int] = []
        for i in (int(j) for j in np.flatnonzero(rest)):
            if self._frictionless[i]:
                continue
            a = abs(force[i])
            if a < lim[i] - band[i]:
                new_mask &= ~(1 << i)
                new_sigma[i] = 0.0
            elif a > lim[i] + band[i]:
                new_mask |= 1 << i
                new_sigma[i] = math.copysign(1.0, force[i])
            else:
                ties.append(i)
        if not ties:
            return new_mask, new_sigma
        self.stats.events["tie_enumerations"] += 1
        direction = {i: (math.copysign(1.0, force[i]) if force[i] != 0.0 else
                         math.copysign(1.0, w if w != 0.0 else 1.0)) for i in ties}
        combos: list[tuple[int, ...]]
        if len(ties) <= _MAX_TIE_ENUMERATION:
            combos = [c for r in range(len(ties) + 1) for c in itertools.combinations(ties, r)]
        else:
            combos = [(), tuple(ties)]
        free = _mask_array(new_mask, self.chain.n)
        masks: list[int] = []
        sigmas: list[FloatArray] = []
        frees: list[NDArray[np.bool_]] = []
        for slipping in combos:
            mask = new_mask
            sig = new_sigma.copy()
            for i in ties:
                if i in slipping:
                    mask |= 1 << i
                    sig[i] = direction[i]
                    free[i] = True
                else:
                    mask &= ~(1 << i)
                    sig[i] = 0.0
                    free[i] = False
            masks.append(mask)
            sigmas.append(sig)
            frees.append(free.copy())
        chosen = self._first_consistent(masks, np.stack(frees, axis=1), np.stack(sigmas, axis=1),
                                        force, v, w, ties, combos, direction)
        if chosen is not None:
            return masks[chosen], sigmas[chosen]
        # Numerical noise defeated every assignment: slip where the stuck force grows outward.
        self.stats.events["fallback"] += 1
        mask = new_mask
        for i in ties:
            mask |= 1 << i
            new_sigma[i] = direction[i]
        return mask, new_sigma

    def _first_consistent(  # noqa: PLR0917
            self, masks: list[int], free: NDArray[np.bool_], sigma_full: FloatArray,
            force: FloatArray, v: FloatArray, w: float, ties: list[int],
            combos: list[tuple[int, ...]], direction: dict[int, float]) -> int | None:
        """The first trial free set (a column of ``free``) that holds for small tau > 0 at every
        tied end, or None.

        The derivatives at the event follow from the full chain, for all trials at once: u1..u4
        are the velocity and its first three derivatives (zero at stuck ends), dF..d3F those of
        the force on each end. A slipping tie needs sigma V >= 0, i.e. the lexicographic sign
        of sigma (u2, u3, u4); a sticking tie needs mu_s Fn - |F| >= 0, i.e. that of
        -direction (dF, d2F, d3F).
        """
        on = free * self._minv[:, None]
        sigma = np.where(self._frictionless[:, None], 0.0, sigma_full)
        u1 = np.where(free, v[:, None], 0.0)
        u2 = on * (force[:, None] - sigma * self._limit_k[:, None])
        df = (self._kb * w)[:, None] - self._k @ u1
        if self._damped:
            df -= self._c @ u2
        u3 = on * df
        d2f = -(self._k @ u2)
        if self._damped:
            d2f -= self._c @ u3
        u4 = on * d2f
        d3f = -(self._k @ u3)
        if self._damped:
            d3f -= self._c @ u4
        for col, (mask, slipping) in enumerate(zip(masks, combos, strict=True)):
            omega = _LazyOmega(self, mask)
            for i in ties:
                if i in slipping:
                    seq = (u2[i, col], u3[i, col], u4[i, col])
                    scale = self._v_scale
                    sgn = direction[i]
                else:
                    seq = (df[i, col], d2f[i, col], d3f[i, col])
                    scale = max(self._limit_s[i], 1e-300)
                    sgn = -direction[i]  # the margin mu_s Fn - |F| must not fall
                if not _lexicographic_nonnegative([sgn * float(d) for d in seq], scale, omega):
                    break
            else:
                return col
        return None

    # ------------------------------------------------------------------ run
    def run(self) -> None:
        n = self.chain.n
        x = np.zeros(n)
        v = np.zeros(n)
        sigma = np.zeros(n)
        free_mask = sum(1 << i for i in range(n) if self._frictionless[i])
        t = 0.0
        knots = [*self.motion.knots(self.duration)[1:], self.duration]
        rest = ~self._frictionless.copy()
        free_mask, sigma = self._decide(t, x, v, free_mask, sigma, rest)
        self._note_slips(t, free_mask)
        next_report = 0.0
        while t < self.duration:
            t_stop = next(k for k in knots if k > t)
            mode = self._mode(free_mask)
            sig_f = np.where(self._frictionless[mode.free], 0.0, sigma[mode.free])
            seg = self._segment(t, mode, sig_f, x, v)
            rows = self._event_functions(seg)
            hit = self._scan(seg, t_stop - t, rows)
            tau = hit[0] if hit is not None else t_stop - t
            t_new = t + tau if hit is not None else t_stop
            seg.t1 = t_new
            seg.h = tau
            self.segments.append(seg)
            self.stats.segments += 1
            x, v = self._state_at_end(seg, tau)
            t = t_new
            if self._progress is not None and t >= next_report:
                self._progress(t / self.duration)
                next_report = t + self.duration / 200.0
            if t >= self.duration:
                break
            if hit is None:
                # A knot of the base motion: the dashpots' share of the stuck forces may jump.
                self.stats.events["knot"] += 1
                rest = ~_mask_array(free_mask, n) & ~self._frictionless
                free_mask, sigma = self._decide(t, x, v, free_mask, sigma, rest)
                self._note_slips(t, free_mask)
                continue
            at_zero = hit[1]
            _a0, _a1, _z, ends, kind, _tol = rows
            rest = ~_mask_array(free_mask, n) & ~self._frictionless
            rest[ends[at_zero & (kind == 0)]] = True
            old_mask, old_sigma = free_mask, sigma.copy()
            free_mask, sigma = self._decide(t, x, v, free_mask, sigma, rest)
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

    def _state_at_end(self, seg: _Segment, tau: float) -> tuple[FloatArray, FloatArray]:
        x = seg.x0.copy()
        v = np.zeros(self.chain.n)
        e, y = self._modal(seg, np.array([tau]))
        seg.end = (e, y)  # for the energy at the end, which the first sample integrates
        nf = len(seg.mode.free)
        x[seg.mode.free] = y[0, :nf]
        v[seg.mode.free] = y[0, nf:]
        return x, v

    def _modal(self, seg: _Segment, tau: FloatArray) -> tuple[ComplexArray, FloatArray]:
        """exp(lam_half tau) (len(tau), modes in half) and y(tau) (len(tau), 2 nF)."""
        # Over one mode of each conjugate pair, weighted (spec.half): half the exponentials.
        e = np.exp(np.multiply.outer(tau, seg.spec.lam_half))
        return e, np.asarray(seg.p0 + np.multiply.outer(tau, seg.p1)
                             + _real_product(e * seg.c_half, seg.spec.vec_half.T), dtype=np.float64)

    # --------------------------------------------------------------- energy
    def _energy_at(self, seg: _Segment, h: FloatArray, e: ComplexArray, y_end: FloatArray
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Vectorised over h: the energy terms from the run's start to seg.t0 + h.

        ``e`` and ``y_end`` are ``_modal(seg, h)``, which the caller has computed already.
        """
        mode, spec = seg.mode, seg.spec
        f, st = mode.free, mode.stuck
        nf = len(f)
        w = seg.w
        assert seg.energy0 is not None, "energies are chained in sample()"
        work0, fric0, damp0 = seg.energy0
        # int_0^h k_b . (s - X): each end's gap to the base is formed before it is integrated,
        # so that ends following the base (mu = 0, a chain in gross slip) do not cancel two
        # large integrals against each other.
        kb_int_gap = (float(mode.kb_s @ (seg.s0 - seg.x0[st])) * h
                      + float(np.sum(mode.kb_s)) * w * (h * h / 2.0))
        cb_dx = np.zeros_like(h)
        fric = np.zeros_like(h)
        phi1 = _phi1_from(spec.lam_half, h, e) if nf else np.zeros((len(h), 0), dtype=np.complex128)
        if nf:
            # The free ends' affine part, then the modes' (kb_modal = Vm_x' k_b,F).
            kb_int_gap = (kb_int_gap + float((seg.s0 - seg.p0[:nf]) @ mode.kb_f) * h
                          + float((w - seg.p1[:nf]) @ mode.kb_f) * (h * h / 2.0)
                          - _real_product(phi1, seg.c_half * spec.kb_modal[spec.half]))
            dxf = y_end[:, :nf] - seg.x0[f]
            cb_dx = dxf @ mode.cb_f
            fric = dxf @ (seg.sigma * mode.limk_f)
        work = w * (kb_int_gap + self._cb_sum * w * h - cb_dx)
        damp = np.zeros_like(h)
        if self._damped:
            damp = self._cb_sum * w * w * h - 2.0 * w * cb_dx
            if nf:
                q = mode.c_ff
                q0, q1 = seg.p0[nf:], seg.p1[nf:]
                damp = damp + float(q0 @ q @ q0) * h + float(q0 @ q @ q1) * h * h \
                    + float(q1 @ q @ q1) * h**3 / 3.0
                wv = spec.vel_modal[:, spec.half]
                phi2 = _phi2(spec.lam_half, h)
                damp = damp + 2.0 * np.real((phi1 * seg.c_half) @ (wv.T @ (q @ q0))
                                            + (phi2 * seg.c_half) @ (wv.T @ (q @ q1)))
                lam_sum = np.add.outer(spec.lam, spec.lam).ravel()
                pair = _phi1(lam_sum, h)  # (m, (2nF)^2)
                coeff = (spec.q_vel_modal * np.outer(seg.c, seg.c)).ravel()
                damp = damp + np.real(pair @ coeff)
        return (np.asarray(work0 + work, dtype=np.float64), np.asarray(fric0 + fric, dtype=np.float64),
                np.asarray(damp0 + damp, dtype=np.float64))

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
                w_, f_, d_ = self._energy_at(seg, np.array([seg.h]), *seg.end)
                end_energy = (float(w_[-1]), float(f_[-1]), float(d_[-1]))
                continue
            tau = np.clip(tt[sel] - seg.t0, 0.0, seg.h)
            mode = seg.mode
            nf = len(mode.free)
            e, y = self._modal(seg, tau)
            if chained:
                # The end's state as the run computed it, not as one more row of this product:
                # BLAS may round a product differently with one more row, and a sample must
                # not depend on whether it was the first.
                e_end, y_end = seg.end
                w_, f_, d_ = self._energy_at(seg, np.append(tau, seg.h), np.concatenate([e, e_end]),
                                             np.concatenate([y, y_end]))
                end_energy = (float(w_[-1]), float(f_[-1]), float(d_[-1]))
                w_, f_, d_ = w_[:-1], f_[:-1], d_[:-1]
            else:
                w_, f_, d_ = self._energy_at(seg, tau, e, y)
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
            g0, g1 = self._stuck_force_affine(seg)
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


def _conjugate_half(lam: ComplexArray) -> tuple[IntArray, FloatArray]:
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


def _mask_array(mask: int, n: int) -> NDArray[np.bool_]:
    return np.array([bool(mask >> i & 1) for i in range(n)], dtype=np.bool_)


class _LazyOmega:
    """The frequency scale 1 / step of a trial free set, built only if a decision needs it.

    Undamped, Cauchy interlacing bounds every free set's highest frequency by the whole
    chain's (M^-1/2 K_FF M^-1/2 is a principal submatrix of M^-1/2 K M^-1/2), so a
    derivative clear of the tolerance at that bound is decided without the free set's modes.
    """

    def __init__(self, solver: EventSolver, mask: int) -> None:
        self._solver = solver
        self._mask = mask
        self.bound = solver._omega_bound
        self._value: float | None = None

    def exact(self) -> float:
        if self._value is None:
            step = self._solver._step_of(self._mask)
            self._value = 1.0 / step if math.isfinite(step) else 1.0
        return self._value


def _lexicographic_nonnegative(seq: list[float], scale: float, omega: _LazyOmega) -> bool:
    """The first derivative clearly away from zero decides; all negligible counts as consistent.

    "Clearly" is 1e-9 scale omega^order, omega the free set's frequency scale.
    """
    for order, d in enumerate(seq, start=1):
        if abs(d) > 1e-9 * scale * omega.bound**order:
            return d > 0.0
        tol = 1e-9 * scale * omega.exact()**order
        if d > tol:
            return True
        if d < -tol:
            return False
    return True


@register("event")
def solve_event(scene: Scene, /, *, output_step: float = 1e-3,
                progress: Callable[[float], None] | None = None, **unknown: Any) -> Result:
    """Event-driven reference solver; the result is sampled on a uniform grid of output_step
    (plus exact sample() at any other times)."""
    if unknown:
        raise ValueError(f"event solver: unknown options {sorted(unknown)}; allowed: output_step, progress")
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
