"""Every shipped run file that can run here, through the real scene runner on a loopback DDS graph:
which nodes started (seen in the graph by this test, not only by the runner's word) and which
did not, the warnings of a bag session, the report of one; and refusals before any node starts."""

from __future__ import annotations

import json
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from fingertip_sensors.session.checks import find_executable, port_free

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "install/fingertip_sensors/lib/fingertip_sensors"
RUN = LIB / "fingertip-run"
SESSIONS = ROOT / "src/fingertip_sensors/sessions"
MODEL = find_executable("fingertip_model", "model_node") is not None
NO_MODEL = "the model node (fingertip_model model_node) is not installed in this checkout"
BAGS = sorted(p.name for p in (ROOT / "bags").iterdir() if (p / "metadata.yaml").is_file())
RIG = {
    "micro_sensor_emulator",
    "load_cell_emulator",
    "micro_sensor_driver",
    "pd3_driver",
    "stage_emulator",
    "slip_detector",
}
ALL_NODES = RIG | {"bag_replay", "model_node", "bag_record", "live_view"}


class GraphWatcher:
    """Every node name in this test's DDS domain, with when it was seen (a thread polling the graph)."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("graph_watcher", context=self.context)
        self.seen: list[tuple[float, frozenset[str]]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        while not self._stop.wait(0.1):
            names = frozenset(n for n, _ in self.node.get_node_names_and_namespaces())
            self.seen.append((time.time(), names))

    def during(self, start: float, end: float) -> set[str]:
        return {n for t, names in self.seen if start <= t <= end for n in names}

    def appeared(self, start: float, end: float) -> set[str]:
        """The names seen in [start, end] that this view did not hold just before start: a node
        of the last session that this view still lists (DDS removes a participant's nodes from
        other views late on a loaded machine) is not one this session started."""
        before = next((names for t, names in reversed(self.seen) if t < start), frozenset())
        return self.during(start, end) - before

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def watcher() -> Iterator[GraphWatcher]:
    one = GraphWatcher()
    yield one
    one.close()


def _sessions(out: Path) -> dict[str, dict[str, Any]]:
    return {p.parent.name: json.loads(p.read_text()) for p in out.glob("*/session.json")}


def _warnings_logged(manifest: dict[str, Any]) -> int:
    detector = next((c for c in manifest["started"] if c["name"] == "slip_detector"), None)
    return (
        0 if detector is None else Path(detector["log"]).read_text().count("] [slip_detector]: warning kind")
    )


def test_every_shipped_run_file_that_can_run_here(watcher: GraphWatcher, tmp_path: Path) -> None:
    files = [f"bag_{b}" for b in BAGS] + ["emulated_rig"]
    if MODEL:
        files.append("paper_simulated")
    if port_free("127.0.0.1", 8765) is None:
        files.append("live_view_paper")
    # And one of this test's own: without the micro sensor, the detector on the load cell alone.
    load_only = tmp_path / "load_only.yaml"
    load_only.write_text(
        yaml.safe_dump(
            {
                "fingertip": "paper",
                "sensors": ["load_cell"],
                "outputs": {"detector": True},
                "source": {"kind": "bag", "bag": str(ROOT / "bags/speed_4mms"), "rate": 1.0},
            }
        )
    )
    out = tmp_path / "out"
    done = subprocess.run(
        [str(RUN), *files, str(load_only), "--out", str(out), *([] if MODEL else ["--without", "model"])],
        capture_output=True,
        text=True,
        timeout=400,
        check=False,
    )
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
    sessions = _sessions(out)
    assert sorted(sessions) == sorted([*files, "load_only"])
    model = {"model_node"} if MODEL else set()
    expected = {f"bag_{b}": {"bag_replay", "slip_detector", *model} for b in BAGS}
    expected["emulated_rig"] = RIG | model
    expected["paper_simulated"] = {"model_node", "bag_record"}
    expected["live_view_paper"] = {"bag_replay", "slip_detector", "live_view", *model}
    expected["load_only"] = {"bag_replay", "slip_detector"}
    for name, manifest in sessions.items():
        started = {c["name"] for c in manifest["started"]}
        assert started == expected[name], name
        assert manifest["ok"], (name, manifest["problems"])
        # Each started node answered the runner by its name on its parameter service (ready_s).
        # This test's own discovery usually sees it in the session too, but can miss a short-lived
        # one (seen once: a 6 s bag_replay never reached this test's graph cache), so per session
        # it checks what must not be there: nothing else of the suite appeared. The runner waits
        # for a session's nodes to leave its graph before the next starts; this test's view of
        # the graph may still hold them (seen under load: over 0.5 s into the next session).
        assert all(c["ready_s"] is not None for c in manifest["started"]), name
        start, end = manifest["wall_clock"]
        late = watcher.appeared(start, end)
        assert not (late & (ALL_NODES - started)), (name, late & (ALL_NODES - started))
        not_started = {s["executable"] for s in manifest["not_started"]}
        if manifest["source"] == "bag":
            assert {"micro_sensor_driver", "pd3_driver", "sensor_emulator"} <= not_started
        if not MODEL:
            assert "model_node" in not_started
        # The runner heard every warning the detector raised (how many depends on the detector
        # and on the machine's load; that the runner missed none does not).
        assert len(manifest["warnings"]) == _warnings_logged(manifest), name
    # Over the whole run, this test saw every kind of node the sessions started.
    assert not {n for m in sessions.values() for n in (c["name"] for c in m["started"])} - watcher.during(
        0, time.time()
    )
    printed = done.stdout.count("  warning t=")
    assert printed == sum(len(m["warnings"]) for m in sessions.values()) > 0
    assert "not started: micro_sensor_driver, pd3_driver" in done.stdout

    detector = next(c for c in sessions["load_only"]["started"] if c["name"] == "slip_detector")
    assert "use_micro_sensor:=false" in detector["argv"]
    assert "can raise: GROSS_SLIP (load-cell plateau)" in Path(detector["log"]).read_text()
    assert "without micro_sensor: GROSS_SLIP only as GROSS_SLIP (load-cell plateau)" in done.stdout

    if MODEL:
        contact = sessions["bag_paper"]["model"]["contact"]
        assert len(contact) > 100
        # The model follows the replayed stage: its stamps are the bag's clock.
        assert all(1_700_000_000 <= row[0] < 1_700_000_004 for row in contact)
        simulated = sessions["paper_simulated"]["model"]["contact"]
        assert simulated and max(r[0] for r in simulated) - min(r[0] for r in simulated) > 2.5

    report = subprocess.run(
        [
            "python",
            "-m",
            "fingertip_sensors.session.report",
            str(out / "bag_paper"),
            "--out",
            str(tmp_path / "report"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert report.returncode == 0, report.stderr
    assert "bag_paper" in report.stdout and "true gross slip at t=2.000 s" in report.stdout
    assert (tmp_path / "report/bag_paper.png").stat().st_size > 20_000


@pytest.mark.skipif(MODEL, reason="the model node is installed: its sessions run above")
def test_a_model_session_is_refused_when_the_model_node_is_missing(tmp_path: Path) -> None:
    done = subprocess.run(
        [str(RUN), "paper_simulated", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert (
        "key 'outputs.model' = True: needs fingertip_model model_node, which is not installed" in done.stderr
    )
    assert not list(tmp_path.iterdir())


def test_bad_input_is_refused_before_any_node_starts(tmp_path: Path, watcher: GraphWatcher) -> None:
    good = yaml.safe_load((SESSIONS / "bag_paper.yaml").read_text())
    cases = {
        "unknown_key": (
            {**good, "outputs": {"detector": True, "recorder": True}},
            "'outputs.recorder' = True",
        ),
        "missing_bag": (
            {**good, "source": {"kind": "bag", "bag": "bags/gone"}},
            "'source.bag' = 'bags/gone'",
        ),
        "no_port": (
            {
                **good,
                "source": {"kind": "hardware", "load_cell": {"port": "/dev/ttyGONE0"}},
                "outputs": {"detector": True},
            },
            "'source.load_cell.port' = '/dev/ttyGONE0'",
        ),
        "no_force": (
            {**good, "source": {"kind": "none"}},
            "'outputs.detector' = True: the detector has no force",
        ),
    }
    for name, (data, _) in cases.items():
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump({**data, "session": name}))
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        (tmp_path / "taken_port.yaml").write_text(
            yaml.safe_dump({**good, "outputs": {"detector": True, "live_view": {"port": port}}})
        )
        start = time.time()
        # One command with every bad file, and a good one: each refusal is said, and nothing starts.
        done = subprocess.run(
            [
                str(RUN),
                *(str(tmp_path / f"{n}.yaml") for n in [*cases, "taken_port"]),
                "bag_paper",
                "--out",
                str(tmp_path / "out"),
            ],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
            cwd=ROOT,
        )
    assert done.returncode == 2, (done.stdout, done.stderr)
    lines = done.stderr.splitlines()
    for name, (_, words) in cases.items():
        assert any(f"{name}.yaml" in line and words in line for line in lines), (name, done.stderr)
    assert any(f"'outputs.live_view.port' = {port}: 127.0.0.1:{port} is taken" in line for line in lines)
    assert all(line.startswith("fingertip-run: cannot start: ") for line in lines), done.stderr
    assert done.stdout == "" and not (tmp_path / "out").exists()
    assert not (watcher.during(start, time.time()) & ALL_NODES)
    # The ros2 run form: the same refusal, the run file named by -p file:=.
    done = subprocess.run(
        [str(LIB / "run_scene"), "--ros-args", "-p", f"file:={tmp_path / 'missing_bag.yaml'}"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        cwd=ROOT,
    )
    assert done.returncode == 2 and "run_scene: cannot start:" in done.stderr and "bags/gone" in done.stderr
