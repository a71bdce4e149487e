"""Solver 1, the reference: event-driven, exact between stick/slip events.

Between events the set of slipping ("free") ends and their slip directions are fixed, the stuck
ends do not move, and the base moves on one affine piece s = s0 + w tau. The free ends then obey
a linear ODE with affine forcing, y' = A y + b0 + b1 tau (y = [X_F, V_F]), solved in closed
form: y = p0 + p1 tau + Vm exp(Lambda tau) c, with A = Vm Lambda Vm^-1 from the first-order
eigendecomposition (so non-proportional dashpots are exact too) and the affine particular
solution p0 + p1 tau. Everything an event depends on (each free end's velocity, each stuck
end's required friction) is then a sum of exponentials plus an affine term, evaluated in a
vectorised sweep at 1/16 of the shortest free period, with a safeguarded Newton polish to
~1e-13 s. The sweep skips what provably cannot reach zero: a constraint whose affine part
stays above the sum of its modal amplitudes is not sampled until that bound fails, and a dip
between two samples is ruled out by a Taylor or Hermite bound with the modes' derivative
bounds. Energies are integrated in closed form over each segment.

At an event the ends at rest (stuck ones and those whose velocity just reached zero) are
decided from the forces: strictly inside the friction cone -> stick, strictly outside -> slip
along the force; a tie at the cone boundary is settled by enumerating stick/slip over the tied
ends and keeping the first assignment whose constraints hold for small tau > 0 (lexicographic
sign of the first three derivatives), i.e. a small complementarity problem.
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
from fingertip_model.solvers import register

__all__ = ["EventSolver", "solve_event"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]

_SAMPLES_PER_PERIOD = 16
# Samples per batch of the sweep: the first batch of a segment is small (many segments end
# soon after they start), later ones double up to the largest, amortising numpy's per-call cost.
_BATCH_FIRST = 64
_BATCH = 1024
_TIME_TOL = 1e-13  # event location [s]
# Cubic Hermite basis on 9 points of [0, 1] (columns broadcast over the dips checked).
_U = np.linspace(0.0, 1.0, 9)[:, None]
_H00, _H10 = 2 * _U**3 - 3 * _U**2 + 1, _U**3 - 2 * _U**2 + _U
_H01, _H11 = -2 * _U**3 + 3 * _U**2, _U**3 - _U**2
_MAX_TIE_ENUMERATION = 8


@dataclass
class _Mode:
    """Everything about one free set that does not depend on the state: built once, cached."""

    free: IntArray
    stuck: IntArray
    lam: ComplexArray
    vec: ComplexArray
    vinv: ComplexArray
    a_mat: FloatArray
    a_inv: FloatArray
    obs: FloatArray  # (nF + nS, 2 nF): [V_F; F_S] = obs @ y + affine part
    obs_modal: ComplexArray  # obs @ vec
    k_fs: FloatArray
    k_ss: FloatArray
    c_ss_w: FloatArray  # unused rows kept simple: c_b of stuck ends
    minv_f: FloatArray
    step: float  # sampling step, a fraction of the shortest free period
    # exp(lam k step) for k = 0.._BATCH: a batch of the sweep starting at t0 is then
    # exp(lam t0) * grid, one complex product per sample instead of one complex exp.
    grid: ComplexArray
    # Closed-form pieces for the energy integrals.
    vel_modal: ComplexArray  # velocity rows of vec (nF, 2nF)
    pos_modal: ComplexArray
    q_vel_modal: ComplexArray  # W^T C_FF W (2nF, 2nF), only used with damping
    c_ff: FloatArray


@dataclass
class _Segment:
    t0: float
    t1: float
    mode: _Mode
    sigma: FloatArray  # slip direction of each free end (0 for frictionless ends)
    x0: FloatArray  # full positions at t0 (stuck ends stay there)
    s0: float
    w: float
    p0: FloatArray
    p1: FloatArray
    c: ComplexArray
    energy0: tuple[float, float, float]  # work, friction dissipation, damping dissipation at t0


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
        self._limit_s = chain.mu_s * chain.normal_force
        self._limit_k = chain.mu_k * chain.normal_force
        # Ends with no friction at all cannot stick: they are free throughout.
        self._frictionless = self._limit_s == 0.0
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
    def _mode(self, free_mask: int) -> _Mode:
        mode = self._modes.get(free_mask)
        if mode is not None:
            return mode
        n = self.chain.n
        free = np.array([i for i in range(n) if free_mask >> i & 1], dtype=np.int64)
        stuck = np.array([i for i in range(n) if not free_mask >> i & 1], dtype=np.int64)
        nf = len(free)
        minv = 1.0 / self._m[free]
        k_ff = self._k[np.ix_(free, free)]
        c_ff = self._c[np.ix_(free, free)]
        a_mat = np.zeros((2 * nf, 2 * nf))
        a_mat[:nf, nf:] = np.eye(nf)
        a_mat[nf:, :nf] = -minv[:, None] * k_ff
        a_mat[nf:, nf:] = -minv[:, None] * c_ff
        if nf:
            lam, vec = np.linalg.eig(a_mat)
            vec = vec.astype(np.complex128)
            cond = np.linalg.cond(vec)
            if not np.isfinite(cond) or cond > 1e10:
                raise RuntimeError(
                    f"event solver: the free subsystem {list(self.chain.index[free])} is (nearly) "
                    f"defective (eigenvector condition {cond:.3g}); a damping ratio that makes two "
                    "modes critically damped at once is not supported by the modal closed form")
            vinv = np.linalg.inv(vec)
            a_inv = np.asarray(np.linalg.inv(a_mat), dtype=np.float64)
            step = 2.0 * math.pi / (_SAMPLES_PER_PERIOD * float(np.max(np.abs(lam))))
        else:
            lam = np.zeros(0, dtype=np.complex128)
            vec = vinv = np.zeros((0, 0), dtype=np.complex128)
            a_inv = np.zeros((0, 0))
            step = math.inf
        ns = len(stuck)
        obs = np.zeros((nf + ns, 2 * nf))
        obs[:nf, nf:] = np.eye(nf)
        obs[nf:, :nf] = -self._k[np.ix_(stuck, free)]
        obs[nf:, nf:] = -self._c[np.ix_(stuck, free)]
        mode = _Mode(
            free=free, stuck=stuck, lam=lam.astype(np.complex128), vec=vec, vinv=vinv, a_mat=a_mat,
            a_inv=a_inv, obs=obs, obs_modal=(obs @ vec).astype(np.complex128),
            k_fs=self._k[np.ix_(free, stuck)], k_ss=self._k[np.ix_(stuck, stuck)],
            c_ss_w=self._cb[stuck], minv_f=minv, step=step,
            grid=np.exp(np.multiply.outer(step * np.arange(_BATCH + 1), lam.astype(np.complex128))) if nf
            else np.zeros((0, 0), dtype=np.complex128),
            vel_modal=vec[nf:, :], pos_modal=vec[:nf, :],
            q_vel_modal=(vec[nf:, :].T @ c_ff @ vec[nf:, :]).astype(np.complex128), c_ff=c_ff)
        self._modes[free_mask] = mode
        self.stats.modes_built += 1
        return mode

    # --------------------------------------------------------------- segments
    def _forcing(self, mode: _Mode, sigma: FloatArray, x: FloatArray, s0: float,
                 w: float) -> tuple[FloatArray, FloatArray]:
        f, st = mode.free, mode.stuck
        nf = len(f)
        acc0 = mode.minv_f * (-mode.k_fs @ x[st] + self._kb[f] * s0 + self._cb[f] * w
                              - sigma * self._limit_k[f])
        acc1 = mode.minv_f * self._kb[f] * w
        b0 = np.concatenate([np.zeros(nf), acc0])
        b1 = np.concatenate([np.zeros(nf), acc1])
        return b0, b1

    def _segment(  # noqa: PLR0917
            self, t0: float, mode: _Mode, sigma: FloatArray, x: FloatArray, v: FloatArray,
            energy0: tuple[float, float, float]) -> _Segment:
        t_piece, s_piece, w = self.motion.piece(t0)
        s0 = s_piece + w * (t0 - t_piece)
        b0, b1 = self._forcing(mode, sigma, x, s0, w)
        p1 = -mode.a_inv @ b1
        p0 = mode.a_inv @ (p1 - b0)
        y0 = np.concatenate([x[mode.free], v[mode.free]])
        c = mode.vinv @ (y0 - p0)
        return _Segment(t0=t0, t1=t0, mode=mode, sigma=sigma, x0=x.copy(), s0=s0, w=w,
                        p0=p0, p1=p1, c=c.astype(np.complex128), energy0=energy0)

    def _y(self, seg: _Segment, tau: FloatArray) -> FloatArray:
        """y(tau) for a 1-D array of tau: shape (len(tau), 2 nF)."""
        e = np.exp(np.multiply.outer(tau, seg.mode.lam))
        modal = np.einsum("jk,ik->ji", e * seg.c, seg.mode.vec)
        return np.asarray(seg.p0 + np.multiply.outer(tau, seg.p1) + modal.real, dtype=np.float64)

    def _stuck_force_affine(self, seg: _Segment) -> tuple[FloatArray, FloatArray]:
        st = seg.mode.stuck
        g0 = -seg.mode.k_ss @ seg.x0[st] + self._kb[st] * seg.s0 + self._cb[st] * seg.w
        g1 = self._kb[st] * seg.w
        return g0, g1

    # ------------------------------------------------------------ event fns
    def _event_functions(self, seg: _Segment) -> tuple[FloatArray, FloatArray, ComplexArray,
                                                         IntArray, IntArray, FloatArray]:
        """g(tau) = a0 + a1 tau + Re(Z exp(lam tau)) >= 0 for every constraint, plus labels.

        Rows: sigma_j V_j for free ends with friction; mu_s Fn_i -+ F_i for stuck ends.
        Returns a0, a1, Z, end index, kind (0 velocity, 1 force upper, 2 force lower), tol.
        """
        mode = seg.mode
        nf = len(mode.free)
        g0, g1 = self._stuck_force_affine(seg)
        obs0 = mode.obs @ seg.p0 + np.concatenate([np.zeros(nf), g0])
        obs1 = mode.obs @ seg.p1 + np.concatenate([np.zeros(nf), g1])
        zobs = mode.obs_modal * seg.c[None, :]
        fric_rows = np.flatnonzero(~self._frictionless[mode.free])
        st = mode.stuck
        ns = len(st)
        rows = np.concatenate([fric_rows, nf + np.arange(ns), nf + np.arange(ns)]).astype(np.int64)
        sign = np.concatenate([seg.sigma[fric_rows], -np.ones(ns), np.ones(ns)])
        cst = np.concatenate([np.zeros(len(fric_rows)), self._limit_s[st], self._limit_s[st]])
        a0 = sign * obs0[rows] + cst
        a1 = sign * obs1[rows]
        z = sign[:, None] * zobs[rows]
        ends = np.concatenate([mode.free[fric_rows], st, st]).astype(np.int64)
        kind = np.concatenate([np.zeros(len(fric_rows)), np.ones(ns), 2 * np.ones(ns)]).astype(np.int64)
        tol = np.concatenate([np.full(len(fric_rows), 1e-12 * self._v_scale),
                              1e-10 * self._limit_s[st] + 1e-300, 1e-10 * self._limit_s[st] + 1e-300])
        return a0, a1, z.astype(np.complex128), ends, kind, tol

    def _scan(self, seg: _Segment, horizon: float) -> tuple[float, NDArray[np.bool_]] | None:
        """First tau in (0, horizon] at which a constraint reaches zero, and which are at zero."""
        a0, a1, z, _ends, _kind, tol = self._event_functions(seg)
        if a0.size == 0:
            return None
        lam = seg.mode.lam
        zl = z * lam[None, :]
        armed = a0 + np.real(z.sum(axis=1)) > tol
        if not np.any(armed) and np.all(np.abs(a1) == 0) and lam.size == 0:
            return None

        def g(tau: float) -> FloatArray:
            e = np.exp(lam * tau)
            return np.asarray(a0 + a1 * tau + np.real(z @ e), dtype=np.float64)

        step = seg.mode.step
        zboth = np.concatenate([z, zl])
        n_g = len(a0)
        if not math.isfinite(step):
            # No free ends: every constraint is affine in tau.
            with np.errstate(divide="ignore", invalid="ignore"):
                roots = np.where(armed & (a1 < 0.0), -a0 / a1, np.inf)
            tau = float(np.min(roots)) if roots.size else math.inf
            if tau > horizon:
                return None
            return tau, self._at_zero(g(tau), a1, tol)
        # Each g_i is bounded below by its affine part less the modes' amplitudes, so a row
        # cannot reach zero before that bound does: it is sampled only from then on, and
        # stretches with no such row are skipped. On the paper scene most rows stay far
        # from zero for most of a segment (a ramping force well inside its cone, a slipping
        # end well above zero velocity), which is where the sweep spent its time.
        t_safe = self._safe_times(a0, a1, z, lam, tol, horizon)
        # Bounds of |g''| and |g''''| on [0, horizon], for ruling out dips between samples.
        growth = np.exp(np.clip(lam.real, 0.0, None) * horizon)
        abs_z = np.abs(z)
        m2 = abs_z @ (np.abs(lam) ** 2 * growth)
        m4 = abs_z @ (np.abs(lam) ** 4 * growth)
        start = float(np.min(t_safe))
        batch = _BATCH_FIRST
        while start < horizon:
            count = min(batch, math.ceil((horizon - start) / step))
            batch = min(2 * batch, _BATCH)
            taus = np.asarray(start + step * np.arange(count + 1), dtype=np.float64)
            taus[-1] = min(taus[-1], horizon)
            active = np.flatnonzero(t_safe <= taus[-1])
            if active.size == 0:
                start = float(np.min(t_safe))
                continue
            n_a = active.size
            # The batch's start folded into the coefficients: z exp(lam (start + k step)) =
            # (z exp(lam start)) grid_k. The last sample may be cut short at the horizon.
            za = zboth[np.concatenate([active, n_g + active])] * np.exp(lam * start)[None, :]
            e = seg.mode.grid[: count + 1]
            if taus[-1] != start + step * count:
                e = e.copy()
                e[-1] = np.exp(lam * (taus[-1] - start))
            # einsum, not @: multithreaded BLAS on these small products costs more than it gains
            # (measured 4x slower process time on 2 cores).
            both = np.einsum("jk,ik->ji", e, za).real
            gv = a0[active][None, :] + np.multiply.outer(taus, a1[active]) + both[:, :n_a]
            dv = a1[active][None, :] + both[:, n_a:]
            self.stats.samples += count
            hit = self._first_hit(taus, gv, dv, armed[active], tol[active], z[active], zl[active],
                                  a0[active], a1[active], lam, m2[active], m4[active])
            if hit is not None:
                return hit, self._at_zero(g(hit), self._slope(hit, a1, zl, lam), tol)
            # Functions that have left the neighbourhood of zero are watched from now on.
            armed[active] |= np.any(gv > tol[active][None, :], axis=0)
            start = float(taus[-1])
            if taus[-1] >= horizon:
                break
        return None

    @staticmethod
    def _safe_times(a0: FloatArray, a1: FloatArray, z: ComplexArray, lam: ComplexArray,  # noqa: PLR0917
                    tol: FloatArray, horizon: float) -> FloatArray:
        """For each row, a time before which it provably stays above ``tol`` (inf: never below).

        g(tau) >= a0 + a1 tau - sum_k |z_k| max(1, exp(Re(lam_k) horizon)) on [0, horizon]; the
        row is safe until that affine bound reaches tol. Rows starting near zero get 0.
        """
        growth = np.exp(np.clip(lam.real, 0.0, None) * horizon)
        amp = np.abs(z) @ growth
        margin = a0 - amp - tol
        with np.errstate(divide="ignore", invalid="ignore"):
            ramp = np.where(a1 < 0.0, margin / -a1, np.inf)
        return np.asarray(np.where(margin <= 0.0, 0.0, ramp), dtype=np.float64)

    @staticmethod
    def _slope(tau: float, a1: FloatArray, zl: ComplexArray, lam: ComplexArray) -> FloatArray:
        return np.asarray(a1 + np.real(zl @ np.exp(lam * tau)), dtype=np.float64)

    @staticmethod
    def _at_zero(gv: FloatArray, dv: FloatArray, tol: FloatArray) -> NDArray[np.bool_]:
        return np.asarray((gv <= tol) | (gv <= np.abs(dv) * 1e-12), dtype=np.bool_)

    def _first_hit(  # noqa: PLR0917 (private hot path: the scan's arrays, positionally)
            self, taus: FloatArray, gv: FloatArray, dv: FloatArray, armed: NDArray[np.bool_],
            tol: FloatArray, z: ComplexArray, zl: ComplexArray, a0: FloatArray,
            a1: FloatArray, lam: ComplexArray, m2: FloatArray, m4: FloatArray) -> float | None:
        # Arming propagates within the batch: a function counts from the first sample above tol.
        above = gv > tol[None, :]
        armed_at = np.logical_or.accumulate(above, axis=0) | armed[None, :]
        right = gv[1:]
        ok = armed_at[:-1]
        cross = ok & (right <= 0.0)
        dip = ok & ~cross & (dv[:-1] < 0.0) & (dv[1:] > 0.0)
        # Unarmed functions that go clearly negative are an inconsistency of the last decision;
        # they are caught as events too (counted), so nothing passes a constraint silently.
        bad = ~ok & (right < -tol[None, :])
        if np.any(dip):
            # Most dips are the bottoms of vibrations far above zero. First a Taylor bound from
            # the left sample, g >= g0 + g0' h - max|g''| h^2 / 2 over the interval (one
            # multiply-add), then for what is left a cubic Hermite fit through both samples,
            # less its error bound (max |g''''| h^4 / 384).
            h_all = taus[1:] - taus[:-1]
            floor = gv[:-1] + dv[:-1] * h_all[:, None] - 0.5 * m2[None, :] * (h_all**2)[:, None]
            dip &= floor <= tol[None, :]
        if np.any(dip):
            jj, ii = np.nonzero(dip)
            h = taus[jj + 1] - taus[jj]
            herm = (_H00 * gv[jj, ii] + _H10 * h * dv[jj, ii] + _H01 * gv[jj + 1, ii]
                    + _H11 * h * dv[jj + 1, ii])
            bound = m4[ii] * h**4 / 384.0
            keep = herm.min(axis=0) - bound <= tol[ii]
            dip = np.zeros_like(dip)
            dip[jj[keep], ii[keep]] = True
        cand = cross | dip | bad
        if not np.any(cand):
            return None
        zz = z.copy()
        best: float | None = None
        for j in np.unique(np.nonzero(cand)[0]):
            lo, hi = float(taus[j]), float(taus[j + 1])
            for i in np.flatnonzero(cand[j]):
                zr, zlr, a0r, a1r = zz[i], zl[i], float(a0[i]), float(a1[i])
                if cross[j, i] or bad[j, i]:
                    root = _find_root(zr, zlr, a0r, a1r, lam, lo, hi)
                else:
                    # The minimum: g' rises through zero there, i.e. -g' falls through zero.
                    tm = _find_root(-zlr, -zlr * lam, -a1r, 0.0, lam, lo, hi)
                    gm = a0r + a1r * tm + float(np.real(zr @ np.exp(lam * tm)))
                    if gm > tol[i]:
                        continue
                    root = _find_root(zr, zlr, a0r, a1r, lam, lo, tm) if gm < 0.0 else tm
                if bad[j, i]:
                    self.stats.events["fallback"] += 1
                if best is None or root < best:
                    best = root
            if best is not None:
                return best
        return best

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
        for slipping in combos:
            mask = new_mask
            sig = new_sigma.copy()
            for i in ties:
                if i in slipping:
                    mask |= 1 << i
                    sig[i] = direction[i]
                else:
                    mask &= ~(1 << i)
                    sig[i] = 0.0
            if self._consistent(t, x, v, mask, sig, ties, slipping, direction):
                return mask, sig
        # Numerical noise defeated every assignment: slip where the stuck force grows outward.
        self.stats.events["fallback"] += 1
        mask = new_mask
        for i in ties:
            mask |= 1 << i
            new_sigma[i] = direction[i]
        return mask, new_sigma

    def _consistent(  # noqa: PLR0917
            self, t: float, x: FloatArray, v: FloatArray, mask: int, sigma_full: FloatArray,
            ties: list[int], slipping: tuple[int, ...], direction: dict[int, float]) -> bool:
        mode = self._mode(mask)
        t_piece, s_piece, w = self.motion.piece(t)
        s0 = s_piece + w * (t - t_piece)
        sigma = np.where(self._frictionless[mode.free], 0.0, sigma_full[mode.free])
        b0, b1 = self._forcing(mode, sigma, x, s0, w)
        nf = len(mode.free)
        y = np.concatenate([x[mode.free], v[mode.free]])
        d1 = mode.a_mat @ y + b0
        d2 = mode.a_mat @ d1 + b1
        d3 = mode.a_mat @ d2
        omega = 1.0 / mode.step if math.isfinite(mode.step) else 1.0
        free_pos = {int(e): j for j, e in enumerate(mode.free)}
        stuck_pos = {int(e): j for j, e in enumerate(mode.stuck)}
        g1 = self._kb[mode.stuck] * w
        for i in ties:
            if i in slipping:
                j = free_pos[i]
                seq = [d1[nf + j], d2[nf + j], d3[nf + j]]
                scale = self._v_scale
                sgn = direction[i]
            else:
                j = stuck_pos[i]
                row = mode.obs[nf + j]
                seq = [row @ d1 + g1[j], row @ d2, row @ d3]
                scale = max(self._limit_s[i], 1e-300)
                sgn = -direction[i]  # the margin mu_s Fn - |F| must not fall
            if not _lexicographic_nonnegative([sgn * d for d in seq], scale, omega):
                return False
        return True

    # ------------------------------------------------------------------ run
    def run(self) -> None:
        n = self.chain.n
        x = np.zeros(n)
        v = np.zeros(n)
        sigma = np.zeros(n)
        free_mask = sum(1 << i for i in range(n) if self._frictionless[i])
        t = 0.0
        energy = (0.0, 0.0, 0.0)
        knots = [*self.motion.knots(self.duration)[1:], self.duration]
        rest = ~self._frictionless.copy()
        free_mask, sigma = self._decide(t, x, v, free_mask, sigma, rest)
        self._note_slips(t, free_mask)
        next_report = 0.0
        while t < self.duration:
            t_stop = next(k for k in knots if k > t)
            mode = self._mode(free_mask)
            sig_f = np.where(self._frictionless[mode.free], 0.0, sigma[mode.free])
            seg = self._segment(t, mode, sig_f, x, v, energy)
            hit = self._scan(seg, t_stop - t)
            tau = hit[0] if hit is not None else t_stop - t
            t_new = t + tau if hit is not None else t_stop
            seg.t1 = t_new
            self.segments.append(seg)
            self.stats.segments += 1
            x, v, energy = self._state_at_end(seg, tau)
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
            _a0, _a1, _z, ends, kind, _tol = self._event_functions(seg)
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

    def _state_at_end(self, seg: _Segment, tau: float) -> tuple[FloatArray, FloatArray,
                                                               tuple[float, float, float]]:
        x = seg.x0.copy()
        v = np.zeros(self.chain.n)
        y = self._y(seg, np.array([tau]))[0]
        nf = len(seg.mode.free)
        x[seg.mode.free] = y[:nf]
        v[seg.mode.free] = y[nf:]
        return x, v, self._energy_increment(seg, tau)

    # --------------------------------------------------------------- energy
    def _energy_increment(self, seg: _Segment, h: float) -> tuple[float, float, float]:
        """(work, friction, damping) at seg.t0 + h, integrated in closed form from seg.t0."""
        w_, f_, d_ = self._energy_at(seg, np.array([h]))
        return float(w_[0]), float(f_[0]), float(d_[0])

    def _energy_at(self, seg: _Segment, h: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Vectorised over h: the energy terms from the run's start to seg.t0 + h."""
        mode = seg.mode
        f, st = mode.free, mode.stuck
        nf = len(f)
        w = seg.w
        work0, fric0, damp0 = seg.energy0
        kb, cb = self._kb, self._cb
        phi1 = _phi1(mode.lam, h)  # (m, 2nF)
        int_s = seg.s0 * h + w * h * h / 2.0
        kb_int_x = float(kb[st] @ seg.x0[st]) * h
        cb_dx = np.zeros_like(h)
        fric = np.zeros_like(h)
        y_end = self._y(seg, h)
        if nf:
            int_xf = (np.multiply.outer(h, seg.p0[:nf]) + np.multiply.outer(h * h / 2.0, seg.p1[:nf])
                      + np.real((phi1 * seg.c) @ mode.pos_modal.T))
            kb_int_x = kb_int_x + int_xf @ kb[f]
            dxf = y_end[:, :nf] - seg.x0[f]
            cb_dx = dxf @ cb[f]
            fric = dxf @ (seg.sigma * self._limit_k[f])
        work = w * (float(np.sum(kb)) * int_s - kb_int_x + float(np.sum(cb)) * w * h - cb_dx)
        damp = np.zeros_like(h)
        if self._damped:
            damp = float(np.sum(cb)) * w * w * h - 2.0 * w * cb_dx
            if nf:
                q = mode.c_ff
                q0, q1 = seg.p0[nf:], seg.p1[nf:]
                damp = damp + float(q0 @ q @ q0) * h + float(q0 @ q @ q1) * h * h \
                    + float(q1 @ q @ q1) * h**3 / 3.0
                wv = mode.vel_modal
                phi2 = _phi2(mode.lam, h)
                damp = damp + 2.0 * np.real((phi1 * seg.c) @ (wv.T @ (q @ q0))
                                            + (phi2 * seg.c) @ (wv.T @ (q @ q1)))
                lam_sum = np.add.outer(mode.lam, mode.lam).ravel()
                pair = _phi1(lam_sum, h)  # (m, (2nF)^2)
                coeff = (mode.q_vel_modal * np.outer(seg.c, seg.c)).ravel()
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
        for si in np.unique(idx):
            seg = self.segments[si]
            sel = np.flatnonzero(idx == si)
            tau = np.clip(tt[sel] - seg.t0, 0.0, max(seg.t1 - seg.t0, 0.0))
            mode = seg.mode
            nf = len(mode.free)
            y = self._y(seg, tau)
            pos[np.ix_(sel, mode.stuck)] = seg.x0[mode.stuck]
            pos[np.ix_(sel, mode.free)] = y[:, :nf]
            vel[np.ix_(sel, mode.free)] = y[:, nf:]
            stuck[np.ix_(sel, mode.free)] = False
            fr[np.ix_(sel, mode.free)] = seg.sigma * self._limit_k[mode.free]
            g0, g1 = self._stuck_force_affine(seg)
            fs = y @ mode.obs[nf:].T + g0 + np.multiply.outer(tau, g1)
            fr[np.ix_(sel, mode.stuck)] = fs
            work[sel], fric[sel], damp[sel] = self._energy_at(seg, tau)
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


def _mask_array(mask: int, n: int) -> NDArray[np.bool_]:
    return np.array([bool(mask >> i & 1) for i in range(n)], dtype=np.bool_)


def _lexicographic_nonnegative(seq: list[float], scale: float, omega: float) -> bool:
    """The first derivative clearly away from zero decides; all negligible counts as consistent."""
    for order, d in enumerate(seq, start=1):
        tol = 1e-9 * scale * omega**order
        if d > tol:
            return True
        if d < -tol:
            return False
    return True


def _find_root(z: ComplexArray, zl: ComplexArray, a0: float, a1: float,  # noqa: PLR0917
               lam: ComplexArray, lo: float, hi: float) -> float:
    """Root of a0 + a1 tau + Re(z . exp(lam tau)) in [lo, hi] (sign change assumed): safeguarded Newton."""

    def g(tau: float) -> tuple[float, float]:
        e = np.exp(lam * tau)
        return a0 + a1 * tau + float(np.real(z @ e)), a1 + float(np.real(zl @ e))

    g_lo, _ = g(lo)
    g_hi, _ = g(hi)
    if g_lo <= 0.0:
        return lo
    if g_hi > 0.0:
        # A tangency sampled on both sides: the minimum is the event.
        return hi
    tau = lo + (hi - lo) * g_lo / (g_lo - g_hi)
    for _ in range(100):
        val, der = g(tau)
        if val > 0.0:
            lo = tau
        else:
            hi = tau
        if hi - lo < _TIME_TOL:
            break
        step = tau - val / der if der != 0.0 else 0.5 * (lo + hi)
        if abs(step - tau) < 0.5 * _TIME_TOL:
            # Newton has converged from one side, which never moves the other end of the
            # bracket: step just past the root so the next value closes it.
            step += math.copysign(0.5 * _TIME_TOL, step - tau)
        tau = step if lo < step < hi else 0.5 * (lo + hi)
    # The end of the bracket at which the constraint has just been reached (g <= 0).
    return hi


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
