"""The driver core: a reader thread from transport through codec, clock, calibration and tare to a sink.

No ROS here: the node hands in a clock and a callback. Faults never end the thread: a broken or
silent link is closed and reopened with exponential back-off, and time is re-anchored when data
comes back.
"""

from __future__ import annotations

import enum
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from operator import sub
from typing import NamedTuple

from fingertip_sensors.device.calibration import Calibration
from fingertip_sensors.device.codec import Decoder
from fingertip_sensors.device.frame import STATUS_OVERLOAD, RawFrame
from fingertip_sensors.device.stamping import CounterStamper
from fingertip_sensors.device.tare import Tare
from fingertip_sensors.device.transport import Transport, TransportError


class LinkState(enum.Enum):
    STARTING = "starting"
    OPENED = "opened"
    """The link is open but no valid frame has been decoded since it was (re)opened."""
    CONNECTED = "connected"
    """A valid frame was decoded since the link was last (re)opened."""
    SILENT = "silent"
    DISCONNECTED = "disconnected"
    STOPPED = "stopped"


class Sample(NamedTuple):
    """One calibrated sample; ``values`` are tared SI values in ``Calibration.outputs`` order."""

    stamp_ns: int
    receive_ns: int
    sequence: int
    values: tuple[float, ...]
    temperature_c: float | None
    saturated: bool


# A NamedTuple's generated __new__ is a Python function; the reader builds one Sample per sample
# with one C call instead.
_new_sample = tuple.__new__


@dataclass(frozen=True, slots=True)
class DriverStats:
    """A snapshot of what the driver has seen since it started."""

    state: LinkState
    taken_at: float
    samples: int = 0
    lost_samples: int = 0
    checksum_errors: int = 0
    malformed_frames: int = 0
    resyncs: int = 0
    bytes_discarded: int = 0
    saturated_samples: int = 0
    connects: int = 0
    counter_jumps: int = 0
    duplicate_samples: int = 0
    """Samples dropped because they repeated the previous sample's counter."""
    sink_errors: int = 0
    last_error: str = ""

    def rate_since(self, earlier: DriverStats) -> float:
        """Samples per second between two snapshots (0 when no time passed)."""
        elapsed = self.taken_at - earlier.taken_at
        return (self.samples - earlier.samples) / elapsed if elapsed > 0 else 0.0


class _SilentError(Exception):
    pass


class SensorDriver:
    """Reads ``transport`` in a dedicated thread and calls ``on_sample`` for every good frame.

    ``clock_ns`` gives the host time (the ROS clock in the node) that stamps are anchored to.
    ``on_state`` is called from the reader thread on every link state change with a reason. The
    link is ``OPENED`` once the transport opens and ``CONNECTED`` only once a valid frame has been
    decoded after that open; ``connects`` counts those connections.
    """

    def __init__(
        self,
        transport: Transport,
        decoder: Decoder,
        calibration: Calibration,
        clock_ns: Callable[[], int],
        on_sample: Callable[[Sample], None],
        *,
        rate_hz: float,
        use_counter: bool = True,
        silence_timeout_s: float = 0.5,
        backoff_initial_s: float = 0.1,
        backoff_max_s: float = 2.0,
        on_state: Callable[[LinkState, str], None] | None = None,
    ) -> None:
        self._transport = transport
        self._decoder = decoder
        self._calibration = calibration
        self.clock_ns = clock_ns
        """Host time the stamps are anchored to [ns]; may be replaced while running (read once
        per read), e.g. when the node's clock switches to or from simulated time."""
        self._on_sample = on_sample
        self._on_state = on_state
        self._stamper = CounterStamper(rate_hz, calibration.layout.counter_modulus, use_counter)
        self._stamp = self._stamper.stamp
        self._convert = calibration.converter()
        self._silence_s = silence_timeout_s
        self._backoff_initial = backoff_initial_s
        self._backoff_max = backoff_max_s
        self.tare = Tare(len(calibration.outputs))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._stats = DriverStats(LinkState.STARTING, time.monotonic())
        self._samples = 0
        self._lost = 0
        self._saturated = 0
        self._sink_errors = 0
        self.handling_ns: deque[int] = deque(maxlen=2000)
        """Recent delays from a read's return to the sink's return for its last frame [ns]."""
        self._sink_error = ""

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError("driver already started")
        self._thread = threading.Thread(target=self._run, name=f"reader {self._transport.description}")
        self._thread.daemon = True
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._set_state(LinkState.STOPPED, "stopped")

    def stats(self) -> DriverStats:
        codec = self._decoder.stats
        with self._lock:
            base = self._stats
        return replace(
            base,
            taken_at=time.monotonic(),
            samples=self._samples,
            lost_samples=self._lost,
            checksum_errors=codec.checksum_errors,
            malformed_frames=codec.malformed,
            resyncs=codec.resyncs,
            bytes_discarded=codec.bytes_discarded,
            saturated_samples=self._saturated,
            counter_jumps=self._stamper.counter_jumps,
            duplicate_samples=self._stamper.duplicates,
            sink_errors=self._sink_errors,
            last_error=base.last_error or self._sink_error,
        )

    def _set_state(self, state: LinkState, reason: str, connected: bool = False) -> None:
        with self._lock:
            old = self._stats
            if old.state is state and not connected:
                return
            # The last error stays what went wrong; opening the port again does not clear it.
            keep_error = state in (LinkState.CONNECTED, LinkState.OPENED)
            self._stats = replace(
                old,
                state=state,
                last_error=old.last_error if keep_error else reason,
                connects=old.connects + (1 if connected else 0),
            )
        if self._on_state is not None:
            self._on_state(state, reason)

    def _run(self) -> None:
        backoff = self._backoff_initial
        transport = self._transport
        while not self._stop.is_set():
            try:
                transport.open()
            except TransportError as error:
                self._set_state(LinkState.DISCONNECTED, str(error))
                self._stop.wait(backoff)
                backoff = min(2 * backoff, self._backoff_max)
                continue
            # Not connected yet: an open port says nothing about the device (it may be mute, or
            # babble at the wrong baud rate); the first valid frame connects (_read_until_fault).
            self._set_state(LinkState.OPENED, f"opened {transport.description}, no valid frame yet")
            self._decoder.reset()
            self._stamper.reconnect()  # an outage still shows as a counter gap
            try:
                if self._read_until_fault():
                    backoff = self._backoff_initial
            finally:
                transport.close()
            if not self._stop.is_set():
                self._stop.wait(backoff)
                backoff = min(2 * backoff, self._backoff_max)

    def _read_until_fault(self) -> bool:
        """Read until the link breaks, falls silent or the driver stops; True if any frame arrived."""
        # The loop runs once per read, i.e. once per sample at 1 kHz, and after each wake-up the
        # interpreter runs with cold caches, so every step costs several times its hot price:
        # everything it calls is looked up once here, and a read costs three clock calls.
        transport = self._transport
        read = transport.read
        feed = self._decoder.feed
        handle = self._handle
        stopped = self._stop.is_set
        monotonic_ns = time.monotonic_ns
        handled = self.handling_ns.append
        silence_ns = int(self._silence_s * 1e9)
        got_frames = False
        last_data = monotonic_ns()
        try:
            while not stopped():
                data = read()
                receive_ns = self.clock_ns()
                started = monotonic_ns()
                if not data:
                    if started - last_data > silence_ns:
                        silent_for = (started - last_data) / 1e9
                        raise _SilentError(f"no data from {transport.description} for {silent_for:.2f} s")
                    continue
                frames = feed(data)
                if frames:
                    last_data = started
                    if not got_frames:
                        got_frames = True
                        self._set_state(
                            LinkState.CONNECTED, f"valid frames from {transport.description}", connected=True
                        )
                    for frame in frames:
                        handle(frame, receive_ns)
                    # Read returned -> last sample of the chunk handed to the sink (published).
                    handled(monotonic_ns() - started)
                elif started - last_data > silence_ns:
                    # Bytes but no good frame: a wrong codec or baud rate looks like this.
                    link = transport.description
                    raise _SilentError(f"no valid frame from {link} in {self._silence_s:.2f} s")
        except TransportError as error:
            self._set_state(LinkState.DISCONNECTED, str(error))
        except _SilentError as silent:
            self._set_state(LinkState.SILENT, str(silent))
        return got_frames

    def _handle(self, frame: RawFrame, receive_ns: int) -> None:
        sequence, counts, temperature, status = frame
        stamped = self._stamp(sequence, receive_ns)
        if stamped is None:
            return  # the previous sample repeated: published once (the stamper counts it)
        stamp_ns, lost, _ = stamped
        values, saturated = self._convert(counts, temperature)
        if status & STATUS_OVERLOAD:
            saturated = True
        self._samples += 1
        if lost:
            self._lost += lost
        if saturated:
            self._saturated += 1
        tare = self.tare
        if tare.collecting:
            tare.add(values)
        bias = tare.subtract
        if bias is not None:
            values = tuple(map(sub, values, bias))
        celsius = None if temperature is None else self._calibration.celsius(temperature)
        try:
            self._on_sample(_new_sample(Sample, (stamp_ns, receive_ns, sequence, values, celsius, saturated)))
        except Exception as error:  # a failing consumer must not end the reader
            self._sink_errors += 1
            self._sink_error = f"sample consumer failed: {error!r}"
