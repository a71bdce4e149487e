"""Frame codecs: round trips, every corruption kind, and fuzzing (the parser never raises)."""

from __future__ import annotations

import random

import pytest
from fingertip_sensors.device.codec import CODEC_NAMES, check_fits, make_decoder, make_encoder
from fingertip_sensors.device.dle_codec import DLE, ETX, STX
from fingertip_sensors.device.frame import FrameLayout, RawFrame
from hypothesis import given, settings
from hypothesis import strategies as st

_LIMITS = {"dle": 1 << 15, "hexline": 1 << 23, "csv": 1 << 31}
LAYOUTS = [FrameLayout(3), FrameLayout(3, with_temperature=True), FrameLayout(1), FrameLayout(6)]


def _frames(name: str, layout: FrameLayout, n: int, seed: int = 1) -> list[RawFrame]:
    rng = random.Random(seed)
    limit = _LIMITS[name]
    out = []
    for i in range(n):
        counts = tuple(rng.randrange(-limit, limit) for _ in range(layout.channels))
        # Plant the framing bytes in the data so that stuffing and escapes are exercised.
        if i % 3 == 0:
            counts = (0x1010, *counts[1:])
        temperature = rng.randrange(-(1 << 15), 1 << 15) if layout.with_temperature else None
        out.append(RawFrame(i % 65536, counts, temperature))
    return out


def _stream(name: str, layout: FrameLayout, frames: list[RawFrame]) -> list[bytes]:
    encoder = make_encoder(name, layout)
    return [encoder.encode(f) for f in frames]


def _decode(name: str, layout: FrameLayout, data: bytes) -> list[RawFrame]:
    decoder = make_decoder(name, layout)
    # CSV drops the first line as a possibly cut one; give it a line to drop.
    return decoder.feed((b"\n" if name == "csv" else b"") + data)


@pytest.mark.parametrize("name", CODEC_NAMES)
@pytest.mark.parametrize("layout", LAYOUTS, ids=lambda lay: f"{lay.channels}ch-t{lay.with_temperature:d}")
def test_round_trip(name: str, layout: FrameLayout) -> None:
    frames = _frames(name, layout, 50)
    decoder = make_decoder(name, layout)
    decoded = decoder.feed((b"\n" if name == "csv" else b"") + b"".join(_stream(name, layout, frames)))
    assert decoded == frames
    assert decoder.stats.frames == 50
    assert decoder.stats.checksum_errors == decoder.stats.malformed == 0


@pytest.mark.parametrize("name", CODEC_NAMES)
def test_extreme_counts_round_trip(name: str) -> None:
    layout = FrameLayout(3, with_temperature=True)
    limit = _LIMITS[name]
    frames = [
        RawFrame(65535, (-limit, limit - 1, 0), -(1 << 15)),
        RawFrame(0, (limit - 1, -limit, -1), (1 << 15) - 1),
    ]
    assert _decode(name, layout, b"".join(_stream(name, layout, frames))) == frames


@pytest.mark.parametrize("name", CODEC_NAMES)
def test_encoder_refuses_counts_out_of_range(name: str) -> None:
    encoder = make_encoder(name, FrameLayout(3))
    with pytest.raises(ValueError, match="does not fit"):
        encoder.encode(RawFrame(0, (_LIMITS[name], 0, 0)))
    with pytest.raises(ValueError, match="channels"):
        encoder.encode(RawFrame(0, (0, 0)))


def test_codec_must_fit_the_adc_range() -> None:
    check_fits("dle", (-32768, 32767))
    with pytest.raises(ValueError, match=r"'dle' carries counts -32768\.\.32767"):
        check_fits("dle", (-8388608, 8388607))


def test_unknown_codec_is_named() -> None:
    with pytest.raises(ValueError, match=r"'morse' is unknown; choose one of dle, hexline, csv"):
        make_decoder("morse", FrameLayout(3))


def _middle_index(frame: bytes, name: str) -> int:
    # A byte inside the data (not the start marker or the final check/terminator).
    return {"dle": 5, "hexline": 8, "csv": 2}[name]


@pytest.mark.parametrize("name", ["dle", "hexline"])
def test_flipped_data_byte_is_a_checksum_error_and_only_that_frame_is_lost(name: str) -> None:
    layout = FrameLayout(3)
    frames = _frames(name, layout, 10)
    wire = _stream(name, layout, frames)
    bad = bytearray(wire[4])
    i = _middle_index(wire[4], name)
    # Flip to another valid-looking symbol so the layout still parses and only the check catches it.
    bad[i] = bad[i] ^ 0x01 if name == "dle" else (ord("7") if bad[i] != ord("7") else ord("8"))
    wire[4] = bytes(bad)
    decoder = make_decoder(name, layout)
    decoded = decoder.feed(b"".join(wire))
    assert decoded == frames[:4] + frames[5:]
    assert decoder.stats.checksum_errors == 1
    assert decoder.stats.resyncs == 0


@pytest.mark.parametrize("name", CODEC_NAMES)
def test_dropped_byte_loses_only_that_frame(name: str) -> None:
    layout = FrameLayout(3)
    frames = _frames(name, layout, 10)
    wire = _stream(name, layout, frames)
    # Drop a separator/header byte: detectable in every codec (CSV loses a field).
    cut = wire[4].index(b",") if name == "csv" else {"dle": 2, "hexline": 5}[name]
    wire[4] = wire[4][:cut] + wire[4][cut + 1 :]
    decoder = make_decoder(name, layout)
    decoded = decoder.feed((b"\n" if name == "csv" else b"") + b"".join(wire))
    assert decoded == frames[:4] + frames[5:]
    assert decoder.stats.malformed + decoder.stats.checksum_errors == 1


@pytest.mark.parametrize("name", CODEC_NAMES)
def test_truncated_frame_followed_by_good_ones(name: str) -> None:
    layout = FrameLayout(3, with_temperature=True)
    frames = _frames(name, layout, 6)
    wire = _stream(name, layout, frames)
    wire[2] = wire[2][: len(wire[2]) // 2]  # the device was cut off mid-frame
    decoded = _decode(name, layout, b"".join(wire))
    # CSV cannot tell where the cut frame ends, so the next line is lost with it.
    expected = frames[:2] + frames[4 if name == "csv" else 3 :]
    assert decoded == expected


@pytest.mark.parametrize("name", CODEC_NAMES)
def test_garbage_between_frames_is_counted_as_resync(name: str) -> None:
    layout = FrameLayout(3)
    frames = _frames(name, layout, 4)
    wire = _stream(name, layout, frames)
    garbage = b"\x00\xffnoise\x01" + (b"\n" if name == "csv" else b"")
    decoder = make_decoder(name, layout)
    data = (b"\n" if name == "csv" else b"") + wire[0] + garbage + wire[1] + garbage + b"".join(wire[2:])
    assert decoder.feed(data) == frames
    if name == "csv":
        # No start marker: each garbage line is a malformed line; the one resync is the initial sync.
        assert (decoder.stats.resyncs, decoder.stats.malformed) == (1, 2)
    else:
        assert decoder.stats.resyncs == 2
    assert decoder.stats.bytes_discarded >= 2 * (len(garbage) - 1)


def test_dle_bad_escape_and_overlong_frames_are_malformed() -> None:
    layout = FrameLayout(3)
    frames = _frames("dle", layout, 3)
    wire = _stream("dle", layout, frames)
    bad_escape = bytes([DLE, STX, 11, DLE, 0x55])  # DLE followed by neither DLE, ETX nor STX
    overlong = bytes([DLE, STX]) + bytes(40) + bytes([DLE, ETX, 0])
    decoder = make_decoder("dle", layout)
    assert decoder.feed(wire[0] + bad_escape + wire[1] + overlong + wire[2]) == frames
    assert decoder.stats.malformed == 2


def test_dle_frame_cut_by_a_new_start_is_malformed() -> None:
    layout = FrameLayout(3)
    frames = _frames("dle", layout, 2)
    wire = _stream("dle", layout, frames)
    decoder = make_decoder("dle", layout)
    assert decoder.feed(wire[0][:7] + wire[1]) == frames[1:]
    assert decoder.stats.malformed == 1


def test_hexline_overlong_line_without_newline_is_dropped() -> None:
    layout = FrameLayout(3)
    frames = _frames("hexline", layout, 2)
    wire = _stream("hexline", layout, frames)
    decoder = make_decoder("hexline", layout)
    assert decoder.feed(b"$" + b"0" * 200) == []
    assert decoder.feed(wire[0] + wire[1]) == frames
    assert decoder.stats.malformed == 1


def test_csv_first_partial_line_is_discarded_after_reset() -> None:
    layout = FrameLayout(3)
    frames = _frames("csv", layout, 3)
    wire = _stream("csv", layout, frames)
    decoder = make_decoder("csv", layout)
    assert decoder.feed(wire[0][3:] + wire[1] + wire[2]) == frames[1:]
    decoder.reset()
    assert decoder.feed(wire[0] + wire[1]) == frames[1:2]
    assert decoder.stats.malformed == 0


@pytest.mark.parametrize("name", CODEC_NAMES)
@settings(max_examples=150, deadline=None)
@given(data=st.binary(max_size=400), cuts=st.lists(st.integers(0, 400), max_size=8))
def test_fuzz_never_raises_and_chunking_does_not_matter(name: str, data: bytes, cuts: list[int]) -> None:
    layout = FrameLayout(3, with_temperature=True)
    whole = make_decoder(name, layout)
    expected = whole.feed(data)
    chunked = make_decoder(name, layout)
    got = []
    start = 0
    for cut in sorted(cuts):
        got += chunked.feed(data[start:cut])
        start = max(start, cut)
    got += chunked.feed(data[start:])
    assert got == expected
    assert whole.stats == chunked.stats
    for frame in got:
        assert len(frame.counts) == 3
        assert 0 <= frame.sequence < 65536
        assert all(-_LIMITS[name] <= c < _LIMITS[name] for c in frame.counts)


@pytest.mark.parametrize("name", CODEC_NAMES)
@settings(max_examples=100, deadline=None)
@given(garbage=st.binary(max_size=200), seed=st.integers(0, 1000))
def test_fuzz_good_frames_after_garbage_are_recovered(name: str, garbage: bytes, seed: int) -> None:
    layout = FrameLayout(3)
    frames = _frames(name, layout, 6, seed)
    decoder = make_decoder(name, layout)
    decoded = decoder.feed(garbage + b"".join(_stream(name, layout, frames)))
    # The garbage may swallow the first frame (or, for CSV, the first line); never more.
    assert decoded[-5:] == frames[-5:]


@pytest.mark.parametrize("name", ["dle", "hexline"])
@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 10_000), position=st.integers(0, 1000), mask=st.integers(1, 255))
def test_fuzz_any_single_byte_change_is_caught(name: str, seed: int, position: int, mask: int) -> None:
    layout = FrameLayout(3, with_temperature=True)
    frames = _frames(name, layout, 3, seed)
    wire = _stream(name, layout, frames)
    bad = bytearray(wire[1])
    bad[position % len(bad)] ^= mask
    decoded = make_decoder(name, layout).feed(wire[0] + bytes(bad) + wire[2])
    # XOR checks catch every single-byte change; framing bytes may take the next frame with them.
    assert frames[1] not in decoded
    assert decoded[:1] == frames[:1]


class _ByteByByteDle:
    """The DLE framing rules as a plain per-byte state machine: the reference the decoder (which
    moves runs of plain bytes as slices) must agree with, frame for frame and count for count."""

    def __init__(self, layout: FrameLayout) -> None:
        self.decoder = make_decoder("dle", layout)  # for its _finish (checks and field parsing)
        self.stats = self.decoder.stats
        self.limit = 5 + 2 * (layout.channels + layout.with_temperature)
        self.state = "hunt"
        self.body = self.decoder._body  # type: ignore[attr-defined]
        self.wire = 0

    def feed(self, data: bytes) -> list[RawFrame]:
        frames, stats, body = [], self.stats, self.body
        for byte in data:
            if self.state == "body":
                self.wire += 1
                if byte == DLE:
                    self.state = "body_dle"
                else:
                    body.append(byte)
                    if len(body) > self.limit:
                        stats.malformed += 1
                        stats.discard(self.wire + 2)
                        self.state = "hunt"
            elif self.state == "body_dle":
                self.wire += 1
                if byte == DLE:
                    body.append(DLE)
                    self.state = "body"
                    if len(body) > self.limit:
                        stats.malformed += 1
                        stats.discard(self.wire + 2)
                        self.state = "hunt"
                elif byte == ETX:
                    self.state = "bcc"
                elif byte == STX:
                    stats.malformed += 1
                    stats.discard(self.wire, lost_framing=False)
                    body.clear()
                    self.wire = 0
                    self.state = "body"
                else:
                    stats.malformed += 1
                    stats.discard(self.wire + 2)
                    self.state = "hunt"
            elif self.state == "bcc":
                self.decoder._body_wire = self.wire  # type: ignore[attr-defined]
                if byte == DLE and not self.decoder._checks(DLE):  # type: ignore[attr-defined]
                    self.state = "cut"
                    continue
                frame = self.decoder._finish(byte)  # type: ignore[attr-defined]
                if frame is not None:
                    frames.append(frame)
                self.state = "bcc_dle" if byte == DLE else "hunt"
            elif self.state == "cut":
                if byte == STX:
                    stats.malformed += 1
                    stats.discard(self.wire + 2, lost_framing=False)
                    body.clear()
                    self.wire = 0
                    self.state = "body"
                else:
                    self.decoder._finish(DLE)  # type: ignore[attr-defined]
                    self.state = "hunt"
                    frames += self.feed(bytes((byte,)))
            elif self.state == "bcc_dle":
                if byte == STX:
                    body.clear()
                    self.wire = 0
                    self.state = "body"
                elif byte == DLE:
                    self.state = "hunt_dle"
                else:
                    self.state = "hunt"
                    frames += self.feed(bytes((byte,)))
            elif self.state == "hunt":
                if byte == DLE:
                    self.state = "hunt_dle"
                else:
                    stats.discard(1)
            elif byte == STX:
                body.clear()
                self.wire = 0
                self.state = "body"
            elif byte == DLE:
                stats.discard(1)
            else:
                stats.discard(2)
                self.state = "hunt"
        return frames


def _frame_with_bcc(layout: FrameLayout, bcc: int, start: int = 0) -> RawFrame:
    """The first frame from counter ``start`` on whose block check byte is ``bcc``."""
    encoder = make_encoder("dle", layout)
    for sequence in range(start, start + 65536):
        frame = RawFrame(sequence % 65536, (1000, -2000, 3000), None)
        if encoder.encode(frame)[-1] == bcc:
            return frame
    raise AssertionError(f"no frame with a BCC of {bcc:#x}")


def test_dle_frames_cut_just_before_their_bcc_lose_only_themselves() -> None:
    layout = FrameLayout(3)
    frames = _frames("dle", layout, 400, seed=7)
    wire = _stream("dle", layout, frames)
    # 20 frames whose check is not 0x10 (a check of 0x10 is the case below), cut just before it.
    cut = [i for i in range(3, 400, 17) if wire[i][-1] != DLE][:20]
    assert len(cut) == 20
    data = b"".join(w[:-1] if i in cut else w for i, w in enumerate(wire))
    for chunk in (len(data), 1, 7):  # whole, byte by byte, odd reads
        decoder = make_decoder("dle", layout)
        got = [f for at in range(0, len(data), chunk) for f in decoder.feed(data[at : at + chunk])]
        assert got == [f for i, f in enumerate(frames) if i not in cut]
        assert (decoder.stats.malformed, decoder.stats.checksum_errors, decoder.stats.resyncs) == (20, 0, 0)
        assert decoder.stats.bytes_discarded == sum(len(wire[i]) - 1 for i in cut)


def test_dle_a_bcc_of_0x10_is_not_taken_for_the_next_frame_start() -> None:
    layout = FrameLayout(3)
    encoder = make_encoder("dle", layout)
    special = _frame_with_bcc(layout, DLE)
    after = RawFrame((special.sequence + 1) % 65536, (5, 6, 7), None)
    good = encoder.encode(special) + encoder.encode(after)
    stray = encoder.encode(special) + b"z" + encoder.encode(after)
    for data, discarded in ((good, 0), (stray, 1)):
        for chunk in (len(data), 1):
            decoder = make_decoder("dle", layout)
            got = [f for at in range(0, len(data), chunk) for f in decoder.feed(data[at : at + chunk])]
            assert got == [special, after]
            assert (decoder.stats.bytes_discarded, decoder.stats.resyncs) == (discarded, discarded)
    # Cut before a BCC that would have been 0x10: its bytes check against the next frame's DLE,
    # so it cannot be told from a good frame; both are kept.
    assert make_decoder("dle", layout).feed(encoder.encode(special)[:-1] + encoder.encode(after)) == [
        special, after]
    # A BCC damaged into 0x10 just before the next frame: a checksum error, the next frame kept.
    damaged = encoder.encode(_frame_with_bcc(layout, 0x55))[:-1] + bytes((DLE,)) + encoder.encode(after)
    decoder = make_decoder("dle", layout)
    assert decoder.feed(damaged) == [after]
    assert (decoder.stats.checksum_errors, decoder.stats.malformed, decoder.stats.resyncs) == (1, 0, 0)


# Streams rich in framing bytes: good frames, cut frames, DLE/STX/ETX runs and random bytes.
_dle_pieces = st.one_of(
    st.integers(0, 30).map(lambda i: ("frame", i)),
    st.integers(0, 30).map(lambda i: ("cut", i)),
    st.integers(0, 30).map(lambda i: ("no_bcc", i)),
    st.lists(st.sampled_from([DLE, STX, ETX, 0x00, 11, 0x30]), max_size=6).map(lambda b: ("raw", bytes(b))),
    st.binary(max_size=20).map(lambda b: ("raw", b)),
)


@settings(max_examples=300, deadline=None)
@given(pieces=st.lists(_dle_pieces, max_size=25), cuts=st.lists(st.integers(0, 600), max_size=6))
def test_dle_decoder_agrees_with_the_byte_by_byte_rules(
    pieces: list[tuple[str, object]], cuts: list[int]
) -> None:
    layout = FrameLayout(3)
    wire = _stream("dle", layout, _frames("dle", layout, 31, seed=5))
    wire[30] = make_encoder("dle", layout).encode(_frame_with_bcc(layout, DLE))
    data = b""
    for kind, value in pieces:
        if kind == "raw":
            data += value  # type: ignore[operator]
        else:
            frame = wire[value]  # type: ignore[index]
            data += {"frame": frame, "cut": frame[: len(frame) // 2], "no_bcc": frame[:-1]}[kind]
    reference = _ByteByByteDle(layout)
    expected = reference.feed(data)
    decoder = make_decoder("dle", layout)
    got: list[RawFrame] = []
    start = 0
    for cut in sorted(cuts):
        got += decoder.feed(data[start:cut])
        start = max(start, cut)
    got += decoder.feed(data[start:])
    assert got == expected
    assert decoder.stats == reference.stats


def _lower_case_line(body: bytes) -> bytes:
    body = body.lower()
    check = 0
    for byte in body:
        check ^= byte
    return b"$" + body + b"*%02x\r\n" % check


@pytest.mark.parametrize(
    ("change", "kind"),
    [
        (lambda line: _lower_case_line(line[1:-5]), "good"),
        (lambda line: line[:6] + b"G" + line[7:], "malformed"),  # not a hex digit
        (lambda line: line[:5] + line[6:11] + b"," + line[11:], "malformed"),  # a comma moved
        (lambda line: line[:-5] + b"#" + line[-4:], "malformed"),  # no '*' before the check
        (lambda line: line[:-2] + b"\n\n", "malformed"),  # no '\r'
        (lambda line: line[:-4] + (b"00" if line[-4:-2] != b"00" else b"01") + line[-2:], "checksum"),
    ],
)
def test_hexline_classifies_each_kind_of_bad_line(change: object, kind: str) -> None:
    layout = FrameLayout(3, with_temperature=True)
    frame = RawFrame(0x1234, (-1, 0x7FFFFF, -(1 << 23)), -5)
    line = make_encoder("hexline", layout).encode(frame)
    decoder = make_decoder("hexline", layout)
    decoded = decoder.feed(change(line))  # type: ignore[operator]
    stats = decoder.stats
    assert decoded == ([frame] if kind == "good" else [])
    assert (stats.malformed, stats.checksum_errors) == {
        "good": (0, 0),
        "malformed": (1, 0),
        "checksum": (0, 1),
    }[kind]


def _stats_tuple(decoder: object) -> tuple[int, int, int, int, int]:
    s = decoder.stats  # type: ignore[attr-defined]
    return (s.frames, s.checksum_errors, s.malformed, s.resyncs, s.bytes_discarded)


@pytest.mark.parametrize("name", ["dle", "hexline"])
@pytest.mark.parametrize("layout", LAYOUTS)
def test_whole_frames_in_one_buffer_decode_as_byte_by_byte(name: str, layout: FrameLayout) -> None:
    """Whole good frames in a read buffer are parsed in place (the fast path); a stuffed, cut or
    damaged frame falls back to the byte-run path. Both must give the same frames and counts."""
    frames = _frames(name, layout, 12, seed=3)
    wire = _stream(name, layout, frames)
    bad = bytearray(wire[4])
    bad[-3] ^= 0x01  # a data byte (dle) or a check digit (hexline): a checksum error
    data = b"junk" + wire[0] + wire[1] + wire[2][:5] + wire[3] + bytes(bad) + b"".join(wire[5:])
    whole = make_decoder(name, layout)
    byte_wise = make_decoder(name, layout)
    got_whole = whole.feed(data)
    got_bytes = [f for i in range(len(data)) for f in byte_wise.feed(data[i : i + 1])]
    assert got_whole == got_bytes
    assert _stats_tuple(whole) == _stats_tuple(byte_wise)
    assert frames[0] in got_whole and frames[4] not in got_whole
    assert whole.stats.frames >= 9  # every intact frame after the junk
