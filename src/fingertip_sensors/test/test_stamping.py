"""Counter-based time stamps and lost-sample counting."""

from __future__ import annotations

import pytest
from fingertip_sensors.device.stamping import CounterStamper

MS = 1_000_000


def test_clock_counts_lost_samples_across_wrap() -> None:
    clock = CounterStamper(1000.0)
    first = clock.stamp(65534, 0)
    assert first.reanchored and first.stamp_ns == 0
    assert clock.stamp(65535, 1 * MS).lost == 0
    gap = clock.stamp(2, 4 * MS)  # 0 and 1 missing, across the wrap
    assert gap.lost == 2
    assert gap.stamp_ns == 4 * MS


def test_clock_stamps_from_the_counter_not_the_arrival() -> None:
    clock = CounterStamper(1000.0)
    clock.stamp(0, 10 * MS)
    # Three samples arrive together, late: their stamps keep the device's spacing.
    stamps = [clock.stamp(i, 15 * MS).stamp_ns for i in (1, 2, 3)]
    # Only the allowed drift creep (1e-3 s/s over 5 ms) moves them.
    assert stamps == pytest.approx([11 * MS, 12 * MS, 13 * MS], abs=10_000)


def test_clock_never_stamps_after_arrival_and_follows_a_slow_device() -> None:
    clock = CounterStamper(1000.0)
    # A device 0.05 % slow: sample n arrives at n * 1.0005 ms.
    for n in range(20000):
        receive = round(n * 1.0005 * MS)
        stamp = clock.stamp(n % 65536, receive)
        assert stamp.stamp_ns <= receive
    assert receive - stamp.stamp_ns < MS // 10


def test_clock_reanchors_on_counter_restart_and_reset() -> None:
    clock = CounterStamper(1000.0)
    clock.stamp(100, 0)
    clock.stamp(101, MS)
    restarted = clock.stamp(0, 2 * MS)  # a rebooted device starts its counter over
    assert restarted.reanchored and restarted.lost == 0
    assert clock.counter_jumps == 1
    impossible = clock.stamp(30000, 3 * MS)  # far more samples than 1 ms can hold
    assert impossible.reanchored
    clock.reset()
    assert clock.stamp(5, 10 * MS).reanchored


def test_clock_receive_time_fallback() -> None:
    clock = CounterStamper(1000.0, use_counter=False)
    clock.stamp(0, 0)
    assert clock.stamp(1, 5 * MS).stamp_ns == 5 * MS


def test_reconnect_counts_the_outage_gap_and_reanchors() -> None:
    clock = CounterStamper(1000.0)
    clock.stamp(100, 0)
    clock.stamp(101, 1 * MS)
    clock.reconnect()
    # 400 ms unplugged, the device kept counting: 102..499 never arrived.
    back = clock.stamp(500, 400 * MS)
    assert (back.lost, back.reanchored, back.stamp_ns) == (398, True, 400 * MS)
    assert clock.stamp(501, 401 * MS).lost == 0
    assert clock.counter_jumps == 0


def test_reconnect_after_a_restart_or_a_long_outage_counts_nothing() -> None:
    clock = CounterStamper(1000.0)
    clock.stamp(30000, 0)
    clock.reconnect()
    # The device restarted (counter near 0 after 100 ms): the gap does not fit the time.
    assert clock.stamp(5, 100 * MS).lost == 0
    clock.reconnect()
    # 40 s away: beyond half a counter period the gap is ambiguous (the counter may have wrapped).
    assert clock.stamp(1005, 40_100 * MS).lost == 0
    assert clock.counter_jumps == 0
    clock.reset()
    assert clock.stamp(9000, 41_000 * MS).lost == 0
