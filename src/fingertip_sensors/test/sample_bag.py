"""Short sample bags written with ``rosbags`` itself (either storage, metadata version 8 or 9).

The bag tests' "freshly written" input, independent of this suite's own writer: two WrenchStamped
streams at a chosen rate plus a few custom ``SlipEvent`` messages, so that a custom type travels
through every path. Message contents are a deterministic counter, not physics.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from fingertip_sensors.bags.qos import rosbags_qos
from fingertip_sensors.bags.typestore import message_definition
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore

from fingertip_model import topics

__all__ = ["SENSOR_QOS", "SampleTopics", "write_sample_bag"]

WRENCH = "geometry_msgs/msg/WrenchStamped"
SLIP_EVENT = "fingertip_msgs/msg/SlipEvent"

# What a sensor driver offers (docs/CONVENTIONS.md), as a bag stores it.
SENSOR_QOS = rosbags_qos(topics.SENSOR_PUBLISHER)


class SampleTopics:
    """Topic names of a sample bag, as a recorder in the root namespace stores them."""

    MICRO = topics.absolute(topics.MICRO_SENSOR)
    LOAD_CELL = topics.absolute(topics.LOAD_CELL)
    EVENTS = topics.absolute(topics.GROUND_TRUTH)


def write_sample_bag(
    path: str | Path,
    store: Typestore,
    *,
    storage: Literal["mcap", "sqlite3"] = "mcap",
    version: Literal[8, 9] = 9,
    rate_hz: float = 1000.0,
    duration_s: float = 0.5,
    start_ns: int = 1_700_000_000_000_000_000,
    events: Sequence[float] = (0.1, 0.2, 0.3),
    store_definitions: bool = True,
) -> int:
    """Write a sample bag; return its message count. ``store`` must know ``fingertip_msgs``."""
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    period_ns = round(1e9 / rate_hz)
    count = 0
    with Writer(Path(path), version=version, storage_plugin=plugin) as writer:
        conns: dict[str, Any] = {}
        for topic, msgtype in (
            (SampleTopics.MICRO, WRENCH),
            (SampleTopics.LOAD_CELL, WRENCH),
            (SampleTopics.EVENTS, SLIP_EVENT),
        ):
            msgdef, digest = message_definition(store, msgtype) if store_definitions else ("", "")
            conns[topic] = writer.add_connection(
                topic,
                msgtype,
                msgdef=msgdef,
                rihs01=digest or "RIHS01_" + "0" * 64,
                offered_qos_profiles=[SENSOR_QOS],
            )
        records: list[tuple[int, str, bytes]] = []
        n = round(duration_s * rate_hz)
        for i in range(n):
            t = start_ns + i * period_ns
            records.append((t, SampleTopics.MICRO, _wrench(store, t, 0.001 * i, "micro")))
            # The load cell runs a quarter period later, as two free-running devices would.
            records.append((t + period_ns // 4, SampleTopics.LOAD_CELL, _wrench(store, t, -0.002 * i, "pd3")))
        for k, at in enumerate(events):
            t = start_ns + round(at * 1e9)
            records.append((t, SampleTopics.EVENTS, _event(store, t, k)))
        for t, topic, data in sorted(records, key=lambda r: r[0]):
            writer.write(conns[topic], t, data)
            count += 1
    return count


def _stamp(store: Typestore, t_ns: int) -> Any:
    sec, nsec = divmod(t_ns, 1_000_000_000)
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def _wrench(store: Typestore, t_ns: int, value: float, frame: str) -> bytes:
    types = store.types
    msg = types[WRENCH](
        header=types["std_msgs/msg/Header"](stamp=_stamp(store, t_ns), frame_id=frame),
        wrench=types["geometry_msgs/msg/Wrench"](
            force=types["geometry_msgs/msg/Vector3"](x=value, y=float("nan"), z=1.0 + value),
            torque=types["geometry_msgs/msg/Vector3"](x=float("nan"), y=value * 1e-3, z=float("nan")),
        ),
    )
    return bytes(store.serialize_cdr(msg, WRENCH))


def _event(store: Typestore, t_ns: int, k: int) -> bytes:
    types = store.types
    msg = types[SLIP_EVENT](
        header=types["std_msgs/msg/Header"](stamp=_stamp(store, t_ns), frame_id="truth"),
        kind=0,
        cantilever=k - 1,
    )
    return bytes(store.serialize_cdr(msg, SLIP_EVENT))
