"""The driver benchmark's CPU placement (pinned / unpinned runs); the benchmark itself prints figures."""

from __future__ import annotations

import os

from fingertip_sensors.benchmark.drivers import _cpu_seconds, _placements, _thread_cpu


def test_pinned_puts_the_driver_and_the_rest_on_different_cpus() -> None:
    assert _placements("pinned", {2, 5}) == [({2}, {5})]
    assert _placements("unpinned", {2, 5}) == [(None, {2, 5})]
    assert _placements("both", {0, 1, 2}) == [({0}, {1}), (None, {0, 1, 2})]


def test_one_cpu_runs_unpinned_only() -> None:
    assert _placements("both", {3}) == [(None, {3})]


def test_cpu_time_of_this_process_covers_its_threads() -> None:
    threads = _thread_cpu(os.getpid())
    assert threads and all(t >= 0.0 for t in threads.values())
    assert _cpu_seconds(os.getpid()) >= max(threads.values())
