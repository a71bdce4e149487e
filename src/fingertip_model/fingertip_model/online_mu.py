"""mu online from the load cell and the stage: ``MuEstimator`` fed with block means on the stage's axis.

``fingertip_model.mu_estimate.MuEstimator`` judges sliding by the regression slope of the
tangential force on the stage position over a window. Fed the raw 1 kHz load cell (2 mN noise in
the bundled bags) with its default 50 ms window, the slope of a stick window is known only to about
a third of the stick stiffness, so some stick windows pass for sliding; their ratios |T|/N, below
mu, enter its mean: on the bundled bags it reported "sliding" from 0.02-1.3 s on, for the
paper bag at 0.12 s (t_A = 2 s) with a value 96 % low, and was still 0.1-6.7 % off at the end
(measured once while this wrapper was written). Here it gets what it needs instead:

* the load cell averaged over ``block`` (10 ms: the stage's period in the bags), which cuts the
  noise by sqrt(10), at the block's mean stamp;
* the stage position at that stamp, interpolated between the stage samples around it (a block
  waits until the stage sample after it has come, so the order in which the two topics arrive
  does not matter);
* a ``window`` of 100 ms (ten blocks; the estimator needs eight samples per window).

Measured on the six bundled bags (``python -m pytest -s tests/test_model_node_mu.py``; t_A the
true gross slip): no estimate before gross slip (press_no_drag: none at all), a first estimate
0.11-0.14 s after t_A, within 1 % of the true mu from that first estimate on (largest error 0.86 %,
depth_1p5mm; 0.32 % on the paper bag).

Pure Python, no rclpy: the model node and any other consumer wrap the same estimator the same way.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Final

from fingertip_model.mu_estimate import MuEstimate, MuEstimator

__all__ = ["MuTracker", "MuTrackerStats"]

# Blocks waiting for a stage sample after them; older ones are dropped (no stage for 10 s).
_MAX_PENDING: Final = 1000
# Stage samples kept for the interpolation.
_STAGE_HISTORY: Final = 256


@dataclass
class MuTrackerStats:
    load_samples: int = 0
    blocks: int = 0
    non_finite: int = 0
    unplaced: int = 0  # blocks with no stage sample before them, or waiting too long
    resets: int = 0


class MuTracker:
    """Streaming mu from stamped load-cell samples and stage positions; see the module docstring.

    Stamps are in seconds on one axis for both streams (the node passes header stamps).
    ``estimate`` is the wrapped ``MuEstimator``'s; ``mu`` the value to run a chain with (the
    kinetic plateau's mean), or None while only a bound is known.
    """

    def __init__(self, *, block: float = 0.01, window: float = 0.1, slide_ratio: float = 0.1) -> None:
        if not (math.isfinite(block) and block > 0.0):
            raise ValueError(f"block = {block!r} s: must be a finite positive span")
        self.block = block
        self.window = window
        self.slide_ratio = slide_ratio
        self.stats = MuTrackerStats()
        self._estimator = MuEstimator(window=window, slide_ratio=slide_ratio)
        self._clear()

    def _clear(self) -> None:
        self._bin = -1
        self._count = 0
        self._sum_t = self._sum_tan = self._sum_nor = 0.0
        self._last_load = -math.inf
        self._pending: deque[tuple[float, float, float]] = deque()
        self._stage: deque[tuple[float, float]] = deque(maxlen=_STAGE_HISTORY)

    def reset(self) -> None:
        """Forget everything, the estimate included (a new run)."""
        self._estimator.reset()
        self._clear()
        self.stats.resets += 1

    @property
    def estimate(self) -> MuEstimate:
        return self._estimator.estimate

    @property
    def mu(self) -> float | None:
        e = self._estimator.estimate
        return e.value if e.source == "sliding" and math.isfinite(e.value) else None

    def add_load(self, stamp: float, tangential: float, normal: float) -> None:
        """One load-cell sample: stamp [s], tangential and normal force [N] (tared)."""
        self.stats.load_samples += 1
        if not (math.isfinite(stamp) and math.isfinite(tangential) and math.isfinite(normal)):
            self.stats.non_finite += 1
            return
        if stamp < self._last_load:  # the stream went back (a looped bag): a new run
            self.reset()
        self._last_load = stamp
        b = math.floor(stamp / self.block)
        if b != self._bin:
            self._close_block()
            self._bin = b
        self._count += 1
        self._sum_t += stamp
        self._sum_tan += tangential
        self._sum_nor += normal

    def add_stage(self, stamp: float, position: float) -> None:
        """One accepted stage sample: stamp [s], base position s [m]."""
        if self._stage and stamp < self._stage[-1][0]:
            self.reset()
        self._stage.append((stamp, position))
        self._place()

    def _close_block(self) -> None:
        if self._count:
            n = self._count
            self._pending.append((self._sum_t / n, self._sum_tan / n, self._sum_nor / n))
            if len(self._pending) > _MAX_PENDING:
                self._pending.popleft()
                self.stats.unplaced += 1
            self._count = 0
            self._sum_t = self._sum_tan = self._sum_nor = 0.0
            self._place()

    def _place(self) -> None:
        """Feed every pending block whose stamp the stage has passed, s interpolated at it."""
        stage = self._stage
        pending = self._pending
        while pending and stage and pending[0][0] <= stage[-1][0]:
            t, tangential, normal = pending.popleft()
            if t < stage[0][0]:
                self.stats.unplaced += 1
                continue
            s = _interpolate(stage, t)
            self.stats.blocks += 1
            self._estimator.update(t, s, tangential, normal)


def _interpolate(stage: deque[tuple[float, float]], t: float) -> float:
    """s at t from the stage history (t within it), searched from the newest sample back."""
    for i in range(len(stage) - 1, 0, -1):
        t0, s0 = stage[i - 1]
        if t0 <= t:
            t1, s1 = stage[i]
            return s0 if t1 == t0 else s0 + (s1 - s0) * (t - t0) / (t1 - t0)
    return stage[0][1]
