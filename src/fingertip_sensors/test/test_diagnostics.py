"""The drivers' diagnostics policy: level, message and values from two statistics snapshots."""

from __future__ import annotations

from dataclasses import replace

from fingertip_sensors.device.diagnostics import Level, driver_report
from fingertip_sensors.device.driver import DriverStats, LinkState, Sample

CONNECTED = DriverStats(LinkState.CONNECTED, taken_at=10.0, samples=1000, connects=1)


def test_a_quiet_interval_is_ok_and_reports_the_rate_since_the_last_report() -> None:
    later = replace(CONNECTED, taken_at=10.5, samples=1500)
    report = driver_report(later, CONNECTED, None, (0.0, 0.0, 0.0))
    assert (report.level, report.message) == (Level.OK, "streaming")
    assert report.values["rate_hz"] == "1000.0"
    assert report.values["samples"] == "1500" and report.values["connection"] == "connected"
    assert report.values["saturated_now"] == "False" and report.values["tare_bias"] == "0, 0, 0"
    assert "temperature_c" not in report.values and "read_to_publish_ms_median" not in report.values


def test_new_lost_bad_or_saturated_samples_warn_with_the_counts_of_the_interval() -> None:
    earlier = replace(CONNECTED, lost_samples=7, checksum_errors=1, saturated_samples=2)
    later = replace(
        earlier, taken_at=11.0, samples=1990, lost_samples=10, checksum_errors=2, malformed_frames=1
    )
    report = driver_report(later, earlier, None, (0.0,))
    assert report.level is Level.WARN
    assert report.message == "3 lost, 2 bad frames, 0 saturated samples since last report"
    assert report.values["lost_samples"] == "10"  # the totals, not the interval's
    saturated = replace(earlier, taken_at=11.0, samples=2000, saturated_samples=3)
    assert driver_report(saturated, earlier, None, (0.0,)).level is Level.WARN


def test_dropped_duplicates_warn_and_are_reported() -> None:
    later = replace(CONNECTED, taken_at=11.0, samples=2000, duplicate_samples=2)
    report = driver_report(later, CONNECTED, None, (0.0,))
    assert report.level is Level.WARN
    assert report.message == (
        "0 lost, 0 bad frames, 0 saturated samples, 2 duplicates dropped since last report")
    assert report.values["duplicate_samples"] == "2"


def test_a_link_that_is_not_connected_is_an_error_with_its_reason() -> None:
    down = replace(CONNECTED, state=LinkState.DISCONNECTED, last_error="cannot open /dev/ttyUSB0")
    report = driver_report(down, CONNECTED, None, (0.0,))
    assert (report.level, report.message) == (Level.ERROR, "disconnected: cannot open /dev/ttyUSB0")
    assert int(Level.ERROR) == 2  # diagnostic_msgs/DiagnosticStatus.ERROR


def test_the_last_sample_and_the_handling_delays_are_reported() -> None:
    sample = Sample(5, 6, 1, (0.1,), 31.257, True)
    report = driver_report(CONNECTED, CONNECTED, sample, (0.5,), [3_000_000, 1_000_000, 2_000_000])
    assert report.values["saturated_now"] == "True" and report.values["temperature_c"] == "31.26"
    assert report.values["read_to_publish_ms_median"] == "2.000"
    assert report.values["read_to_publish_ms_p99"] == "2.000"
    assert report.values["tare_bias"] == "0.5"


def test_a_link_opened_without_a_valid_frame_is_an_error_never_ok() -> None:
    # A mute device after a reopen: the port is open, nothing decodes.
    opened = replace(CONNECTED, state=LinkState.OPENED, last_error="no data from pty /x for 0.51 s")
    report = driver_report(replace(opened, taken_at=11.0), opened, None, (0.0,))
    assert report.level is Level.ERROR and report.values["connection"] == "opened"
    assert report.message == (
        "opened: no valid frame since the link was opened; no bytes discarded since last report; "
        "last error: no data from pty /x for 0.51 s")
    # A babbling one: bytes discarded, resyncs, no frame.
    babbling = replace(opened, taken_at=11.0, bytes_discarded=3056, resyncs=2)
    report = driver_report(babbling, opened, None, (0.0,))
    assert report.level is Level.ERROR
    assert "3056 bytes discarded, 2 resyncs since last report" in report.message
    starting = DriverStats(LinkState.STARTING, taken_at=0.0)
    assert driver_report(starting, starting, None, (0.0,)).level is Level.ERROR


def test_a_connected_interval_without_frames_or_with_discarded_bytes_warns() -> None:
    quiet = replace(CONNECTED, taken_at=10.25)
    report = driver_report(quiet, CONNECTED, None, (0.0,))
    assert (report.level, report.message) == (Level.WARN, "no valid frame since last report")
    assert report.values["rate_hz"] == "0.0"
    babbling = replace(CONNECTED, taken_at=10.25, bytes_discarded=500, resyncs=1, malformed_frames=2)
    report = driver_report(babbling, CONNECTED, None, (0.0,))
    assert report.level is Level.WARN
    assert report.message == "no valid frame since last report (2 bad frames, 500 bytes discarded, 1 resyncs)"
    # Frames came, and so did stray bytes between them.
    mixed = replace(CONNECTED, taken_at=10.5, samples=1400, bytes_discarded=7, resyncs=1)
    report = driver_report(mixed, CONNECTED, None, (0.0,))
    assert report.level is Level.WARN
    assert report.message == (
        "0 lost, 0 bad frames, 0 saturated samples, 7 bytes discarded, 1 resyncs since last report")
