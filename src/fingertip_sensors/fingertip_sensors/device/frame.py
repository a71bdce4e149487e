"""What every frame codec produces and counts, independent of its byte layout."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple


class RawFrame(NamedTuple):
    """One decoded sample in device units (a named tuple: decoders build one per sample, cheaply).

    ``sequence`` is the device's free-running sample counter (modulo ``FrameLayout.counter_modulus``),
    ``counts`` the A/D readings of the measuring channels in order, ``temperature`` the raw
    temperature reading where the device reports one, and ``status`` the device's flag bits
    where its framing carries them (0 otherwise).
    """

    sequence: int
    counts: tuple[int, ...]
    temperature: int | None = None
    status: int = 0


STATUS_OVERLOAD = 0x01
"""Status bit a device sets when its A/D converter clipped on this sample."""

TEMPERATURE_COUNTS = (-(1 << 15), (1 << 15) - 1)
"""Range of a raw temperature reading in every codec: a 16-bit two's complement count. A
calibration's temperature terms are checked over all of it, so no reading can upset them."""


@dataclass(frozen=True, slots=True)
class FrameLayout:
    """The shape of the samples a codec carries; both ends of a link must agree on it."""

    channels: int
    with_temperature: bool = False
    counter_modulus: int = 1 << 16

    def __post_init__(self) -> None:
        if not 1 <= self.channels <= 16:
            raise ValueError(f"channels={self.channels} is outside 1..16")


@dataclass(slots=True)
class CodecStats:
    """Running counts of what a decoder saw on the wire.

    ``checksum_errors``: complete frames whose block check failed. ``malformed``: frames that
    were truncated, too long, badly escaped or carried fields that do not parse. ``resyncs``:
    times the decoder had to hunt for the next frame start after losing framing (each episode
    of discarded bytes counts once). ``bytes_discarded``: bytes that belonged to no good frame.
    """

    frames: int = 0
    checksum_errors: int = 0
    malformed: int = 0
    resyncs: int = 0
    bytes_discarded: int = 0
    _hunting: bool = field(default=False, repr=False)

    def discard(self, n_bytes: int, lost_framing: bool = True) -> None:
        """Count bytes thrown away.

        Bytes of a frame whose bounds were clear (a bad block check) do not lose framing; stray
        bytes between frames do, and one resync lasts until the next good frame.
        """
        if n_bytes <= 0:
            return
        self.bytes_discarded += n_bytes
        if lost_framing and not self._hunting:
            self.resyncs += 1
            self._hunting = True

    def good_frame(self) -> None:
        self.frames += 1
        self._hunting = False
