"""bag_replay in its own process, a raw subscriber (benchmark.probe) in another: byte-for-byte replay;
/clock held until playback starts; the services (is_paused's answer in its message, play_next, seek,
stop); several bags, playback_until, QoS overrides; damaged chunks and lying metadata reported; the
progress line on a terminal; what bad parameters get.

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
            replies.setdefault(name, []).append((future.result().success, future.result().message))
        # The state is the message; success says only that the question was answered.
        assert replies["is_paused"] == [(True, "paused"), (True, "playing")]
        assert replies["resume"] == [(True, "playing")]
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
    # Parameter values that are wrong whatever the bag holds: status 2, one line.
    for param, words in (("start_offset:=99.0", "start_offset=99.0 refused: the bag spans"),
                         ("regex:=(", "parameter regex='(' refused: not a regular expression"),
                         ("remap:=['/a']", "parameter remap has rule '/a'"),
                         ("rat:=2.0", "has no parameter 'rat'; it accepts")):
        proc, _ = replay(fresh_bags["mcap_v9"], tmp_path, "-p", param)
        assert proc.returncode == 2 and words in proc.stderr, (param, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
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


def test_clock_is_held_until_playback_starts(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    bag = fresh_bags["mcap_v9"]
    with open_bag(bag) as b:
        start, events = b.start_ns, [m.timestamp for m in b.messages([SampleTopics.EVENTS])]
    out = tmp_path / "probe.pkl"
    topic = f"/t{next(_RUNS)}/events"
    sub = subprocess.Popen([sys.executable, "-m", "fingertip_sensors.benchmark.probe", "--timeout", "12",
                            "--out", str(out), "--topic", "/clock=rosgraph_msgs/msg/Clock",
                            "--topic", f"{topic}={TYPES[SampleTopics.EVENTS]}"], env=dict(os.environ))
    try:
        proc, _ = replay(bag, tmp_path, "-p", "wait_for_subscribers:=30.0", "-p", "delay:=1.0",
                         "-p", "clock:=rate", "-p", "clock_rate:=200.0",
                         "-p", f"topics:=[{SampleTopics.EVENTS}]",
                         "-p", f"remap:=['{SampleTopics.EVENTS}:={topic}']")
        assert proc.returncode == 0, proc.stderr
        assert sub.wait(timeout=60) == 0
    finally:
        sub.kill()
    received = pickle.loads(out.read_bytes())
    clocks = [(at, deserialize_message(d, Clock).clock) for t, at, d in received if t == "/clock"]
    stamps = [c.sec * 1_000_000_000 + c.nanosec for _, c in clocks]
    first_event = next(at for t, at, _ in received if t == topic)
    # Playback began 0.1 s (the first event's offset) before that event arrived.
    began = first_event - (events[0] - start)
    held = [s for (at, _), s in zip(clocks, stamps, strict=True) if at < began - 20_000_000]
    assert len(held) > 50  # a second of delay at 200 Hz, held at the start
    assert set(held) == {start}
    assert stamps == sorted(stamps) and stamps[-1] >= events[-1]  # never back, and it reached the end


def test_services_play_next_seek_stop_and_qos_override(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: PLC0415
    from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: PLC0415
    from rcl_interfaces.srv import SetParameters  # noqa: PLC0415
    from rclpy.qos import DurabilityPolicy  # noqa: PLC0415

    bag = fresh_bags["mcap_v9"]
    with open_bag(bag) as b:
        micro = [(m.timestamp, m.data) for m in b.messages([SampleTopics.MICRO])]
        start = b.start_ns
    topic = f"/t{next(_RUNS)}/micro"
    overrides = tmp_path / "qos.yaml"
    overrides.write_text(f"{SampleTopics.MICRO}:\n  durability: transient_local\n  depth: 50\n")
    sub, out = probe(tmp_path, {topic: TYPES[SampleTopics.MICRO]}, 4)
    args = [str(REPLAY), "--ros-args", "-p", f"bag:={bag}", "-p", "start_paused:=true",
            "-p", f"topics:=[{SampleTopics.MICRO}]", "-p", f"remap:=['{SampleTopics.MICRO}:={topic}']",
            "-p", "wait_for_subscribers:=30.0", "-p", f"qos_profile_overrides_path:={overrides}",
            "-p", f"report_path:={tmp_path / 'report.json'}"]
    player = subprocess.Popen(args, env=dict(os.environ), text=True, stderr=subprocess.PIPE)
    rclpy.init()
    node = rclpy.create_node("bag_replay_services_client")

    def call(name: str) -> tuple[bool, str]:
        client = node.create_client(Trigger, f"/bag_replay/{name}")
        assert client.wait_for_service(timeout_sec=30)
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=30)
        return future.result().success, future.result().message

    try:
        assert call("is_paused") == (True, "paused")
        infos = node.get_publishers_info_by_topic(topic)
        assert infos and infos[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        for k in range(3):
            assert call("play_next") == (True, f"published the message stamped {micro[k][0]} ns")
        setter = node.create_client(SetParameters, "/bag_replay/set_parameters")
        assert setter.wait_for_service(timeout_sec=30)
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.2)
        future = setter.call_async(SetParameters.Request(parameters=[ParameterMsg(name="seek", value=value)]))
        rclpy.spin_until_future_complete(node, future, timeout_sec=30)
        assert future.result().results[0].successful
        after = next(t for t, _ in micro if t >= start + 200_000_000)
        assert call("play_next") == (True, f"published the message stamped {after} ns")
        assert sub.wait(timeout=60) == 0
        assert call("stop") == (True, "stopping")
        assert player.wait(timeout=30) == 0
    finally:
        node.destroy_node()
        rclpy.shutdown()
        player.kill()
        sub.kill()
    got = [d for _, _, d in pickle.loads(out.read_bytes())]
    assert got == [d for _, d in micro[:3]] + [dict(micro)[after]]
    assert json.loads((tmp_path / "report.json").read_text())["published"] == 4


def test_several_bags_and_playback_until(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    with open_bag(fresh_bags["mcap_v9"]) as a:
        until = a.start_ns + 150_000_000
        other = tmp_path / "other"
        info = a.topics[SampleTopics.EVENTS]
        with McapBagWriter(other) as writer:  # a second bag: the events on a topic of its own
            writer.add_topic("/extra/events", info.msgtype, info.msgdef, info.type_hash, info.qos)
            for m in a.messages([SampleTopics.EVENTS]):
                writer.write("/extra/events", m.timestamp + 1, m.data)
        wanted = [(m.topic, m.data) for m in a.messages([SampleTopics.LOAD_CELL], stop_ns=until + 1)]
        extra = [m.data for m in a.messages([SampleTopics.EVENTS], stop_ns=until)]
    topics = {SampleTopics.LOAD_CELL: TYPES[SampleTopics.LOAD_CELL],
              "/extra/events": TYPES[SampleTopics.EVENTS]}
    received, report = replay_into_probe(
        fresh_bags["mcap_v9"], tmp_path, topics, len(wanted) + len(extra), "-p", f"bags:=[{other}]",
        "-p", f"topics:=[{SampleTopics.LOAD_CELL}, /extra/events]", "-p", f"playback_until_nsec:={until}",
        "-p", "rate:=2")  # an integer for a double is taken
    assert [d for t, _, d in received if t == SampleTopics.LOAD_CELL] == [d for _, d in wanted]
    assert [d for t, _, d in received if t == "/extra/events"] == extra and extra
    assert report["published"] == len(wanted) + len(extra) and len(report["bags"]) == 2


def test_corrupt_chunk_and_lying_metadata_are_reported(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    from mcap.reader import make_reader  # noqa: PLC0415

    with open_bag(fresh_bags["mcap_v9"]) as bag, McapBagWriter(tmp_path / "w", chunk_size=4096) as writer:
        for t in bag.topics.values():
            writer.add_topic(t.name, t.msgtype, t.msgdef, t.type_hash, t.qos)
        for m in bag.messages():
            writer.write(m.topic, m.timestamp, m.data)
        total = bag.message_count
    file = writer.storage_file
    with file.open("rb") as handle:
        summary = make_reader(handle).get_summary()
    victim = summary.chunk_indexes[1]
    data = bytearray(file.read_bytes())
    middle = victim.chunk_start_offset + victim.chunk_length // 2
    data[middle: middle + 16] = b"\xff" * 16
    file.write_bytes(bytes(data))
    meta = tmp_path / "w" / "metadata.yaml"
    meta.write_text(meta.read_text().replace(f"message_count: {total}", f"message_count: {total + 7}"))
    with open_bag(tmp_path / "w") as damaged:
        readable = sum(1 for _ in damaged.messages())
    received, report = replay_into_probe(tmp_path / "w", tmp_path, TYPES, readable, "-p", "rate:=10.0")
    assert len(received) == readable == report["published"] < total
    (damage,) = report["damaged_chunks"]  # named by file and offset, the cause in parentheses
    assert damage.startswith(f"{file}: the chunk at byte {victim.chunk_start_offset} is unreadable (")
    assert damage.endswith("); skipping its messages")
    assert f"{meta} says {total + 7} messages; the storage files hold {total}" in report["problems"]


def test_progress_line_on_a_terminal(fresh_bags: dict[str, Path], tmp_path: Path) -> None:
    import pty  # noqa: PLC0415

    master, slave = pty.openpty()
    args = [str(REPLAY), "--ros-args", "-p", f"bag:={fresh_bags['mcap_v9']}", "-p", "progress_rate:=20.0",
            "-p", f"remap:=['{SampleTopics.MICRO}:=/t{next(_RUNS)}/m']", "-p", "delay:=0.5"]
    proc = subprocess.run(args, stdout=slave, stderr=subprocess.PIPE, timeout=60, env=dict(os.environ),
                          check=False)
    os.close(slave)
    screen = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        screen += chunk
    os.close(master)
    assert proc.returncode == 0
    text = screen.decode()
    assert "[WAITING] bag time" in text and "[RUNNING] bag time" in text and "\r" in text
