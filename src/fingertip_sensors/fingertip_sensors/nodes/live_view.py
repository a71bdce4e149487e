"""``live_view``: a Foxglove WebSocket server (foxglove-sdk) forwarding the session's topics live.

Each topic in ``topics`` is taken up once a publisher appears (its type from the graph), as
``bag_record`` does: a Foxglove channel is advertised with the ``ros2msg`` schema (the full
definition, dependencies appended) and message encoding ``cdr``, and every message's CDR bytes
go out unchanged, so Foxglove decodes them as it decodes a ROS 2 bag. The server binds to
127.0.0.1 by default; the shipped layout (share/fingertip_sensors/layouts/fingertip.json) plots
the forces, the model and the warnings. Connect the Foxglove app to ``ws://127.0.0.1:8765``.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import foxglove
from fingertip_model.ros.entry import StartupError, run_node
from fingertip_model.ros.messages import message_class
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from fingertip_model import topics
from fingertip_sensors.bags.reader import BagError
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore, message_definition
from fingertip_sensors.session.plan import LIVE_VIEW_TOPICS

_SPECS = [
    ParameterSpec(
        "host",
        "127.0.0.1",
        "Address the WebSocket server binds (loopback: only this machine) [-]",
        check=lambda v: None if v else "an address",
    ),
    ParameterSpec("port", 8765, "TCP port of the WebSocket server [-]", low=1, high=65535),
    ParameterSpec("topics", [topics.absolute(t) for t in LIVE_VIEW_TOPICS], "Topics forwarded [-]"),
    ParameterSpec(
        "discovery_period",
        0.2,
        "How often topics without a publisher are looked for [s]",
        low=0.01,
        high=60.0,
    ),
]


def _qos(infos: list[Any]) -> QoSProfile:
    """What the publishers offer: best effort if any of them is, transient local if all are."""
    best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
    latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=100,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class LiveViewNode(Node):
    def __init__(self) -> None:
        super().__init__("live_view")
        self.params = p = ParameterSet(self, _SPECS)
        try:
            self.server = foxglove.start_server(name="fingertip slip suite", host=p["host"], port=p["port"])
        except Exception as error:  # the SDK raises its own error types for a port it cannot bind
            raise StartupError(
                f"parameter port={p['port']} refused: cannot serve on {p['host']}:{p['port']} ({error})"
            ) from error
        self._store = make_typestore(interface_dirs())
        self._pending = list(p["topics"])
        self._channels: dict[str, foxglove.Channel] = {}
        self._subs: dict[str, Any] = {}
        self.forwarded: dict[str, int] = {}
        self.create_timer(p["discovery_period"], self._discover)
        self.get_logger().info(
            f"Foxglove WebSocket server on ws://{p['host']}:{self.server.port}; "
            f"forwarding {len(self._pending)} topics as they appear"
        )

    def _discover(self) -> None:
        for topic in list(self._pending):
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            msgtype = infos[0].topic_type
            try:
                definition, _ = message_definition(self._store, msgtype)
                cls = message_class(msgtype)
            except (BagError, LookupError) as err:
                self.get_logger().error(f"cannot forward {topic} of type {msgtype}: {err}")
                self._pending.remove(topic)
                continue
            channel = foxglove.Channel(
                topic,
                message_encoding="cdr",
                schema=foxglove.Schema(name=msgtype, encoding="ros2msg", data=definition.encode()),
            )
            self._channels[topic] = channel
            self.forwarded[topic] = 0
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic, c=channel: self._forward(t, c, data), _qos(infos), raw=True
            )
            self._pending.remove(topic)
            self.get_logger().info(f"forwarding {topic} ({msgtype})")

    def _forward(self, topic: str, channel: foxglove.Channel, data: bytes) -> None:
        channel.log(bytes(data), log_time=time.time_ns())
        self.forwarded[topic] += 1

    def destroy_node(self) -> None:
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(LiveViewNode, args, name="live_view"))


if __name__ == "__main__":
    main()
