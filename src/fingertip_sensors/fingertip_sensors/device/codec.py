"""Choosing a frame codec by name: the decoders a driver runs and the encoders the emulator runs."""

from __future__ import annotations

from typing import Protocol

from fingertip_sensors.device.csv_codec import CsvDecoder, CsvEncoder
from fingertip_sensors.device.dle_codec import DleDecoder, DleEncoder
from fingertip_sensors.device.frame import CodecStats, FrameLayout, RawFrame
from fingertip_sensors.device.hexline_codec import HexLineDecoder, HexLineEncoder


class Decoder(Protocol):
    """Turns a byte stream into frames; tolerant of any input."""

    name: str
    stats: CodecStats

    def feed(self, data: bytes) -> list[RawFrame]: ...

    def reset(self) -> None: ...


class Encoder(Protocol):
    """Turns frames into the bytes a device would send."""

    name: str

    def encode(self, frame: RawFrame) -> bytes: ...


_DECODERS: dict[str, type[DleDecoder] | type[HexLineDecoder] | type[CsvDecoder]] = {
    "dle": DleDecoder,
    "hexline": HexLineDecoder,
    "csv": CsvDecoder,
}
_ENCODERS: dict[str, type[DleEncoder] | type[HexLineEncoder] | type[CsvEncoder]] = {
    "dle": DleEncoder,
    "hexline": HexLineEncoder,
    "csv": CsvEncoder,
}
CODEC_NAMES: tuple[str, ...] = tuple(_DECODERS)
_COUNT_RANGE = {
    "dle": (-(1 << 15), (1 << 15) - 1),
    "hexline": (-(1 << 23), (1 << 23) - 1),
    "csv": (-(1 << 31), (1 << 31) - 1),
}


def count_range(name: str) -> tuple[int, int]:
    """The smallest and largest channel count codec ``name`` can carry."""
    if name not in _COUNT_RANGE:
        raise ValueError(f"codec {name!r} is unknown; choose one of {', '.join(CODEC_NAMES)}")
    return _COUNT_RANGE[name]


def check_fits(name: str, adc_range: tuple[int, int]) -> None:
    """Refuse a codec too narrow for a calibration's A/D range (its counts would not fit a frame)."""
    low, high = count_range(name)
    if adc_range[0] < low or adc_range[1] > high:
        raise ValueError(
            f"codec {name!r} carries counts {low}..{high}, narrower than the calibration's adc_range "
            f"{list(adc_range)}; choose a wider codec"
        )


def make_decoder(name: str, layout: FrameLayout) -> Decoder:
    """The decoder called ``name`` (one of ``CODEC_NAMES``) for ``layout``."""
    try:
        return _DECODERS[name](layout)
    except KeyError:
        raise ValueError(f"codec {name!r} is unknown; choose one of {', '.join(CODEC_NAMES)}") from None


def make_encoder(name: str, layout: FrameLayout) -> Encoder:
    """The encoder called ``name`` (one of ``CODEC_NAMES``) for ``layout``."""
    try:
        return _ENCODERS[name](layout)
    except KeyError:
        raise ValueError(f"codec {name!r} is unknown; choose one of {', '.join(CODEC_NAMES)}") from None
