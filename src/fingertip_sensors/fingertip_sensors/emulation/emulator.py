"""The device emulator core: frames of any codec to a real pseudo-terminal or a UDP socket.

It stands in for the physical sensor only: it samples a source at the device rate, quantises
through the inverse calibration, encodes with the real codec and writes the bytes to a real tty,
with fault knobs (count noise, dropped bytes, corrupted frames, unplugging).
"""

from __future__ import annotations

import contextlib
import os
import pty
import random
import socket
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from fingertip_sensors.device.calibration import Calibration
from fingertip_sensors.device.codec import Encoder
from fingertip_sensors.device.frame import RawFrame
from fingertip_sensors.emulation.sources import Source


class Link(Protocol):
    description: str

    @property
    def plugged(self) -> bool: ...

    def plug(self) -> None: ...

    def unplug(self) -> None: ...

    def write(self, data: bytes) -> bool: ...


class PtyLink:
    """A pseudo-terminal whose slave end appears at ``link_path`` (a symlink, as udev makes for
    /dev/serial/by-id), so a driver can reopen the same name after an unplug/replug even though the
    kernel hands out a new /dev/pts number."""

    def __init__(self, link_path: str | Path) -> None:
        self.link_path = Path(link_path)
        self.description = f"pty {self.link_path}"
        self._master: int | None = None
        self._slave: int | None = None
        self._lock = threading.Lock()

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def plug(self) -> None:
        with self._lock:
            if self._master is not None:
                return
            master, slave = pty.openpty()
            # Raw from the start: no line discipline may rewrite or hold back frame bytes before the
            # driver has opened (and configured) the port itself.
            tty.setraw(slave)
            os.set_blocking(master, False)
            temporary = self.link_path.with_name(self.link_path.name + ".new")
            try:
                with contextlib.suppress(FileNotFoundError):
                    temporary.unlink()
                temporary.symlink_to(os.ttyname(slave))
                temporary.replace(self.link_path)
            except OSError:
                os.close(master)
                os.close(slave)
                raise
            # Holding the slave open keeps writes working while no driver has the port open.
            self._master, self._slave = master, slave

    def unplug(self) -> None:
        with self._lock:
            master, slave = self._master, self._slave
            self._master = self._slave = None
            with contextlib.suppress(FileNotFoundError):
                self.link_path.unlink()
            for fd in (master, slave):
                if fd is not None:
                    os.close(fd)

    def write(self, data: bytes) -> bool:
        """False when unplugged or when the tty buffer is full (nobody reading): the bytes are lost,
        as a UART's would be."""
        with self._lock:
            master = self._master
            if master is None:
                return False
            try:
                written = os.write(master, data)
            except (BlockingIOError, OSError):
                return False
            return written == len(data)


class UdpLink:
    """Datagrams, one per frame, to ``host:port``; unplugged means nothing is sent."""

    def __init__(self, host: str, port: int) -> None:
        self.description = f"udp {host}:{port}"
        self._address = (host, port)
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._plugged = False

    @property
    def plugged(self) -> bool:
        return self._plugged

    def plug(self) -> None:
        self._plugged = True

    def unplug(self) -> None:
        self._plugged = False

    def write(self, data: bytes) -> bool:
        if not self._plugged:
            return False
        try:
            return self._socket.sendto(data, self._address) == len(data)
        except OSError:
            return False


@dataclass(frozen=True)
class Faults:
    """Fault knobs; probabilities are per frame."""

    noise_counts: float = 0.0
    """Standard deviation of Gaussian noise added to every channel, in A/D counts."""
    drop_byte_probability: float = 0.0
    """Chance that one byte of a frame is lost on the wire."""
    corrupt_probability: float = 0.0
    """Chance that one byte of a frame's data is changed on the wire."""
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_byte_probability", "corrupt_probability"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}={value} is outside 0..1")
        if not self.noise_counts >= 0.0:
            raise ValueError(f"noise_counts={self.noise_counts} must be >= 0")


@dataclass(frozen=True, slots=True)
class SentFrame:
    """What the emulator put on the wire for one sample (for tests and the benchmark)."""

    sequence: int
    values: tuple[float, ...]
    """The SI values a perfect driver recovers: the quantised counts through the calibration."""
    written_ns: int
    """CLOCK_REALTIME just before the one write call that put the whole frame on the link."""
    damaged: bool
    delivered: bool


@dataclass
class EmulatorStats:
    frames: int = 0
    corrupted: int = 0
    bytes_dropped: int = 0
    undelivered: int = 0


# How far the bytes of a frame that the corruption may touch stay from its ends: the first two
# and the last three bytes are framing (start marker, end marker and check) in every codec.
_HEAD, _TAIL = 2, 3


class Emulator:
    """Emits one frame every 1/``rate_hz`` s from a dedicated thread (absolute deadlines, so the
    mean rate is exact even when a single sleep overshoots)."""

    def __init__(
        self,
        link: Link,
        encoder: Encoder,
        calibration: Calibration,
        source: Source,
        *,
        rate_hz: float,
        faults: Faults | None = None,
        celsius: float | None = None,
        start_sequence: int = 0,
        log_size: int = 0,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz={rate_hz} must be positive")
        self.link = link
        self._encoder = encoder
        self._calibration = calibration
        self._source = source
        self._rate = rate_hz
        self.faults = faults or Faults()
        self._celsius = celsius
        self._sequence = start_sequence
        self._index = 0
        self._rng = random.Random(self.faults.seed)
        self.stats = EmulatorStats()
        self.log: deque[SentFrame] = deque(maxlen=log_size)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.paused = False
        """While True the device is plugged but silent (it sends nothing)."""

    def frame_bytes(self) -> tuple[bytes, SentFrame]:
        """Build the next frame (advancing the counter) without writing it."""
        t = self._index / self._rate
        self._index += 1
        values = self._source(t)
        counts, temperature = self._calibration.to_counts(values, self._celsius)
        if self.faults.noise_counts > 0:
            low, high = self._calibration.adc_range
            sigma = self.faults.noise_counts
            counts = tuple(min(max(round(c + self._rng.gauss(0.0, sigma)), low), high) for c in counts)
        frame = RawFrame(self._sequence % 65536, counts, temperature)
        self._sequence += 1
        data = self._encoder.encode(frame)
        damaged = False
        rng = self._rng
        if self.faults.corrupt_probability and rng.random() < self.faults.corrupt_probability:
            data = self._corrupt(data)
            self.stats.corrupted += 1
            damaged = True
        if self.faults.drop_byte_probability and rng.random() < self.faults.drop_byte_probability:
            cut = rng.randrange(len(data))
            data = data[:cut] + data[cut + 1 :]
            self.stats.bytes_dropped += 1
            damaged = True
        sent = SentFrame(frame.sequence, self._calibration.to_si(counts, temperature), 0, damaged, False)
        return data, sent

    def _corrupt(self, data: bytes) -> bytes:
        rng = self._rng
        buffer = bytearray(data)
        i = rng.randrange(_HEAD, max(_HEAD + 1, len(buffer) - _TAIL))
        buffer[i] ^= rng.randrange(1, 256)
        return bytes(buffer)

    def emit(self) -> SentFrame:
        """Write the next frame now."""
        data, sent = self.frame_bytes()
        # Stamped before the write: after it, this thread may wait for the GIL long enough that the
        # driver has already published the frame (a frame could then seem to arrive before it left).
        written_ns = time.time_ns()
        delivered = self.link.write(data)
        sent = SentFrame(sent.sequence, sent.values, written_ns, sent.damaged, delivered)
        self.stats.frames += 1
        self.stats.undelivered += not delivered
        self.log.append(sent)
        return sent

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("emulator already started")
        name = f"emulator {self.link.description}"
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def _run(self) -> None:
        period = 1.0 / self._rate
        deadline = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if deadline > now:
                time.sleep(deadline - now)
            deadline += period
            if now - deadline > 1.0:
                # Suspended (debugger, overloaded host): do not burst a second of frames.
                deadline = time.monotonic()
            if not self.paused:
                self.emit()
