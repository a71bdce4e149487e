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


def test_noise_statistics_and_seed() -> None:
    t = np.arange(20000) * 1e-3
    a = ChannelModel(noise_std=0.01).apply(t, np.zeros_like(t), np.random.default_rng(1))
    b = ChannelModel(noise_std=0.01).apply(t, np.zeros_like(t), np.random.default_rng(1))
    assert np.array_equal(a, b)
    other_seed = ChannelModel(noise_std=0.01).apply(t, np.zeros_like(t), np.random.default_rng(2))
    assert not np.array_equal(a, other_seed)
    assert np.std(a) == pytest.approx(0.01, rel=0.05)
    assert abs(np.mean(a)) < 5 * 0.01 / np.sqrt(t.size)  # white: no offset


def test_drift_is_a_random_walk_of_the_stated_size() -> None:
    # Steps of drift_std sqrt(dt), independent: over many walks the spread after time T is
    # drift_std sqrt(T); white noise of the same size would not grow with T.
    drift_std, dt, steps, walks = 0.1, 1e-3, 4000, 400
    t = np.arange(steps) * dt
    rng = np.random.default_rng(2)
    ends = np.array([ChannelModel(drift_std=drift_std).apply(t, np.zeros_like(t), rng) for _ in range(walks)])
    steps_std = np.std(np.diff(ends, axis=1))
    assert steps_std == pytest.approx(drift_std * np.sqrt(dt), rel=0.02)
    for i in (steps // 4, steps - 1):
        assert np.std(ends[:, i]) == pytest.approx(drift_std * np.sqrt(t[i]), rel=0.15)
    # Correlated in time, unlike noise: neighbouring readings nearly equal.
    assert np.corrcoef(ends[:, -1], ends[:, -2])[0, 1] > 0.99


def test_clock_jitter_moves_each_sample_by_the_stated_amount() -> None:
    rng = np.random.default_rng(3)
    exact = sample_times(SamplingModel(1000.0), 0.0, 1.0, rng)
    assert exact.size == 1000 and np.allclose(np.diff(exact), 1e-3)
    jittery = sample_times(SamplingModel(1000.0, jitter_std=1e-4), 0.0, 10.0, rng)
    assert np.all(np.diff(jittery) > 0)
    error = jittery - np.arange(jittery.size) * 1e-3
    assert np.std(error) == pytest.approx(1e-4, rel=0.05)
    with pytest.raises(ValueError, match="jitter_std"):
        SamplingModel(1000.0, jitter_std=1e-3)


def test_clock_drops_single_samples_and_bursts() -> None:
    rng = np.random.default_rng(4)
    lossy = sample_times(SamplingModel(1000.0, drop_probability=0.1), 0.0, 10.0, rng)
    assert lossy.size == pytest.approx(9000, abs=5 * np.sqrt(10000 * 0.1 * 0.9))
    assert np.max(np.diff(lossy)) < 0.01  # single losses: no long gap
    bursty = sample_times(SamplingModel(1000.0, burst_rate_hz=2.0, burst_length_s=0.05), 0.0, 10.0, rng)
    gaps = np.diff(bursty)
    long_gaps = gaps[gaps > 0.01]
    # About 20 bursts of 50 ms (overlapping ones merge): gaps at least a burst long, nothing else lost.
    assert 8 <= long_gaps.size <= 35 and np.all(long_gaps >= 0.05)
    assert gaps[gaps <= 0.01] == pytest.approx(1e-3)
