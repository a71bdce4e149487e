"""Synthetic sensor models: what a real force sensor does to a true signal.

Each channel applies, in this order: bias (constant plus a random-walk drift), white Gaussian
noise, saturation at the full-scale range, and quantisation to the converter's step. A
``SamplingModel`` says when samples are taken: a nominal rate with jitter, and samples that are
lost (independent dropouts and bursts). Everything is drawn
from one ``numpy.random.Generator`` so that a seed reproduces a recording exactly. SI units.
Pure numpy; reusable by the device emulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["ChannelModel", "SamplingModel", "sample_times"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ChannelModel:
    """One measured axis. Units are those of the signal (N or N m); times in s."""

    noise_std: float = 0.0  # white noise standard deviation
    quantum: float = 0.0  # converter step; 0: no quantisation
    full_scale: float = float("inf")  # readings clip to [-full_scale, +full_scale]
    bias: float = 0.0  # constant offset
    drift_std: float = 0.0  # random-walk bias drift, standard deviation per sqrt(second)

    def __post_init__(self) -> None:
        for name in ("noise_std", "quantum", "drift_std"):
            value = getattr(self, name)
            if not (value >= 0 and np.isfinite(value)):
                raise ValueError(f"ChannelModel.{name} is {value!r}; expected a finite number >= 0")
        if not self.full_scale > 0:
            raise ValueError(f"ChannelModel.full_scale is {self.full_scale!r}; expected > 0")

    def apply(self, times: FloatArray, true: FloatArray, rng: np.random.Generator) -> FloatArray:
        """The readings for true values ``true`` at ``times`` (same shape, 1-D)."""
        t = np.asarray(times, dtype=np.float64)
        x = np.asarray(true, dtype=np.float64).copy()
        if t.shape != x.shape or t.ndim != 1:
            raise ValueError(f"times {t.shape} and true {x.shape} must be equal 1-D shapes")
        x += self.bias
        if self.drift_std > 0 and t.size:
            dt = np.diff(t, prepend=t[0])
            x += np.cumsum(rng.normal(0.0, 1.0, t.size) * self.drift_std * np.sqrt(np.maximum(dt, 0.0)))
        if self.noise_std > 0:
            x += rng.normal(0.0, self.noise_std, t.size)
        x = np.clip(x, -self.full_scale, self.full_scale)
        if self.quantum > 0:
            # Quantise after clipping, then clip again so that the top code stays inside the range.
            x = np.clip(np.round(x / self.quantum) * self.quantum, -self.full_scale, self.full_scale)
        return np.asarray(x, dtype=np.float64)


@dataclass(frozen=True)
class SamplingModel:
    """When a synthetic sensor takes its samples: nominal rate, timing jitter and lost samples."""

    rate_hz: float
    jitter_std: float = 0.0  # standard deviation of each sample's time error [s]
    drop_probability: float = 0.0  # independent loss of single samples [-]
    burst_rate_hz: float = 0.0  # expected dropout bursts per second [1/s]
    burst_length_s: float = 0.0  # length of each burst [s]

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"SamplingModel.rate_hz is {self.rate_hz!r}; expected > 0 Hz")
        if not 0 <= self.jitter_std < 0.5 / self.rate_hz:
            # Jitter beyond half a period would reorder samples, which no real sensor does.
            raise ValueError(
                f"SamplingModel.jitter_std is {self.jitter_std!r} s; expected in [0, {0.5 / self.rate_hz}) s"
            )
        if not 0 <= self.drop_probability < 1:
            raise ValueError(
                f"SamplingModel.drop_probability is {self.drop_probability!r}; expected in [0, 1)"
            )
        if self.burst_rate_hz < 0 or self.burst_length_s < 0:
            raise ValueError("SamplingModel burst_rate_hz and burst_length_s must be >= 0")


def sample_times(clock: SamplingModel, start: float, stop: float, rng: np.random.Generator) -> FloatArray:
    """The instants [s] in [start, stop) at which ``clock`` takes a sample, lost ones removed."""
    n = int(np.floor((stop - start) * clock.rate_hz))
    nominal = start + np.arange(n) / clock.rate_hz
    t = nominal + (rng.normal(0.0, clock.jitter_std, n) if clock.jitter_std > 0 else 0.0)
    keep = rng.random(n) >= clock.drop_probability if clock.drop_probability > 0 else np.ones(n, bool)
    if clock.burst_rate_hz > 0 and clock.burst_length_s > 0:
        bursts = rng.uniform(start, stop, rng.poisson(clock.burst_rate_hz * (stop - start)))
        for b in bursts:
            keep &= ~((nominal >= b) & (nominal < b + clock.burst_length_s))
    return np.asarray(t[keep], dtype=np.float64)
