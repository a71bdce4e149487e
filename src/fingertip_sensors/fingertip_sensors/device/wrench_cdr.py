"""geometry_msgs/WrenchStamped serialised in one ``struct.pack``: the bytes rclpy itself would make.

rclpy's typed ``Publisher.publish(msg)`` converts the Python message to C field by field, which is
most of a driver's per-sample cost at 1 kHz; ``publish`` also takes a message already serialised
(as ``ros2 bag play`` does), and this module builds those bytes. The format is the one every ROS 2
rmw puts on the wire, CDR (XCDR1) little-endian, alignment counted from the end of the 4-byte
encapsulation header::

    00 01 00 00                      encapsulation: plain CDR, little-endian
    int32 sec, uint32 nanosec        header.stamp
    uint32 n, n bytes                header.frame_id, UTF-8, NUL-terminated (n counts the NUL)
    0..7 zero bytes                  to the next multiple of 8
    6 x float64                      wrench.force.x/y/z, wrench.torque.x/y/z

The tests check the bytes against ``rclpy.serialization`` both ways.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from operator import itemgetter

from fingertip_sensors.device.calibration import WRENCH_FIELDS

_ENCAPSULATION = b"\x00\x01\x00\x00"
_NS = 1_000_000_000


class WrenchCdr:
    """Serialises stamped wrenches for one ``frame_id``; ``fields`` (names from ``WRENCH_FIELDS``)
    are the axes a sample's values fill, in order; the other axes are NaN (not measured)."""

    def __init__(self, frame_id: str, fields: Sequence[str]) -> None:
        unknown = [f for f in fields if f not in WRENCH_FIELDS]
        if unknown or len(set(fields)) != len(fields):
            raise ValueError(f"fields {list(fields)} must be distinct names from {WRENCH_FIELDS}")
        text = frame_id.encode("utf-8") + b"\x00"
        # The doubles align to 8 counted from after the encapsulation: stamp (8) + length (4) + text.
        padding = -(8 + 4 + len(text)) % 8
        self.frame_id = frame_id
        # Everything between the stamp and the doubles is constant (length, text, padding): one
        # ready-made field. The six axes are picked from (values..., NaN) by one itemgetter, so
        # ``encode`` (once per sample) runs no Python loop.
        self._constant = struct.pack("<I", len(text)) + text + bytes(padding)
        self._pack = struct.Struct(f"<4siI{len(self._constant)}s6d").pack
        self._count = len(fields)
        nan_slot = len(fields)
        self._axes = itemgetter(*(fields.index(f) if f in fields else nan_slot for f in WRENCH_FIELDS))

    def encode(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        """The serialised message: ``stamp_ns`` (ns since the epoch) and the values of ``fields``."""
        if len(values) != self._count:
            raise ValueError(f"{len(values)} values for {self._count} fields")
        sec, nanosec = divmod(stamp_ns, _NS)
        axes = self._axes((*values, math.nan))
        return self._pack(_ENCAPSULATION, sec, nanosec, self._constant, *axes)
