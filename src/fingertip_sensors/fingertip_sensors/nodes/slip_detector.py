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
far more CPU than the core's work on it (doc/detection.md, "The node").
"""

from __future__ import annotations

import math
import struct
import sys
import threading
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from fingertip_model.ros.entry import StartupError, run_node
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec
from fingertip_model.ros.polling import Polled, spin_inputs, take_waiting
from fingertip_model.ros.qos import EVENTS, LATCHED
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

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
        "stale_after", 0.25, "a sensor this far behind the newest stamp is silent [s]", low=0.001, high=60.0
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
        self._pub = self.create_publisher(SlipWarning, topics.SLIP_WARNING, EVENTS)
        self._state = self.create_publisher(DiagnosticStatus, topics.SLIP_STATE, LATCHED)
        self._diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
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
            batch: list[tuple[float, int, str, tuple[float, ...]]] = []
            for sub, role in self._inputs:
                for data in take_waiting(sub, _TAKE_MAX):
                    sample = self._sample(role, data)
                    if sample is not None:
                        batch.append((sample[0], len(batch), role, sample[1]))
            if len(batch) > 1:
                batch.sort()
            for stamp, _seq, role, values in batch:
                self._push(role, stamp, values)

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

    def _on_input(self, role: str) -> Callable[[bytes], None]:
        """The executor's callback for one input (input_period 0)."""

        def callback(data: bytes) -> None:
            sample = self._sample(role, data)
            if sample is not None:
                self._push(role, *sample)

        return callback

    def _push(self, role: str, stamp: float, values: tuple[float, ...]) -> None:
        if role == "stage":
            out = self.core.stage(stamp, *values)
        elif role == "micro":
            out = self.core.micro(stamp, *values)
        else:
            out = self.core.load(stamp, *values)
        for warning in out:
            self._publish(warning)

    def _publish(self, w: DetectorWarning) -> None:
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
        self.get_logger().info(
            f"warning kind {w.kind} source {w.source} at {w.stamp:.4f} s, lead "
            f"{w.lead_time:.3f} s, evidence {w.evidence}"
        )
        self._publish_report()

    def _report(self) -> None:
        with self._lock:
            self._publish_report()

    def _publish_report(self) -> None:
        assessment = self.core.assessment()
        silent = [n for n in ("micro", "load") if assessment[f"{n}_silent"]]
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
