"""The hand-made WrenchStamped bytes are the ones rclpy makes, and rclpy reads them back."""

from __future__ import annotations

import math

import pytest
from fingertip_sensors.device.wrench_cdr import WrenchCdr

serialization = pytest.importorskip("rclpy.serialization")
WrenchStamped = pytest.importorskip("geometry_msgs.msg").WrenchStamped

FIELDS = ("force.x", "force.z", "torque.y")


def _typed(frame_id: str, stamp_ns: int, values: tuple[float, ...]) -> object:
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = frame_id
    axes = dict.fromkeys(("force.x", "force.y", "force.z", "torque.x", "torque.y", "torque.z"), math.nan)
    axes.update(zip(FIELDS, values, strict=True))
    for name, value in axes.items():
        vector, axis = name.split(".")
        setattr(getattr(msg.wrench, vector), axis, value)
    return msg


# Every frame_id length modulo 8 (the padding before the doubles), and a non-ASCII one.
@pytest.mark.parametrize(
    "frame_id", ["", "a", "ab", "abc", "load", "micro", "sensor", "pd3_lin", "load_cell", "µ"]
)
def test_bytes_match_rclpy_and_read_back(frame_id: str) -> None:
    stamp_ns, values = 1_797_000_000_123_456_789, (-0.25, 1.5, 3e-4)
    ours = WrenchCdr(frame_id, FIELDS).encode(stamp_ns, values)
    theirs = serialization.serialize_message(_typed(frame_id, stamp_ns, values))
    assert len(ours) == len(theirs)
    # rclpy leaves its padding bytes undefined; everything else must be identical.
    text_end = 16 + len(frame_id.encode()) + 1
    doubles = len(theirs) - 48
    assert ours[:text_end] == theirs[:text_end]
    assert ours[doubles:] == theirs[doubles:]
    assert set(ours[text_end:doubles]) <= {0}
    back = serialization.deserialize_message(ours, WrenchStamped)
    assert back.header.frame_id == frame_id
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == divmod(stamp_ns, 1_000_000_000)
    assert (back.wrench.force.x, back.wrench.force.z, back.wrench.torque.y) == values
    assert all(math.isnan(v) for v in (back.wrench.force.y, back.wrench.torque.x, back.wrench.torque.z))


def test_other_outputs_fill_their_own_axes() -> None:
    ours = WrenchCdr("f", ("torque.z", "force.y")).encode(0, (1.0, 2.0))
    back = serialization.deserialize_message(ours, WrenchStamped)
    assert (back.wrench.torque.z, back.wrench.force.y) == (1.0, 2.0)
    assert math.isnan(back.wrench.force.x) and math.isnan(back.wrench.torque.y)


def test_bad_fields_and_value_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="distinct names"):
        WrenchCdr("f", ("force.w",))
    with pytest.raises(ValueError, match="2 values for 3 fields"):
        WrenchCdr("f", FIELDS).encode(0, (1.0, 2.0))
