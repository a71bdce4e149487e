"""bag_record in its own process: record-then-replay is lossless; a signal leaves a complete bag; a
hard kill leaves everything up to the last flush readable. Behaviour only, never timing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from fingertip_sensors.bags.reader import BagError, open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore
from mcap_ros2.reader import read_ros2_messages
from sample_bag import SampleTopics, write_sample_bag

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


def test_bad_parameters_are_refused(tmp_path: Path) -> None:
    args = [
        str(EXE / "bag_record"),
        "--ros-args",
        "-p",
        f"output:={tmp_path / 'x'}",
        "-p",
        "compression:=rar",
    ]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=60, env=dict(os.environ), check=False)
    assert proc.returncode == 2
    assert "parameter compression='rar' refused: allowed is one of none, zstd, lz4" in proc.stderr
    assert "parameter topics is empty" in proc.stderr
