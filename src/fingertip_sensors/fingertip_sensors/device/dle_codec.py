"""Binary framing with DLE byte stuffing and an XOR block check (Leptrino-style F/T sensors).

Frame on the wire (all multi-byte fields little-endian, two's complement)::

    DLE STX | LEN | CMD | SEQ(2) | STATUS | CH0(2) .. CHn-1(2) | [TEMP(2)] | DLE ETX | BCC

``DLE``=0x10, ``STX``=0x02, ``ETX``=0x03. ``LEN`` counts the bytes from ``LEN`` through the last
data byte before stuffing. ``CMD`` is 0x30 (a streamed sample). Every 0x10 between ``LEN`` and the
last data byte is sent twice. ``BCC`` is the XOR of the unstuffed bytes from ``LEN`` through the
last data byte and of ``ETX``; the ``DLE`` before ``ETX`` (like ``DLE STX`` and the stuffing DLEs)
is not in it, and ``BCC`` itself is not stuffed.

Because ``BCC`` is not stuffed, a ``DLE`` where the ``BCC`` belongs is either a ``BCC`` of 0x10
or the start of the next frame (the frame was cut just before its ``BCC``); the byte after it
decides. A frame whose check is not 0x10 followed by ``DLE STX`` was cut: it is dropped as
malformed and the next frame is read from that ``DLE STX``. A frame whose check is 0x10 is good
either way (its bytes match the check) and the ``DLE`` may still start the next frame.
"""

from __future__ import annotations

import struct
from functools import reduce
from operator import xor

from fingertip_sensors.device.frame import CodecStats, FrameLayout, RawFrame

DLE = 0x10
STX = 0x02
ETX = 0x03
_DLE_BYTE = bytes((DLE,))
CMD_SAMPLE = 0x30
_HEADER = 5  # LEN, CMD, SEQ(2), STATUS
_COUNT_MIN = -(1 << 15)
_COUNT_MAX = (1 << 15) - 1

# Decoder states. _BCC_DLE: a good frame ended with a BCC of 0x10, which may also be the next frame's
# DLE. _CUT: a DLE came where the BCC belongs and the frame does not check against it; an STX next
# says the frame was cut before its BCC, anything else that the DLE was a wrong BCC.
_HUNT, _HUNT_DLE, _BODY, _BODY_DLE, _BCC, _BCC_DLE, _CUT = range(7)

# RawFrame's generated __new__ is a Python function; the hot path builds the tuple in one C call.
_new_frame = tuple.__new__


def _payload_length(layout: FrameLayout) -> int:
    return _HEADER + 2 * (layout.channels + (1 if layout.with_temperature else 0))


class DleEncoder:
    """Builds DLE/STX frames for a layout (used by the emulator and by tests)."""

    name = "dle"

    def __init__(self, layout: FrameLayout) -> None:
        self._layout = layout
        self._length = _payload_length(layout)
        self._fmt = "<BBHB" + "h" * ((self._length - _HEADER) // 2)

    def encode(self, frame: RawFrame) -> bytes:
        values = list(frame.counts)
        if len(values) != self._layout.channels:
            raise ValueError(f"frame has {len(values)} channels, layout wants {self._layout.channels}")
        if self._layout.with_temperature:
            if frame.temperature is None:
                raise ValueError("layout carries a temperature but the frame has none")
            values.append(frame.temperature)
        for value in values:
            if not _COUNT_MIN <= value <= _COUNT_MAX:
                raise ValueError(f"count {value} does not fit int16 ({_COUNT_MIN}..{_COUNT_MAX})")
        payload = struct.pack(
            self._fmt, self._length, CMD_SAMPLE, frame.sequence % 65536, frame.status & 0xFF, *values
        )
        bcc = reduce(xor, payload, ETX)
        stuffed = payload.replace(b"\x10", b"\x10\x10")
        return b"\x10\x02" + stuffed + b"\x10\x03" + bytes((bcc,))


class DleDecoder:
    """Incremental DLE/STX parser: feed it any bytes, get back the good frames; it never raises."""

    name = "dle"

    def __init__(self, layout: FrameLayout) -> None:
        self._layout = layout
        self._length = _payload_length(layout)
        self._struct = struct.Struct("<BBHB" + "h" * ((self._length - _HEADER) // 2))
        self._wire_length = self._length + 5  # a frame without stuffed bytes: DLE STX .. DLE ETX BCC
        self._state = _HUNT
        self._body = bytearray()
        self._body_wire = 0  # bytes of the current frame as sent, for the discard count
        self.stats = CodecStats()

    def reset(self) -> None:
        """Forget a partial frame (after the link was reopened)."""
        self._state = _HUNT
        self._body.clear()
        self._body_wire = 0

    def feed(self, data: bytes) -> list[RawFrame]:
        # The usual read at 1 kHz: exactly one whole frame without stuffed bytes, between frames.
        # Checked here in a few comparisons; anything else (or a bad frame) takes the full parser.
        if (
            self._state == _HUNT
            and len(data) == self._wire_length
            and data[0] == DLE
            and data[1] == STX
            and data[-3] == DLE
            and data[-2] == ETX
            and data.find(_DLE_BYTE, 2, -3) < 0
        ):
            frame = self._whole(data, 2, data[-1])
            if frame is not None:
                if data[-1] == DLE:
                    self._state = _BCC_DLE
                return [frame]
        return self._feed(data)

    def _feed(self, data: bytes) -> list[RawFrame]:
        # A state machine over the bytes, except that the runs it only copies or skips (plain body
        # bytes up to the next DLE, stray bytes before one) are found with bytes.find and moved as
        # one slice: a frame takes a handful of steps instead of one Python iteration per byte.
        frames: list[RawFrame] = []
        stats = self.stats
        body = self._body
        state = self._state
        limit = self._length
        view = memoryview(data)
        pos = 0
        size = len(data)
        while pos < size:
            if state == _BODY:
                end = data.find(_DLE_BYTE, pos)
                if end < 0:
                    end = size
                room = limit - len(body)
                if end - pos > room:
                    # The byte after the room left makes the frame longer than the layout allows.
                    self._body_wire += room + 1
                    stats.malformed += 1
                    stats.discard(self._body_wire + 2)
                    state = _HUNT
                    pos += room + 1
                    continue
                body += view[pos:end]
                self._body_wire += end - pos
                pos = end
                if pos < size:  # stopped at a DLE: an escape, the end, or a new start
                    self._body_wire += 1
                    state = _BODY_DLE
                    pos += 1
                continue
            if state == _HUNT:
                start = data.find(_DLE_BYTE, pos)
                if start < 0:
                    stats.discard(size - pos)
                    break
                stats.discard(start - pos)
                # The usual case: a whole good frame without stuffed bytes lies in the buffer; it is
                # checked and unpacked in place (what the steps below would conclude, in one step).
                end = start + 2 + limit  # where its DLE ETX must be
                if (
                    end + 3 <= size
                    and data[start + 1] == STX
                    and data[end] == DLE
                    and data[end + 1] == ETX
                    and data.find(_DLE_BYTE, start + 2, end) < 0
                ):
                    frame = self._whole(data, start + 2, data[end + 2])
                    if frame is not None:
                        frames.append(frame)
                        pos = end + 3
                        if data[end + 2] == DLE:
                            state = _BCC_DLE
                        continue
                state = _HUNT_DLE
                pos = start + 1
                continue
            byte = data[pos]
            pos += 1
            if state == _BODY_DLE:
                self._body_wire += 1
                if byte == DLE:
                    body.append(DLE)
                    state = _BODY
                    if len(body) > limit:
                        stats.malformed += 1
                        stats.discard(self._body_wire + 2)
                        state = _HUNT
                elif byte == ETX:
                    state = _BCC
                elif byte == STX:
                    # A new frame began inside this one: the old one was cut short.
                    stats.malformed += 1
                    stats.discard(self._body_wire, lost_framing=False)
                    body.clear()
                    self._body_wire = 0
                    state = _BODY
                else:
                    stats.malformed += 1
                    stats.discard(self._body_wire + 2)
                    state = _HUNT
            elif state == _BCC:
                if byte == DLE and not self._checks(DLE):
                    state = _CUT  # the next byte decides: a cut frame or a wrong BCC
                    continue
                frame = self._finish(byte)
                if frame is not None:
                    frames.append(frame)
                state = _BCC_DLE if byte == DLE else _HUNT
            elif state == _BCC_DLE:
                if byte == STX:  # the BCC's 0x10 was also the next frame's DLE
                    body.clear()
                    self._body_wire = 0
                    state = _BODY
                elif byte == DLE:
                    state = _HUNT_DLE
                else:
                    pos -= 1  # a stray byte after a frame: hunt from it
                    state = _HUNT
            elif state == _CUT:
                if byte == STX:
                    # Cut just before its BCC: only this frame is lost, the DLE STX starts the next.
                    stats.malformed += 1
                    stats.discard(self._body_wire + 2, lost_framing=False)
                    body.clear()
                    self._body_wire = 0
                    state = _BODY
                else:
                    self._finish(DLE)  # the DLE was this frame's (wrong) BCC
                    pos -= 1
                    state = _HUNT
            elif byte == STX:  # _HUNT_DLE from here on
                body.clear()
                self._body_wire = 0
                state = _BODY
            elif byte == DLE:
                stats.discard(1)
            else:
                stats.discard(2)
                state = _HUNT
        self._state = state
        return frames

    def _whole(self, data: bytes, first: int, bcc: int) -> RawFrame | None:
        """The frame whose unstuffed payload is ``data[first:first + LEN]``, when it is good;
        None (nothing counted) otherwise, for the byte-wise path to judge."""
        length = self._length
        if data[first] != length or data[first + 1] != CMD_SAMPLE:
            return None
        if reduce(xor, data[first : first + length], ETX) != bcc:
            return None
        fields = self._struct.unpack_from(data, first)
        self.stats.good_frame()
        if self._layout.with_temperature:
            return _new_frame(RawFrame, (fields[2], fields[4:-1], fields[-1], fields[3]))
        return _new_frame(RawFrame, (fields[2], fields[4:], None, fields[3]))

    def _checks(self, bcc: int) -> bool:
        """Whether the frame in the body is well formed and its check is ``bcc`` (nothing counted)."""
        body = self._body
        return (
            len(body) == self._length
            and body[0] == self._length
            and body[1] == CMD_SAMPLE
            and reduce(xor, body, ETX) == bcc
        )

    def _finish(self, bcc: int) -> RawFrame | None:
        body = self._body
        stats = self.stats
        wire = self._body_wire + 3
        check = reduce(xor, body, ETX)
        if len(body) != self._length or body[0] != self._length or body[1] != CMD_SAMPLE:
            stats.malformed += 1
            stats.discard(wire, lost_framing=False)
            return None
        if check != bcc:
            stats.checksum_errors += 1
            stats.discard(wire, lost_framing=False)
            return None
        _, _, sequence, status, *values = self._struct.unpack(body)
        temperature = values.pop() if self._layout.with_temperature else None
        stats.good_frame()
        return RawFrame(sequence, tuple(values), temperature, status)
