"""Synthetic sensor models: each effect does what it says, and a seed reproduces a recording."""

from __future__ import annotations

import numpy as np
import pytest
from fingertip_sensors.emulation.sensor_model import ChannelModel, SamplingModel, sample_times


def test_quantisation_saturation_and_bias() -> None:
    t = np.linspace(0.0, 1.0, 101)
    true = np.linspace(-2.0, 2.0, 101)
    out = ChannelModel(quantum=0.25, full_scale=1.0, bias=0.1).apply(t, true, np.random.default_rng(0))
    assert np.all(np.abs(out) <= 1.0)
    assert np.allclose(out / 0.25, np.round(out / 0.25))
    assert out[0] == -1.0 and out[-1] == 1.0


def test_noise_and_drift_statistics_and_seed() -> None:
    t = np.arange(20000) * 1e-3
    a = ChannelModel(noise_std=0.01).apply(t, np.zeros_like(t), np.random.default_rng(1))
    b = ChannelModel(noise_std=0.01).apply(t, np.zeros_like(t), np.random.default_rng(1))
    assert np.array_equal(a, b)
    assert np.std(a) == pytest.approx(0.01, rel=0.05)
    drift = ChannelModel(drift_std=0.1).apply(t, np.zeros_like(t), np.random.default_rng(2))
    assert abs(drift[-1]) < 0.1 * np.sqrt(t[-1]) * 5  # a random walk of the stated size


def test_clock_jitter_drops_and_bursts() -> None:
    rng = np.random.default_rng(3)
    exact = sample_times(SamplingModel(1000.0), 0.0, 1.0, rng)
    assert exact.size == 1000 and np.allclose(np.diff(exact), 1e-3)
    jittery = sample_times(SamplingModel(1000.0, jitter_std=1e-4), 0.0, 1.0, rng)
    assert np.all(np.diff(jittery) > 0)
    lossy = sample_times(
        SamplingModel(1000.0, drop_probability=0.1, burst_rate_hz=2.0, burst_length_s=0.05), 0.0, 10.0, rng
    )
    assert 7000 < lossy.size < 9000
    with pytest.raises(ValueError, match="jitter_std"):
        SamplingModel(1000.0, jitter_std=1e-3)
