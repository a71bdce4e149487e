"""bag_replay and slip_detector in their own processes on loopback DDS: the live node warns before
the bag's truth allows, and raises exactly the warnings fingertip-detect raises offline."""

from __future__ import annotations

import json
import os
import re
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from _polling import wait_for
from diagnostic_msgs.msg import DiagnosticStatus
from fingertip_model.ros.qos import EVENTS, LATCHED
from rclpy.executors import SingleThreadedExecutor

from fingertip_model import topics
from fingertip_msgs.msg import SlipWarning

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "install/fingertip_sensors/lib/fingertip_sensors"
TIP = {
    "name": "paper (believed)",
    "radius": "10 mm",
    "dr": "1 mm",
    "dr0": "1 mm",
    "l0": "1 mm",
    "youngs_modulus": "0.2032 MPa",
    "density": "1100 kg/m^3",
}


class Listener:
    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("warning_listener", context=self.context)
        self.warnings: list[SlipWarning] = []
        self.states: list[DiagnosticStatus] = []
        self.node.create_subscription(SlipWarning, topics.SLIP_WARNING, self.warnings.append, EVENTS)
        self.node.create_subscription(DiagnosticStatus, topics.SLIP_STATE, self.states.append, LATCHED)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def listener() -> Iterator[Listener]:
    one = Listener()
    yield one
    one.close()


def _stamp(w: SlipWarning) -> float:
    return w.header.stamp.sec + w.header.stamp.nanosec * 1e-9


def _start_detector(tip: Path, *params: str) -> subprocess.Popen[str]:
    args = [str(LIB / "slip_detector"), "--ros-args", "-p", f"fingertip:={tip}"]
    for param in params:
        args += ["-p", param]
    return subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ)
    )


def _replay_paper() -> None:
    """bags/paper's three sensor streams, played once a subscriber is there."""
    topics = "[/fingertip/micro_sensor/wrench,/fingertip/load_cell/wrench,/fingertip/stage/position]"
    replay = subprocess.run(
        [str(LIB / "bag_replay"), "--ros-args", "-p", f"bag:={ROOT / 'bags/paper'}",
         "-p", "wait_for_subscribers:=20.0", "-p", f"topics:={topics}"],
        capture_output=True, text=True, timeout=120, check=False, env=dict(os.environ),
    )
    assert replay.returncode == 0, replay.stderr


def test_replayed_bag_gives_the_offline_warnings(listener: Listener, tmp_path: Path) -> None:
    tip = tmp_path / "tip.yaml"
    tip.write_text("".join(f"{k}: {v}\n" for k, v in TIP.items()))
    offline = tmp_path / "offline.jsonl"
    subprocess.run(
        [
            str(LIB / "fingertip-detect"),
            str(ROOT / "bags/paper"),
            "--fingertip",
            str(tip),
            "--out",
            str(offline),
        ],
        check=True,
        timeout=120,
        capture_output=True,
    )
    expected = [json.loads(line) for line in offline.read_text().splitlines()]
    assert any(w["kind"] == SlipWarning.KIND_GROSS_SLIP for w in expected)

    detector = _start_detector(tip)
    try:
        _replay_paper()
        wait_for(lambda: len(listener.warnings) >= len(expected), "the node's warnings", 20.0)
        time.sleep(1.5)  # nothing more may come, and the periodic state reports every sample taken
    finally:
        detector.terminate()
        out, _ = detector.communicate(timeout=20)
    got = [(w.kind, w.source, round(_stamp(w), 6)) for w in listener.warnings]
    want = [(w["kind"], w["source"], round(w["stamp"], 6)) for w in expected]
    state = {kv.key: float(kv.value) for kv in listener.states[-1].values if kv.key.endswith("_samples")}
    # paper: 3000 micro, 3000 load-cell and 300 stage messages (bags/README.md). The subscriptions
    # are best effort (sensor-data QoS): on a machine too loaded to keep up, DDS may drop a sample,
    # and a warning then comes from the next one. Where the node saw every sample it must give
    # exactly the offline warnings; where it did not, the same warnings within a few samples.
    if state == {"micro_samples": 3000.0, "load_samples": 3000.0, "stage_samples": 300.0}:
        assert got == want, out
    else:
        assert [g[:2] for g in got] == [w[:2] for w in want], (state, out)
        assert all(abs(g[2] - w[2]) < 0.01 for g, w in zip(got, want, strict=True)), (state, out)
    gross = next(w for w in listener.warnings if w.kind == SlipWarning.KIND_GROSS_SLIP)
    # The bag's true gross slip is at bag time 2.000 s (bags/README.md).
    assert 1_700_000_002.0 <= _stamp(gross) < 1_700_000_002.05
    assert "can raise: GROSS_SLIP" in out
    last = {kv.key: kv.value for kv in listener.states[-1].values}
    # Every warning went out (none withheld as late), and the node says how late the latest was
    # after its evidence arrived.
    assert "warnings_withheld_late" not in last, out
    assert 0.0 <= float(last["warning_delay_max_ms"]) <= 500.0
    # The replay has ended: the inputs stopped together, which only the wall clock shows.
    assert {k: last[k] for k in ("micro_silent", "load_silent", "stage_silent")} == dict.fromkeys(
        ("micro_silent", "load_silent", "stage_silent"), "1"
    ), last


def test_no_warning_is_sent_later_than_max_delay_after_its_evidence_arrived(
    listener: Listener, tmp_path: Path
) -> None:
    # 1 ms: below the wait for the stage sample that covers a force sample (up to 10 ms on this
    # bag, by its timing), so some warnings cannot go out in time; which ones depends on the
    # machine, the rule does not: a warning is sent within max_delay of its evidence or not at all.
    tip = tmp_path / "tip.yaml"
    tip.write_text("".join(f"{k}: {v}\n" for k, v in TIP.items()))
    detector = _start_detector(tip, "max_delay:=0.001")
    try:
        _replay_paper()
        time.sleep(1.5)
    finally:
        detector.terminate()
        out, _ = detector.communicate(timeout=20)
    sent = [float(x) for x in re.findall(r"sent ([0-9.]+) ms after its evidence arrived", out)]
    withheld = re.findall(r"withheld: its evidence arrived ([0-9]+) ms ago", out)
    # bags/paper raises one warning, its gross slip (offline and live, the test above): sent in
    # time, or withheld and counted. Its evidence waits for its stage sample (9 ms in a run here), so it is
    # withheld unless the replay, held up, publishes the two together.
    assert len(sent) == len(listener.warnings), out
    assert all(d <= 1.0 for d in sent), out
    assert len(sent) + len(withheld) == 1, out
    last = {kv.key: kv.value for kv in listener.states[-1].values}
    assert last.get("warnings_withheld_late", "0") == str(len(withheld)), last


def test_a_detector_without_a_fingertip_file_refuses_to_start(tmp_path: Path) -> None:
    done = subprocess.run(
        [
            str(LIB / "slip_detector"),
            "--ros-args",
            "-p",
            f"fingertip:={tmp_path / 'x.yaml'}",
            "-p",
            "threshhold:=3.0",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        env=dict(os.environ),
    )
    assert done.returncode == 2
    assert "threshhold" in done.stderr and "it accepts" in done.stderr


@pytest.mark.parametrize("frame_id", ["", "a", "abcd", "load_cell", "micro_sensor"])
def test_the_node_reads_stamps_and_fields_straight_from_the_cdr_bytes(frame_id: str) -> None:
    from fingertip_sensors.nodes.slip_detector import _decode  # noqa: PLC0415
    from geometry_msgs.msg import PointStamped, WrenchStamped  # noqa: PLC0415
    from rclpy.serialization import serialize_message  # noqa: PLC0415

    w = WrenchStamped()
    w.header.stamp.sec, w.header.stamp.nanosec, w.header.frame_id = 1_700_000_002, 123_456_789, frame_id
    w.wrench.force.x, w.wrench.force.z, w.wrench.torque.y = -0.12, 1.07, -0.001
    assert _decode(serialize_message(w), 6) == (
        1_700_000_002 + 123_456_789 * 1e-9,
        (-0.12, 0.0, 1.07, 0.0, -0.001, 0.0),
    )
    p = PointStamped()
    p.header.frame_id, p.point.x, p.point.z = frame_id, 0.004, 0.002
    assert _decode(serialize_message(p), 3) == (0.0, (0.004, 0.0, 0.002))
    assert _decode(serialize_message(p)[:-1], 3) is None
