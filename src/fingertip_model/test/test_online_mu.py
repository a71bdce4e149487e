"""MuTracker: MuEstimator fed with load-cell block means on the stage's axis (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fingertip_model.online_mu import MuTracker
from fingertip_model.scene import load_scene

from fingertip_model import simulate

PAPER = load_scene("paper")


def synthetic(seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A 1 kHz load cell with 2 mN noise (the bundled bags' model) and a 100 Hz stage."""
    result = simulate(PAPER, solver="event")
    rng = np.random.default_rng(seed)
    t_load = np.arange(0, 3000) * 1e-3
    r = result.sample(t_load)
    tangential = -r.total_friction + rng.normal(0.0, 2e-3, t_load.size)
    total_normal = float(np.sum(result.chain.normal_force))
    normal = np.full(t_load.size, total_normal) + rng.normal(0.0, 2e-3, t_load.size)
    t_stage = np.arange(0, 301) * 0.01
    return t_load, tangential, normal, t_stage, PAPER.velocity * t_stage


def run(tracker: MuTracker, stage_first: bool) -> list[tuple[float, float | None]]:
    t_load, tangential, normal, t_stage, s = synthetic()
    out = []
    j = 0
    for i, t in enumerate(t_load):
        if stage_first:
            while j < t_stage.size and t_stage[j] <= t:
                tracker.add_stage(t_stage[j], s[j])
                j += 1
        tracker.add_load(t, tangential[i], normal[i])
        if not stage_first:
            while j < t_stage.size and t_stage[j] <= t - 0.004:  # the stage arrives late
                tracker.add_stage(t_stage[j], s[j])
                j += 1
        out.append((t, tracker.mu))
    return out


@pytest.mark.parametrize("stage_first", [True, False])
def test_converges_after_gross_slip_only(stage_first: bool) -> None:
    tracker = MuTracker()
    history = run(tracker, stage_first)
    first = next(t for t, mu in history if mu is not None)
    assert 2.0 < first < 2.2  # t_A = 2 s: only the kinetic plateau fixes mu
    errors = [abs(mu - PAPER.mu_k) / PAPER.mu_k for t, mu in history if mu is not None]
    assert max(errors) < 0.01
    estimate = tracker.estimate
    assert estimate.source == "sliding" and estimate.since > 1.9
    assert estimate.lower_bound == pytest.approx(PAPER.mu_k, rel=0.02)


def test_bound_only_before_slip_and_reset_on_backward_stamps() -> None:
    tracker = MuTracker()
    t_load, tangential, normal, t_stage, s = synthetic()
    for j, t in enumerate(t_stage[:150]):
        tracker.add_stage(t, s[j])
        for i in range(10 * j, 10 * j + 10):
            tracker.add_load(t_load[i], tangential[i], normal[i])
    assert tracker.mu is None and tracker.estimate.source == "bound"
    assert 0.0 < tracker.estimate.lower_bound < PAPER.mu_k
    tracker.add_load(0.0, tangential[0], normal[0])  # the stream starts over (a looped bag)
    assert tracker.stats.resets == 1 and tracker.estimate.source == "none"
    tracker.add_load(math.nan, 0.0, 1.0)
    assert tracker.stats.non_finite == 1
