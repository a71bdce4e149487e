"""The slip detector's pure core on signals of known shape and on simulated trials."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from fingertip_sensors.detection.bag_streams import BagSample
from fingertip_sensors.detection.core import (
    KIND_CENTRE_ZONE_SLIP,
    KIND_GROSS_SLIP,
    SOURCE_MODEL,
    SlipDetector,
)
from fingertip_sensors.detection.evaluate import paper_fingertip, score
from fingertip_sensors.detection.fingertip import FingertipError, fingertip_from_mapping, load_fingertip
from fingertip_sensors.detection.fz_minimum import FzMinimum
from fingertip_sensors.detection.offline import detect_samples
from fingertip_sensors.detection.offline import main as detect_main
from fingertip_sensors.detection.plateau import PlateauTest
from fingertip_sensors.detection.trials import by_name, simulate_trial

ROOT = Path(__file__).resolve().parents[3]
TIP = {
    "name": "t",
    "radius": "10 mm",
    "dr": "1 mm",
    "dr0": "1 mm",
    "l0": "1 mm",
    "youngs_modulus": "0.2032 MPa",
    "density": "1100 kg/m^3",
}


def _samples(streams):  # type: ignore[no-untyped-def]
    out = [BagSample("micro", r[0], tuple(r[1:])) for r in streams.micro]
    out += [BagSample("load", r[0], tuple(r[1:])) for r in streams.load]
    out += [BagSample("stage", r[0], tuple(r[1:])) for r in streams.stage]
    return sorted(out, key=lambda s: s.stamp)


def test_fingertip_file_refuses_mu_and_names_the_key(tmp_path: Path) -> None:
    with pytest.raises(FingertipError, match=r"key 'mu' = 0\.3 is not a fingertip key.*never mu"):
        fingertip_from_mapping({**TIP, "mu": 0.3})
    with pytest.raises(FingertipError, match="missing density"):
        fingertip_from_mapping({k: v for k, v in TIP.items() if k != "density"})
    with pytest.raises(FingertipError, match="scene key 'radius': got '10 furlongs'"):
        fingertip_from_mapping({**TIP, "radius": "10 furlongs"})
    bad = tmp_path / "tip.yaml"
    bad.write_text("radius: [10 mm\n")
    with pytest.raises(FingertipError, match="not valid YAML at line 2"):
        load_fingertip(bad)
    assert fingertip_from_mapping(TIP).radius == pytest.approx(0.01)


def test_plateau_test_fires_after_the_onset_and_not_on_a_clean_ramp() -> None:
    rng = np.random.default_rng(1)
    k, sigma, v = 2.0, 5e-5, 0.002
    ramp = PlateauTest()
    for i in range(3000):
        s = v * i * 1e-3
        assert ramp.update(s, k * s + rng.normal(0, sigma)) is None
    onset = 2000
    test = PlateauTest()
    fired = None
    for i in range(3000):
        s = v * i * 1e-3
        load = k * min(s, v * onset * 1e-3) + rng.normal(0, sigma)
        if test.update(s, load) is not None:
            fired = i
            break
    assert fired is not None and onset < fired < onset + 60
    assert 0 < test.onset_lag() < 80


def test_plateau_test_is_not_fired_by_a_spike_nor_by_a_bend() -> None:
    rng = np.random.default_rng(5)
    k, sigma, v = 2.0, 5e-5, 0.002
    spiked = PlateauTest()
    for i in range(3000):
        s = v * i * 1e-3
        spike = -0.05 if i == 1500 else 0.0  # one torn reading, 1000 sigma below the line
        assert spiked.update(s, k * s + spike + rng.normal(0, sigma)) is None, i
    # A softening contact (the load cell as slip spreads): from 2000 on it follows the stage at
    # 70 % of its stiffness. The shortfall grows like a ramp, so the ramp filters see it, but the
    # force has not stopped following the stage.
    bent = PlateauTest()
    saw_ramp = False
    for i in range(4000):
        s = v * i * 1e-3
        s0 = v * 2000 * 1e-3
        load = k * s if s < s0 else k * s0 + 0.7 * k * (s - s0)
        assert bent.update(s, load + rng.normal(0, sigma)) is None, i
        saw_ramp = saw_ramp or bent.last_statistic > bent.threshold
    assert saw_ramp and bent.last_slope_ratio > 0.5
    # The same shortfall that flattens fires at once.
    flat = PlateauTest()
    fired = next(i for i in range(4000)
                 if flat.update(v * i * 1e-3, k * min(v * i * 1e-3, v * 2.0) + rng.normal(0, sigma)))
    assert 2000 < fired < 2060 and flat.last_slope_ratio < 0.5


def test_a_frozen_reading_is_found_stuck_and_never_taken_for_a_plateau() -> None:
    # Both sensors follow a drag; the load cell's reading freezes at 1.0 s (a hung converter)
    # while the micro sensor goes on following the stage: no warning, the load cell counted stuck.
    rng = np.random.default_rng(6)
    det = SlipDetector(fingertip_from_mapping(TIP))
    warnings = []
    frozen = math.nan
    for i in range(2500):
        t = i * 1e-3
        s = max(t - 0.3, 0.0) * 0.002
        if i % 10 == 0:
            warnings += det.stage(t, s, 0.002)
        warnings += det.micro(t, -1.9 * s + rng.normal(0, 5e-5), 0.128)
        load = -32.0 * s + rng.normal(0, 2e-3)
        if t >= 1.0:
            frozen = load if math.isnan(frozen) else frozen
            load = frozen
        warnings += det.load(t, load, 1.2)
    assert warnings == []
    assert det.counters.get("load_stuck") == 1


def test_plateau_test_never_fires_while_the_stage_stands_still() -> None:
    rng = np.random.default_rng(2)
    test = PlateauTest()
    for i in range(1500):
        s = 0.002 * i * 1e-3
        test.update(s, 2.0 * s + rng.normal(0, 5e-5))
    for _ in range(3000):  # stopped: the force holds, nothing follows and nothing is missing
        assert test.update(0.003, 2.0 * 0.003 + rng.normal(0, 5e-5)) is None


def test_fz_minimum_fires_after_a_dip_and_reports_its_time() -> None:
    rng = np.random.default_rng(3)
    cue = FzMinimum()
    t_min = 1.2
    hit = None
    for i in range(3000):
        t = i * 1e-3
        fz = 0.128 - 0.004 * math.exp(-(((t - t_min) / 0.25) ** 2)) + rng.normal(0, 1e-4)
        hit = hit or cue.update(t, fz, moving=True)
    assert hit is not None
    assert abs(hit[0] - t_min) < 0.05 and hit[1] > 0.003
    flat = FzMinimum()
    assert all(flat.update(i * 1e-3, 0.128 + rng.normal(0, 1e-4), moving=True) is None for i in range(5000))


def test_bad_samples_are_counted_and_never_warn() -> None:
    det = SlipDetector(fingertip_from_mapping(TIP))
    assert det.stage(0.0, 0.0, 0.002) == []
    assert det.micro(0.001, math.nan, 0.1) == []
    assert det.load(0.001, 0.0, math.inf) == []
    assert det.micro(0.002, 0.0, 0.1) == [] and det.micro(0.002, 0.0, 0.1) == []
    assert det.micro(0.0015, 0.0, 0.1) == []
    assert det.stage(0.01, 0.0, -0.001) == []
    assert det.counters == {
        "micro_nonfinite": 1,
        "load_nonfinite": 1,
        "micro_duplicate": 1,
        "micro_out_of_order": 1,
        "stage_impossible_depth": 1,
    }


@pytest.mark.parametrize("name", ["press_no_drag", "stop_before_slip"])
def test_no_gross_slip_without_one(name: str) -> None:
    trial = by_name(name)
    warnings, _ = detect_samples(
        _samples(simulate_trial(trial)), fingertip_from_mapping(trial.believed_fingertip())
    )
    assert [w for w in warnings if w.kind == KIND_GROSS_SLIP] == []
    if name == "press_no_drag":
        assert warnings == []


def test_gross_slip_is_reported_just_after_it_happens() -> None:
    trial = by_name("paper_ramp")
    streams = simulate_trial(trial)
    warnings, _ = detect_samples(_samples(streams), fingertip_from_mapping(trial.believed_fingertip()))
    gross = [w for w in warnings if w.kind == KIND_GROSS_SLIP]
    assert len(gross) == 1
    assert 0.0 <= gross[0].stamp - streams.strokes[0].gross_slip < 0.05


def test_second_stroke_rearms_and_the_calibrated_model_warns_ahead_not_early() -> None:
    trial = by_name("two_strokes_reversal")
    streams = simulate_trial(trial)
    warnings, det = detect_samples(_samples(streams), fingertip_from_mapping(trial.believed_fingertip()))
    assert len([w for w in warnings if w.kind == KIND_GROSS_SLIP]) == 2
    second = streams.strokes[1]
    model_cz = [w for w in warnings if w.kind == KIND_CENTRE_ZONE_SLIP and w.source == SOURCE_MODEL]
    assert len(model_cz) == 1
    assert second.centre_zone_slip - 0.02 <= model_cz[0].stamp < second.gross_slip
    assert abs(model_cz[0].lead_time - (second.gross_slip - model_cz[0].stamp)) < 0.15 * (
        second.gross_slip - model_cz[0].stamp
    )
    sc = score("t", warnings, streams.strokes)
    assert sc.false_alarms == 0 and sc.gross_missed == 0
    assert det.assessment()["gross_slips"] == 2.0


def test_a_missing_sensor_says_what_cannot_be_raised() -> None:
    det = SlipDetector(paper_fingertip())
    can, cannot = det.capabilities(micro=False, load=True)
    assert any(c.startswith("GROSS_SLIP (load-cell plateau)") for c in can)
    assert not any("Fz minimum" in c for c in can)
    can, cannot = det.capabilities(micro=False, load=False)
    assert any(c.startswith("GROSS_SLIP: no tangential force input") for c in cannot)


def test_fingertip_detect_writes_the_line_format(tmp_path: Path) -> None:
    tip = tmp_path / "tip.yaml"
    tip.write_text("\n".join(f"{k}: {v}" for k, v in TIP.items()) + "\n")
    out = tmp_path / "w.jsonl"
    assert detect_main([str(ROOT / "bags/paper"), "--fingertip", str(tip), "--out", str(out)]) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert lines and {"stamp", "kind", "source", "lead_time", "confidence", "evidence"} == set(lines[0])
    gross = [w for w in lines if w["kind"] == 2]
    assert len(gross) == 1 and 1700000002.0 <= gross[0]["stamp"] < 1700000002.05
    assert (
        detect_main([str(ROOT / "bags/paper"), "--fingertip", str(tmp_path / "none.yaml"), "--out", str(out)])
        == 2
    )


def test_warnings_do_not_depend_on_how_the_topics_interleave() -> None:
    trial = by_name("two_strokes_reversal")
    samples = _samples(simulate_trial(trial))
    tip = fingertip_from_mapping(trial.believed_fingertip())
    reference, _ = detect_samples(samples, tip)
    # Each topic keeps its order; across topics a sample may arrive up to 60 ms late.
    rng = np.random.default_rng(4)
    arrival = [s.stamp + rng.uniform(0.0, 0.06) for s in samples]
    by_topic: dict[str, list[float]] = {}
    for s, a in zip(samples, arrival, strict=True):
        by_topic.setdefault(s.role, []).append(a)
    for times in by_topic.values():  # monotone arrival within a topic
        times[:] = np.maximum.accumulate(times)
    cursor = dict.fromkeys(by_topic, 0)
    keyed = []
    for s in samples:
        keyed.append((by_topic[s.role][cursor[s.role]], s))
        cursor[s.role] += 1
    shuffled = [s for _, s in sorted(keyed, key=lambda k: k[0])]
    assert shuffled != samples
    warnings, _ = detect_samples(shuffled, tip)
    assert [(w.kind, w.source, w.stamp) for w in warnings] == [(w.kind, w.source, w.stamp) for w in reference]


def test_the_calibration_replay_matches_the_chain_stepped_live() -> None:
    # The calibration replays the stage history in one compiled call and works out the stroke
    # from the recorded stick states; it must say what the chain stepped sample by sample says.
    from fingertip_sensors.detection.model_cue import ModelCue, _Run  # noqa: PLC0415

    cue = ModelCue(paper_fingertip())
    t = np.arange(0.0, 6.0, 0.01)
    s = np.where(t < 0.3, 0.0, 0.002 * (t - 0.3))
    s = np.where(t < 2.2, s, s[t < 2.2][-1] - 0.002 * (t - 2.2))  # a reversal: a second stroke
    cue.set_depth(0.002, float(t[0]), float(s[0]))
    for tk, sk, prev in zip(t[1:], s[1:], s[:-1], strict=True):
        if sk != prev and (tk < 0.31 or abs(tk - 2.21) < 1e-9):
            cue.new_stroke(float(tk))
        cue.stage(float(tk), float(sk))
    states = []
    for mu in (0.08, 0.12, 0.3):
        drive = cue._drive(cue.dt)
        fast = cue._replay(mu, mu, cue.dt, drive)
        chain = cue._chain_for(mu, mu)
        live = _Run(chain, cue.dt, cue._zone(chain), float(t[0]), float(s[0]))
        starts = list(cue._strokes)
        for (ta, sa), (tb, sb) in zip(cue._history[:-1], cue._history[1:], strict=True):
            while starts and starts[0] <= tb:
                live.step_to(starts[0], (ta, sa, tb, sb))
                live.stroke = type(live.stroke)()
                starts.pop(0)
            live.step_to(tb, (ta, sa, tb, sb))
        assert fast.stepper.time == pytest.approx(live.stepper.time, abs=1e-12)
        # The base is interpolated by different formulas: equal to rounding.
        assert np.allclose(fast.stepper.position, live.stepper.position, rtol=0, atol=1e-13)
        fast_times = [fast.stroke.first_loaded_slip, fast.stroke.centre_zone_slip, fast.stroke.gross_slip]
        live_times = [live.stroke.first_loaded_slip, live.stroke.centre_zone_slip, live.stroke.gross_slip]
        assert fast_times == pytest.approx(live_times, abs=1e-9, nan_ok=True), mu
        assert fast.stroke.waiting_for_stick == live.stroke.waiting_for_stick
        assert np.array_equal(fast.slipped, live.slipped)
        states.append(fast.stroke)
    # The second stroke went its own way at each mu (a test of something, not of nan = nan).
    assert math.isfinite(states[0].gross_slip) and math.isfinite(states[1].centre_zone_slip)
    assert len({st.first_loaded_slip for st in states}) == 3


def test_a_drag_that_stops_short_of_gross_slip_and_goes_on_resumes_its_tests() -> None:
    # The paper's drag stops at 85 % of its gross-slip travel, holds, and goes on the same way:
    # the resumed stroke is 0.3 s long, shorter than a fresh fit needs before it can judge.
    from fingertip_sensors.detection.trials import Trial  # noqa: PLC0415

    trial = Trial(
        "stop_then_continue",
        {"mu": 0.11889835551182025, "duration": 3.4},
        ((0.0, 0.0), (0.3, 0.0), (2.0, 0.0034), (2.4, 0.0034), (3.4, 0.0054)),
        seed=40,
    )
    streams = simulate_trial(trial)
    gross = [s.gross_slip for s in streams.strokes if math.isfinite(s.gross_slip)]
    assert len(gross) == 1
    det_warnings, det = detect_samples(_samples(streams), fingertip_from_mapping(trial.believed_fingertip()))
    warned = [w.stamp for w in det_warnings if w.kind == KIND_GROSS_SLIP]
    assert det.counters.get("strokes_resumed") == 1
    assert len(warned) == 1 and 0.0 <= warned[0] - gross[0] < 0.05, (warned, gross)
