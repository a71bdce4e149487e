"""The randomized trial generator (``fingertip-trials --random N --seed S``): deterministic per
seed, valid trials, faults that do what they say, and the shipped trials left as they were."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from fingertip_sensors.detection import trials
from fingertip_sensors.detection.fingertip import load_fingertip
from fingertip_sensors.detection.trials import (
    MOTIONS,
    TRIALS,
    Noise,
    Trial,
    main,
    random_trials,
    simulate_trial,
    trial_from_record,
    trial_record,
)


def test_random_draws_are_deterministic_per_seed_and_valid(monkeypatch: pytest.MonkeyPatch) -> None:
    # The draws alone (the pilot simulation replaced by the quasi-static guess): fast.
    monkeypatch.setattr(trials, "_pilot_gross_travel", lambda changes, v, hold, guess: guess)
    a = random_trials(12, seed=7)
    assert a == random_trials(12, seed=7)
    assert random_trials(3, seed=7) == a[:3]
    assert random_trials(3, seed=8) != a[:3]
    for trial in a:
        _check_valid(trial)


@pytest.mark.slow
def test_random_trials_are_deterministic_per_seed_and_valid() -> None:
    a = random_trials(3, seed=3)
    b = random_trials(3, seed=3)
    assert a == b
    assert [t.name for t in a] == [f"rand_3_{k}" for k in range(3)]
    # Trial k does not depend on how many are drawn, and another seed draws other trials.
    assert random_trials(1, seed=3) == a[:1]
    assert random_trials(1, seed=4)[0] != a[0]
    for trial in a:
        _check_valid(trial)


def _check_valid(trial: Trial) -> None:
    scene = trial.scene()  # validates every value
    assert trial.meta["motion_kind"] in MOTIONS
    assert 0.005 <= scene.radius <= 0.020
    assert 0.001 <= scene.depth <= min(0.003, scene.radius)
    assert 0.1e6 <= scene.youngs_modulus <= 3.0e6
    assert 0.08 <= scene.mu_s <= 0.6 and scene.mu_k <= scene.mu_s
    times = [t for t, _ in trial.motion]
    assert times[0] == 0.0 and all(b > a for a, b in itertools.pairwise(times))
    assert scene.duration == pytest.approx(times[-1])
    assert scene.duration < 25.0
    if trial.meta["motion_kind"] != "press_no_drag":
        assert 0.0005 * 0.999 <= trial.meta["speed"] <= 0.008 * 1.001
    tip = trial.believed_fingertip()
    assert "mu" not in tip and "mu_s" not in tip
    # The record reads back as the same trial.
    assert trial_from_record(yaml.safe_load(yaml.safe_dump(trial_record(trial)))) == trial


@pytest.mark.slow
def test_random_trial_simulates_with_truth_and_writes_its_parameters(tmp_path: Path) -> None:
    assert main(["--random", "3", "--seed", "5", "--out", str(tmp_path), "--only", "rand_5_1"]) == 0
    bag = tmp_path / "rand_5_1"
    assert (bag / "metadata.yaml").is_file()
    record = yaml.safe_load((bag / "trial.yaml").read_text())
    trial = trial_from_record(record)
    assert trial == random_trials(2, seed=5)[1]
    load_fingertip(bag / "fingertip.yaml")  # a fingertip file the detector takes
    truth = yaml.safe_load((bag / "truth.yaml").read_text())
    streams = simulate_trial(trial)
    kind = trial.meta["motion_kind"]
    if kind == "press_no_drag":
        assert not truth["strokes"]
    else:
        assert truth["strokes"]
    if kind in ("ramp", "long_hold", "reversal", "multi_stroke", "accelerating", "decelerating"):
        assert math.isfinite(streams.strokes[0].gross_slip)
    if kind == "stop_before_slip":
        assert not any(math.isfinite(s.gross_slip) for s in streams.strokes)


@pytest.mark.slow
def test_stop_then_continue_resumed_stroke_has_truth() -> None:
    # A drag stopped part way and resumed in the same direction: the ends left at their limit
    # slide on at once, so the resumed stroke never holds; it still gets its truth.
    trial = Trial(
        "resume",
        {"mu": 0.11889835551182025, "duration": 4.5},
        ((0.0, 0.0), (0.3, 0.0), (1.3, 0.002), (1.8, 0.002), (4.5, 0.0074)),
        seed=11,
    )
    strokes = simulate_trial(trial).strokes
    assert len(strokes) == 2
    assert not math.isfinite(strokes[0].gross_slip)
    assert strokes[1].start == pytest.approx(1.8, abs=0.02)
    assert 1.8 < strokes[1].gross_slip < 4.5


def test_faults_leave_shipped_trials_alone_and_act() -> None:
    # The new Noise fields default to the shipped values.
    assert Noise() == Noise(micro_rate=1000.0, load_rate=1000.0, stage_rate=100.0, jitter_std=20e-6)
    assert all(t.noise.spike_probability == 0 and t.noise.freeze_length == 0 for t in TRIALS)
    base = Trial(
        "f",
        {"mu": 0.3, "duration": 0.6},
        ((0.0, 0.0), (0.1, 0.0), (0.6, 0.001)),
        seed=9,
    )
    clean = simulate_trial(base)
    faulty = simulate_trial(
        Trial(
            "f",
            base.changes,
            base.motion,
            Noise(
                nan_probability=0.05,
                nan_sensor="micro",
                freeze_start=0.2,
                freeze_length=0.1,
                freeze_sensor="load",
                load_time_offset=0.01,
                spike_probability=0.01,
                spike_size=100.0,
                spike_sensor="micro",
            ),
            seed=9,
        )
    )
    # Same underlying draws: the stage and the micro stamps are the shipped ones.
    assert np.array_equal(clean.stage, faulty.stage)
    assert np.array_equal(clean.micro[:, 0], faulty.micro[:, 0])
    assert 0 < np.isnan(faulty.micro[:, 1]).sum() < 0.2 * len(faulty.micro)
    assert np.allclose(faulty.load[:, 0], clean.load[:, 0] + 0.01)
    frozen = (faulty.load[:, 0] - 0.01 >= 0.2) & (faulty.load[:, 0] - 0.01 < 0.3)
    assert frozen.sum() > 50 and np.unique(faulty.load[frozen, 1]).size == 1
    ok = ~np.isnan(faulty.micro[:, 1])
    assert np.max(np.abs(faulty.micro[ok, 1] - clean.micro[ok, 1])) > 50 * 5e-5
    rates = Noise(micro_rate=2000.0, stage_rate=50.0)
    rated = simulate_trial(Trial("f", base.changes, base.motion, rates, seed=9))
    assert len(rated.micro) == pytest.approx(2 * len(clean.micro), rel=0.01)
    assert len(rated.stage) == pytest.approx(len(clean.stage) / 2, rel=0.05)
