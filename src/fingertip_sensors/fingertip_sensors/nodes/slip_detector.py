"""``slip_detector``: warns a grasp controller of centre-zone and gross slip.

Wires ``fingertip_sensors.detection.SlipDetector`` to ROS: the micro sensor, the load cell and
the stage in (sensor-data QoS), ``fingertip/slip_warning`` (``fingertip_msgs/SlipWarning``) out,
a latched ``fingertip/slip_state`` (``diagnostic_msgs/DiagnosticStatus``: the current
assessment as key/values) and ``/diagnostics``. The core places every force sample on the
stage's motion by interpolation, whatever order the topics arrive in, so the node fed by
``bag_replay`` raises the warnings ``fingertip-detect`` raises offline on the same bag.

The inputs are taken by the node itself every ``input_period`` (``fingertip_model.ros.polling``),
every waiting sample at once and fed to the core in stamp order, on a plain loop of its own while
the executor serves parameters and timers in a second thread: an executor wake per message cost
far more CPU than the core's work on it (doc/detection.md, "The node"). A warning is published from
inside the core's call, as soon as it is raised.
"""

from __future__ import annotations

import bisect
import math
import struct
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from fingertip_model.ros.entry import StartupError, run_node
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec
from fingertip_model.ros.polling import Polled, spin_inputs, take_waiting_received
from fingertip_model.ros.qos import EVENTS, LATCHED
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import MessageInfo

from fingertip_model import topics
from fingertip_msgs.msg import SlipWarning
from fingertip_sensors.detection.core import CUES, DetectorConfig, DetectorWarning, SlipDetector
from fingertip_sensors.detection.fingertip import FingertipError, load_fingertip

# Sensor-data QoS (best effort) deep enough for a second of two 1 kHz streams arriving in a burst.
_SENSOR_QOS = QoSProfile(
    depth=200, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST
)
# Samples taken per topic and wake at most: the whole history, so that a node held up takes its
# backlog in one wake.
_TAKE_MAX = 200
# Force samples whose arrival is remembered, to time the warnings they raise: a second of both.
_ARRIVALS_KEPT = 2000


def _cues(value: Any) -> str | None:
    bad = [c for c in value if c not in CUES]
    return f"a list of cues from {', '.join(CUES)}" if bad or not value else None


_SPECS = [
    ParameterSpec(
        "fingertip",
        "",
        "YAML file of the fingertip as you believe it is (name, radius, dr, dr0, l0, "
        "youngs_modulus, density) [-]; never mu",
        check=lambda v: None if v else "a fingertip file path",
    ),
    ParameterSpec(
        "zone_fraction",
        1.0 / 3.0,
        "centre zone: |x| <= zone_fraction * contact half-width [-]",
        low=0.01,
        high=1.0,
    ),
    ParameterSpec("cues", list(CUES), "cues in use [-]", value_type=Parameter.Type.STRING_ARRAY, check=_cues),
    ParameterSpec("threshold", 5.5, "plateau test threshold [standard deviations]", low=2.0, high=50.0),
    ParameterSpec("min_speed", 5e-5, "the stage counts as moving above this speed [m/s]", low=1e-7, high=1.0),
    ParameterSpec(
        "stale_after",
        0.25,
        "a sensor this far behind the newest stamp, or from which nothing has arrived for this "
        "long (wall clock), is silent [s]",
        low=0.001,
        high=60.0,
    ),
    ParameterSpec(
        "max_delay",
        0.5,
        "a warning is not sent when its evidence sample arrived longer ago than this (the node "
        "fell behind its input): it is counted (warnings_withheld_late) and logged [s]",
        low=0.001,
        high=60.0,
    ),
    ParameterSpec("use_micro_sensor", True, "subscribe to the micro sensor [-]"),
    ParameterSpec("use_load_cell", True, "subscribe to the load cell [-]"),
    ParameterSpec(
        "diagnostics_period",
        1.0,
        "period of /diagnostics and the state topic [s]",
        low=0.05,
        high=60.0,
        read_only=False,
    ),
    ParameterSpec(
        "input_period",
        # 1 ms: on the node benchmark, 2-10 ms cost within run-to-run noise as much CPU (the core's
        # own work dominates) and added half their period of delay; doc/detection.md, "The node".
        0.001,
        "the force and stage samples are taken from their queues this often, all waiting ones at "
        "once, in stamp order (steady clock) [s]; 0: each as it arrives, through the executor",
        low=0.0,
        high=0.1,
    ),
]


def _decode(data: bytes, doubles: int) -> tuple[float, tuple[float, ...]] | None:
    """Header stamp [s] and the trailing float64 fields of a stamped message in CDR (XCDR1,
    little-endian): encapsulation (4), stamp (8), frame_id (uint32 length + text), padding to 8
    counted from after the encapsulation, then the doubles. None when the bytes do not fit."""
    if len(data) < 16 or data[1] != 1:
        return None
    sec, nanosec, length = struct.unpack_from("<iII", data, 4)
    offset = 16 + length
    offset += -(offset - 4) % 8
    if offset + 8 * doubles != len(data):
        return None
    return sec + nanosec * 1e-9, struct.unpack_from(f"<{doubles}d", data, offset)


class SlipDetectorNode(Node):
    def __init__(self) -> None:
        super().__init__("slip_detector")
        self.params = p = ParameterSet(self, _SPECS)
        try:
            fingertip = load_fingertip(p["fingertip"])
            config = DetectorConfig(
                zone_fraction=p["zone_fraction"],
                cues=tuple(p["cues"]),
                threshold=p["threshold"],
                min_speed=p["min_speed"],
                stale_after=p["stale_after"],
            )
        except (FingertipError, ValueError) as error:
            raise StartupError(str(error)) from error
        self.core = SlipDetector(fingertip, config)
        self._warnings = 0
        self._max_delay_ns = round(p["max_delay"] * 1e9)
        self._stale_ns = round(p["stale_after"] * 1e9)
        # When DDS received each recent force sample (stamp order), and the newest of each input
        # [ns, CLOCK_REALTIME]: how late a warning is, and whether an input has stopped.
        self._arrivals: deque[tuple[float, int]] = deque(maxlen=_ARRIVALS_KEPT)
        self._received: dict[str, int] = {}
        self._withheld = 0
        # The latest and the largest delay from a sent warning's evidence arrival [ns].
        self._delay_last_ns: int | None = None
        self._delay_max_ns = 0
        self._pub = self.create_publisher(SlipWarning, topics.SLIP_WARNING, EVENTS)
        self._state = self.create_publisher(DiagnosticStatus, topics.SLIP_STATE, LATCHED)
        self._diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        # Each warning goes out the moment the core raises it, not once the call that raised it
        # returns: a first gross slip's warning would otherwise wait for the model's calibration
        # that follows it (10-40 ms of CPU, several times that on a loaded machine).
        self.core.on_warning = self._publish
        # The inputs are taken on the node's own loop while the executor serves parameters and the
        # timers in another thread (spin); this keeps the core and its reports apart.
        self._lock = threading.RLock()
        polled = Polled() if p["input_period"] > 0.0 else None
        # Raw subscriptions: the fields the core needs are read straight from the CDR bytes, which
        # costs a fraction of rclpy building a Python message per sample.
        self._inputs: list[tuple[Any, str]] = []
        roles = [("stage", PointStamped, topics.STAGE)]
        if p["use_micro_sensor"]:
            roles.append(("micro", WrenchStamped, topics.MICRO_SENSOR))
        if p["use_load_cell"]:
            roles.append(("load", WrenchStamped, topics.LOAD_CELL))
        for role, msg_type, topic in roles:
            sub = self.create_subscription(
                msg_type, topic, self._on_input(role), _SENSOR_QOS, raw=True, callback_group=polled
            )
            self._inputs.append((sub, role))
        can, cannot = self.core.capabilities(micro=p["use_micro_sensor"], load=p["use_load_cell"])
        self.get_logger().info(
            f"fingertip {fingertip.name!r}; can raise: {'; '.join(can) or 'nothing'}"
            + (f"; cannot raise: {'; '.join(cannot)}" if cannot else "")
        )
        self._timer = self.create_timer(p["diagnostics_period"], self._report)
        # Spun by an executor other than spin's loop, the node takes its inputs on this timer.
        self._input_timer = None
        if polled is not None:
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self._input_timer = self.create_timer(p["input_period"], self._take_inputs, clock=steady)
        p.on_change = self._changed

    def _changed(self, name: str, value: Any) -> None:
        if name == "diagnostics_period":
            with self._lock:
                self._timer.cancel()
                self._timer = self.create_timer(float(value), self._report)

    def spin(self, executor: Executor) -> int:
        """Run the node (``run_node`` calls this): the inputs on this thread's own ``input_period``
        loop, the executor in a second thread for parameters and the timers."""
        timer, self._input_timer = self._input_timer, None
        return spin_inputs(self, executor, timer, self.params["input_period"], self._take_inputs,
                           name="slip_detector")

    def _take_inputs(self) -> None:
        """Every waiting sample of every input, fed to the core in stamp order as offline.

        The core's warnings do not depend on how the topics interleave within the lags its tests
        cover (tens of ms); a backlog fed topic by topic could put a held-up second of one topic
        before the others, past ``stale_after``.
        """
        with self._lock:
            batch: list[tuple[float, int, str, tuple[float, ...], int]] = []
            for sub, role in self._inputs:
                for data, received in take_waiting_received(sub, _TAKE_MAX):
                    sample = self._sample(role, data)
                    if sample is not None:
                        batch.append((sample[0], len(batch), role, sample[1], received))
            if len(batch) > 1:
                batch.sort()
            for stamp, _seq, role, values, received in batch:
                self._arrived(role, stamp, received)
                self._push(role, stamp, values)

    def _arrived(self, role: str, stamp: float, received: int) -> None:
        self._received[role] = max(received, self._received.get(role, 0))
        if role != "stage":
            self._arrivals.append((stamp, received))

    def _sample(self, role: str, data: bytes) -> tuple[float, tuple[float, ...]] | None:
        """A message's stamp [s] and the values the core takes for its role; None (counted) when
        its bytes do not decode."""
        decoded = _decode(data, 3 if role == "stage" else 6)
        if decoded is None:
            key = f"{role}_undecodable"
            self.core.counters[key] = self.core.counters.get(key, 0) + 1
            return None
        stamp, v = decoded
        if role == "stage":
            return stamp, (v[0], v[2])  # x: along the drag, z: depth
        return stamp, (v[0], v[2], v[4])  # fx, fz, ty

    def _on_input(self, role: str) -> Callable[[bytes, MessageInfo], None]:
        """The executor's callback for one input (input_period 0)."""

        def callback(data: bytes, info: MessageInfo) -> None:
            sample = self._sample(role, data)
            if sample is not None:
                self._arrived(role, sample[0], info["received_timestamp"])
                self._push(role, *sample)

        return callback

    def _push(self, role: str, stamp: float, values: tuple[float, ...]) -> None:
        """One sample into the core; its warnings are published by ``core.on_warning``."""
        if role == "stage":
            self.core.stage(stamp, *values)
        elif role == "micro":
            self.core.micro(stamp, *values)
        else:
            self.core.load(stamp, *values)

    def _evidence_delay_ns(self, w: DetectorWarning) -> int | None:
        """How long ago the warning's evidence sample (the force sample of its stamp, else the
        newest before it) arrived [ns]; None when no arrival that old is remembered."""
        arrivals = self._arrivals
        i = bisect.bisect_right(arrivals, (w.stamp, math.inf)) - 1
        if i < 0:
            return None
        return time.time_ns() - arrivals[i][1]

    def _publish(self, w: DetectorWarning) -> None:
        delay = self._evidence_delay_ns(w)
        if delay is not None and delay > self._max_delay_ns:
            # The controller must not act on a warning about data this old: the node fell behind.
            self._withheld += 1
            self.get_logger().warning(
                f"warning kind {w.kind} source {w.source} at {w.stamp:.4f} s withheld: its evidence "
                f"arrived {delay * 1e-6:.0f} ms ago (max_delay {self._max_delay_ns * 1e-6:.0f} ms)"
            )
            self._publish_report()
            return
        msg = SlipWarning()
        sec = math.floor(w.stamp)
        msg.header.stamp.sec = int(sec)
        msg.header.stamp.nanosec = min(round((w.stamp - sec) * 1e9), 999_999_999)
        msg.header.frame_id = "fingertip"
        msg.kind, msg.source = w.kind, w.source
        msg.lead_time = float(w.lead_time)
        msg.confidence = float(w.confidence)
        msg.evidence_names = list(w.evidence)
        msg.evidence_values = [float(v) for v in w.evidence.values()]
        self._pub.publish(msg)
        self._warnings += 1
        if delay is not None:
            self._delay_last_ns = delay
            self._delay_max_ns = max(self._delay_max_ns, delay)
        after = f"{delay * 1e-6:.1f} ms" if delay is not None else "unknown"
        self.get_logger().info(
            f"warning kind {w.kind} source {w.source} at {w.stamp:.4f} s, lead "
            f"{w.lead_time:.3f} s, sent {after} after its evidence arrived, evidence {w.evidence}"
        )
        self._publish_report()

    def _report(self) -> None:
        with self._lock:
            self._publish_report()

    def _publish_report(self) -> None:
        assessment = self.core.assessment()
        # The core judges silence on the data's own clock (a sensor behind the others); an input
        # that stopped with the rest (a cut link) shows only on the wall clock.
        now = time.time_ns()
        for role in (r for _, r in self._inputs):
            quiet = now - self._received.get(role, 0) > self._stale_ns
            key = f"{role}_silent"
            assessment[key] = float(bool(assessment.get(key, 0.0)) or quiet)
        silent = [n for n in ("micro", "load", "stage") if assessment.get(f"{n}_silent")]
        bad = {k: v for k, v in self.core.counters.items() if v}
        level = DiagnosticStatus.OK
        message = "ok"
        if silent:
            level, message = DiagnosticStatus.WARN, f"silent: {', '.join(silent)}"
        if bad:
            level = DiagnosticStatus.WARN
            message = (message + "; " if message != "ok" else "") + "dropped or flagged input"
        values = [KeyValue(key=k, value=f"{v:.6g}") for k, v in assessment.items()]
        values += [KeyValue(key=k, value=str(v)) for k, v in bad.items()]
        values.append(KeyValue(key="warnings", value=str(self._warnings)))
        if self._withheld:
            level = DiagnosticStatus.WARN
            values.append(KeyValue(key="warnings_withheld_late", value=str(self._withheld)))
        if self._delay_last_ns is not None:
            # From the evidence sample's arrival to the warning's publication.
            values.append(KeyValue(key="warning_delay_last_ms", value=f"{self._delay_last_ns * 1e-6:.3g}"))
            values.append(KeyValue(key="warning_delay_max_ms", value=f"{self._delay_max_ns * 1e-6:.3g}"))
        status = DiagnosticStatus(
            level=level, name="slip_detector", message=message, hardware_id="fingertip", values=values
        )
        self._state.publish(status)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(array)


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(SlipDetectorNode, args, name="slip_detector"))


if __name__ == "__main__":
    main()
