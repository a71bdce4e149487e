"""Counter-based time stamps and lost-sample counting."""

from __future__ import annotations

import pytest
from fingertip_sensors.device.stamping import CounterStamper, Stamp

MS = 1_000_000


def _stamp(clock: CounterStamper, sequence: int, receive_ns: int) -> Stamp:
    stamp = clock.stamp(sequence, receive_ns)
    assert stamp is not None, f"counter {sequence} taken for a duplicate"
    return stamp


def test_clock_counts_lost_samples_across_wrap() -> None:
    clock = CounterStamper(1000.0)
    first = clock.stamp(65534, 0)
    assert first is not None and first.reanchored and first.stamp_ns == 0
    assert _stamp(clock, 65535, 1 * MS).lost == 0
    gap = _stamp(clock, 2, 4 * MS)  # 0 and 1 missing, across the wrap
    assert gap.lost == 2
    assert gap.stamp_ns == 4 * MS


def test_clock_stamps_from_the_counter_not_the_arrival() -> None:
    clock = CounterStamper(1000.0)
    _stamp(clock, 0, 10 * MS)
    # Three samples arrive together, late: their stamps keep the device's spacing.
    stamps = [_stamp(clock, i, 15 * MS).stamp_ns for i in (1, 2, 3)]
    # Only the allowed drift creep (1e-3 s/s over 5 ms) moves them.
    assert stamps == pytest.approx([11 * MS, 12 * MS, 13 * MS], abs=10_000)


def test_clock_never_stamps_after_arrival_and_follows_a_slow_device() -> None:
    clock = CounterStamper(1000.0)
    # A device 0.05 % slow: sample n arrives at n * 1.0005 ms.
    for n in range(20000):
        receive = round(n * 1.0005 * MS)
        stamp = _stamp(clock, n % 65536, receive)
        assert stamp.stamp_ns <= receive
    assert receive - stamp.stamp_ns < MS // 10


def test_clock_reanchors_on_counter_restart_and_reset() -> None:
    clock = CounterStamper(1000.0)
    _stamp(clock, 100, 0)
    _stamp(clock, 101, MS)
    restarted = _stamp(clock, 0, 2 * MS)  # a rebooted device starts its counter over
    assert restarted.reanchored and restarted.lost == 0
    assert clock.counter_jumps == 1
    impossible = _stamp(clock, 30000, 3 * MS)  # far more samples than 1 ms can hold
    assert impossible.reanchored
    clock.reset()
    assert _stamp(clock, 5, 10 * MS).reanchored


def test_clock_receive_time_fallback() -> None:
    clock = CounterStamper(1000.0, use_counter=False)
    _stamp(clock, 0, 0)
    assert _stamp(clock, 1, 5 * MS).stamp_ns == 5 * MS


def test_reconnect_counts_the_outage_gap_and_reanchors() -> None:
    clock = CounterStamper(1000.0)
    _stamp(clock, 100, 0)
    _stamp(clock, 101, 1 * MS)
    clock.reconnect()
    # 400 ms unplugged, the device kept counting: 102..499 never arrived.
    back = _stamp(clock, 500, 400 * MS)
    assert (back.lost, back.reanchored, back.stamp_ns) == (398, True, 400 * MS)
    assert _stamp(clock, 501, 401 * MS).lost == 0
    assert clock.counter_jumps == 0


def test_reconnect_after_a_restart_or_a_long_outage_counts_nothing() -> None:
    clock = CounterStamper(1000.0)
    _stamp(clock, 30000, 0)
    clock.reconnect()
    # The device restarted (counter near 0 after 100 ms): the gap does not fit the time.
    assert _stamp(clock, 5, 100 * MS).lost == 0
    clock.reconnect()
    # 40 s away: beyond half a counter period the gap is ambiguous (the counter may have wrapped).
    assert _stamp(clock, 1005, 40_100 * MS).lost == 0
    assert clock.counter_jumps == 0
    clock.reset()
    assert _stamp(clock, 9000, 41_000 * MS).lost == 0


def test_a_repeated_counter_is_a_duplicate_dropped_without_reanchoring() -> None:
    clock = CounterStamper(1000.0)
    _stamp(clock, 100, 0)
    kept = _stamp(clock, 101, 1 * MS)
    # The same frame again, 0.8 ms later (an adapter repeating it): no second sample.
    assert clock.stamp(101, 1 * MS + 800_000) is None
    after = _stamp(clock, 102, 2 * MS)
    assert (after.lost, after.reanchored, after.stamp_ns) == (0, False, 2 * MS)
    assert kept.stamp_ns == 1 * MS
    assert (clock.duplicates, clock.counter_jumps) == (1, 0)
    # The first sample after a reopen repeating the last one before it: dropped as well, and the
    # next new sample re-anchors and counts the outage gap.
    clock.reconnect()
    assert clock.stamp(102, 100 * MS) is None
    back = _stamp(clock, 150, 148 * MS)
    assert (back.lost, back.reanchored) == (47, True)
    assert (clock.duplicates, clock.counter_jumps) == (2, 0)
