"""Does a force still follow the stage? A matched test for the onset of a plateau.

While a contact (or the centre cantilever) sticks, the tangential force it transmits grows in
proportion to the stage's travel: ``L = a + k s``. When it slides, the force stops following:
past the onset the shortfall against that line grows like a ramp, ``k (s - s_onset)``. The test
fits the line on samples old enough not to be under test (a fixed delay, with exponential
forgetting so a slowly softening contact is tracked), standardises each new sample's shortfall
by the fit's residual noise, and runs a bank of ramp-matched filters over the last 8..128
samples (the generalised likelihood ratio of a ramp of unknown onset, evaluated at a few
onsets, each updated in O(1) per sample). Each filter is judged against the spread it shows
while nothing happens (at least the white-noise 1), so that a drifting bias raises its bar
instead of firing it. It fires when any filter exceeds ``threshold`` (in standard deviations).

Only travel counts: a stage at rest predicts no growth, so a drag that stops is never a plateau.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["PlateauResult", "PlateauTest"]

_LAGS = (8, 16, 32, 64, 128)
_DELAY = 128
# A standardised residual enters the filters clipped to this: one outlier (a spike, a torn
# frame) then moves no filter past the threshold, while a real plateau's residuals, which grow
# sample by sample, are clipped only once they are already decisive.
_Z_CLIP = 4.0


@dataclass(frozen=True)
class PlateauResult:
    """A fired test: the statistic [sigma], the filter's lag [samples], the fitted stiffness
    [N/m], the shortfall at the firing sample [N]."""

    statistic: float
    lag: int
    stiffness: float
    shortfall: float


class PlateauTest:
    """One channel's test. Feed ``update(s, load)`` with the stage travel s [m] and the load
    along the drag [N] (positive and growing while stuck); returns a ``PlateauResult`` when the
    test fires, else None. ``reset()`` starts a new stroke.

    ``forget``: samples of memory of the line fit; ``min_fit``: samples in the fit before the
    test is armed; ``min_stiffness_z``: the fitted slope must be this many standard errors above
    zero (a channel that does not follow the stage at all cannot plateau); ``max_slope_ratio``:
    a plateau is confirmed only where the force's slope against the travel since the estimated
    onset is below this share of the stick stiffness (a contact that slides stops following the
    stage; one that softens as slip spreads, or a drifting bias, bends the line but does not
    flatten it).
    """

    def __init__(
        self,
        threshold: float = 5.5,
        forget: float = 1000.0,
        min_fit: int = 150,
        min_stiffness_z: float = 8.0,
        max_slope_ratio: float = 0.5,
    ) -> None:
        self.threshold = threshold
        self.max_slope_ratio = max_slope_ratio
        self._lam = 1.0 - 1.0 / forget
        self.min_fit = min_fit
        self.min_stiffness_z = min_stiffness_z
        self.reset()

    def reset(self) -> None:
        self._pending: deque[tuple[float, float]] = deque()
        self._w = self._sx = self._sy = self._sxx = self._sxy = self._syy = 0.0
        self._count = 0
        self._var = math.nan
        self._z: deque[float] = deque(maxlen=_LAGS[-1])
        # Per filter, in the order of _LAGS (lists, not dicts: this loop runs per sample).
        self._a = [0.0] * len(_LAGS)
        self._b = [0.0] * len(_LAGS)
        self._norm = [math.sqrt(sum((lag - j) ** 2 for j in range(lag))) for lag in _LAGS]
        # Each filter's observed spread under no change (1 for white noise); see update().
        self._spread = [1.0] * len(_LAGS)
        self._armed = False
        self.stiffness = math.nan
        self.stiffness_z = 0.0
        self.last_statistic = 0.0
        self.last_slope_ratio = math.nan

    @property
    def armed(self) -> bool:
        """Enough fit behind the test: samples, a noise estimate, and travel in the fit at least
        three times the travel under test (a slope error extrapolated looks just like a ramp).
        Once armed in a stroke the fit only grows, so the answer is kept."""
        if self._armed:
            return True
        if not (self._count >= self.min_fit and math.isfinite(self._var) and self._var > 0.0):
            return False
        w = self._w
        span = math.sqrt(max(self._sxx / w - (self._sx / w) ** 2, 0.0) * 12.0)
        pending = self._pending
        self._armed = bool(pending) and span >= 3.0 * abs(pending[-1][0] - pending[0][0])
        return self._armed

    def _fit_add(self, s: float, y: float) -> None:
        lam = self._lam
        self._w = lam * self._w + 1.0
        self._sx = lam * self._sx + s
        self._sy = lam * self._sy + y
        self._sxx = lam * self._sxx + s * s
        self._sxy = lam * self._sxy + s * y
        self._syy = lam * self._syy + y * y
        self._count += 1

    def _line(self) -> tuple[float, float, float] | None:
        """(intercept, slope, slope's standard error) of the weighted fit, None if degenerate."""
        w = self._w
        if w < 3:
            return None
        mx, my = self._sx / w, self._sy / w
        vxx = self._sxx / w - mx * mx
        if vxx <= 0.0:
            return None
        k = (self._sxy / w - mx * my) / vxx
        a = my - k * mx
        resid = max(self._syy / w - my * my - k * k * vxx, 0.0)
        self._var = resid * w / max(w - 2.0, 1.0)
        se = math.sqrt(self._var / (vxx * w))
        return a, k, se

    def update(self, s: float, load: float) -> PlateauResult | None:
        self._pending.append((s, load))
        if len(self._pending) > _DELAY:
            self._fit_add(*self._pending.popleft())
        line = self._line() if self._count >= 3 else None
        if line is None or not self.armed:
            return None
        a, k, se = line
        self.stiffness = k
        self.stiffness_z = k / se if se > 0 else 0.0
        if not k > self.min_stiffness_z * se:
            self._z.clear()
            self._a = [0.0] * len(_LAGS)
            self._b = [0.0] * len(_LAGS)
            return None
        # The line's own uncertainty at s (its intercept and slope errors) adds to the noise.
        w = self._w
        mx = self._sx / w
        sigma = math.sqrt(self._var * (1.0 + 1.0 / w) + (se * (s - mx)) ** 2)
        shortfall = a + k * s - load
        z = max(-_Z_CLIP, min(_Z_CLIP, shortfall / sigma))
        zs = self._z
        n = len(zs)
        acc_a, acc_b, norm, spread = self._a, self._b, self._norm, self._spread
        quiet = 0.6 * self.threshold
        best = 0.0
        best_lag = 0
        for i, lag in enumerate(_LAGS):
            # B_L = sum_{j<L} (L - j) z_{t-j}, A_L = sum_{j<L} z_{t-j}, both over the last L samples.
            old = zs[-lag] if n >= lag else 0.0
            acc_b[i] = acc_b[i] - acc_a[i] + lag * z
            acc_a[i] = acc_a[i] + z - old
            raw = acc_b[i] / norm[i]
            stat = raw / math.sqrt(spread[i])
            if n >= lag and stat < quiet:
                # Drift or coloured noise widens a filter's spread beyond the white-noise 1; the
                # statistic is judged against the spread it shows while nothing happens.
                spread[i] = max(1.0, spread[i] + (raw * raw - spread[i]) / 1000.0)
            if stat > best:
                best, best_lag = stat, lag
        zs.append(z)
        self.last_statistic = best
        if best > self.threshold and self._flat_since_onset(k):
            return PlateauResult(best, best_lag, k, shortfall)
        return None

    def recent_slope(self, samples: int = 100) -> float:
        """The force's least-squares slope against the travel over the newest ``samples``
        [N/m]; NaN with fewer than 8 or no travel among them."""
        recent = list(self._pending)[-samples:]
        if len(recent) < 8:
            return math.nan
        xs = np.fromiter((p[0] for p in recent), dtype=np.float64, count=len(recent))
        ys = np.fromiter((p[1] for p in recent), dtype=np.float64, count=len(recent))
        dx = xs - xs.mean()
        sxx = float(dx @ dx)
        return float(dx @ (ys - ys.mean())) / sxx if sxx > 0.0 else math.nan

    def _flat_since_onset(self, k: float) -> bool:
        """The force's least-squares slope against the travel over the samples since the most
        likely onset (at least 8) is below ``max_slope_ratio`` of the stick stiffness k."""
        lag = max(self.onset_lag(), 8)
        recent = list(self._pending)[-lag:]
        if len(recent) < 3:
            return False
        xs = np.fromiter((p[0] for p in recent), dtype=np.float64, count=len(recent))
        ys = np.fromiter((p[1] for p in recent), dtype=np.float64, count=len(recent))
        dx = xs - xs.mean()
        sxx = float(dx @ dx)
        if sxx <= 0.0:
            return False
        ratio = float(dx @ (ys - ys.mean())) / sxx / k
        self.last_slope_ratio = ratio
        return ratio < self.max_slope_ratio

    def onset_lag(self) -> int:
        """Samples back to the most likely onset of the ramp now under test (the ramp GLR's
        maximiser over every onset within the filter bank's reach)."""
        z = np.asarray(self._z, dtype=np.float64)[::-1]  # z[0] the newest
        if z.size == 0:
            return 0
        lags = np.arange(1, z.size + 1)
        # For onset j samples back: sum_{i<j} (j - i) z_i / sqrt(sum (j - i)^2).
        cz = np.cumsum(z)
        ciz = np.cumsum(np.arange(z.size) * z)
        num = lags * cz - ciz
        den = np.sqrt(lags * (lags + 1) * (2 * lags + 1) / 6.0)
        return int(lags[int(np.argmax(num / den))])
