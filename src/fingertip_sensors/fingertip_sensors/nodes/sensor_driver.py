"""``micro_sensor_driver`` and ``pd3_driver``: one driver node, parameterised by the sensor's profile.

The reading, decoding, stamping and calibration live in the pure-Python ``SensorDriver``; this
module wires it to ROS. Samples are published from the driver's reader thread (rclpy publishers
are thread-safe), so no executor hop sits between a frame's last byte and the wire, and they are
published serialised (``WrenchCdr``), which costs a fraction of rclpy's typed publish.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from fingertip_model.ros import qos
from fingertip_model.ros.entry import StartupError, run_node
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec
from geometry_msgs.msg import WrenchStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import ClockChange, JumpThreshold, TimeJump
from rclpy.node import Node
from std_srvs.srv import Trigger

from fingertip_model import topics
from fingertip_sensors.device.calibration import (
    Calibration,
    CalibrationError,
    load_calibration,
    shipped_calibration,
)
from fingertip_sensors.device.codec import CODEC_NAMES, check_fits, make_decoder
from fingertip_sensors.device.diagnostics import driver_report
from fingertip_sensors.device.driver import DriverStats, LinkState, Sample, SensorDriver
from fingertip_sensors.device.transport import SerialTransport, Transport, UdpTransport
from fingertip_sensors.device.wrench_cdr import WrenchCdr


@dataclass(frozen=True)
class SensorProfile:
    """What differs between the two drivers: names and defaults."""

    node_name: str
    topic: str
    calibration: str
    codec: str
    port: str
    baud_rate: int
    frame_id: str
    sample_rate: float


MICRO_SENSOR = SensorProfile(
    node_name="micro_sensor_driver",
    topic=topics.MICRO_SENSOR,
    calibration="micro_sensor.yaml",
    codec="hexline",
    port="/dev/ttyACM0",
    baud_rate=921600,
    frame_id="micro_sensor",
    sample_rate=1000.0,
)
PD3 = SensorProfile(
    node_name="pd3_driver",
    topic=topics.LOAD_CELL,
    calibration="pd3.yaml",
    codec="dle",
    port="/dev/ttyUSB0",
    baud_rate=460800,
    frame_id="load_cell",
    sample_rate=1000.0,
)


# Keep-last depth of the wrench publisher; tests/multihost measure what it carries and costs.
HISTORY_DEPTH = 5000


def _non_empty(value: Any) -> str | None:
    return None if isinstance(value, str) and value.strip() else "a non-empty string"


def _specs(profile: SensorProfile) -> list[ParameterSpec]:
    return [
        ParameterSpec("transport", "serial", "Byte link to the sensor [-]", choices=("serial", "udp")),
        ParameterSpec("port", profile.port, "Serial device path (transport serial) [-]", check=_non_empty),
        ParameterSpec("baud_rate", profile.baud_rate, "Serial line rate [Bd] (8N1)", low=50, high=12_000_000),
        ParameterSpec(
            "udp_host", "127.0.0.1", "Local address to receive on (transport udp) [-]", check=_non_empty
        ),
        ParameterSpec(
            "udp_port", 47000, "Local UDP port to receive on (transport udp) [-]", low=1, high=65535
        ),
        ParameterSpec(
            "codec", profile.codec, "Frame protocol on the link (see README) [-]", choices=CODEC_NAMES
        ),
        ParameterSpec(
            "calibration_file",
            shipped_calibration(profile.calibration),
            "Calibration YAML: counts to SI (format in README) [-]",
            check=_non_empty,
        ),
        ParameterSpec(
            "frame_id", profile.frame_id, "frame_id of the published wrench [-]", False, check=_non_empty
        ),
        ParameterSpec("sample_rate", profile.sample_rate, "Device sample rate [Hz]", low=1.0, high=100_000.0),
        ParameterSpec(
            "time_source",
            "device_counter",
            "Stamp from the device's sample counter anchored to the ROS clock, or the host receive time [-]",
            choices=("device_counter", "host_receive"),
        ),
        ParameterSpec("read_timeout", 0.05, "Longest blocking read [s]", low=0.001, high=1.0),
        ParameterSpec(
            "silence_timeout", 0.5, "No valid frame for this long means silent [s]", low=0.01, high=60.0
        ),
        ParameterSpec("reconnect_backoff_initial", 0.1, "First reconnect delay [s]", low=0.001, high=10.0),
        ParameterSpec("reconnect_backoff_max", 2.0, "Longest reconnect delay [s]", low=0.01, high=60.0),
        ParameterSpec("tare_samples", 100, "Samples averaged by ~/tare [1]", False, low=1, high=100_000),
        ParameterSpec("tare_on_start", False, "Tare once the first samples arrive [-]"),
        ParameterSpec("diagnostics_period", 1.0, "Period of /diagnostics reports [s]", low=0.1, high=60.0),
        ParameterSpec(
            "history_depth",
            HISTORY_DEPTH,
            "Samples the reliable wrench publisher keeps for readers that have not acknowledged them "
            "[samples], 1..1000000: a reliable reader on another host (a recorder) loses nothing in "
            "a link outage shorter than about history_depth / sample_rate - 0.2 s; the default 5000 "
            "carries 4.8 s at 1 kHz and takes about 3.5 MB (0.7 KB per sample) while full",
            low=1,
            high=1_000_000,
        ),
    ]


class DriverNode(Node):
    """A sensor driver node; ``profile`` picks the sensor's names and defaults."""

    def __init__(self, profile: SensorProfile, **kwargs: Any) -> None:
        super().__init__(profile.node_name, **kwargs)
        self.params = ParameterSet(self, _specs(profile))
        p = self.params
        if p["reconnect_backoff_initial"] > p["reconnect_backoff_max"]:
            raise StartupError(
                f"parameter reconnect_backoff_initial={p['reconnect_backoff_initial']!r} refused: allowed is "
                f"<= reconnect_backoff_max={p['reconnect_backoff_max']!r}"
            )
        try:
            self.calibration: Calibration = load_calibration(p["calibration_file"])
        except CalibrationError as error:
            raise StartupError(str(error)) from error
        try:
            check_fits(p["codec"], self.calibration.adc_range)
        except ValueError as error:
            raise StartupError(f"parameter codec={p['codec']!r} refused: {error}") from error
        self._fields: Sequence[str] = self.calibration.outputs
        self._cdr = WrenchCdr(p["frame_id"], self._fields)
        self.params.on_change = self._on_parameter
        self._publisher = self.create_publisher(
            WrenchStamped, profile.topic, qos.profile(topics.QosChoice("reliable", p["history_depth"]))
        )
        self._diagnostics = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        services = MutuallyExclusiveCallbackGroup()
        self.create_service(Trigger, "~/tare", self._tare, callback_group=services)
        self.create_service(Trigger, "~/reset_tare", self._reset_tare, callback_group=services)
        transport: Transport
        if p["transport"] == "udp":
            transport = UdpTransport(p["udp_host"], p["udp_port"], p["read_timeout"])
            self._hardware_id = f"udp:{p['udp_host']}:{p['udp_port']}"
        else:
            transport = SerialTransport(p["port"], p["baud_rate"], p["read_timeout"])
            self._hardware_id = p["port"]
        self._ros_clock = self.get_clock()
        self.driver = SensorDriver(
            transport,
            make_decoder(p["codec"], self.calibration.layout),
            self.calibration,
            self._clock_source(self._ros_clock.ros_time_is_active),
            self._publish,
            rate_hz=p["sample_rate"],
            use_counter=p["time_source"] == "device_counter",
            silence_timeout_s=p["silence_timeout"],
            backoff_initial_s=p["reconnect_backoff_initial"],
            backoff_max_s=p["reconnect_backoff_max"],
            on_state=self._on_state,
        )
        # Registered once the driver exists (the callback swaps its clock function); the driver has
        # not started, so a change before this point is caught by reading the state again.
        self._clock_jumps = self._ros_clock.create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=None, on_clock_change=True),
            post_callback=self._on_clock_change,
        )
        self.driver.clock_ns = self._clock_source(self._ros_clock.ros_time_is_active)
        self._report_stats: DriverStats = self.driver.stats()
        self._last_sample: Sample | None = None
        # The publisher's C handle takes the serialised bytes directly: Publisher.publish wraps the
        # same call in the handle's context manager (keeps it from being destroyed mid-call) and
        # two isinstance checks, a few microseconds per message at 1 kHz. Here the guard is not
        # needed: destroy_node (also what a context shutdown calls) joins the reader thread before
        # the publisher is destroyed, and a publish after shutdown raises RCLError, handled below.
        self._publish_raw = self._publisher.handle.publish_raw
        self.create_timer(p["diagnostics_period"], self._report)
        if p["tare_on_start"]:
            self.driver.tare.start(p["tare_samples"])
        self.get_logger().info(
            f"{self.calibration.sensor}: {transport.description}, codec {p['codec']}, calibration "
            f"{self.calibration.source}, publishing {self._publisher.topic_name}"
        )
        self.driver.start()

    def _clock_source(self, sim_time: bool) -> Callable[[], int]:
        # Without a /clock override ROS time is the system clock (CLOCK_REALTIME): the reader calls
        # time.time_ns itself, as Clock.now() builds a Time object per call (several microseconds,
        # once per read). The jump callback swaps the function when simulated time starts or stops.
        if sim_time:
            return lambda: int(self._ros_clock.now().nanoseconds)
        return time.time_ns

    def _on_clock_change(self, jump: TimeJump) -> None:
        if jump.clock_change in (ClockChange.ROS_TIME_ACTIVATED, ClockChange.ROS_TIME_DEACTIVATED):
            self.driver.clock_ns = self._clock_source(jump.clock_change == ClockChange.ROS_TIME_ACTIVATED)

    def _on_parameter(self, name: str, value: Any) -> None:
        if name == "frame_id":
            self._cdr = WrenchCdr(value, self._fields)  # swapped whole: the reader sees old or new

    def _publish(self, sample: Sample) -> None:
        # The message goes out serialised (WrenchCdr): the typed publish of rclpy would convert
        # a WrenchStamped field by field, the largest cost per sample at 1 kHz.
        try:
            self._publish_raw(self._cdr.encode(sample.stamp_ns, sample.values))
        except RuntimeError:
            if self.context.ok():
                raise
            return  # shutting down: the reader thread outlives the context by a read timeout
        self._last_sample = sample  # for diagnostics: one store per sample

    def _on_state(self, state: LinkState, reason: str) -> None:
        logger = self.get_logger()
        if state is LinkState.CONNECTED:
            logger.info(f"link {state.value}: {reason}")
        elif state is LinkState.OPENED:
            # Throttled too: a mute device is reopened after every silence timeout.
            logger.info(f"link {state.value}: {reason}", throttle_duration_sec=5.0)
        elif state is not LinkState.STOPPED:
            # Throttled: a retry loop while unplugged would otherwise flood the log.
            logger.warning(f"link {state.value}: {reason}; retrying", throttle_duration_sec=5.0)

    def _tare(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        samples = int(self.params["tare_samples"])
        if self.driver.stats().state is not LinkState.CONNECTED:
            response.success = False
            response.message = (
                f"not taring: the link is {self.driver.stats().state.value} (no valid frames coming in)"
            )
            return response
        self.driver.tare.start(samples)
        timeout = 2.0 * samples / self.params["sample_rate"] + 1.0
        if not self.driver.tare.wait(timeout):
            self.driver.tare.cancel()
            response.success = False
            response.message = (
                f"tare of {samples} samples did not finish within {timeout:.2f} s; bias unchanged"
            )
            return response
        bias = ", ".join(f"{n}={b:.6g}" for n, b in zip(self._fields, self.driver.tare.bias, strict=True))
        response.success = True
        response.message = f"tared over {samples} samples: bias {bias} (SI)"
        return response

    def _reset_tare(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.driver.tare.reset()
        response.success = True
        response.message = "tare bias cleared"
        return response

    def _report(self) -> None:
        stats = self.driver.stats()
        previous, self._report_stats = self._report_stats, stats
        report = driver_report(
            stats, previous, self._last_sample, self.driver.tare.bias, self.driver.handling_ns
        )
        status = DiagnosticStatus(
            name=f"{self.get_fully_qualified_name()}: {self.calibration.sensor}",
            hardware_id=self._hardware_id,
            level=bytes([report.level]),
            message=report.message,
            values=[KeyValue(key=k, value=v) for k, v in report.values.items()],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._ros_clock.now().to_msg()
        self._diagnostics.publish(array)

    def destroy_node(self) -> None:
        # Also reached through the context's shutdown when the constructor failed before the
        # driver existed.
        driver = getattr(self, "driver", None)
        if driver is not None:
            driver.stop()
        super().destroy_node()


def micro_sensor_main(args: list[str] | None = None) -> None:
    """``micro_sensor_driver``: the 3-axis micro force sensor at the centre of the fingertip."""
    sys.exit(run_node(partial(DriverNode, MICRO_SENSOR), args, name=MICRO_SENSOR.node_name, threads=2))


def pd3_main(args: list[str] | None = None) -> None:
    """``pd3_driver``: the Nitta PD3-32-10-105 3-axis load cell above the fingertip."""
    sys.exit(run_node(partial(DriverNode, PD3), args, name=PD3.node_name, threads=2))
