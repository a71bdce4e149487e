"""The bundled bags read by a second, independent reader (mcap + mcap_ros2) give the same messages
as rosbags does, and their ground truth is where the README says."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from fingertip_sensors.bags.reader import open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore, register_bag_types
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = sorted(p for p in (ROOT / "bags").iterdir() if (p / "metadata.yaml").exists())


def test_bundled_bags_exist_and_fit_the_size_budget() -> None:
    assert {p.name for p in BUNDLED} >= {"paper", "press_no_drag", "sensor_faults"}
    assert sum(f.stat().st_size for f in (ROOT / "bags").rglob("*") if f.is_file()) < 20 * 2**20


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return bool(a == b)


@pytest.mark.parametrize("bag", BUNDLED, ids=[p.name for p in BUNDLED])
def test_second_reader_gets_the_same_messages(bag: Path) -> None:
    store = make_typestore(interface_dirs())
    with open_bag(bag) as b:
        register_bag_types(store, b)
        ours = [(m.topic, m.timestamp, m.data, b.topics[m.topic].msgtype) for m in b.messages()]
    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as handle:
        theirs = list(
            make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                log_time_order=True
            )
        )
    assert len(theirs) == len(ours)
    for (topic, stamp, data, msgtype), (_, channel, message, decoded) in zip(ours, theirs, strict=True):
        assert (channel.topic, message.log_time, bytes(message.data)) == (topic, stamp, data)
        mine = store.deserialize_cdr(data, msgtype)
        assert decoded.header.stamp.sec == mine.header.stamp.sec
        assert decoded.header.stamp.nanosec == mine.header.stamp.nanosec
        if msgtype.endswith("WrenchStamped"):
            for axis in ("x", "y", "z"):
                assert _same(getattr(decoded.wrench.force, axis), getattr(mine.wrench.force, axis))
                assert _same(getattr(decoded.wrench.torque, axis), getattr(mine.wrench.torque, axis))
        elif msgtype.endswith("SlipEvent"):
            assert (decoded.kind, decoded.cantilever) == (mine.kind, mine.cantilever)
        elif msgtype.endswith("PointStamped"):
            assert (decoded.point.x, decoded.point.z) == (mine.point.x, mine.point.z)


def test_ground_truth_matches_the_scenes() -> None:
    def events(name: str) -> list[tuple[int, int]]:
        store = make_typestore(interface_dirs())
        with open_bag(ROOT / "bags" / name) as b:
            msgs = b.messages(["/fingertip/ground_truth/slip_events"])
            return [
                (e.kind, e.cantilever)
                for e in (store.deserialize_cdr(m.data, "fingertip_msgs/msg/SlipEvent") for m in msgs)
            ]

    assert events("press_no_drag") == []  # the false-alarm recording: no slip at all
    paper = events("paper")
    assert paper[-1] == (2, 0) and (1, 0) in paper  # gross slip last, the centre slid
