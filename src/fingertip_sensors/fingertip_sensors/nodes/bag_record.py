"""bag_record: subscribe to topics raw and write them to a rosbag2 MCAP bag with their definitions.

Topics are subscribed once the graph shows a publisher (the type comes from the graph), with a QoS
adapted to the publishers' offers, which are stored in the bag for the replay. The writing is
``bags.writer.McapBagWriter``; the definitions come from ``bags.typestore``. SIGINT and SIGTERM
only set a flag (no I/O in the handler): the node's own loop then closes the bag, leaving a
complete one. A periodic flush bounds what a hard kill can lose. See ``doc/bags.md``.

Exit status: 0 after a clean stop, 1 when the bag cannot be written, 2 for a bad parameter.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from types import FrameType
from typing import Any

from fingertip_model.ros import qos
from fingertip_model.ros.entry import StartupError, run_node
from fingertip_model.ros.messages import message_class
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from fingertip_model import topics
from fingertip_sensors.bags.qos import subscription_choice
from fingertip_sensors.bags.reader import BagError
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore, message_definition
from fingertip_sensors.bags.writer import McapBagWriter

_SPECS = [
    ParameterSpec("output", "", "directory of the new rosbag2 bag; must not exist yet [-]"),
    ParameterSpec(
        "topics",
        [],
        "absolute names of the topics to record [-]; at least one",
        value_type=Parameter.Type.STRING_ARRAY,
    ),
    ParameterSpec(
        "flush_period",
        0.5,
        "close the MCAP chunk and flush to the OS this often [s], (0, 60]",
        low=0.001,
        high=60.0,
    ),
    ParameterSpec(
        "discovery_period",
        0.1,
        "look for publishers of missing topics this often [s], (0, 10]",
        low=0.001,
        high=10.0,
    ),
    ParameterSpec(
        "compression",
        "zstd",
        "MCAP chunk compression: none, zstd or lz4 [-]",
        choices=("none", "zstd", "lz4"),
    ),
    ParameterSpec(
        "max_duration",
        0.0,
        "stop by itself after this long [s], >= 0; 0: until a signal",
        low=0.0,
        high=math.inf,
    ),
    # Keep all by default: after an outage a reliable publisher resends its whole backlog at once,
    # faster than this Python recorder writes; a keep-last queue would drop (and acknowledge) what
    # it has not written yet. Fast DDS bounds a keep-all queue (max_samples, 5000 by default,
    # 100 000 in config/fastdds_two_hosts.xml); beyond it the reader stops acknowledging and the
    # publisher's own history must hold the rest.
    ParameterSpec(
        "depth",
        0,
        "subscription queue depth [messages], >= 0; 0: keep all (nothing a reliable publisher sends "
        "is dropped by the recorder's queue)",
        low=0,
        high=math.inf,
    ),
]


class BagRecordNode(Node):
    """Records the requested topics until a signal (or ``max_duration``), then finishes the bag."""

    def __init__(self) -> None:
        super().__init__("bag_record")
        # Collect every bad start-up value, so that the exit (status 2) reports all of them.
        parameters = ParameterSet(self, _SPECS, collect_errors=True)
        self.params, errors = parameters.values, parameters.errors
        # Empty defaults that must be given, checked here: a check on the spec would refuse the default.
        if not self.params["topics"]:
            errors.append("parameter topics is empty; expected at least one absolute topic name")
        if not self.params["output"]:
            errors.append("parameter output is empty; expected the path of a new bag directory")
        if errors:
            raise StartupError(*errors)
        self.stop_requested = threading.Event()
        self._lock = threading.Lock()
        self._pending = [topics.absolute(t) for t in self.params["topics"]]
        self._subs: dict[str, Any] = {}
        try:
            self._store = make_typestore(interface_dirs())
            self._writer: McapBagWriter | None = McapBagWriter(
                self.params["output"], compression=self.params["compression"]
            )
        except BagError as err:
            raise StartupError(str(err), status=1) from err
        self._started = time.monotonic()
        self.create_timer(self.params["discovery_period"], self._discover)
        self.create_timer(self.params["flush_period"], self._flush)
        self._discover()
        self.get_logger().info(f"recording {self._pending} into {self.params['output']}")

    def _discover(self) -> None:
        if self.params["max_duration"] > 0 and time.monotonic() - self._started > self.params["max_duration"]:
            self.stop_requested.set()
        for topic in list(self._pending):
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            msgtype = infos[0].topic_type
            try:
                msgdef, type_hash = message_definition(self._store, msgtype)
                cls = message_class(msgtype)
            except (BagError, LookupError) as err:
                self.get_logger().error(f"cannot record {topic} of type {msgtype}: {err}")
                self._pending.remove(topic)
                continue
            offers = [_to_rosbags_qos(i.qos_profile) for i in infos]
            with self._lock:
                assert self._writer is not None
                self._writer.add_topic(topic, msgtype, msgdef, type_hash, offers)
            self._subs[topic] = self.create_subscription(
                cls,
                topic,
                lambda data, t=topic: self._on_message(t, data),
                self._request_qos(offers),
                raw=True,
            )
            self._pending.remove(topic)
            self.get_logger().info(f"subscribed to {topic} ({msgtype})")

    def _request_qos(self, offers: list[Qos]) -> QoSProfile:
        return qos.profile(subscription_choice(offers, self.params["depth"]))

    def _on_message(self, topic: str, data: bytes) -> None:
        stamp = self.get_clock().now().nanoseconds
        with self._lock:
            if self._writer is not None:
                self._writer.write(topic, stamp, bytes(data))

    def _flush(self) -> None:
        with self._lock:
            if self._writer is not None:
                self._writer.flush()

    def spin(self, executor: Executor) -> int:
        """Record until SIGINT/SIGTERM (or max_duration), then close the bag; the exit status."""

        def _on_signal(signum: int, frame: FrameType | None) -> None:
            self.stop_requested.set()  # only a flag: the bag is closed by the loop below

        signal.signal(signal.SIGINT, _on_signal)
        signal.signal(signal.SIGTERM, _on_signal)
        try:
            while not self.stop_requested.is_set():
                executor.spin_once(timeout_sec=0.05)
        finally:
            self.close()
        return 0

    def close(self) -> None:
        """Finish the bag (footer, summary, metadata.yaml) and log what it holds."""
        with self._lock:
            writer, self._writer = self._writer, None
        if writer is None:
            return
        writer.close()
        counts = writer.topic_counts
        self.get_logger().info(
            f"wrote {writer.message_count} messages to {writer.path}: "
            + ", ".join(f"{t}: {n}" for t, n in counts.items())
            + (f"; never saw a publisher of {self._pending}" if self._pending else "")
        )


def _to_rosbags_qos(profile: QoSProfile) -> Qos:
    def t(duration: Any) -> QosTime:
        sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(
        QosHistory(int(profile.history)),
        int(profile.depth),
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        t(profile.deadline),
        t(profile.lifespan),
        QosLiveliness(int(profile.liveliness)),
        t(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


def main(args: list[str] | None = None) -> None:
    """Entry point: record until SIGINT/SIGTERM (or max_duration), then close the bag."""
    # rclpy's own handlers would end the spin with an exception; the node's only set a flag.
    sys.exit(run_node(BagRecordNode, args, name="bag_record",
                      signal_handler_options=SignalHandlerOptions.NO))


if __name__ == "__main__":
    main()
