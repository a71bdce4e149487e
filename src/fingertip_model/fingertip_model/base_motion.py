"""Base motion s(t): piecewise linear in time (the paper's ramp, or a recorded stage trajectory).

Piecewise linear is what the event-driven solver needs: on every piece the forcing is affine
in t, so the chain's motion is closed form there; the knots are extra segment boundaries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["BaseMotion"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BaseMotion:
    """s(t) through knots (times, positions), s = 0 before t = 0, slope ``tail_velocity`` after."""

    times: tuple[float, ...]
    positions: tuple[float, ...]
    tail_velocity: float

    @staticmethod
    def ramp(velocity: float) -> BaseMotion:
        """The paper's drag s = v t from t = 0 (the press is done before t = 0)."""
        return BaseMotion((0.0,), (0.0,), float(velocity))

    @staticmethod
    def recorded(times: Sequence[float], positions: Sequence[float]) -> BaseMotion:
        """A recorded trajectory, taken relative to its first sample and held after the last."""
        p0 = float(positions[0])
        return BaseMotion(tuple(float(t) for t in times), tuple(float(p) - p0 for p in positions), 0.0)

    def position(self, t: ArrayLike) -> FloatArray:
        tt = np.asarray(t, dtype=np.float64)
        knots_t = np.asarray(self.times)
        knots_s = np.asarray(self.positions)
        s = np.interp(tt, knots_t, knots_s)
        after = tt > knots_t[-1]
        s = np.where(after, knots_s[-1] + self.tail_velocity * (tt - knots_t[-1]), s)
        return np.asarray(np.where(tt < knots_t[0], knots_s[0], s), dtype=np.float64)

    def velocity(self, t: ArrayLike) -> FloatArray:
        """s'(t), right-continuous (at a knot, the slope of the piece that starts there)."""
        tt = np.asarray(t, dtype=np.float64)
        knots_t = np.asarray(self.times)
        slopes = np.append(np.diff(self.positions) / np.diff(knots_t), self.tail_velocity)
        idx = np.searchsorted(knots_t, tt, side="right") - 1
        v = np.where(idx >= 0, slopes[np.clip(idx, 0, None)], 0.0)
        return np.asarray(v, dtype=np.float64)

    def knots(self, t_end: float) -> list[float]:
        """The times in [0, t_end) at which the slope may change."""
        return [t for t in self.times if 0.0 <= t < t_end]

    def piece(self, t: float) -> tuple[float, float, float]:
        """(t_start, s(t_start), slope) of the piece containing t, for t >= 0."""
        knots_t = self.times
        i = int(np.searchsorted(np.asarray(knots_t), t, side="right")) - 1
        i = max(i, 0)
        slope = (self.tail_velocity if i == len(knots_t) - 1
                 else (self.positions[i + 1] - self.positions[i]) / (knots_t[i + 1] - knots_t[i]))
        return knots_t[i], self.positions[i], slope
