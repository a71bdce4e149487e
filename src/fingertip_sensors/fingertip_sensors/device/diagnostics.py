"""What a driver's periodic diagnostics report says, from two snapshots of its statistics.

The policy lives here, without ROS, so that it is tested on its own: ERROR while the link is not
connected (the reason is the last error), WARN for a report interval that saw new lost, bad or
saturated samples, OK otherwise. The node copies the report into a
diagnostic_msgs/DiagnosticStatus.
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
    if stats.state is not LinkState.CONNECTED:
        level, message = Level.ERROR, f"{stats.state.value}: {stats.last_error}"
    elif new_lost or new_bad or new_saturated:
        level = Level.WARN
        message = (
            f"{new_lost} lost, {new_bad} bad frames, {new_saturated} saturated samples since last report"
        )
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
