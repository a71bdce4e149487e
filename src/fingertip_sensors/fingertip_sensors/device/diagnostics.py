"""What a driver's periodic diagnostics report says, from two snapshots of its statistics.

The policy lives here, without ROS, so that it is tested on its own:

* ERROR while the link is not connected, i.e. no valid frame has been decoded since the link was
  last (re)opened (``opened``, ``silent``, ``disconnected``, ``starting``): an open port is not a
  working device, and a mute or babbling one must never read as healthy;
* WARN for a report interval, while connected, that decoded no frame at all, or saw new lost,
  bad, saturated or duplicated samples, or discarded bytes;
* OK ("streaming") otherwise.

The node copies the report into a diagnostic_msgs/DiagnosticStatus.
"""

from __future__ import annotations

import enum
from collections.abc import Collection, Sequence
from dataclasses import dataclass

from fingertip_sensors.device.driver import DriverStats, LinkState, Sample

__all__ = ["DriverReport", "Level", "driver_report"]


class Level(enum.IntEnum):
    """The levels of diagnostic_msgs/DiagnosticStatus, with their values."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class DriverReport:
    level: Level
    message: str
    values: dict[str, str]
    """Key-value pairs in the order they are reported."""


def driver_report(
    stats: DriverStats,
    previous: DriverStats,
    last_sample: Sample | None,
    tare_bias: Sequence[float],
    handling_ns: Collection[int] = (),
) -> DriverReport:
    """The report for the interval from ``previous`` to ``stats``.

    ``last_sample`` is the latest published sample (its saturation and temperature are reported),
    ``handling_ns`` recent read-to-publish delays [ns] (their median and p99 are reported).
    """
    new_lost = stats.lost_samples - previous.lost_samples
    new_bad = (stats.checksum_errors + stats.malformed_frames) - (
        previous.checksum_errors + previous.malformed_frames
    )
    new_saturated = stats.saturated_samples - previous.saturated_samples
    new_duplicates = stats.duplicate_samples - previous.duplicate_samples
    new_samples = stats.samples - previous.samples
    new_discarded = stats.bytes_discarded - previous.bytes_discarded
    new_resyncs = stats.resyncs - previous.resyncs
    discarded = f"{new_discarded} bytes discarded, {new_resyncs} resyncs" if new_discarded else ""
    if stats.state is not LinkState.CONNECTED:
        level = Level.ERROR
        if stats.state is LinkState.OPENED:
            parts = [
                "no valid frame since the link was opened",
                f"{discarded or 'no bytes discarded'} since last report",
            ]
            if stats.last_error:
                parts.append(f"last error: {stats.last_error}")
            message = f"opened: {'; '.join(parts)}"
        else:
            message = f"{stats.state.value}: {stats.last_error or 'the link was not opened yet'}"
    elif new_samples == 0:
        level = Level.WARN
        detail = ", ".join(part for part in (f"{new_bad} bad frames" if new_bad else "", discarded) if part)
        message = "no valid frame since last report" + (f" ({detail})" if detail else "")
    elif new_lost or new_bad or new_saturated or new_duplicates or new_discarded:
        level = Level.WARN
        message = f"{new_lost} lost, {new_bad} bad frames, {new_saturated} saturated samples"
        if new_duplicates:
            message += f", {new_duplicates} duplicates dropped"
        if discarded:
            message += f", {discarded}"
        message += " since last report"
    else:
        level, message = Level.OK, "streaming"
    values = {
        "connection": stats.state.value,
        "rate_hz": f"{stats.rate_since(previous):.1f}",
        "samples": str(stats.samples),
        "lost_samples": str(stats.lost_samples),
        "checksum_errors": str(stats.checksum_errors),
        "malformed_frames": str(stats.malformed_frames),
        "resyncs": str(stats.resyncs),
        "bytes_discarded": str(stats.bytes_discarded),
        "saturated_samples": str(stats.saturated_samples),
        "saturated_now": str(last_sample is not None and last_sample.saturated),
        "connects": str(stats.connects),
        "counter_jumps": str(stats.counter_jumps),
        "duplicate_samples": str(stats.duplicate_samples),
        "tare_bias": ", ".join(f"{b:.6g}" for b in tare_bias),
        "last_error": stats.last_error,
    }
    handling = sorted(handling_ns)
    if handling:
        values["read_to_publish_ms_median"] = f"{handling[len(handling) // 2] / 1e6:.3f}"
        values["read_to_publish_ms_p99"] = f"{handling[int(0.99 * (len(handling) - 1))] / 1e6:.3f}"
    if last_sample is not None and last_sample.temperature_c is not None:
        values["temperature_c"] = f"{last_sample.temperature_c:.2f}"
    return DriverReport(level, message, values)
