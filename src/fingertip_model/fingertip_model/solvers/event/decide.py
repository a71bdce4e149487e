"""The decision at an event: which ends at rest stick and which slip, in which direction.

The ends at rest (stuck ones and those whose velocity just reached zero) are decided from the
forces: strictly inside the friction cone -> stick, strictly outside -> slip along the force.
A tie at the cone boundary is settled by enumerating stick/slip over the tied ends and keeping
the first assignment whose constraints hold for small tau > 0 (lexicographic sign of the first
three derivatives, all assignments evaluated at once), i.e. a small complementarity problem.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import NDArray

from fingertip_model.base_motion import BaseMotion
from fingertip_model.solvers.event.modes import Modes
from fingertip_model.solvers.event.system import ChainSystem, FloatArray, Stats, mask_array

__all__ = ["Decider"]

_MAX_TIE_ENUMERATION = 8


class Decider:
    """Decides the free set at the events of one run."""

    def __init__(self, system: ChainSystem, modes: Modes, motion: BaseMotion, stats: Stats) -> None:
        self._sys = system
        self._modes = modes
        self._motion = motion
        self._stats = stats

    def decide(  # noqa: PLR0917
            self, t: float, x: FloatArray, v: FloatArray, free_mask: int, sigma_full: FloatArray,
            rest: NDArray[np.bool_]) -> tuple[int, FloatArray]:
        """New free set and slip directions for the ends at rest; v is zeroed there in place."""
        sys_ = self._sys
        t_piece, s_piece, w = self._motion.piece(t)
        s = s_piece + w * (t - t_piece)
        v[rest] = 0.0
        force = sys_.forces(x, v, s, w)
        lim = sys_.limit_s
        band = 1e-9 * lim
        new_mask = free_mask
        new_sigma = sigma_full.copy()
        ties: list[int] = []
        for i in (int(j) for j in np.flatnonzero(rest)):
            if sys_.frictionless[i]:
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
        self._stats.events["tie_enumerations"] += 1
        direction = {i: (math.copysign(1.0, force[i]) if force[i] != 0.0 else
                         math.copysign(1.0, w if w != 0.0 else 1.0)) for i in ties}
        combos: list[tuple[int, ...]]
        if len(ties) <= _MAX_TIE_ENUMERATION:
            combos = [c for r in range(len(ties) + 1) for c in itertools.combinations(ties, r)]
        else:
            combos = [(), tuple(ties)]
        free = mask_array(new_mask, sys_.n)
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
        self._stats.events["fallback"] += 1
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
        sys_ = self._sys
        on = free * sys_.minv[:, None]
        sigma = np.where(sys_.frictionless[:, None], 0.0, sigma_full)
        u1 = np.where(free, v[:, None], 0.0)
        u2 = on * (force[:, None] - sigma * sys_.limit_k[:, None])
        df = (sys_.kb * w)[:, None] - sys_.k @ u1
        if sys_.damped:
            df -= sys_.c @ u2
        u3 = on * df
        d2f = -(sys_.k @ u2)
        if sys_.damped:
            d2f -= sys_.c @ u3
        u4 = on * d2f
        d3f = -(sys_.k @ u3)
        if sys_.damped:
            d3f -= sys_.c @ u4
        for col, (mask, slipping) in enumerate(zip(masks, combos, strict=True)):
            omega = _LazyOmega(self._modes, mask)
            for i in ties:
                if i in slipping:
                    seq = (u2[i, col], u3[i, col], u4[i, col])
                    scale = sys_.v_scale
                    sgn = direction[i]
                else:
                    seq = (df[i, col], d2f[i, col], d3f[i, col])
                    scale = max(sys_.limit_s[i], 1e-300)
                    sgn = -direction[i]  # the margin mu_s Fn - |F| must not fall
                if not _lexicographic_nonnegative([sgn * float(d) for d in seq], scale, omega):
                    break
            else:
                return col
        return None


class _LazyOmega:
    """The frequency scale 1 / step of a trial free set, built only if a decision needs it.

    Undamped, Cauchy interlacing bounds every free set's highest frequency by the whole
    chain's (M^-1/2 K_FF M^-1/2 is a principal submatrix of M^-1/2 K M^-1/2), so a
    derivative clear of the tolerance at that bound is decided without the free set's modes.
    """

    def __init__(self, modes: Modes, mask: int) -> None:
        self._modes = modes
        self._mask = mask
        self.bound = modes.omega_bound
        self._value: float | None = None

    def exact(self) -> float:
        if self._value is None:
            step = self._modes.step_of(self._mask)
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
