"""The online run (fingertip_model.online): the chain on stamped stage samples, without ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fingertip_model.chain import Chain
from fingertip_model.online import (
    KIND_CENTRE_SLIP,
    KIND_END_FIRST_SLIP,
    KIND_GROSS_SLIP,
    OnlineConfig,
    OnlineModel,
    stroke_events,
)
from fingertip_model.scene import load_scene
from fingertip_model.stepper import OnlineStepper

from fingertip_model import simulate

EPOCH = 1_700_000_000 * 1_000_000_000
PAPER = load_scene("paper")
MU = (PAPER.mu_s, PAPER.mu_k)
V = PAPER.velocity
DT = 1e-3


def feed_all(model: OnlineModel, times: np.ndarray, positions: np.ndarray, depth: float = 0.002,
             ) -> list[tuple[float, int, int]]:
    events = []
    for t, s in zip(times, positions, strict=True):
        out = model.feed(EPOCH + round(float(t) * 1e9), float(s), depth)
        assert out.accepted, out
        events += [(e.time, e.kind, e.cantilever) for e in out.events]
    return events


def offline(times: np.ndarray, positions: np.ndarray, **changes: float):  # type: ignore[no-untyped-def]
    scene = PAPER.replace(trajectory_times=tuple(float(t) for t in times),
                          trajectory_positions=tuple(float(s) for s in positions),
                          duration=float(times[-1]), **changes)
    return simulate(scene, solver="stepper", dt=DT)


def assert_same_events(got: list[tuple[float, int, int]], want: list[tuple[float, int, int]],
                       tol: float = 1e-9) -> None:
    assert [e[1:] for e in got] == [e[1:] for e in want]
    assert max((abs(a[0] - b[0]) for a, b in zip(got, want, strict=True)), default=0.0) <= tol


STOP_REVERSE_T = [0.0, 2.5, 3.0, 8.0, 8.5]
STOP_REVERSE_S = [0.0, V * 2.5, V * 2.5, V * 2.5 - V * 5.0, V * 2.5 - V * 5.0]


def test_ramp_first_slips_equal_the_offline_stepper() -> None:
    times = np.arange(0, 251) * 0.01  # a 100 Hz stage, 10 steps per sample
    positions = V * times
    events = feed_all(OnlineModel(PAPER, mu=MU), times, positions)
    result = offline(times, positions)
    loaded = result.chain.normal_force > 0
    ends = {k: t for t, kind, k in events if kind == KIND_END_FIRST_SLIP}
    for i, k in enumerate(result.chain.index):
        if loaded[i]:
            assert ends[int(k)] == pytest.approx(result.first_slip_time[i], abs=1e-12)
        else:
            assert int(k) not in ends  # the contact-edge ends carry no load: no event
    gross = [t for t, kind, _ in events if kind == KIND_GROSS_SLIP]
    assert gross == [pytest.approx(result.gross_slip_time, abs=1e-12)]
    assert [k for _, kind, k in events if kind == KIND_CENTRE_SLIP] == [0]
    assert_same_events(events, stroke_events(result, times))


def test_stop_reverse_drag_gives_two_strokes_as_offline() -> None:
    times = np.arange(0, 851) * 0.01
    positions = np.interp(times, STOP_REVERSE_T, STOP_REVERSE_S)
    model = OnlineModel(PAPER, mu=MU)
    events = feed_all(model, times, positions)
    want = stroke_events(offline(times, positions), times)
    assert_same_events(events, want)
    gross = [t for t, kind, _ in events if kind == KIND_GROSS_SLIP]
    assert len(gross) == 2 and gross[0] == pytest.approx(2.0, abs=2e-3) and 6.5 < gross[1] < 7.5
    # The stop re-sticks the contact (stroke 2), the end of the reverse drag again (stroke 3).
    assert model.stats.strokes == 3


def test_stage_rate_does_not_change_the_numbers_on_a_straight_line() -> None:
    fast = np.arange(0, 2501) * 0.001
    slow = np.arange(0, 251) * 0.01
    a = feed_all(OnlineModel(PAPER, mu=MU), fast, V * fast)
    b = feed_all(OnlineModel(PAPER, mu=MU), slow, V * slow)
    assert_same_events(a, b, tol=1e-12)


def test_jittered_stamps_stay_within_one_step() -> None:
    rng = np.random.default_rng(3)
    times = np.arange(0, 251) * 0.01 + np.concatenate([[0.0], rng.uniform(-2e-4, 2e-4, 250)])
    events = feed_all(OnlineModel(PAPER, mu=MU), times, V * (times - times[0]))
    ramp = np.arange(0, 251) * 0.01
    want = stroke_events(offline(ramp, V * ramp), ramp)
    assert_same_events(events, want, tol=DT + 1e-9)


def test_backward_stamp_restarts_cleanly() -> None:
    times = np.arange(0, 151) * 0.01
    model = OnlineModel(PAPER, mu=MU)
    first = feed_all(model, times, V * times)
    again = feed_all(model, times, V * times)  # a looped bag: the stamps start over
    assert model.stats.resets == 1
    assert_same_events(again, first, tol=0.0)


def test_bad_samples_are_dropped_and_counted_never_integrated() -> None:
    model = OnlineModel(PAPER, mu=MU)
    good = np.arange(0, 101) * 0.01
    clean = feed_all(OnlineModel(PAPER, mu=MU), good, V * good)
    events = []
    for t in good:
        stamp = EPOCH + round(t * 1e9)
        if 0.3 < t < 0.35:
            assert model.feed(stamp + 1_000_000, math.nan, 0.002).reason == "non_finite"
            assert model.feed(stamp + 2_000_000, V * t, 0.011).reason == "depth_impossible"
            assert model.feed(stamp + 3_000_000, V * t + 0.01, 0.002).reason == "jump"  # 10 mm in 3 ms
        out = model.feed(stamp, V * t, 0.002)
        events += [(e.time, e.kind, e.cantilever) for e in out.events]
        if 0.3 < t < 0.35:
            assert model.feed(stamp, V * t, 0.002).reason == "duplicate"
    assert model.stats.dropped == {"non_finite": 4, "depth_impossible": 4, "duplicate": 4, "jump": 4}
    assert_same_events(events, clean, tol=0.0)


def test_repeated_jumps_resynchronise_at_the_new_position() -> None:
    model = OnlineModel(PAPER, OnlineConfig(resync_after=3), mu=MU)
    model.feed(EPOCH, 0.0, 0.002)
    model.feed(EPOCH + 10_000_000, 2e-5, 0.002)
    outs = [model.feed(EPOCH + (2 + k) * 10_000_000, 0.05, 0.002) for k in range(3)]
    assert [o.what for o in outs] == ["dropped", "dropped", "resync"]
    assert model.stats.resyncs == 1 and model.time == 0.0 and model.chain is not None


def test_long_gap_is_bridged_and_reported() -> None:
    times = np.concatenate([np.arange(0, 51) * 0.01, [1.5], 1.5 + np.arange(1, 101) * 0.01])
    model = OnlineModel(PAPER, OnlineConfig(max_gap=0.1), mu=MU)
    events = feed_all(model, times, V * times)
    assert model.stats.bridged_gaps == 1
    assert model.stats.bridged_time == pytest.approx(1.0)
    assert model.stats.longest_gap == pytest.approx(1.0)
    # Across the gap the chain took 100 steps of 10 ms; the end state is near the fine run's.
    fine = OnlineModel(PAPER, mu=MU)
    full = np.arange(0, 251) * 0.01
    fine_events = feed_all(fine, full, V * full)
    assert model.time == pytest.approx(fine.time)
    got = {(kind, k): t for t, kind, k in events}
    want = {(kind, k): t for t, kind, k in fine_events}
    assert got.keys() == want.keys()
    assert max(abs(got[key] - want[key]) for key in got) <= 0.02  # the bridge's coarse steps


def test_depth_change_re_derives_and_carries_the_state() -> None:
    model = OnlineModel(PAPER, mu=MU)
    times = np.arange(0, 51) * 0.01
    feed_all(model, times, V * times)
    chain = model.chain
    stepper = model.stepper
    assert chain is not None and stepper is not None
    before = dict(zip(chain.index.tolist(), stepper.position.tolist(), strict=True))
    out = model.feed(EPOCH + 510_000_000, V * 0.51, 0.0015)  # shallower: fewer ends in contact
    assert out.accepted and model.stats.depth_changes == 1
    new = model.chain
    assert new is not None and new.n < chain.n
    assert new.normal_force[new.centre] < chain.normal_force[chain.centre]
    stepper = model.stepper
    assert stepper is not None
    for k, x in zip(new.index.tolist(), stepper.position.tolist(), strict=True):
        # One step on from the carried state: the bending is continuous, not reset.
        assert x == pytest.approx(before[k], abs=2 * V * DT + 1e-9)
    model.feed(EPOCH + 520_000_000, V * 0.52, 0.002)  # deeper again: the edge ends land unbent
    deeper = model.chain
    stepper = model.stepper
    assert deeper is not None and stepper is not None and deeper.n == chain.n
    landed = np.isin(deeper.index, new.index, invert=True)
    s = stepper.base_position
    assert np.allclose(stepper.position[landed], s, atol=V * DT)
    # A change below the tolerance keeps the contact as it is.
    model.feed(EPOCH + 530_000_000, V * 0.53, 0.002 + 1e-7)
    assert model.chain is deeper


def test_lift_off_is_no_contact_and_touch_down_starts_fresh() -> None:
    model = OnlineModel(PAPER, mu=MU)
    model.feed(EPOCH, 0.0, 0.002)
    model.feed(EPOCH + 10_000_000, V * 0.01, 0.002)
    assert model.feed(EPOCH + 20_000_000, V * 0.02, 0.0).accepted
    assert model.chain is None and model.stats.lift_offs == 1
    contact = model.contact()
    assert contact.total_normal_force == 0.0 and math.isnan(contact.time_to_gross_slip)
    assert model.profile().position.size == 0
    micro, load = model.readings()
    assert float(micro.force_x) == 0.0 and float(load.force_z) == 0.0
    model.feed(EPOCH + 30_000_000, V * 0.03, -0.001)  # a gap above the plane: still no contact
    model.feed(EPOCH + 40_000_000, V * 0.04, 0.002)
    stepper = model.stepper
    assert stepper is not None and model.stats.touch_downs == 1
    assert np.all(stepper.stuck) and np.all(stepper.position == 0.0)
    assert model.time == pytest.approx(0.04)  # the clock ran on through the lift-off
    assert model.profile().rest_position[model.chain.centre] == pytest.approx(V * 0.04)  # type: ignore[union-attr]


def test_unknown_mu_predicts_nothing_until_known() -> None:
    times = np.arange(0, 301) * 0.01
    model = OnlineModel(PAPER, mu=None)
    events = []
    for t in times:
        out = model.feed(EPOCH + round(t * 1e9), V * t, 0.002)
        events += out.events
        assert math.isnan(model.predict()) or t >= 2.2
        if t == pytest.approx(2.2):
            stepper = model.stepper
            assert stepper is not None and np.all(stepper.stuck[model.chain.normal_force > 0])  # type: ignore[union-attr]
            assert model.set_mu(MU)  # the estimate arrives after the real gross slip
            assert not model.set_mu((MU[0] * 1.001, MU[1] * 1.001), tolerance=0.005)
    assert events == []  # the stroke during which mu became known is not a prediction
    assert model.in_gross_slip and model.contact().time_to_gross_slip == 0.0


def test_an_estimate_waits_for_the_next_stroke() -> None:
    times = np.arange(0, 601) * 0.01
    positions = np.interp(times, STOP_REVERSE_T, STOP_REVERSE_S)
    model = OnlineModel(PAPER, mu=None)
    events = []
    applied_at = None
    for t, s in zip(times, positions, strict=True):
        events += model.feed(EPOCH + round(t * 1e9), float(s), 0.002).events
        if t == pytest.approx(2.2):
            assert model.propose_mu(MU) and model.mu == MU and model.stats.replays == 1
        if t == pytest.approx(2.3):
            assert not model.propose_mu((MU[0] * 1.02, MU[1] * 1.02))
            assert model.mu == MU  # held back: the ends are sliding at the old limit
        if applied_at is None and model.mu not in (None, MU):
            applied_at = t
    assert applied_at == pytest.approx(2.51)  # the first sample at which the contact sticks again
    assert all(e.time > 2.51 for e in events) and events  # the next stroke's slips are predictions


def test_look_ahead_predicts_the_gross_slip_time() -> None:
    model = OnlineModel(PAPER, mu=MU)
    times = np.arange(0, 101) * 0.01
    feed_all(model, times, V * times)
    predicted = model.time + model.predict()
    assert predicted == pytest.approx(2.0, abs=0.01)  # prediction_dt = 5 ms
    # At rest the base cannot bring gross slip about; beyond the horizon is inf too.
    model.feed(EPOCH + 1_010_000_000, V * 1.0, 0.002)
    assert model.predict() == math.inf
    short = OnlineModel(PAPER, OnlineConfig(prediction_horizon=0.5), mu=MU)
    feed_all(short, times, V * times)
    assert short.predict() == math.inf
    # Between refreshes the time counts down on the model's clock.
    model.feed(EPOCH + 1_020_000_000, V * 1.01, 0.002)
    model.predict()
    t0 = model.time_to_gross_slip()
    model.feed(EPOCH + 1_030_000_000, V * 1.02, 0.002)
    assert model.time_to_gross_slip() == pytest.approx(t0 - 0.01)


def test_mu_and_scene_changes_carry_the_state() -> None:
    model = OnlineModel(PAPER, mu=MU)
    times = np.arange(0, 51) * 0.01
    feed_all(model, times, V * times)
    stepper = model.stepper
    assert stepper is not None
    x = stepper.position
    model.set_scene(PAPER.replace(youngs_modulus=PAPER.youngs_modulus * 1.1))
    new = model.stepper
    assert new is not None and new is not stepper
    assert np.array_equal(new.position, x)
    assert model.chain is not None and model.chain.normal_force[model.chain.centre] == pytest.approx(
        1.1 * Chain.from_scene(PAPER).normal_force[model.chain.centre])
    model.set_mu((0.01, 0.01))  # far below the load: the ends give way in the next step
    model.feed(EPOCH + 510_000_000, V * 0.51, 0.002)
    assert model.stats.mu_changes == 1 and model.contact().count_slipping > 0


def test_set_state_continues_bitwise() -> None:
    chain = Chain.from_scene(PAPER.replace(mu_s=0.15, damping_ratio=0.05))
    a = OnlineStepper(chain, DT)
    for j in range(1, 1900):
        a.step(V * j * DT, V)
    b = OnlineStepper(chain, DT)
    b.set_state(a.position, a.velocity, time=a.time, base_position=a.base_position,
                base_velocity=a.base_velocity, slip_direction=a.slip_direction,
                first_slip_time=a.first_slip_time, friction=a.friction)
    assert np.count_nonzero(a.slip_direction) > 0
    for j in range(1900, 3000):
        a.step(V * j * DT, V)
        b.step(V * j * DT, V)
    assert np.array_equal(a.position, b.position) and np.array_equal(a.velocity, b.velocity)
    assert np.array_equal(a.first_slip_time, b.first_slip_time, equal_nan=True)
    assert a.gross_slip_time == b.gross_slip_time
    with pytest.raises(ValueError, match="slip_direction"):
        b.set_state(a.position, a.velocity, time=0.0, base_position=0.0, base_velocity=0.0,
                    slip_direction=np.full(chain.n, 2))


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="whole number of nanoseconds"):
        OnlineConfig(dt=1.5e-10)
    with pytest.raises(ValueError, match="theta"):
        OnlineConfig(theta=0.2)
    with pytest.raises(ValueError, match="mu"):
        OnlineModel(PAPER, mu=(0.1, 0.2))
