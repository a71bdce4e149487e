"""bag_replay in its own process, a raw subscriber (benchmark.probe) in another: byte-for-byte replay.

Assertions are on content, order and exit status, never on timing.
"""

from __future__ import annotations

import itertools
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import rclpy
from fingertip_sensors.bags.reader import open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore
from fingertip_sensors.bags.writer import McapBagWriter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sample_bag import SampleTopics, write_sample_bag
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
REPLAY = ROOT / "install/fingertip_sensors/lib/fingertip_sensors/bag_replay"
BUNDLED = (
    sorted(p for p in (ROOT / "bags").iterdir() if (p / "metadata.yaml").exists())
    if (ROOT / "bags").is_dir()
    else []
)
_RUNS = itertools.count()
TYPES = {
    SampleTopics.MICRO: "geometry_msgs/msg/WrenchStamped",
    SampleTopics.LOAD_CELL: "geometry_msgs/msg/WrenchStamped",
    SampleTopics.EVENTS: "fingertip_msgs/msg/SlipEvent",
}


@pytest.fixture(scope="module")
def fresh_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    store = make_typestore(interface_dirs())
    root = tmp_path_factory.mktemp("bags")
    bags = {}
    for storage, version in (("mcap", 9), ("sqlite3", 8)):
        path = root / f"{storage}_v{version}"
        write_sample_bag(path, store, storage=storage, version=version, duration_s=0.3)
        bags[f"{storage}_v{version}"] = path
    return bags


def replay(
    bag: Path, tmp: Path, *params: str, timeout: float = 60.0
) -> tuple[subprocess.CompletedProcess[str], Any]:
    report = tmp / "report.json"
    args = [str(REPLAY), "--ros-args", "-p", f"bag:={bag}", "-p", f"report_path:={report}", *params]
    proc = subprocess.run(
        args, capture_output=True, text=True, timeout=timeout, env=dict(os.environ), check=False
    )
    return proc, json.loads(report.read_text()) if report.exists() else None


def probe(tmp: Path, topics: dict[str, str], expect: int) -> tuple[subprocess.Popen[str], Path]:
    out = tmp / "probe.pkl"
    args = [
        sys.executable,
        "-m",
        "fingertip_sensors.benchmark.probe",
        "--expect",
        str(expect),
        "--timeout",
        "60",
        "--out",
        str(out),
    ]
    for topic, msgtype in topics.items():
        args += ["--topic", f"{topic}={msgtype}"]
    return subprocess.Popen(args, env=dict(os.environ), text=True), out


def replay_into_probe(
    bag: Path, tmp: Path, topics: dict[str, str], expect: int, *params: str
) -> tuple[Any, Any]:
    """Replay into a probe; recorded topics are pushed under a fresh prefix so that no subscriber
    left over from another test (a killed process lingers in discovery) can count as the probe."""
    prefix = f"/t{next(_RUNS)}"
    # A test that remaps by itself names unique output topics already.
    own_remap = any(p.startswith("remap:=") for p in params)
    moved = [] if own_remap else [t for t in topics if t != "/clock"]
    renamed = {(prefix + t if t in moved else t): m for t, m in topics.items()}
    extra = ["-p", "remap:=[" + ", ".join(f"'{t}:={prefix}{t}'" for t in moved) + "]"] if moved else []
    sub, out = probe(tmp, renamed, expect)
    try:
        proc, report = replay(bag, tmp, "-p", "wait_for_subscribers:=30.0", *extra, *params)
        assert proc.returncode == 0, proc.stderr
        assert sub.wait(timeout=60) == 0, "the probe did not receive every expected message"
    finally:
        sub.kill()
    received = [(t.removeprefix(prefix), at, d) for t, at, d in pickle.loads(out.read_bytes())]
    if report is not None:
        report["topics"] = {t.removeprefix(prefix): n for t, n in report["topics"].items()}
    return received, report


def topic_types(bag: Path) -> dict[str, str]:
    with open_bag(bag) as b:
        return {t.name: t.msgtype for t in b.topics.values()}


@pytest.mark.parametrize("name", ["mcap_v9", "sqlite3_v8"])
def test_fresh_bag_replays_byte_for_byte_in_order(
    fresh_bags: dict[str, Path], tmp_path: Path, name: str
) -> None:
    bag = fresh_bags[name]
    with open_bag(bag) as b:
        recorded = [(m.topic, m.data) for m in b.messages()]
    received, report = replay_into_probe(bag, tmp_path, TYPES, len(recorded), "-p", "rate:=4.0")
    # One publisher per topic and in-order delivery per topic: compare each topic's stream exactly.
    for topic in TYPES:
        assert [d for t, _, d in received if t == topic] == [d for t, d in recorded if t == topic]
    assert report["published"] == len(recorded) and report["passes"] == 1


@pytest.mark.parametrize("bag", BUNDLED, ids=[p.name for p in BUNDLED])
def test_bundled_bag_replays_byte_for_byte(bag: Path, tmp_path: Path) -> None:
    types = topic_types(bag)
    with open_bag(bag) as b:
        recorded = [(m.topic, m.data) for m in b.messages()]
    # Rate 2, not the benchmark's 20: this asserts the bytes, and a CI host busy with other
    # tests must not turn a slow probe into a loss (speed is measured by benchmark.replay).
    received, _ = replay_into_probe(bag, tmp_path, types, len(recorded), "-p", "rate:=2.0")
    for topic in types:
        assert [d for t, _, d in received if t == topic] == [d for t, d in recorded if t == topic]


def test_filter_remap_offset_duration_and_loop(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    bag = fresh_bags["mcap_v9"]
    left = f"/left{next(_RUNS)}/wrench"  # unique: no lingering subscriber of an earlier run matches
    with open_bag(bag) as b:
        lo, hi = b.start_ns + 100_000_000, b.start_ns + 200_000_000
        wanted = [m.data for m in b.messages([SampleTopics.MICRO], lo, hi)]
    topics = {
        left: TYPES[SampleTopics.MICRO],
        SampleTopics.LOAD_CELL: TYPES[SampleTopics.LOAD_CELL],
    }
    received, report = replay_into_probe(
        bag,
        tmp_path,
        topics,
        2 * len(wanted),
        "-p",
        f"topics:=[{SampleTopics.MICRO}]",
        "-p",
        f"remap:=['{SampleTopics.MICRO}:={left}']",
        "-p",
        "start_offset:=0.1",
        "-p",
        "duration:=0.1",
        "-p",
        "loop:=true",
        "-p",
        "rate:=1.0",
        "-p",
        "max_passes:=2",
    )
    assert [t for t, _, _ in received] == [left] * len(received)
    assert [d for _, _, d in received] == wanted + wanted
    assert report["passes"] == 2 and report["topics"] == {left: 2 * len(wanted)}


def test_start_paused_resumes_on_service(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    bag = fresh_bags["mcap_v9"]
    with open_bag(bag) as b:
        count = b.message_count
    prefix = f"/t{next(_RUNS)}"
    sub, out = probe(tmp_path, {prefix + t: m for t, m in TYPES.items()}, count)
    remaps = ", ".join(f"'{t}:={prefix}{t}'" for t in TYPES)
    # Paused playback waits for the probe first, so nothing is sent before it is matched.
    args = [
        str(REPLAY),
        "--ros-args",
        "-p",
        f"bag:={bag}",
        "-p",
        "start_paused:=true",
        "-p",
        "rate:=4.0",
        "-p",
        "wait_for_subscribers:=30.0",
        "-p",
        f"remap:=[{remaps}]",
    ]
    player = subprocess.Popen(args, env=dict(os.environ), text=True, stderr=subprocess.PIPE)
    rclpy.init()
    node = rclpy.create_node("bag_replay_test_client")
    try:
        replies = {}
        for name in ("is_paused", "resume", "is_paused"):
            client = node.create_client(Trigger, f"/bag_replay/{name}")
            assert client.wait_for_service(timeout_sec=30)
            future = client.call_async(Trigger.Request())
            rclpy.spin_until_future_complete(node, future, timeout_sec=30)
            replies.setdefault(name, []).append(future.result().message)
        assert replies["is_paused"][0] == "paused" and replies["resume"] == ["playing"]
        assert sub.wait(timeout=60) == 0
        assert player.wait(timeout=60) == 0
    finally:
        node.destroy_node()
        rclpy.shutdown()
        player.kill()
        sub.kill()
    assert len(pickle.loads(out.read_bytes())) == count


def test_clock_per_message_carries_bag_time(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    bag = fresh_bags["sqlite3_v8"]
    with open_bag(bag) as b:
        stamps = [m.timestamp for m in b.messages([SampleTopics.EVENTS])]
    received, _ = replay_into_probe(
        bag,
        tmp_path,
        {"/clock": "rosgraph_msgs/msg/Clock", SampleTopics.EVENTS: TYPES[SampleTopics.EVENTS]},
        2 * len(stamps),
        "-p",
        f"topics:=[{SampleTopics.EVENTS}]",
        "-p",
        "clock:=per_message",
        "-p",
        "rate:=4.0",
    )
    clocks = [deserialize_message(d, Clock).clock for t, _, d in received if t == "/clock"]
    assert [c.sec * 1_000_000_000 + c.nanosec for c in clocks] == stamps


def test_bad_inputs_fail_with_a_reason(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    proc, _ = replay(tmp_path / "missing", tmp_path)
    assert proc.returncode == 1 and "does not exist" in proc.stderr
    (tmp_path / "corrupt.mcap").write_bytes(b"\x00" * 64)
    proc, _ = replay(tmp_path / "corrupt.mcap", tmp_path)
    assert proc.returncode == 1 and "neither MCAP nor sqlite3" in proc.stderr
    proc, _ = replay(fresh_bags["mcap_v9"], tmp_path, "-p", "regex:=^/nothing$")
    assert proc.returncode == 1 and "matches none" in proc.stderr
    proc, _ = replay(fresh_bags["mcap_v9"], tmp_path, "-p", "rate:=-1.0")
    assert proc.returncode == 2 and "rate" in proc.stderr
    store = make_typestore(interface_dirs())
    write_sample_bag(tmp_path / "nodef", store, storage="sqlite3", duration_s=0.01, store_definitions=False)
    # Hide the package .msg files: the type then has no definition anywhere.
    env = dict(os.environ, AMENT_PREFIX_PATH=os.environ["VIRTUAL_ENV"])
    args = [str(REPLAY), "--ros-args", "-p", f"bag:={tmp_path / 'nodef'}"]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=60, env=env, check=False)
    assert proc.returncode == 1 and "no definition for" in proc.stderr and "SlipEvent" in proc.stderr


def test_truncated_mcap_plays_what_is_readable(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    with open_bag(fresh_bags["mcap_v9"]) as bag, McapBagWriter(tmp_path / "w", chunk_size=4096) as writer:
        for t in bag.topics.values():
            writer.add_topic(t.name, t.msgtype, t.msgdef, t.type_hash, t.qos)
        for m in bag.messages():
            writer.write(m.topic, m.timestamp, m.data)
    data = writer.storage_file.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with open_bag(cut) as b:
        readable = b.message_count
    received, report = replay_into_probe(cut, tmp_path, TYPES, readable, "-p", "rate:=10.0")
    assert len(received) == readable == report["published"]
    assert f"of {len(data) // 2}" in report["truncated"]
