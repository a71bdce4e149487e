"""The driver core against the emulator over a real pseudo-terminal, through pyserial (no ROS)."""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from _polling import wait_for
from fingertip_sensors.device.calibration import Calibration, load_calibration
from fingertip_sensors.device.codec import make_decoder, make_encoder
from fingertip_sensors.device.driver import LinkState, Sample, SensorDriver
from fingertip_sensors.device.transport import SerialTransport, TransportError
from fingertip_sensors.emulation.emulator import Emulator, Faults, PtyLink, SentFrame
from fingertip_sensors.emulation.sources import StickSlipWaveform

CONFIG = Path(__file__).resolve().parents[1] / "config"
SENSORS = {"pd3": "dle", "micro_sensor": "hexline"}


class Rig:
    def __init__(
        self, tmp: Path, sensor: str, codec: str, faults: Faults | None = None, silence_timeout_s: float = 2.0
    ) -> None:
        self.calibration: Calibration = load_calibration(CONFIG / f"{sensor}.yaml")
        self.link = PtyLink(tmp / f"{sensor}-{codec}")
        self.link.plug()
        layout = self.calibration.layout
        source = StickSlipWaveform(centre=sensor == "micro_sensor")
        self.emulator = Emulator(
            self.link,
            make_encoder(codec, layout),
            self.calibration,
            source,
            rate_hz=1000.0,
            faults=faults,
            celsius=31.0 if layout.with_temperature else None,
            start_sequence=65500,  # cross the counter wrap early
            log_size=100_000,
        )
        self.samples: list[Sample] = []
        self.states: list[LinkState] = []
        self._lock = threading.Lock()
        self.driver = SensorDriver(
            SerialTransport(str(self.link.link_path), 921600, 0.02),
            make_decoder(codec, layout),
            self.calibration,
            time.time_ns,
            self._on_sample,
            rate_hz=1000.0,
            # Long by default: a busy host that starves the reader for a moment must not make a
            # test about values or counters reopen the port under it; the silence test sets it short.
            silence_timeout_s=silence_timeout_s,
            backoff_initial_s=0.02,
            backoff_max_s=0.1,
            on_state=lambda state, _reason: self.states.append(state),
        )
        self.driver.start()
        wait_for(lambda: self.driver.stats().state is LinkState.OPENED, "the driver to open the pty")
        self.prime()
        assert self.driver.stats().state is LinkState.CONNECTED

    def prime(self) -> None:
        """Send frames until one comes through: a decoder may drop the first (CSV drops a line)."""
        before = len(self.samples)
        for _ in range(50):
            self.emulator.emit()
            time.sleep(0.005)
            if len(self.samples) > before:
                return
        raise AssertionError("no frame came through the link")

    def _on_sample(self, sample: Sample) -> None:
        with self._lock:
            self.samples.append(sample)

    def send(self, n: int) -> list[SentFrame]:
        before = len(self.samples)
        sent = []
        for _ in range(n):
            sent.append(self.emulator.emit())
            time.sleep(0.001)  # no faster than the nominal 1 kHz the clock assumes
        good = sum(1 for s in sent if s.delivered and not s.damaged)
        wait_for(lambda: len(self.samples) >= before + good, f"{good} samples")
        return sent

    def close(self) -> None:
        self.driver.stop()
        self.link.unplug()


@pytest.fixture
def rig_factory(tmp_path: Path) -> Iterator[Callable[..., Rig]]:
    rigs: list[Rig] = []

    def make(sensor: str, codec: str, faults: Faults | None = None, silence_timeout_s: float = 2.0) -> Rig:
        rigs.append(Rig(tmp_path, sensor, codec, faults, silence_timeout_s))
        return rigs[-1]

    yield make
    for rig in rigs:
        rig.close()


@pytest.mark.parametrize(("sensor", "codec"), [*SENSORS.items(), ("pd3", "csv"), ("micro_sensor", "csv")])
def test_values_match_what_the_emulator_sent(
    rig_factory: Callable[..., Rig], sensor: str, codec: str
) -> None:
    rig = rig_factory(sensor, codec)
    # The first frames may arrive before the driver has flushed the port: send, then compare a tail.
    rig.send(20)
    start = len(rig.samples)
    sent = rig.send(300)
    got = rig.samples[start:]
    # A frame the pty refused (its buffer full while this busy host starved the reader) never
    # reached the driver: it must show up as lost, and nothing else may.
    delivered = [f for f in sent if f.delivered]
    assert [s.sequence for s in got] == [f.sequence for f in delivered]
    for sample, frame in zip(got, delivered, strict=True):
        assert sample.values == pytest.approx(frame.values, rel=1e-12, abs=1e-15)
    stats = rig.driver.stats()
    assert stats.lost_samples == len(sent) - len(delivered)
    assert stats.checksum_errors == 0
    stamps = [s.stamp_ns for s in got]
    assert stamps == sorted(stamps)
    assert all(s.stamp_ns <= s.receive_ns for s in got)
    if rig.calibration.temperature is not None:
        assert got[0].temperature_c == pytest.approx(31.0, abs=0.01)


@pytest.mark.parametrize(("sensor", "codec"), SENSORS.items())
def test_corrupted_frames_are_the_only_ones_lost(
    rig_factory: Callable[..., Rig], sensor: str, codec: str
) -> None:
    rig = rig_factory(sensor, codec, Faults(corrupt_probability=0.05, seed=7))
    rig.send(5)
    base = rig.driver.stats()
    sent = rig.send(600)
    stats = rig.driver.stats()
    damaged = sum(s.damaged for s in sent)
    assert damaged > 10
    # A damaged last frame is only counted as lost once a later frame arrives.
    rig.emulator.faults = Faults()
    rig.send(1)
    stats = rig.driver.stats()
    assert stats.lost_samples - base.lost_samples == damaged
    assert (
        stats.checksum_errors + stats.malformed_frames - base.checksum_errors - base.malformed_frames
        >= damaged
    )


def test_dropped_bytes_and_noise_are_survived(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory("pd3", "dle", Faults(drop_byte_probability=0.05, noise_counts=3.0, seed=3))
    rig.send(5)
    start = len(rig.samples)
    sent = rig.send(400)
    good = {f.sequence: f.values for f in sent if not f.damaged}
    got = rig.samples[start:]
    assert [s.sequence for s in got] == list(good)
    for sample in got:
        assert sample.values == pytest.approx(good[sample.sequence], abs=1e-12)


def test_unplug_and_replug_recovers_and_reanchors(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory("micro_sensor", "hexline")
    rig.send(50)
    last_before = rig.samples[-1].sequence
    rig.link.unplug()
    wait_for(lambda: LinkState.DISCONNECTED in rig.states, "the driver to see the unplug")
    unplugged = sum(not rig.emulator.emit().delivered for _ in range(30))  # the device keeps counting
    rig.link.plug()
    wait_for(lambda: rig.states[-1] is LinkState.OPENED, "the driver to reopen the port")
    before_prime = len(rig.samples)
    rig.prime()
    first_after = rig.samples[-1].sequence
    # Re-anchored: the first sample after the reopen is stamped with its arrival, not with the
    # counter time carried on from before the outage.
    reopened = rig.samples[before_prime]
    assert reopened.stamp_ns == reopened.receive_ns
    assert reopened.stamp_ns > rig.samples[before_prime - 1].stamp_ns
    start = len(rig.samples)
    sent = rig.send(100)
    assert [s.sequence for s in rig.samples[start:]] == [f.sequence for f in sent]
    stats = rig.driver.stats()
    assert stats.state is LinkState.CONNECTED
    assert "pty" in stats.last_error or "serial" in stats.last_error
    # Frames sent while unplugged (and any the reopened port flushed) show as the counter gap
    # across the outage: exactly those are lost, and time is re-anchored.
    assert unplugged == 30
    assert stats.lost_samples == (first_after - last_before) % 65536 - 1 >= 30


def test_silent_device_is_reported_then_resumes(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory("pd3", "dle", silence_timeout_s=0.2)
    rig.send(20)
    wait_for(lambda: rig.driver.stats().state is LinkState.SILENT, "the silence to be reported")
    assert "no data" in rig.driver.stats().last_error
    wait_for(lambda: rig.driver.stats().state is LinkState.OPENED, "the driver to reopen")
    rig.prime()
    before = len(rig.samples)
    rig.send(30)
    assert len(rig.samples) >= before + 30


def test_a_mute_or_babbling_device_is_never_connected(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory("pd3", "dle", silence_timeout_s=0.2)
    rig.states.clear()
    seen: set[LinkState] = set()

    def watch(seconds: float, write: Callable[[], object]) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            write()
            seen.add(rig.driver.stats().state)
            time.sleep(0.002)

    # Mute: the port reopens after each silence, and opening it is not connecting.
    wait_for(lambda: LinkState.SILENT in rig.states, "the silence to be reported")
    connects = rig.driver.stats().connects
    watch(0.8, lambda: None)
    # Babbling: bytes, but no valid frame (a wrong baud rate or codec looks like this).
    noise = random.Random(4)
    babble = lambda: rig.link.write(bytes(noise.randrange(256) for _ in range(16)).replace(b"\x10", b"\x11"))  # noqa: E731
    watch(0.8, babble)
    assert seen <= {LinkState.OPENED, LinkState.SILENT}, seen
    assert LinkState.OPENED in seen and LinkState.CONNECTED not in rig.states
    stats = rig.driver.stats()
    assert stats.connects == connects and stats.bytes_discarded > 0 and stats.resyncs > 0
    assert "no valid frame" in stats.last_error
    # The first valid frame connects.
    wait_for(lambda: rig.driver.stats().state is LinkState.OPENED, "the driver to reopen")
    rig.prime()
    assert rig.driver.stats().state is LinkState.CONNECTED
    assert rig.driver.stats().connects == connects + 1


def test_a_repeated_frame_is_published_once(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory("pd3", "dle")
    rig.send(5)
    before = rig.driver.stats()
    start = len(rig.samples)
    sequences = []
    for i in range(40):
        data, sent = rig.emulator.frame_bytes()
        sequences.append(sent.sequence)
        assert rig.link.write(data)
        time.sleep(0.001)
        if i % 10 == 3:  # the same frame again, under a millisecond later
            assert rig.link.write(data)
            time.sleep(0.0008)
    wait_for(lambda: len(rig.samples) >= start + 40, "40 samples")
    time.sleep(0.05)
    got = rig.samples[start:]
    assert [s.sequence for s in got] == sequences
    stats = rig.driver.stats()
    assert stats.duplicate_samples - before.duplicate_samples == 4
    assert stats.counter_jumps == before.counter_jumps and stats.lost_samples == before.lost_samples
    stamps = [s.stamp_ns for s in got]
    assert stamps == sorted(stamps)


def test_tare_through_the_driver(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory("pd3", "dle")
    rig.emulator._source = lambda t: (1.0, 2.0, 0.05)
    rig.send(5)
    rig.driver.tare.start(20)
    rig.send(25)
    assert rig.driver.tare.wait(1.0)
    assert rig.driver.tare.bias == pytest.approx((1.0, 2.0, 0.05), abs=1e-3)
    rig.send(5)
    assert rig.samples[-1].values == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    rig.driver.tare.reset()
    rig.send(5)
    assert rig.samples[-1].values == pytest.approx((1.0, 2.0, 0.05), abs=1e-3)


def test_saturation_is_flagged(rig_factory: Callable[..., Rig]) -> None:
    rig = rig_factory("pd3", "dle")
    rig.emulator._source = lambda t: (11.0, 1.0, 0.0)  # beyond the 10 N rated friction
    rig.send(10)
    assert rig.samples[-1].saturated
    assert rig.driver.stats().saturated_samples >= 10


def test_missing_port_is_reported_and_retried(tmp_path: Path) -> None:
    errors: list[str] = []
    driver = SensorDriver(
        SerialTransport(str(tmp_path / "nothing"), 115200, 0.02),
        make_decoder("dle", load_calibration(CONFIG / "pd3.yaml").layout),
        load_calibration(CONFIG / "pd3.yaml"),
        time.time_ns,
        lambda sample: None,
        rate_hz=1000.0,
        backoff_initial_s=0.01,
        backoff_max_s=0.02,
        on_state=lambda state, reason: errors.append(reason),
    )
    driver.start()
    link = PtyLink(tmp_path / "nothing")
    try:
        wait_for(lambda: driver.stats().state is LinkState.DISCONNECTED, "the open failure")
        assert "nothing" in errors[0]
        # Retried until the device appears: plugged in later, it is opened without a restart.
        link.plug()
        wait_for(lambda: driver.stats().state is LinkState.OPENED, "the driver to open the late port")
        assert driver.stats().connects == 0
    finally:
        driver.stop()
        link.unplug()
    with pytest.raises(TransportError, match="not open"):
        SerialTransport("/dev/null", 9600, 0.1).read()
