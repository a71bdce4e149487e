"""The pure bag core without a ROS graph: reading, validation, selection, timing maths, writing."""

from __future__ import annotations

import itertools
import math
import sqlite3
from pathlib import Path
from typing import Any

import pytest
from fingertip_model.topics import QosChoice
from fingertip_sensors.bags.playback import (
    PlaybackClock,
    merge_offers,
    output_topic,
    parse_remaps,
    playback_window,
    select_topics,
)
from fingertip_sensors.bags.qos import REPLAY_FALLBACK, publisher_choice, rosbags_qos, subscription_choice
from fingertip_sensors.bags.reader import BagError, open_bag
from fingertip_sensors.bags.typestore import (
    interface_dirs,
    make_typestore,
    message_definition,
    register_bag_types,
    unknown_types,
)
from fingertip_sensors.bags.writer import McapBagWriter
from hypothesis import given
from hypothesis import strategies as st
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from sample_bag import SENSOR_QOS, SampleTopics, write_sample_bag

EVENT = "fingertip_msgs/msg/SlipEvent"


@pytest.fixture(scope="module")
def store() -> Any:
    return make_typestore(interface_dirs())


@pytest.mark.parametrize(("storage", "version"), [("mcap", 9), ("mcap", 8), ("sqlite3", 9), ("sqlite3", 8)])
def test_reads_both_storages_and_versions_in_time_order(
    tmp_path: Path, store: Any, storage: Any, version: Any
) -> None:
    count = write_sample_bag(tmp_path / "b", store, storage=storage, version=version, duration_s=0.05)
    with open_bag(tmp_path / "b") as bag:
        assert (bag.storage, bag.version, bag.message_count) == (storage, version, count)
        messages = list(bag.messages())
        assert len(messages) == count
        assert [m.timestamp for m in messages] == sorted(m.timestamp for m in messages)
        assert bag.topics[SampleTopics.EVENTS].msgtype == EVENT
        assert bag.topics[SampleTopics.MICRO].qos == (SENSOR_QOS,)
        event = store.deserialize_cdr(next(m.data for m in messages if m.topic == SampleTopics.EVENTS), EVENT)
        assert event.header.frame_id == "truth"


def test_bare_storage_file_opens(tmp_path: Path, store: Any) -> None:
    write_sample_bag(tmp_path / "b", store, duration_s=0.02)
    with open_bag(tmp_path / "b" / "b.mcap") as bag:
        assert bag.version is None and bag.message_count == 43


def test_custom_type_from_stored_definition_only(tmp_path: Path, store: Any) -> None:
    write_sample_bag(tmp_path / "b", store, duration_s=0.01)
    bare = make_typestore()  # no package .msg files: SlipEvent is known only from the bag
    with open_bag(tmp_path / "b") as bag:
        assert unknown_types(bare, bag) == {SampleTopics.EVENTS: EVENT}
        assert register_bag_types(bare, bag) == [EVENT]
        assert unknown_types(bare, bag) == {}
        assert bare.hash_rihs01(EVENT) == store.hash_rihs01(EVENT)


def test_unknown_type_without_definition_is_reported(tmp_path: Path, store: Any) -> None:
    write_sample_bag(tmp_path / "b", store, storage="sqlite3", duration_s=0.01, store_definitions=False)
    bare = make_typestore()
    with open_bag(tmp_path / "b") as bag:
        register_bag_types(bare, bag)
        assert unknown_types(bare, bag) == {SampleTopics.EVENTS: EVENT}


def test_missing_corrupt_and_unsupported_inputs_are_refused(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="does not exist"):
        open_bag(tmp_path / "nope")
    (tmp_path / "junk.mcap").write_bytes(b"not a bag at all")
    with pytest.raises(BagError, match="neither MCAP nor sqlite3"):
        open_bag(tmp_path / "junk.mcap")
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(BagError, match=r"expected \.mcap or \.db3"):
        open_bag(tmp_path / "x.txt")
    db = tmp_path / "bad.db3"
    sqlite3.connect(db).execute("create table t (x)").connection.commit()
    with pytest.raises(BagError, match="cannot read bag"):
        open_bag(db)


def test_truncated_mcap_is_salvaged_and_says_where(tmp_path: Path, store: Any) -> None:
    write_sample_bag(tmp_path / "b", store, duration_s=0.5)
    with open_bag(tmp_path / "b") as bag, McapBagWriter(tmp_path / "small", chunk_size=4096) as writer:
        for t in bag.topics.values():
            writer.add_topic(t.name, t.msgtype, t.msgdef, t.type_hash, t.qos)
        full = list(bag.messages())
        for m in full:
            writer.write(m.topic, m.timestamp, m.data)
    data = writer.storage_file.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with open_bag(cut) as bag:
        assert bag.truncation is not None
        assert f"of {len(data) * 2 // 3}" in bag.truncation.describe()
        part = list(bag.messages())
    assert 0 < len(part) < len(full)
    assert part == full[: len(part)]
    cut.write_bytes(data[:40])
    with pytest.raises(BagError, match="no readable message"):
        open_bag(cut)


def test_writer_round_trip_flush_and_kill(tmp_path: Path, store: Any) -> None:
    msgdef, digest = message_definition(store, EVENT)
    writer = McapBagWriter(tmp_path / "rec", chunk_size=4096)
    writer.add_topic("/e", EVENT, msgdef, digest, [SENSOR_QOS])
    payloads = [bytes(store.serialize_cdr(_event(store, i), EVENT)) for i in range(300)]
    for i, p in enumerate(payloads[:200]):
        writer.write("/e", 1000 + i, p)
    writer.flush()
    # Without close(): what a hard kill leaves. Everything up to the flush must read back.
    with open_bag(tmp_path / "rec") as bag:
        assert [m.data for m in bag.messages()] == payloads[:200]
    for i, p in enumerate(payloads[200:], start=200):
        writer.write("/e", 1000 + i, p)
    writer.close()
    with open_bag(tmp_path / "rec") as bag:
        assert bag.truncation is None and bag.version == 9
        assert [m.data for m in bag.messages()] == payloads
        assert bag.topics["/e"].type_hash == digest and bag.topics["/e"].qos == (SENSOR_QOS,)
    with pytest.raises(BagError, match="exists already"):
        McapBagWriter(tmp_path / "rec")


def test_select_topics_filters_like_ros2_bag_play() -> None:
    topics = ["/a/wrench", "/b/wrench", "/clock_like", "/events"]
    assert select_topics(topics) == topics
    assert select_topics(topics, include=["a/wrench"]) == ["/a/wrench"]
    assert select_topics(topics, include_regex="wrench$", exclude=["/b/wrench"]) == ["/a/wrench"]
    assert select_topics(topics, exclude_regex="^/(a|b)/") == ["/clock_like", "/events"]
    with pytest.raises(ValueError, match="matches none"):
        select_topics(topics, include_regex="nothing")
    with pytest.raises(ValueError, match="does not have"):
        select_topics(topics, include=["/missing"])
    with pytest.raises(ValueError, match="not a regular expression"):
        select_topics(topics, include_regex="(")


def test_remaps_and_window() -> None:
    remaps = parse_remaps(["a/wrench:=/left/wrench"])
    assert output_topic("/a/wrench", remaps) == "/left/wrench"
    assert output_topic("/b", remaps) == "/b"
    with pytest.raises(ValueError, match="remap"):
        parse_remaps(["no-separator"])
    window = playback_window(10**9, 3 * 10**9, 0.5, 1.0)
    assert (window.start_ns, window.stop_ns) == (1_500_000_000, 2_500_000_000)
    assert playback_window(0, 100, 0.0, 0.0).stop_ns == 101
    with pytest.raises(ValueError, match="start_offset"):
        playback_window(0, 10**9, 2.0, 0.0)
    with pytest.raises(ValueError, match="duration"):
        playback_window(0, 10**9, 0.0, -1.0)


def test_merge_offers() -> None:
    assert merge_offers([]) is None
    assert merge_offers([SENSOR_QOS, SENSOR_QOS]) == SENSOR_QOS
    best_effort = SENSOR_QOS._replace(reliability=QosReliability.BEST_EFFORT, depth=5)
    merged = merge_offers([SENSOR_QOS, best_effort])
    assert merged is not None and merged.reliability == QosReliability.BEST_EFFORT and merged.depth == 100


def test_a_replay_offers_what_the_bag_recorded() -> None:
    latched, keep_all = QosChoice("reliable", 1, "transient_local"), QosChoice("reliable", 0)
    for choice in (QosChoice("reliable", 100), QosChoice("best_effort", 5), latched, keep_all):
        assert publisher_choice(rosbags_qos(choice)) == choice
    assert publisher_choice(None) == REPLAY_FALLBACK
    # Discovery data carries no history: the bag holds UNKNOWN/0, the replay keeps a deep history.
    unknown = SENSOR_QOS._replace(history=QosHistory.UNKNOWN, depth=0)
    assert publisher_choice(unknown) == QosChoice("reliable", REPLAY_FALLBACK.depth)
    assert publisher_choice(SENSOR_QOS._replace(depth=0)).depth == REPLAY_FALLBACK.depth


def test_a_recorder_asks_only_for_what_every_publisher_offers() -> None:
    latched = SENSOR_QOS._replace(durability=QosDurability.TRANSIENT_LOCAL)
    best_effort = SENSOR_QOS._replace(reliability=QosReliability.BEST_EFFORT)
    assert subscription_choice([latched, latched], 1000) == QosChoice("reliable", 1000, "transient_local")
    assert subscription_choice([latched, best_effort], 7) == QosChoice("best_effort", 7, "volatile")


def test_clock_rate_pause_and_rate_change() -> None:
    clock = PlaybackClock(1_000, wall_now=10.0, rate=2.0)
    assert clock.wall_time(1_000 + 10**9) == pytest.approx(10.5)
    clock.pause(10.25)
    assert clock.bag_time(99.0) == 1_000 + 500_000_000
    assert math.isinf(clock.wall_time(2_000_000_000))
    clock.resume(20.0)
    assert clock.bag_time(20.25) == 1_000 + 1_000_000_000
    clock.set_rate(1.0, 20.25)
    assert clock.wall_time(1_000 + 2 * 10**9) == pytest.approx(21.25)
    with pytest.raises(ValueError, match="rate"):
        clock.set_rate(0.0, 21.0)


@given(
    rate=st.floats(0.01, 100.0),
    stamps=st.lists(st.integers(0, 10**10), min_size=2, max_size=20),
    pause_at=st.floats(0.0, 5.0),
    pause_for=st.floats(0.0, 5.0),
)
def test_clock_keeps_order_and_spacing_through_a_pause(
    rate: float, stamps: list[int], pause_at: float, pause_for: float
) -> None:
    stamps.sort()
    clock = PlaybackClock(stamps[0], 0.0, rate)
    clock.pause(pause_at)
    clock.resume(pause_at + pause_for)
    due = [clock.wall_time(s) for s in stamps]
    assert due == sorted(due)
    for (a, b), (ta, tb) in zip(itertools.pairwise(stamps), itertools.pairwise(due), strict=True):
        assert tb - ta == pytest.approx((b - a) * 1e-9 / rate, abs=1e-6)


def _event(store: Any, i: int) -> Any:
    t = store.types
    return t[EVENT](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id="x"
        ),
        kind=2,
        cantilever=i,
    )
