"""bag_record in its own process: record-then-replay is lossless; a signal leaves a complete bag; a
hard kill leaves everything up to the last flush readable, and bag_reindex makes it a bag every reader
opens; selection, QoS overrides, pause, split, snapshot and stop through the services; what bad
input gets. Behaviour only, never timing (the throughput is benchmark.record's)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from fingertip_sensors.bags.reader import BagError, open_bag
from fingertip_sensors.bags.recorder import LOST_KEY
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.reader import read_ros2_messages
from rclpy.qos import ReliabilityPolicy
from rosbags.rosbag2 import Reader
from sample_bag import SampleTopics, write_sample_bag
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
EXE = ROOT / "install/fingertip_sensors/lib/fingertip_sensors"
TOPICS = [SampleTopics.MICRO, SampleTopics.LOAD_CELL, SampleTopics.EVENTS]


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("src") / "sample"
    write_sample_bag(path, make_typestore(interface_dirs()), duration_s=0.3)
    return path


def start_recorder(out: Path, *params: str) -> subprocess.Popen[str]:
    args = [str(EXE / "bag_record"), "--ros-args", "-p", f"output:={out}", "-p", f"topics:={TOPICS}", *params]
    return subprocess.Popen(args, env=dict(os.environ), text=True, stderr=subprocess.PIPE)


def play(bag: Path, tmp: Path, wait: float = 30.0) -> dict[str, object]:
    report = tmp / "report.json"
    args = [
        str(EXE / "bag_replay"),
        "--ros-args",
        "-p",
        f"bag:={bag}",
        "-p",
        f"wait_for_subscribers:={wait}",
        # A recorder of an earlier test can linger in DDS discovery and satisfy the wait above
        # before this test's recorder, which subscribes only once it sees the replay's
        # publishers, has matched: give it time to. Rate 1 keeps the stream within what the
        # Python recorder takes on a busy host (see doc/bags.md).
        "-p",
        f"delay:={2.0 if wait > 0 else 0.0}",
        "-p",
        "rate:=1.0",
        "-p",
        f"report_path:={report}",
    ]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=90, env=dict(os.environ), check=False)
    assert proc.returncode == 0, proc.stderr
    return dict(json.loads(report.read_text()))


def wait_until_readable(path: Path, count: int, timeout: float = 30.0) -> int:
    """Poll the growing bag until ``count`` messages read back (or give up): no timing is asserted."""
    deadline = time.monotonic() + timeout
    seen = 0
    while time.monotonic() < deadline:
        try:
            with open_bag(path) as bag:
                seen = bag.message_count
        except BagError:
            seen = 0
        if seen >= count:
            break
        time.sleep(0.1)
    return seen


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_record_then_replay_is_lossless_and_signal_leaves_complete_bag(
    source: Path, tmp_path: Path, signum: int
) -> None:
    out = tmp_path / "rec"
    recorder = start_recorder(out, "-p", "flush_period:=0.2")
    try:
        report = play(source, tmp_path)
        assert wait_until_readable(out, int(str(report["published"]))) == report["published"]
        recorder.send_signal(signum)
        assert recorder.wait(timeout=30) == 0
    finally:
        recorder.kill()
    with open_bag(source) as src, open_bag(out) as rec:
        assert rec.truncation is None and rec.version == 9 and (out / "metadata.yaml").exists()
        for topic in TOPICS:
            assert [m.data for m in rec.messages([topic])] == [m.data for m in src.messages([topic])]
            assert rec.topics[topic].msgtype == src.topics[topic].msgtype
            assert rec.topics[topic].type_hash == src.topics[topic].type_hash
        # Offers as the graph reports them (reliability, durability; history/depth are not discovered).
        assert rec.topics[SampleTopics.MICRO].qos[0].reliability.name == "RELIABLE"
    assert play(out, tmp_path, wait=0.0)["published"] == report["published"]  # the recorded bag replays too
    # The mcap tools read it too, decoding every message from the stored definitions.
    decoded = list(read_ros2_messages(str(next(out.glob("*.mcap")))))
    assert len(decoded) == report["published"]


def test_hard_kill_keeps_everything_up_to_the_last_flush(source: Path, tmp_path: Path) -> None:
    out = tmp_path / "killed"
    recorder = start_recorder(out, "-p", "flush_period:=0.2")
    try:
        report = play(source, tmp_path)
        published = int(str(report["published"]))
        assert wait_until_readable(out, published) == published
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=30)
    finally:
        recorder.kill()
    assert not (out / "metadata.yaml").exists()
    with open_bag(out) as bag, open_bag(source) as src:
        assert bag.truncation is not None
        for topic in TOPICS:
            assert [m.data for m in bag.messages([topic])] == [m.data for m in src.messages([topic])]
    # rosbags and the mcap library's indexed reader refuse it until bag_reindex has run.
    with pytest.raises(Exception):  # noqa: B017  # rosbags: no metadata.yaml
        Reader(out).open()
    proc = subprocess.run([str(EXE / "bag_reindex"), str(out)], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "rewritten with" in proc.stdout and (out / "metadata.yaml").exists()
    with Reader(out) as reader, open_bag(source) as src:
        for topic in TOPICS:
            conns = [c for c in reader.connections if c.topic == topic]
            recorded = [bytes(d) for _, _, d in reader.messages(conns)]
            assert recorded == [m.data for m in src.messages([topic])]
    (mcap_file,) = out.glob("*.mcap")
    with mcap_file.open("rb") as handle:
        decoded = list(make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == published


def call(node: Any, service: str, timeout: float = 30.0) -> tuple[bool, str]:
    """Call a std_srvs/Trigger service; (success, message)."""
    client = node.create_client(Trigger, service)
    assert client.wait_for_service(timeout_sec=timeout), f"no service {service}"
    future = client.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    result = future.result()
    node.destroy_client(client)
    return bool(result.success), str(result.message)


@pytest.fixture
def client() -> Iterator[Any]:
    rclpy.init()
    node = rclpy.create_node("bag_record_test_client")
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_selection_qos_override_pause_resume_split_and_stop(
    source: Path, tmp_path: Path, client: Any
) -> None:
    out = tmp_path / "rec"
    overrides = tmp_path / "qos.yaml"
    overrides.write_text(f"{SampleTopics.MICRO}:\n  reliability: best_effort\n  depth: 1000\n")
    args = [str(EXE / "bag_record"), "--ros-args", "-p", f"output:={out}", "-p", "regex:=^/fingertip/",
            "-p", f"exclude_topics:=[{SampleTopics.EVENTS}]", "-p", "start_paused:=true",
            "-p", f"qos_profile_overrides_path:={overrides}"]
    recorder = subprocess.Popen(args, env=dict(os.environ), text=True, stderr=subprocess.PIPE)
    try:
        assert call(client, "/bag_record/is_paused") == (True, "paused")
        play(source, tmp_path)  # paused: none of it is recorded
        deadline, subs = time.monotonic() + 20, []
        while not subs and time.monotonic() < deadline:  # the client's graph learns of it by discovery
            rclpy.spin_once(client, timeout_sec=0.1)
            subs = [i for i in client.get_subscriptions_info_by_topic(SampleTopics.MICRO)
                    if i.node_name == "bag_record"]
        assert subs and subs[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        assert call(client, "/bag_record/resume") == (True, "recording")
        assert call(client, "/bag_record/is_paused") == (True, "recording")
        report = play(source, tmp_path)
        wanted = sum(n for t, n in dict(report["topics"]).items() if t != SampleTopics.EVENTS)
        wait_until_readable(out, wanted, timeout=10.0)  # a best-effort stream may lose some: counted
        assert call(client, "/bag_record/split_bagfile") == (True, "writing rec_1.mcap")
        assert call(client, "/bag_record/stop") == (True, "stopping")
        assert recorder.wait(timeout=30) == 0
    finally:
        recorder.kill()
        _, stderr = recorder.communicate()
    assert f"recording topics matching '^/fingertip/', except {SampleTopics.EVENTS} into {out}" in stderr
    assert "recording []" not in stderr
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    lost = yaml.safe_load(meta["custom_data"][LOST_KEY])
    with open_bag(out) as rec, open_bag(source) as src:
        assert sorted(rec.topics) == sorted([SampleTopics.MICRO, SampleTopics.LOAD_CELL])
        assert [f.name for f in rec.files] == ["rec_0.mcap", "rec_1.mcap"] and not rec.problems
        for topic in rec.topics:  # one replay's worth (the paused one left nothing), every loss counted
            recorded, sent = [m.data for m in rec.messages([topic])], [m.data for m in src.messages([topic])]
            assert _in_order_within(recorded, sent)
            assert len(recorded) + lost[topic]["dds"] + lost[topic]["buffer"] == len(sent)


def _in_order_within(part: list[bytes], whole: list[bytes]) -> bool:
    """Whether ``part`` is ``whole`` with some elements left out, order kept."""
    rest = iter(whole)
    return all(any(x == y for y in rest) for x in part)


def test_snapshot_mode_writes_the_ring_on_request(source: Path, tmp_path: Path, client: Any) -> None:
    out = tmp_path / "snap"
    recorder = start_recorder(out, "-p", "snapshot_mode:=true")
    try:
        report = play(source, tmp_path)
        # The recorder has taken what it received and written none of it yet.
        assert wait_until_readable(out, 1, timeout=1.0) == 0
        ok, message = call(client, "/bag_record/snapshot")
        assert ok and message == f"wrote {report['published']} messages"
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=30) == 0
    finally:
        recorder.kill()
    with open_bag(out) as bag:
        assert bag.message_count == report["published"]


def test_unwritable_output_is_one_line_and_status_1(tmp_path: Path) -> None:
    args = [str(EXE / "bag_record"), "--ros-args", "-p", "output:=/dev/null/rec", "-p", "all:=true"]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=60, env=dict(os.environ), check=False)
    assert proc.returncode == 1
    assert proc.stderr.strip() == (
        "bag_record: cannot start: cannot create the output directory '/dev/null/rec': Not a directory")


def test_bad_parameters_are_refused(tmp_path: Path) -> None:
    def run(*params: str) -> subprocess.CompletedProcess[str]:
        args = [str(EXE / "bag_record"), "--ros-args", "-p", f"output:={tmp_path / 'x'}", *params]
        return subprocess.run(args, capture_output=True, text=True, timeout=60, env=dict(os.environ),
                              check=False)

    proc = run("-p", "compression:=rar")
    assert proc.returncode == 2
    assert "parameter compression='rar' refused: allowed is one of none, zstd, lz4" in proc.stderr
    assert "nothing to record: parameters all, topics and regex are all empty" in proc.stderr
    proc = run("-p", "topic:=[/a]")  # a typo of topics
    assert proc.returncode == 2 and "has no parameter 'topic'; it accepts" in proc.stderr
    assert "topics" in proc.stderr.split("it accepts")[1]
    proc = run("-p", "regex:=(")
    assert proc.returncode == 2 and "parameter regex='(' refused: not a regular expression" in proc.stderr
    assert not (tmp_path / "x").exists()
