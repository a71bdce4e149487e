"""The micro sensor's normal-force minimum: the paper's experimental cue of centre-zone slip.

On real hardware the centre cantilever's normal force dips while the centre zone is loaded
tangentially and recovers once it slides (the paper's section 4, point A). The cantilever model
keeps each normal force constant, so this cue cannot fire on model-made data; it is kept for
real fingertips and tested on signals of that shape. The cue smooths Fz (exponential, time
constant ``tau``), and fires once per stroke when the smoothed value has dropped below its
value at the stroke's start by a margin (``k`` noise deviations, and at least ``min_relative``
of the value) and then risen from its lowest point by that margin again; the minimum's time
goes into the evidence.
"""

from __future__ import annotations

import math

__all__ = ["FzMinimum"]


class FzMinimum:
    """Feed ``update(stamp, fz)``; returns (time of the minimum, drop [N]) when it fires."""

    def __init__(self, tau: float = 0.05, k: float = 10.0, min_relative: float = 0.01) -> None:
        self.min_relative = min_relative
        self.tau = tau
        self.k = k
        self._var_diff = math.nan  # running variance of raw first differences (noise estimate)
        self.reset_stroke()
        self._last_raw = math.nan
        self._last_t = math.nan

    def reset_stroke(self) -> None:
        self._smooth = math.nan
        self._ref = math.nan
        self._min = math.inf
        self._t_min = math.nan
        self._fired = False

    def _noise(self, alpha: float) -> float:
        sigma = math.sqrt(self._var_diff / 2.0) if math.isfinite(self._var_diff) else math.nan
        return sigma * math.sqrt(alpha / (2.0 - alpha))

    def update(self, stamp: float, fz: float, moving: bool) -> tuple[float, float] | None:
        dt = stamp - self._last_t if math.isfinite(self._last_t) else 1e-3
        if math.isfinite(self._last_raw):
            d2 = (fz - self._last_raw) ** 2
            self._var_diff = d2 if math.isnan(self._var_diff) else 0.999 * self._var_diff + 0.001 * d2
        self._last_raw, self._last_t = fz, stamp
        alpha = min(1.0, max(dt, 1e-5) / self.tau)
        self._smooth = fz if math.isnan(self._smooth) else self._smooth + alpha * (fz - self._smooth)
        if not moving or self._fired:
            if not moving:
                self._ref = self._smooth
                self._min, self._t_min = math.inf, math.nan
            return None
        if math.isnan(self._ref):
            self._ref = self._smooth
        if self._smooth < self._min:
            self._min, self._t_min = self._smooth, stamp
        noise = self._noise(alpha)
        if not noise > 0:
            return None
        drop = self._ref - self._min
        margin = max(self.k * noise, self.min_relative * abs(self._ref))
        if drop > margin and self._smooth - self._min > margin:
            self._fired = True
            return self._t_min, drop
        return None
