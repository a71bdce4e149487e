"""ASCII-hex line protocol with an NMEA-0183 style XOR checksum (MEMS 3-axis tactile chips).

One sample per line, fixed width, upper- or lower-case hex::

    $SSSS,XXXXXX,YYYYYY,ZZZZZZ[,TTTT]*CC\\r\\n

``SSSS``: 16-bit sample counter. Each channel: 24-bit two's complement in 6 hex digits (one per
channel, as many as the layout has). ``TTTT``: 16-bit two's complement temperature, only when the
layout carries one. ``CC``: XOR of every character strictly between ``$`` and ``*``, 2 hex digits.
"""

from __future__ import annotations

import re
from functools import reduce
from operator import xor

from fingertip_sensors.device.frame import TEMPERATURE_COUNTS, CodecStats, FrameLayout, RawFrame

_COUNT_BITS = 24
_COUNT_MIN = -(1 << (_COUNT_BITS - 1))
_COUNT_MAX = (1 << (_COUNT_BITS - 1)) - 1
_TEMP_MIN, _TEMP_MAX = TEMPERATURE_COUNTS
_COUNT_SIGN = 1 << (_COUNT_BITS - 1)
_TEMP_SIGN = 1 << 15
_START = 0x24  # '$'
_END = 0x0A  # '\n'
# RawFrame's generated __new__ is a Python function; the hot path builds the tuple in one C call.
_new_frame = tuple.__new__


def _line_length(layout: FrameLayout) -> int:
    """Characters from '$' through '\\n'."""
    body = 4 + 7 * layout.channels + (5 if layout.with_temperature else 0)
    return 1 + body + 3 + 2


def _checksum(body: bytes) -> int:
    return reduce(xor, body, 0)


def _checksum_fold(body: bytes) -> int:
    """``_checksum`` of at most 32 bytes in a few big-integer steps instead of one call per byte:
    XOR-ing the number with itself shifted by half its width leaves the XOR of the two halves in
    the low half; halving down to 8 bits leaves the XOR of all bytes (the bits above are ignored)."""
    x = int.from_bytes(body, "little")
    x ^= x >> 128
    x ^= x >> 64
    x ^= x >> 32
    x ^= x >> 16
    x ^= x >> 8
    return x & 0xFF


def _line_pattern(layout: FrameLayout) -> re.Pattern[bytes]:
    """The whole line, one group per field in order: counter, channels, [temperature], check."""
    hex_digits = b"[0-9A-Fa-f]"
    pattern = rb"\$(" + hex_digits + rb"{4})" + (rb",(" + hex_digits + rb"{6})") * layout.channels
    if layout.with_temperature:
        pattern += rb",(" + hex_digits + rb"{4})"
    return re.compile(pattern + rb"\*(" + hex_digits + rb"{2})\r\n")


class HexLineEncoder:
    """Formats samples as checksummed ASCII-hex lines."""

    name = "hexline"

    def __init__(self, layout: FrameLayout) -> None:
        self._layout = layout

    def encode(self, frame: RawFrame) -> bytes:
        if len(frame.counts) != self._layout.channels:
            raise ValueError(f"frame has {len(frame.counts)} channels, layout wants {self._layout.channels}")
        fields = [f"{frame.sequence % 65536:04X}"]
        for value in frame.counts:
            if not _COUNT_MIN <= value <= _COUNT_MAX:
                raise ValueError(f"count {value} does not fit int24 ({_COUNT_MIN}..{_COUNT_MAX})")
            fields.append(f"{value & 0xFFFFFF:06X}")
        if self._layout.with_temperature:
            if frame.temperature is None:
                raise ValueError("layout carries a temperature but the frame has none")
            if not _TEMP_MIN <= frame.temperature <= _TEMP_MAX:
                raise ValueError(f"temperature {frame.temperature} does not fit int16")
            fields.append(f"{frame.temperature & 0xFFFF:04X}")
        body = ",".join(fields).encode("ascii")
        return b"$" + body + f"*{_checksum(body):02X}\r\n".encode("ascii")


class HexLineDecoder:
    """Incremental line parser; never raises on any input."""

    name = "hexline"

    def __init__(self, layout: FrameLayout) -> None:
        self._layout = layout
        self._length = _line_length(layout)
        self._pattern = _line_pattern(layout)
        self._line = bytearray()
        self._in_line = False
        self.stats = CodecStats()

    def reset(self) -> None:
        self._line.clear()
        self._in_line = False

    def feed(self, data: bytes) -> list[RawFrame]:
        # The usual read at 1 kHz: exactly one whole good line, between lines; anything else (or a
        # bad line) takes the full parser.
        if not self._in_line and len(data) == self._length:
            frame = self._whole(data, 0)
            if frame is not None:
                return [frame]
        return self._feed(data)

    def _feed(self, data: bytes) -> list[RawFrame]:
        frames: list[RawFrame] = []
        stats = self.stats
        line = self._line
        view = memoryview(data)
        pos = 0
        size = len(data)
        while pos < size:
            if not self._in_line:
                start = data.find(b"$", pos)
                if start < 0:
                    stats.discard(size - pos)
                    break
                stats.discard(start - pos)
                # The usual case: a whole good line lies in the buffer; it is parsed in place (what
                # collecting it byte run by byte run below would conclude, without the copies).
                frame = self._whole(data, start)
                if frame is not None:
                    frames.append(frame)
                    pos = start + self._length
                    continue
                line.clear()
                line.append(_START)
                self._in_line = True
                pos = start + 1
                continue
            # Inside a line: take bytes up to the next newline or the next '$', whichever first.
            end = data.find(b"\n", pos)
            restart = data.find(b"$", pos, end if end >= 0 else size)
            if restart >= 0:
                line.extend(view[pos:restart])
                stats.malformed += 1
                stats.discard(len(line), lost_framing=False)
                self._in_line = False
                pos = restart
                continue
            if end < 0:
                line.extend(view[pos:])
                if len(line) > self._length:
                    stats.malformed += 1
                    stats.discard(len(line))
                    self._in_line = False
                break
            line.extend(view[pos : end + 1])
            pos = end + 1
            self._in_line = False
            frame = self._parse(bytes(line))
            if frame is not None:
                frames.append(frame)
        return frames

    def _whole(self, data: bytes, start: int) -> RawFrame | None:
        """The line starting at ``data[start]`` when it is complete and good; None (nothing
        counted) otherwise, for the collecting path to judge."""
        match = self._pattern.match(data, start)
        if match is None:
            return None
        fields = match.groups()
        body = data[start + 1 : start + self._length - 5]
        if int(fields[-1], 16) != (_checksum_fold(body) if len(body) <= 32 else _checksum(body)):
            return None
        self.stats.good_frame()
        return self._frame(fields)

    def _frame(self, fields: tuple[bytes, ...]) -> RawFrame:
        """The frame of a matched line's groups: counter, channels, [temperature], check."""
        # Two's complement by flipping the sign bit and subtracting its weight (no branch, no call).
        channels = self._layout.channels
        temperature = None
        if self._layout.with_temperature:
            temperature = (int(fields[channels + 1], 16) ^ _TEMP_SIGN) - _TEMP_SIGN
        counts = tuple([(int(v, 16) ^ _COUNT_SIGN) - _COUNT_SIGN for v in fields[1 : channels + 1]])
        return _new_frame(RawFrame, (int(fields[0], 16), counts, temperature, 0))

    def _parse(self, line: bytes) -> RawFrame | None:
        stats = self.stats
        match = self._pattern.fullmatch(line) if len(line) == self._length else None
        if match is None:
            stats.malformed += 1
            stats.discard(len(line), lost_framing=False)
            return None
        fields = match.groups()
        if int(fields[-1], 16) != _checksum(line[1:-5]):
            stats.checksum_errors += 1
            stats.discard(len(line), lost_framing=False)
            return None
        stats.good_frame()
        return self._frame(fields)
