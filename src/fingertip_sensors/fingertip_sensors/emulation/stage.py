"""The stage of the emulated rig: a scene's scripted drag, sampled on a fixed grid and looped.

``sensor_emulator`` with ``source:=model`` sends what the sensors read during the scene's
simulation, frame ``i`` at scene time ``i / rate``, and starts again after the run. This is the
matching stage: sample ``k`` is the base position and depth at scene time ``k / rate``, looping
with the same period, so a stage started together with the emulated sensors describes the drag
their values come from.
"""

from __future__ import annotations

import math

from fingertip_model.scene import Scene

__all__ = ["ScriptedStage"]


class ScriptedStage:
    """Sample ``k`` of the scene's drag: ``(scene time, s [m], depth [m])``."""

    def __init__(self, scene: Scene, rate_hz: float, *, loop: bool = True) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz={rate_hz!r}: must be a positive number")
        self._motion = scene.base_motion()
        self._depth = scene.depth
        self.rate_hz = rate_hz
        # The emulator's run holds the samples on arange(0, duration, 1/rate): as many here.
        self.samples_per_pass = max(1, math.ceil(scene.duration * rate_hz - 1e-9))
        self.loop = loop

    def sample(self, k: int) -> tuple[float, float, float]:
        if k < 0:
            raise ValueError(f"k={k}: samples count from 0")
        n = self.samples_per_pass
        step = k % n if self.loop else min(k, n - 1)
        t = step / self.rate_hz
        return t, float(self._motion.position(t)), self._depth
