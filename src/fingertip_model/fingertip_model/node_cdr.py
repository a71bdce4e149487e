"""The model node's per-sample messages as CDR bytes, built and read in one ``struct`` call each.

rclpy's typed ``publish(msg)`` converts a Python message field by field; at one message per model
sample that was the largest cost of the node (a ContactSummary took ~40 us to publish typed on the
project's machine). ``Publisher.publish`` also takes serialised bytes, which these build. CDR
(XCDR1) little-endian, alignment counted from the end of the 4-byte encapsulation header:

fingertip_msgs/ContactSummary::

    int32 sec, uint32 nanosec, uint32 n, frame_id (n bytes with the NUL), pad to 8
    float64 total_friction, total_normal_force, friction_moment, stick_ratio
    uint32 count_stuck, count_slipping, uint8 centre_state, pad to 8
    float64 centre_shear, centre_normal, bool gross_slip, pad to 8, float64 time_to_gross_slip

fingertip_msgs/ChainState::

    the header, pad to 8, float64 base_position, base_velocity
    then per sequence: pad to 4, uint32 n, pad to the element's size (also when n = 0), the elements
    int32[] index, float64[] rest_position, position, velocity, friction, normal_force,
    uint8[] state, float64[] first_slip_time

geometry_msgs/WrenchStamped: the header, pad to 8, six float64 (force x y z, torque x y z).
geometry_msgs/PointStamped: the header, pad to 8, three float64 (x y z).

The inputs are read the same way: taken raw, a stage or load-cell sample costs a ``struct`` call
instead of building a Python message. Messages in another encapsulation than plain little-endian
CDR are left to rclpy (None).

struct and numpy; the tests check the bytes against ``rclpy.serialization`` both ways.
"""

from __future__ import annotations

import struct

import numpy as np
import numpy.typing as npt

__all__ = ["ChainCdr", "ContactCdr", "WrenchCdr", "read_point_stamped", "read_wrench_stamped"]

_ENCAPSULATION = b"\x00\x01\x00\x00"
_NS = 1_000_000_000


def _frame(frame_id: str) -> bytes:
    """Length, text with its NUL, and the padding that brings the next float64 to a multiple of 8."""
    text = frame_id.encode("utf-8") + b"\x00"
    return struct.pack("<I", len(text)) + text + bytes(-(8 + 4 + len(text)) % 8)


class ContactCdr:
    """Serialised fingertip_msgs/ContactSummary for one frame_id."""

    def __init__(self, frame_id: str) -> None:
        self._frame = _frame(frame_id)
        self._pack = struct.Struct(f"<4siI{len(self._frame)}s4dIIB7x2d?7xd").pack

    def encode(self, stamp_ns: int, total_friction: float, total_normal_force: float,  # noqa: PLR0917
               friction_moment: float, stick_ratio: float, count_stuck: int, count_slipping: int,
               centre_state: int, centre_shear: float, centre_normal: float, gross_slip: bool,
               time_to_gross_slip: float) -> bytes:
        sec, nanosec = divmod(stamp_ns, _NS)
        return self._pack(_ENCAPSULATION, sec, nanosec, self._frame, total_friction, total_normal_force,
                          friction_moment, stick_ratio, count_stuck, count_slipping, centre_state,
                          centre_shear, centre_normal, gross_slip, time_to_gross_slip)


class ChainCdr:
    """Serialised fingertip_msgs/ChainState for one frame_id.

    The message's layout depends only on the number of ends, so it is laid out once per n: a
    buffer with the lengths and paddings in place and a numpy view of it per array, into which
    ``encode`` copies the values (one copy per array instead of a conversion, a copy and a join
    of the pieces)."""

    _FIELDS = (("index", "<i4"), ("rest_position", "<f8"), ("position", "<f8"), ("velocity", "<f8"),
               ("friction", "<f8"), ("normal_force", "<f8"), ("state", "u1"), ("first_slip_time", "<f8"))

    def __init__(self, frame_id: str) -> None:
        self._frame = _frame(frame_id)
        self._head = struct.Struct(f"<4siI{len(self._frame)}s2d")
        self._n = -1
        self._buffer = bytearray()
        self._views: list[npt.NDArray[np.generic]] = []

    def _layout(self, n: int) -> None:
        """The buffer and views for n ends: per sequence, pad to 4, uint32 n, pad to the element's
        size (also when n = 0, as Fast CDR writes it), the elements."""
        offset = self._head.size - 4  # CDR alignment counts from the end of the encapsulation
        places = []
        for _, dtype in self._FIELDS:
            size = np.dtype(dtype).itemsize
            offset += -offset % 4
            length_at = offset
            offset += 4
            offset += -offset % size
            places.append((length_at, offset, dtype))
            offset += size * n
        buffer = bytearray(offset + 4)
        views: list[npt.NDArray[np.generic]] = []
        for length_at, start, dtype in places:
            struct.pack_into("<I", buffer, length_at + 4, n)
            views.append(np.frombuffer(buffer, dtype=dtype, count=n, offset=start + 4))
        self._n, self._buffer, self._views = n, buffer, views

    def encode(self, stamp_ns: int, base_position: float, base_velocity: float,  # noqa: PLR0917
               index: npt.ArrayLike, rest_position: npt.ArrayLike, position: npt.ArrayLike,
               velocity: npt.ArrayLike, friction: npt.ArrayLike, normal_force: npt.ArrayLike,
               state: npt.ArrayLike, first_slip_time: npt.ArrayLike) -> bytes:
        values = (index, rest_position, position, velocity, friction, normal_force, state, first_slip_time)
        n = len(index)  # type: ignore[arg-type]  # ArrayLike: the 1-D arrays or sequences given
        if any(len(array) != n for array in values):  # type: ignore[arg-type]
            raise ValueError(f"ChainState arrays: got shapes {[np.shape(a) for a in values]}; "
                             "allowed: one value per end in each")
        if n != self._n:
            self._layout(n)
        sec, nanosec = divmod(stamp_ns, _NS)
        self._head.pack_into(self._buffer, 0, _ENCAPSULATION, sec, nanosec, self._frame, base_position,
                             base_velocity)
        for view, array in zip(self._views, values, strict=True):
            view[...] = array  # numpy's casting: int64 -> int32, bool -> uint8, as before
        return bytes(self._buffer)


class WrenchCdr:
    """Serialised geometry_msgs/WrenchStamped for one frame_id (all six axes given)."""

    def __init__(self, frame_id: str) -> None:
        self._frame = _frame(frame_id)
        self._pack = struct.Struct(f"<4siI{len(self._frame)}s6d").pack

    def encode(self, stamp_ns: int, force: tuple[float, float, float], torque: tuple[float, float, float],
               ) -> bytes:
        sec, nanosec = divmod(stamp_ns, _NS)
        return self._pack(_ENCAPSULATION, sec, nanosec, self._frame, *force, *torque)


_HEAD = struct.Struct("<xBxxiII")  # encapsulation (its second byte: 1 = CDR little-endian), stamp, length
_POINT = struct.Struct("<3d")
_WRENCH = struct.Struct("<6d")


def _body(data: bytes) -> tuple[int, int] | None:
    """(stamp [ns], offset of the first float64), or None for another encapsulation."""
    kind, sec, nanosec, length = _HEAD.unpack_from(data)
    if data[0] != 0 or kind != 1:
        return None
    end = 16 + length  # encapsulation 4, stamp 8, length 4, then the text
    return sec * _NS + nanosec, end + (-(end - 4) % 8)


def read_point_stamped(data: bytes) -> tuple[int, float, float, float] | None:
    """(stamp [ns], x, y, z) of serialised geometry_msgs/PointStamped; None: not plain LE CDR."""
    head = _body(data)
    if head is None:
        return None
    x, y, z = _POINT.unpack_from(data, head[1])
    return head[0], x, y, z


def read_wrench_stamped(data: bytes) -> tuple[int, tuple[float, ...]] | None:
    """(stamp [ns], (force x y z, torque x y z)) of serialised geometry_msgs/WrenchStamped."""
    head = _body(data)
    if head is None:
        return None
    return head[0], _WRENCH.unpack_from(data, head[1])
