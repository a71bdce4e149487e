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


# --- writer split, damaged and lying bags, reindex ----------------------------------------------

WRENCH = "geometry_msgs/msg/WrenchStamped"


def _wrench_bag(path: Path, store: Any, count: int = 2000, **writer: Any) -> list[tuple[str, int, bytes]]:
    """A bag of ``count`` WrenchStamped messages on two topics, 1 ms apart, in small chunks."""
    msgdef, digest = message_definition(store, WRENCH)
    sample = bytes(store.serialize_cdr(store.types[WRENCH](
        header=store.types["std_msgs/msg/Header"](
            stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="f"),
        wrench=store.types["geometry_msgs/msg/Wrench"](
            force=store.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            torque=store.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))), WRENCH))
    written = []
    with McapBagWriter(path, chunk_size=writer.pop("chunk_size", 4096), **writer) as w:
        for topic in ("/a", "/b"):
            w.add_topic(topic, WRENCH, msgdef, digest, [SENSOR_QOS])
        for i in range(count):
            topic, stamp = ("/a", "/b")[i % 2], 10**18 + i * 1_000_000
            data = sample[:-8] + i.to_bytes(8, "little")  # distinct payloads: torque.z counts
            w.write(topic, stamp, data)
            written.append((topic, stamp, data))
    return written


def test_split_by_size_and_duration_gives_rosbag2_files(tmp_path: Path, store: Any) -> None:
    from mcap.reader import make_reader  # noqa: PLC0415
    from rosbags.rosbag2 import Reader  # noqa: PLC0415

    written = _wrench_bag(tmp_path / "size", store, compression="none", max_bag_size=40_000)
    files = sorted((tmp_path / "size").glob("*.mcap"))
    assert len(files) > 2 and (tmp_path / "size" / "size_1.mcap") in files
    with Reader(tmp_path / "size") as reader:  # rosbags reads the split bag through metadata.yaml
        assert [(c.topic, t, bytes(d)) for c, t, d in reader.messages()] == written
    for file in files:  # and every file is a complete MCAP on its own
        with file.open("rb") as handle:
            assert make_reader(handle).get_summary().statistics.message_count > 0
    _wrench_bag(tmp_path / "time", store, max_bag_duration_ns=500_000_000)  # 2 s of messages
    with open_bag(tmp_path / "time") as bag:
        assert [f.name for f in bag.files] == [f"time_{i}.mcap" for i in range(4)]
        assert [(m.topic, m.timestamp, m.data) for m in bag.messages()] == written


def test_corrupt_chunk_is_named_and_the_rest_plays(tmp_path: Path, store: Any) -> None:
    written = _wrench_bag(tmp_path / "b", store)
    file = tmp_path / "b" / "b_0.mcap"
    from mcap.reader import make_reader  # noqa: PLC0415

    with file.open("rb") as handle:
        chunks = make_reader(handle).get_summary().chunk_indexes
    victim = chunks[len(chunks) // 2]
    data = bytearray(file.read_bytes())
    middle = victim.chunk_start_offset + victim.chunk_length // 2
    data[middle: middle + 16] = b"\xff" * 16
    file.write_bytes(bytes(data))
    damages: list[Any] = []
    with open_bag(tmp_path / "b") as bag:
        got = [(m.topic, m.timestamp, m.data) for m in bag.messages(on_damage=damages.append)]
    lost = [w for w in written if victim.message_start_time <= w[1] <= victim.message_end_time]
    assert got == [w for w in written if w not in lost] and lost
    (damage,) = damages
    assert damage.file == file and damage.offset == victim.chunk_start_offset
    assert f"{file}: the chunk at byte {victim.chunk_start_offset} is unreadable" in damage.describe()


def test_metadata_that_lies_is_reported(tmp_path: Path, store: Any) -> None:
    _wrench_bag(tmp_path / "b", store, compression="none", max_bag_size=40_000)
    meta = tmp_path / "b" / "metadata.yaml"
    text = meta.read_text()
    (tmp_path / "b" / "b_1.mcap").unlink()
    with open_bag(tmp_path / "b") as bag:
        assert any("names storage file b_1.mcap, which is not there" in p for p in bag.problems)
        assert 0 < bag.message_count < 2000  # what is there still plays
    _wrench_bag(tmp_path / "c", store)
    meta = tmp_path / "c" / "metadata.yaml"
    meta.write_text(meta.read_text().replace("message_count: 2000", "message_count: 2500"))
    with open_bag(tmp_path / "c") as bag:
        assert f"{meta} says 2500 messages; the storage files hold 2000" in bag.problems
    assert "message_count: 2000" in text


def test_reindex_makes_a_killed_bag_whole(tmp_path: Path, store: Any) -> None:
    import yaml  # noqa: PLC0415
    from fingertip_sensors.bags.recorder import LOST_KEY, LOST_SIDECAR  # noqa: PLC0415
    from fingertip_sensors.bags.reindex import reindex  # noqa: PLC0415
    from mcap.reader import make_reader  # noqa: PLC0415
    from rosbags.rosbag2 import Reader  # noqa: PLC0415

    msgdef, digest = message_definition(store, EVENT)
    writer = McapBagWriter(tmp_path / "k", chunk_size=4096)
    writer.add_topic("/e", EVENT, msgdef, digest, [SENSOR_QOS])
    payloads = [bytes(store.serialize_cdr(_event(store, i), EVENT)) for i in range(500)]
    for i, p in enumerate(payloads[:300]):
        writer.write("/e", 1000 + i, p, publish_time_ns=500 + i)
    writer.flush()
    (tmp_path / "k" / LOST_SIDECAR).write_text("/e:\n  dds: 3\n  buffer: 0\n")
    # No close: what SIGKILL leaves. Tail garbage: a record cut in the middle.
    writer._stream.write(b"\x06" + (10**6).to_bytes(8, "little") + b"\x00" * 20)  # type: ignore[union-attr]
    writer._stream.flush()  # type: ignore[union-attr]
    result = reindex(tmp_path / "k")
    assert result.message_count == 300 and result.rewritten
    with Reader(tmp_path / "k") as reader:
        assert [bytes(d) for _, _, d in reader.messages()] == payloads[:300]
    meta = yaml.safe_load((tmp_path / "k" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert yaml.safe_load(meta["custom_data"][LOST_KEY]) == {"/e": {"dds": 3, "buffer": 0}}
    with (tmp_path / "k" / "k_0.mcap").open("rb") as handle:
        messages = list(make_reader(handle).iter_messages())
        assert [m.publish_time for _, _, m in messages] == [500 + i for i in range(300)]
    assert not (tmp_path / "k" / LOST_SIDECAR).exists()


# --- recorder core ---------------------------------------------------------------------------------


def test_topic_filter_as_ros2_bag_record() -> None:
    from fingertip_sensors.bags.recorder import TopicFilter  # noqa: PLC0415

    every = TopicFilter(all_topics=True, exclude_regex="^/rosout")
    assert every.wants("/a/b") and not every.wants("/rosout") and not every.wants("/_hidden/x")
    assert TopicFilter(topics=["/_hidden/x"]).wants("/_hidden/x")  # named: recorded even if hidden
    some = TopicFilter(regex="wrench$", exclude_topics=["/b/wrench"])
    assert some.wants("/a/wrench") and not some.wants("/b/wrench") and not some.wants("/a/x")
    with pytest.raises(ValueError, match="nothing to record"):
        TopicFilter()
    with pytest.raises(ValueError, match="parameter regex='\\(' refused: not a regular expression"):
        TopicFilter(regex="(")


def test_sequence_gaps_count_what_a_subscription_missed() -> None:
    from fingertip_sensors.bags.recorder import SequenceGaps  # noqa: PLC0415

    gaps = SequenceGaps()
    assert [gaps.missed("p", s) for s in (7, 8, 11, 12)] == [0, 0, 2, 0]  # 7: joined late, no loss
    assert gaps.missed("q", 1) == 0 and gaps.missed("p", 1) == 0  # another publisher; a restart


def test_take_order_times_keep_held_back_samples_behind_the_resent_one(tmp_path: Path, store: Any) -> None:
    from fingertip_sensors.bags.recorder import TakeOrderTimes  # noqa: PLC0415

    # Taken in order 0..5; 1 was lost and resent at 900, after 2..4 had arrived (and waited for it).
    received = [100, 900, 300, 400, 500, 1000]
    times = TakeOrderTimes()
    stamps = [times.time(0, r) for r in received]
    assert stamps == [100, 900, 901, 902, 903, 1000]
    assert times.time(1, 50) == 50 and times.time(1, 50) == 51  # topics apart; a tie moves on too
    recorder, _ = _recorder(tmp_path, store)
    recorder.start()
    for i, stamp in enumerate(stamps):
        recorder.push(0, stamp, stamp, i.to_bytes(2, "little"))
    recorder.close()
    with open_bag(tmp_path / "r") as bag:  # read back in log-time order: the order taken
        assert [int.from_bytes(m.data, "little") for m in bag.messages()] == list(range(6))


def _recorder(tmp_path: Path, store: Any, **options: Any) -> tuple[Any, list[str]]:
    from fingertip_sensors.bags.recorder import Recorder, RecordOptions  # noqa: PLC0415

    warnings: list[str] = []
    recorder = Recorder(McapBagWriter(tmp_path / "r"), RecordOptions(**options), warnings.append)
    msgdef, digest = message_definition(store, EVENT)
    recorder.add_topic("/e", EVENT, msgdef, digest, [SENSOR_QOS])
    return recorder, warnings


def test_recorder_counts_losses_warns_and_stores_them(tmp_path: Path, store: Any) -> None:
    import yaml  # noqa: PLC0415
    from fingertip_sensors.bags.recorder import LOST_KEY  # noqa: PLC0415

    recorder, warnings = _recorder(tmp_path, store, max_cache_size=1000)
    # The writer thread is not started: the buffer fills as behind a stalled disk.
    for i in range(30):
        recorder.push(0, 1000 + i, 1000 + i, bytes(100))
    recorder.count_dds_loss(0, 4)
    assert recorder.lost() == {"/e": {"dds": 4, "buffer": 20}}
    assert recorder.close() == {"/e": 10}
    assert warnings and "lost 24 messages" in warnings[0] and "raise max_cache_size" in warnings[0]
    meta = yaml.safe_load((tmp_path / "r" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert yaml.safe_load(meta["custom_data"][LOST_KEY]) == {"/e": {"dds": 4, "buffer": 20}}


def test_recorder_pause_and_snapshot_ring(tmp_path: Path, store: Any) -> None:
    recorder, _ = _recorder(tmp_path, store, snapshot_mode=True, snapshot_duration_ns=99, poll_s=0.001)
    recorder.start()
    recorder.pause()
    recorder.push(0, 1, 1, b"paused")  # left out, not a loss
    recorder.resume()
    for i in range(300):
        recorder.push(0, 1000 + i, 1000 + i, i.to_bytes(2, "little"))
    assert recorder.snapshot() == 100  # the ring keeps the last 99 ns: stamps 1199..1299
    assert recorder.snapshot() == 0
    recorder.close()
    with open_bag(tmp_path / "r") as bag:
        assert [m.timestamp for m in bag.messages()] == list(range(1200, 1300))
    assert recorder.lost() == {"/e": {"dds": 0, "buffer": 0}}


def test_qos_override_file(tmp_path: Path) -> None:
    from fingertip_sensors.bags.qos import load_qos_overrides  # noqa: PLC0415

    good = tmp_path / "q.yaml"
    good.write_text("/a:\n  reliability: best_effort\n  depth: 5\n  deadline: {sec: 1, nsec: 2}\n")
    (qa,) = load_qos_overrides(good).values()
    assert (qa.reliability, qa.depth) == (QosReliability.BEST_EFFORT, 5)
    assert (qa.deadline.sec, qa.deadline.nsec) == (1, 2)
    assert qa.durability == QosDurability.VOLATILE and qa.history == QosHistory.KEEP_LAST
    bad = tmp_path / "bad.yaml"
    bad.write_text("/a:\n  reliability: sometimes\n")
    with pytest.raises(ValueError, match=r"reliability='sometimes'; allowed is one of reliable, best_effort"):
        load_qos_overrides(bad)
    bad.write_text("/a:\n  depht: 3\n")
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['depht'\]"):
        load_qos_overrides(bad)


# --- playback: window, read-ahead -------------------------------------------------------------------


def test_playback_until_and_which_errors_are_parameters() -> None:
    from fingertip_sensors.bags.playback import BadParameterError, NothingToPlayError  # noqa: PLC0415

    assert playback_window(0, 10**9, 0.0, 0.0, until_ns=400).stop_ns == 401
    with pytest.raises(BadParameterError, match=r"start_offset=2\.0 refused: the bag spans 1\.000000 s"):
        playback_window(0, 10**9, 2.0, 0.0)
    with pytest.raises(BadParameterError):
        select_topics(["/a"], include_regex="(")
    with pytest.raises(BadParameterError):
        parse_remaps(["/a:=b c"])
    with pytest.raises(NothingToPlayError):
        select_topics(["/a"], include_regex="^/b")


def test_read_ahead_passes_and_seek() -> None:
    from fingertip_sensors.bags.playback import PASS_END, PlaybackWindow, ReadAhead  # noqa: PLC0415

    stamps = list(range(0, 100, 10))

    def read(lo: int, hi: int) -> Any:
        return iter([s for s in stamps if lo <= s < hi])

    reader = ReadAhead(read, PlaybackWindow(0, 100), passes=2, capacity=3, batch=2)
    reader.start()
    got = []
    while (item := reader.get(timeout=5)) is not None:
        got.append(item)
    assert got == [*stamps, PASS_END, *stamps, PASS_END]
    reader = ReadAhead(read, PlaybackWindow(0, 100), passes=1, capacity=4)
    reader.start()
    assert reader.get(timeout=5) == 0
    reader.seek(70, passes_left=1)
    assert [reader.get(timeout=5) for _ in range(4)] == [70, 80, 90, PASS_END]
    assert reader.get(timeout=5) is None
    reader.close()
