"""Tare: average a number of calibrated samples and subtract that bias from later ones."""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from operator import sub


class Tare:
    """Thread-safe tare state for one sensor's outputs.

    ``start(n)`` begins averaging the next ``n`` samples passed to ``add``; when the n-th arrives
    the mean becomes the new bias and ``wait`` returns. Samples whose value is NaN on an output do
    not count towards that output's mean.
    """

    def __init__(self, outputs: int) -> None:
        self._outputs = outputs
        self._bias: tuple[float, ...] = (0.0,) * outputs
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._done.set()
        self._target = 0
        self._seen = 0
        self._sums = [0.0] * outputs
        self._counts = [0] * outputs
        # Plain attributes for the reader's per-sample path, which reads them without the lock (a
        # reference read is atomic): ``collecting`` says whether ``add`` wants samples,
        # ``subtract`` is the bias, or None while it is zero (nothing to subtract).
        self.collecting = False
        self.subtract: tuple[float, ...] | None = None

    @property
    def bias(self) -> tuple[float, ...]:
        return self._bias

    def start(self, samples: int) -> None:
        if samples < 1:
            raise ValueError(f"tare samples={samples} must be at least 1")
        with self._lock:
            self._target = samples
            self._seen = 0
            self._sums = [0.0] * self._outputs
            self._counts = [0] * self._outputs
            self._done.clear()
            self.collecting = True

    def add(self, values: Sequence[float]) -> bool:
        """Feed one raw (untared) sample; True when this sample completed a tare."""
        if self._done.is_set():
            return False
        with self._lock:
            if self._done.is_set():
                return False
            for i, v in enumerate(values):
                if not math.isnan(v):
                    self._sums[i] += v
                    self._counts[i] += 1
            self._seen += 1
            if self._seen < self._target:
                return False
            self._set_bias(tuple(s / c if c else 0.0 for s, c in zip(self._sums, self._counts, strict=True)))
            self._finish()
            return True

    def _set_bias(self, bias: tuple[float, ...]) -> None:
        self._bias = bias
        self.subtract = bias if any(bias) else None

    def _finish(self) -> None:
        self.collecting = False
        self._done.set()

    def wait(self, timeout: float) -> bool:
        """Block until a running tare has finished; False on timeout."""
        return self._done.wait(timeout)

    def cancel(self) -> None:
        """Abandon a running tare; the bias stays as it was."""
        with self._lock:
            self._finish()

    def reset(self) -> None:
        """Drop the bias (and any tare in progress)."""
        with self._lock:
            self._set_bias((0.0,) * self._outputs)
            self._finish()

    def apply(self, values: Sequence[float]) -> tuple[float, ...]:
        bias = self.subtract
        if bias is None:
            return tuple(values)  # untared (the usual case): subtracting zeros changes nothing
        return tuple(map(sub, values, bias))
