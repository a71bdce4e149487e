"""The detector's view of a bag: its force, stage and ground-truth samples in recorded order.

Topics are recognised by their suite names (``fingertip_model.topics``) under any namespace.
A message that cannot be decoded is counted and skipped, never fatal.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fingertip_model import topics
from fingertip_sensors.bags.qos import rosbags_qos
from fingertip_sensors.bags.reader import open_bag
from fingertip_sensors.bags.typestore import (
    interface_dirs,
    make_typestore,
    message_definition,
    register_bag_types,
)
from fingertip_sensors.bags.writer import McapBagWriter

__all__ = ["BagSample", "read_bag", "write_streams"]

START_NS = 1_700_000_000_000_000_000
_ROLES = {
    topics.MICRO_SENSOR: "micro",
    topics.LOAD_CELL: "load",
    topics.STAGE: "stage",
    topics.GROUND_TRUTH: "truth",
}


@dataclass(frozen=True)
class BagSample:
    """One decoded sample: role (micro, load, stage, truth), header stamp [s] and its values
    (force.x, force.z, torque.y | point.x, point.z | kind, cantilever)."""

    role: str
    stamp: float
    values: tuple[float, ...]


@dataclass
class BagRead:
    samples: list[BagSample]
    undecodable: int = 0
    roles: dict[str, str] = field(default_factory=dict)  # role -> topic


def _role(topic: str) -> str | None:
    for name, role in _ROLES.items():
        if topic == topics.absolute(name) or topic.endswith("/" + name):
            return role
    return None


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def read_bag(path: str | Path) -> BagRead:
    """Every suite sample of the bag, in the bag's (receive-time) order."""
    out = BagRead([])
    with open_bag(path) as bag:
        store = make_typestore(interface_dirs())
        register_bag_types(store, bag)
        wanted = {}
        for topic, info in bag.topics.items():
            role = _role(topic)
            if role is not None and role not in out.roles:
                wanted[topic] = (role, info.msgtype)
                out.roles[role] = topic
        for message in bag.messages(list(wanted)):
            role, msgtype = wanted[message.topic]
            try:
                msg: Any = store.deserialize_cdr(message.data, msgtype)
                if role in ("micro", "load"):
                    w = msg.wrench
                    values: tuple[float, ...] = (w.force.x, w.force.z, w.torque.y)
                elif role == "stage":
                    values = (msg.point.x, msg.point.z)
                else:
                    values = (float(msg.kind), float(msg.cantilever))
                out.samples.append(BagSample(role, _stamp(msg.header), values))
            except Exception:
                out.undecodable += 1
    return out


def _header(store: Any, t: float, frame: str) -> Any:
    sec, nsec = divmod(START_NS + round(float(t) * 1e9), 1_000_000_000)
    types = store.types
    return types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
    )


def _records(store: Any, streams: Any) -> Iterator[tuple[float, str, bytes]]:
    types = store.types
    vec = types["geometry_msgs/msg/Vector3"]
    nan = float("nan")
    for name, frame, rows in (
        (topics.MICRO_SENSOR, "micro_sensor", streams.micro),
        (topics.LOAD_CELL, "load_cell", streams.load),
    ):
        for t, fx, fz, my in rows:
            msg = types["geometry_msgs/msg/WrenchStamped"](
                header=_header(store, t, frame),
                wrench=types["geometry_msgs/msg/Wrench"](
                    force=vec(x=float(fx), y=nan, z=float(fz)), torque=vec(x=nan, y=float(my), z=nan)
                ),
            )
            yield t, topics.absolute(name), bytes(store.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))
    for t, s, d in streams.stage:
        msg = types["geometry_msgs/msg/PointStamped"](
            header=_header(store, t, "stage"),
            point=types["geometry_msgs/msg/Point"](x=float(s), y=0.0, z=float(d)),
        )
        yield (
            t,
            topics.absolute(topics.STAGE),
            bytes(store.serialize_cdr(msg, "geometry_msgs/msg/PointStamped")),
        )
    for t, kind, k in streams.events:
        msg = types["fingertip_msgs/msg/SlipEvent"](
            header=_header(store, t, "ground_truth"), kind=kind, cantilever=k
        )
        yield (
            t,
            topics.absolute(topics.GROUND_TRUTH),
            bytes(store.serialize_cdr(msg, "fingertip_msgs/msg/SlipEvent")),
        )


def write_streams(path: Path, streams: Any) -> None:
    """Write sampled streams (``trials.Streams``) as a rosbag2 bag at ``path`` (replaced)."""
    import shutil  # noqa: PLC0415

    if path.exists():
        shutil.rmtree(path)
    store = make_typestore(interface_dirs())
    records = sorted(_records(store, streams), key=lambda r: r[0])
    with McapBagWriter(path, compression="zstd", chunk_size=512 * 1024) as writer:
        for name, msgtype in (
            (topics.MICRO_SENSOR, "geometry_msgs/msg/WrenchStamped"),
            (topics.LOAD_CELL, "geometry_msgs/msg/WrenchStamped"),
            (topics.STAGE, "geometry_msgs/msg/PointStamped"),
            (topics.GROUND_TRUTH, "fingertip_msgs/msg/SlipEvent"),
        ):
            msgdef, digest = message_definition(store, msgtype)
            writer.add_topic(
                topics.absolute(name), msgtype, msgdef, digest, [rosbags_qos(topics.SENSOR_PUBLISHER)]
            )
        for t, topic, data in records:
            writer.write(topic, START_NS + round(float(t) * 1e9), data)
