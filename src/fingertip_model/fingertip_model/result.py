"""The result of one simulation: time series per cantilever, derived totals and the energy balance."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fingertip_model.chain import Chain
from fingertip_model.energy import EnergyBalance

__all__ = ["EnergyBalance", "Result", "first_slip_times", "gross_slip_time"]


FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


# A solver that can evaluate its own solution anywhere gives the Result this hook, so that
# sample() is exact rather than interpolated.
Sampler = Callable[[FloatArray], "Result"]


@dataclass(frozen=True)
class Result:
    """Arrays (m,) over time, (m, n) over time and cantilevers k = chain.index (-N .. N).

    ``position`` and ``velocity`` are the free ends' tangential displacement X_k from their rest
    positions (``chain.rest_position``) and its rate; ``friction`` is f_k of MODEL.md
    (m X'' = k_b (s - X) + links - f): positive when it resists a drag towards +x.
    """

    solver: str
    chain: Chain
    time: FloatArray
    base_position: FloatArray
    base_velocity: FloatArray
    position: FloatArray
    velocity: FloatArray
    friction: FloatArray
    stuck: BoolArray
    first_slip_time: FloatArray
    gross_slip_time: float
    energy: EnergyBalance
    stats: dict[str, Any] = field(default_factory=dict)
    sampler: Sampler | None = field(default=None, repr=False, compare=False)

    @property
    def normal_force(self) -> FloatArray:
        return self.chain.normal_force

    @property
    def total_friction(self) -> FloatArray:
        """Sum of the friction forces on all free ends (the paper's Fig. 4) [N]."""
        return np.asarray(np.sum(self.friction, axis=1), dtype=np.float64)

    @property
    def friction_moment(self) -> FloatArray:
        """Moment of the friction forces about the equator: h * sum f_k [N m] (lever arm h)."""
        return self.chain.height * self.total_friction

    @property
    def centre_shear(self) -> FloatArray:
        """Base reaction of the centre cantilever, k_b,0 (s - X_0) [N] (the micro sensor's shear)."""
        c = self.chain.centre
        return np.asarray(self.chain.bending_stiffness[c] * (self.base_position - self.position[:, c]),
                          dtype=np.float64)

    @property
    def centre_normal(self) -> FloatArray:
        """Normal force on the centre cantilever, F_n,0 [N] (constant: no normal-tangential coupling)."""
        return np.full(self.time.shape, self.chain.normal_force[self.chain.centre])

    @property
    def slip_order(self) -> NDArray[np.int64]:
        """Indices k sorted by first-slip time (ends that never slipped left out)."""
        t = self.first_slip_time
        slipped = np.flatnonzero(np.isfinite(t))
        order = slipped[np.argsort(t[slipped], kind="stable")]
        return np.asarray(self.chain.index[order], dtype=np.int64)

    def sample(self, times: ArrayLike) -> Result:
        """The result on another time grid: exact when the solver gave a sampler, else linear."""
        tt = np.asarray(times, dtype=np.float64)
        if tt.ndim != 1 or tt.size == 0:
            raise ValueError(f"times: got shape {tt.shape}; allowed: a non-empty 1-D array")
        if self.sampler is not None:
            return self.sampler(tt)

        lin = _Linear(self.time, tt)

        idx = np.clip(np.searchsorted(self.time, tt, side="right") - 1, 0, len(self.time) - 1)
        return Result(solver=self.solver, chain=self.chain, time=tt,
                      base_position=lin(self.base_position), base_velocity=self.base_velocity[idx],
                      position=lin(self.position), velocity=lin(self.velocity),
                      friction=lin(self.friction), stuck=self.stuck[idx],
                      first_slip_time=self.first_slip_time, gross_slip_time=self.gross_slip_time,
                      energy=self.energy.interpolate(self.time, tt), stats=dict(self.stats))

    def summary(self) -> dict[str, Any]:
        """JSON-ready scalars."""
        def num(x: float) -> float | None:
            return None if not np.isfinite(x) else float(x)

        return {
            "solver": self.solver,
            "n_cantilevers": int(self.chain.n),
            "k": [int(k) for k in self.chain.index],
            "normal_force": [float(x) for x in self.chain.normal_force],
            "first_slip_time": {str(int(k)): num(float(t))
                                for k, t in zip(self.chain.index, self.first_slip_time, strict=True)},
            "slip_order": [int(k) for k in self.slip_order],
            "gross_slip_time": num(self.gross_slip_time),
            "max_total_friction": float(np.max(self.total_friction)) if self.time.size else None,
            "energy": {
                "work": float(self.energy.work[-1]),
                "elastic": float(self.energy.elastic[-1]),
                "kinetic": float(self.energy.kinetic[-1]),
                "friction_dissipation": float(self.energy.friction_dissipation[-1]),
                "damping_dissipation": float(self.energy.damping_dissipation[-1]),
                "max_abs_residual": float(np.max(np.abs(self.energy.residual))),
                "relative_residual": self.energy.relative_residual,
            },
            "stats": {k: v for k, v in self.stats.items() if isinstance(v, int | float | str | bool)},
        }


def first_slip_times(time: FloatArray, stuck: BoolArray) -> FloatArray:
    """For sampled solvers: the first sample time at which each end is not stuck (NaN if never)."""
    slipping = ~stuck
    out = np.full(stuck.shape[1], np.nan)
    any_slip = slipping.any(axis=0)
    first = np.argmax(slipping, axis=0)
    out[any_slip] = time[first[any_slip]]
    return out


def gross_slip_time(first_slip: FloatArray) -> float:
    """t_A: when the last end starts to slide (NaN unless every end has slipped)."""
    if first_slip.size == 0 or not np.all(np.isfinite(first_slip)):
        return float("nan")
    return float(np.max(first_slip))


class _Linear:
    """Linear interpolation from the times ``xp`` to ``x`` as ``np.interp`` does it on finite
    data (clamped outside, the sample itself at a sample time, the last of repeated times, NaN
    at a NaN time unless there is one sample), for every column of an array at once: the
    bracketing samples and weights are found once, not once per column (a 20001-end chain has
    60003), and the result is formed in place (at n = 20001 on a 2001-point grid, 320 MB)."""

    def __init__(self, xp: FloatArray, x: FloatArray) -> None:
        self._n = xp.size
        self._j = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, max(self._n - 2, 0))
        self._lo = x < xp[0]
        self._hi = x >= xp[-1]
        self._nan = np.isnan(x)
        if self._n > 1:
            self._dx = x - xp[self._j]
            self._span = xp[self._j + 1] - xp[self._j]
            self._on_sample = self._dx == 0.0

    def __call__(self, values: FloatArray) -> FloatArray:
        a = np.asarray(values, dtype=np.float64)
        if self._n == 1:
            out = np.repeat(a[:1], self._j.size, axis=0)
        else:
            j = self._j
            shape = (-1,) + (1,) * (a.ndim - 1)
            left = a[j]
            out = a[j + 1]
            # np.interp's expression and order: slope = (f1 - f0) / (x1 - x0), slope (x - x0) + f0.
            with np.errstate(invalid="ignore", divide="ignore"):
                out -= left
                out /= self._span.reshape(shape)
                out *= self._dx.reshape(shape)
                out += left
            out[self._on_sample] = left[self._on_sample]
            out[self._lo] = a[0]
            out[self._hi] = a[-1]
            out[self._nan] = np.nan  # (a single sample is returned even there, as np.interp does)
        return out
