"""Online estimate of the friction coefficient from the load cell and the stage.

A user never knows mu. What the data carries about it:

* At every instant friction is bounded by mu times the normal load, so ``|T| / N`` is a lower
  bound on mu_s whenever the stage has dragged (T: tangential, N: normal force from the load
  cell, both tared).
* Once the contact slides as a whole (gross slip), friction is kinetic: ``|T| / N = mu_k``.
  Sliding shows as a tangential force that no longer follows the stage: over a stretch of
  stage travel the regression slope of T on s falls from the stick stiffness to about zero.

``MuEstimator`` is fed one stamped load-cell sample and stage position at a time; its
``estimate`` says which of the two it knows (``source``: "none", "bound" or "sliding"), the
value, its standard error, and since when. Before any gross slip it gives only the bound:
nothing in a stick phase fixes mu (the cantilever model's deviation from a linear stick is
about 1 % of the force at centre-zone slip, below the drift of a real load cell).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Literal

__all__ = ["MuEstimate", "MuEstimator"]

Source = Literal["none", "bound", "sliding"]


@dataclass(frozen=True)
class MuEstimate:
    """What is known of mu now: ``value`` (NaN if nothing), ``std`` (standard error; inf for a
    bound), ``lower_bound`` (largest |T|/N seen, less two noise deviations), ``source``,
    ``since`` (stamp of the first sample behind a sliding estimate [s], NaN otherwise)."""

    value: float
    std: float
    lower_bound: float
    source: Source
    since: float


class MuEstimator:
    """Streaming mu estimate; see the module docstring.

    ``window`` [s]: span of the regression of T on s; ``slide_ratio``: a window whose slope is
    below this fraction of the stick stiffness (the steepest slope seen) counts as sliding;
    ``min_travel`` [m]: stage travel a window needs before its slope is judged;
    ``noise`` [N]: tangential noise of one sample, for the bound's margin (estimated from the
    data when None).
    """

    def __init__(self, *, window: float = 0.05, slide_ratio: float = 0.1, min_travel: float = 2e-5,
                 noise: float | None = None) -> None:
        if not (window > 0 and math.isfinite(window)):
            raise ValueError(f"window = {window!r} s: must be a finite positive span")
        if not 0 < slide_ratio < 1:
            raise ValueError(f"slide_ratio = {slide_ratio!r}: must lie in (0, 1)")
        self.window = window
        self.slide_ratio = slide_ratio
        self.min_travel = min_travel
        self._noise = noise
        self._buf: deque[tuple[float, float, float, float]] = deque()
        self._stick_slope = 0.0
        self._bound = 0.0
        self._n = 0
        self._sum = 0.0
        self._sum_sq = 0.0
        self._since = math.nan
        self._resid_sq = 0.0
        self._resid_n = 0

    def reset(self) -> None:
        """Forget everything (a new contact)."""
        self.__init__(window=self.window, slide_ratio=self.slide_ratio,  # type: ignore[misc]
                      min_travel=self.min_travel, noise=self._noise)

    def update(self, stamp: float, stage_position: float, tangential: float, normal: float) -> None:
        """One sample: stamp [s], stage position s [m], tared tangential and normal forces [N]."""
        if not all(math.isfinite(v) for v in (stamp, stage_position, tangential, normal)):
            return
        buf = self._buf
        buf.append((stamp, stage_position, tangential, normal))
        while buf and buf[0][0] < stamp - self.window:
            buf.popleft()
        if len(buf) < 8:
            return
        n = len(buf)
        ms = sum(b[1] for b in buf) / n
        mt = sum(b[2] for b in buf) / n
        mn = sum(b[3] for b in buf) / n
        sss = sum((b[1] - ms) ** 2 for b in buf)
        travel = max(b[1] for b in buf) - min(b[1] for b in buf)
        if travel < self.min_travel or sss <= 0.0 or mn <= 0.0:
            return
        slope = sum((b[1] - ms) * (b[2] - mt) for b in buf) / sss
        resid = sum((b[2] - mt - slope * (b[1] - ms)) ** 2 for b in buf) / max(n - 2, 1)
        self._resid_sq += resid
        self._resid_n += 1
        noise = self._noise if self._noise is not None else math.sqrt(self._resid_sq / self._resid_n)
        # The window mean's own noise and the noise of the normal force set the bound's margin.
        margin = 2.0 * noise / math.sqrt(n)
        self._bound = max(self._bound, (abs(mt) - margin) / mn)
        # Friction resists the drag: in stick |T| grows with the travel, |slope| is the stiffness.
        self._stick_slope = max(self._stick_slope, abs(slope))
        if self._stick_slope > 0 and abs(slope) < self.slide_ratio * self._stick_slope:
            ratio = abs(mt) / mn
            if self._n == 0:
                self._since = buf[0][0]
            self._n += 1
            self._sum += ratio
            self._sum_sq += ratio * ratio

    @property
    def estimate(self) -> MuEstimate:
        if self._n >= 3:
            mean = self._sum / self._n
            var = max(self._sum_sq / self._n - mean * mean, 0.0)
            # Consecutive windows overlap: count independent windows, not samples.
            return MuEstimate(mean, math.sqrt(var), self._bound, "sliding", self._since)
        if self._bound > 0.0:
            return MuEstimate(math.nan, math.inf, self._bound, "bound", math.nan)
        return MuEstimate(math.nan, math.inf, 0.0, "none", math.nan)
