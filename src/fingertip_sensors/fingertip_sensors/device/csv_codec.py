"""Plain decimal CSV stream, one sample per line, as A/D bridge boards print a load cell's amplifier.

::

    SEQ,C0,C1,...,Cn-1[,T]\\r\\n

``SEQ``: sample counter 0..65535 in decimal. ``Ci``: signed decimal counts. ``T``: signed decimal
temperature counts (int16) when the layout carries one. ``\\r`` is optional. The format has no check
field: a corrupted digit that still parses cannot be detected (choose ``dle`` or ``hexline`` where
the source can send them). Lines are capped at 128 characters.
"""

from __future__ import annotations

import re

from fingertip_sensors.device.frame import TEMPERATURE_COUNTS, CodecStats, FrameLayout, RawFrame

_MAX_LINE = 128
_COUNT_LIMIT = 1 << 31
_TEMP_MIN, _TEMP_MAX = TEMPERATURE_COUNTS


class CsvEncoder:
    """Formats samples as CSV lines."""

    name = "csv"

    def __init__(self, layout: FrameLayout) -> None:
        self._layout = layout

    def encode(self, frame: RawFrame) -> bytes:
        if len(frame.counts) != self._layout.channels:
            raise ValueError(f"frame has {len(frame.counts)} channels, layout wants {self._layout.channels}")
        values = [frame.sequence % 65536, *frame.counts]
        if self._layout.with_temperature:
            if frame.temperature is None:
                raise ValueError("layout carries a temperature but the frame has none")
            values.append(frame.temperature)
        for value in values[1:]:
            if not -_COUNT_LIMIT <= value < _COUNT_LIMIT:
                raise ValueError(f"count {value} does not fit int32")
        if self._layout.with_temperature and not _TEMP_MIN <= values[-1] <= _TEMP_MAX:
            raise ValueError(f"temperature {values[-1]} does not fit int16 ({_TEMP_MIN}..{_TEMP_MAX})")
        return (",".join(str(v) for v in values) + "\r\n").encode("ascii")


class CsvDecoder:
    """Incremental CSV line parser. The first line after (re)connecting is discarded as it is
    probably the tail of a line already in flight; never raises."""

    name = "csv"

    def __init__(self, layout: FrameLayout) -> None:
        self._layout = layout
        fields = layout.channels + (1 if layout.with_temperature else 0)
        self._pattern = re.compile(rb"(\d{1,5})" + rb"(?:,(-?\d{1,10}))" * fields + rb"\r?\n")
        self._line = bytearray()
        self._synced = False
        self.stats = CodecStats()

    def reset(self) -> None:
        self._line.clear()
        self._synced = False

    def feed(self, data: bytes) -> list[RawFrame]:
        frames: list[RawFrame] = []
        stats = self.stats
        pos = 0
        size = len(data)
        while pos < size:
            end = data.find(b"\n", pos)
            if end < 0:
                self._line.extend(data[pos:])
                if len(self._line) > _MAX_LINE:
                    stats.malformed += self._synced
                    stats.discard(len(self._line))
                    self._line.clear()
                    self._synced = False
                break
            self._line.extend(data[pos : end + 1])
            pos = end + 1
            line = bytes(self._line)
            self._line.clear()
            if not self._synced:
                stats.discard(len(line))
                self._synced = True
                continue
            frame = self._parse(line)
            if frame is not None:
                frames.append(frame)
        return frames

    def _parse(self, line: bytes) -> RawFrame | None:
        stats = self.stats
        match = self._pattern.fullmatch(line)
        values = [int(g) for g in match.groups()] if match else []
        sequence_ok = bool(values) and values[0] < 65536
        if not sequence_ok or any(not -_COUNT_LIMIT <= v < _COUNT_LIMIT for v in values[1:]):
            stats.malformed += 1
            stats.discard(len(line), lost_framing=False)
            return None
        temperature = values[-1] if self._layout.with_temperature else None
        if temperature is not None and not _TEMP_MIN <= temperature <= _TEMP_MAX:
            # Beyond any reading a calibration's temperature terms were checked for.
            stats.malformed += 1
            stats.discard(len(line), lost_framing=False)
            return None
        counts = tuple(values[1 : 1 + self._layout.channels])
        stats.good_frame()
        return RawFrame(values[0], counts, temperature)
