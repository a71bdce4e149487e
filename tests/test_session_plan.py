"""Run files without a ROS graph: what each shipped one starts and leaves out, and every refusal
naming the key and the value before any node starts."""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from fingertip_sensors.detection.core import KIND_CENTRE_ZONE_SLIP, KIND_GROSS_SLIP
from fingertip_sensors.emulation.stage import ScriptedStage
from fingertip_sensors.session.checks import check_plan, find_executable, port_free
from fingertip_sensors.session.layout import suite_layout
from fingertip_sensors.session.outcome import outcome
from fingertip_sensors.session.plan import plan_session
from fingertip_sensors.session.runfile import RunFileError, load_run_file, parse_run_file

from fingertip_model import load_scene

ROOT = Path(__file__).resolve().parents[1]
SESSIONS = ROOT / "src/fingertip_sensors/sessions"
DRIVERS = {"micro_sensor_driver", "pd3_driver"}
MODEL_MISSING = (
    "key 'outputs.model' = True: needs fingertip_model model_node, which is not installed "
    "here (not in the ament index on AMENT_PREFIX_PATH)"
)
BAG = {"fingertip": "paper", "source": {"kind": "bag", "bag": "bags/paper"}, "outputs": {"detector": True}}


def _plan(data: dict[str, Any], tmp_path: Path) -> Any:
    return plan_session(parse_run_file(data), tmp_path / "session", cwd=ROOT)


def _refusal(data: Any) -> str:
    with pytest.raises(RunFileError) as caught:
        parse_run_file(data)
    return str(caught.value)


@pytest.fixture
def taken_port() -> Iterator[int]:
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        yield server.getsockname()[1]


def test_every_bundled_bag_has_a_shipped_run_file_through_model_and_detector(tmp_path: Path) -> None:
    bags = sorted(p.name for p in (ROOT / "bags").iterdir() if (p / "metadata.yaml").is_file())
    assert len(bags) == 6
    for bag in bags:
        plan = plan_session(load_run_file(SESSIONS / f"bag_{bag}.yaml"), tmp_path / bag, cwd=ROOT)
        assert set(plan.started) == {"bag_replay", "model_node", "slip_detector"}
        assert DRIVERS | {"sensor_emulator", "stage_emulator", "live_view", "bag_record"} == {
            s.executable for s in plan.skipped
        }
        replay = plan.node("bag_replay")
        assert replay is not None and replay.parameter("bag") == str(ROOT / "bags" / bag)
        model = plan.node("model_node")
        assert model is not None and model.parameter("motion") == "stage" and model.parameter("mu") == "auto"
        problems = check_plan(plan)
        assert problems == ([] if find_executable("fingertip_model", "model_node") else [MODEL_MISSING])


def test_the_shipped_sessions_start_only_what_they_need(tmp_path: Path) -> None:
    rig = plan_session(load_run_file(SESSIONS / "emulated_rig.yaml"), tmp_path / "rig", cwd=ROOT)
    assert set(rig.started) == {
        "micro_sensor_emulator",
        "load_cell_emulator",
        "micro_sensor_driver",
        "pd3_driver",
        "stage_emulator",
        "model_node",
        "slip_detector",
    }
    assert rig.synchronised_start and rig.end == "duration" and rig.duration == 4.0
    micro = rig.node("micro_sensor_driver")
    emulator = rig.node("micro_sensor_emulator")
    assert micro is not None and emulator is not None
    assert (
        micro.parameter("port") == emulator.parameter("link_path") == str(tmp_path / "rig/micro_sensor.pty")
    )
    assert emulator.parameter("silent") == "true" and emulator.parameter("source") == "model"

    simulated = plan_session(load_run_file(SESSIONS / "paper_simulated.yaml"), tmp_path / "sim", cwd=ROOT)
    assert set(simulated.started) == {"model_node", "bag_record"}
    assert {"bag_replay", "slip_detector", "sensor_emulator", *DRIVERS} <= {
        s.executable for s in simulated.skipped
    }
    assert simulated.end == "duration" and simulated.duration == load_scene("paper").duration + 0.5
    model = simulated.node("model_node")
    assert model is not None and model.parameter("motion") == "scene" and model.parameter("mu") == "scene"

    live = plan_session(load_run_file(SESSIONS / "hardware.yaml"), tmp_path / "hw", cwd=ROOT)
    assert set(live.started) == {
        "micro_sensor_driver",
        "pd3_driver",
        "model_node",
        "slip_detector",
        "bag_record",
    }
    pd3 = live.node("pd3_driver")
    assert pd3 is not None and pd3.parameter("port") == "/dev/ttyUSB0" and pd3.parameter("codec") == "dle"
    assert {"bag_replay", "sensor_emulator", "stage_emulator"} <= {s.executable for s in live.skipped}


def test_without_the_micro_sensor_the_detector_runs_on_the_load_cell_alone(tmp_path: Path) -> None:
    plan = _plan({**BAG, "sensors": ["load_cell"]}, tmp_path)
    detector = plan.node("slip_detector")
    replay = plan.node("bag_replay")
    assert detector is not None and replay is not None
    assert detector.parameter("use_micro_sensor") == "false" and detector.parameter("use_load_cell") == "true"
    assert "/fingertip/micro_sensor/wrench" not in (replay.parameter("topics") or "")
    assert "model_node" not in plan.started
    assert any(
        r.startswith("without micro_sensor: GROSS_SLIP only as GROSS_SLIP (load-cell plateau)")
        for r in plan.cannot_raise
    ), plan.cannot_raise


def test_no_model_node_where_nothing_consumes_it(tmp_path: Path) -> None:
    plan = _plan(BAG, tmp_path)
    assert "model_node" not in plan.started
    assert any(s.executable == "model_node" and "nothing" in s.reason for s in plan.skipped)


@pytest.mark.parametrize(
    ("data", "words"),
    [
        ({**BAG, "outputs": {"detecter": True}}, ["'outputs.detecter' = True", "detector, model"]),
        ({**BAG, "sorce": 1}, ["'sorce' = 1", "top-level keys"]),
        ({**BAG, "source": {"kind": "tape"}}, ["'source.kind' = 'tape'", "bag, emulator"]),
        ({**BAG, "source": {"kind": "bag", "bag": "bags/paper", "rate": -2}}, ["'source.rate' = -2"]),
        ({**BAG, "source": {"kind": "none"}}, ["'outputs.detector' = True", "no force input"]),
        ({**BAG, "sensors": []}, ["'outputs.detector' = True", "no force input"]),
        ({**BAG, "sensors": ["thermometer"]}, ["'sensors' = ['thermometer']"]),
        ({**BAG, "outputs": {"live_view": {"port": 70000}}}, ["'outputs.live_view.port' = 70000"]),
        (
            {**BAG, "outputs": {"model": {"mu": "auto"}}, "sensors": ["micro_sensor"]},
            ["'outputs.model.mu' = 'auto'"],
        ),
        (
            {
                "fingertip": "paper",
                "source": {"kind": "hardware", "load_cell": {"codec": "dle"}},
                "outputs": {"detector": True},
            },
            ["'source.load_cell.port' = None"],
        ),
    ],
)
def test_a_bad_run_file_is_refused_naming_key_and_value(data: Any, words: list[str]) -> None:
    message = _refusal(data)
    for word in words:
        assert word in message, message


def test_a_missing_bag_a_missing_port_and_a_taken_port_are_refused(tmp_path: Path, taken_port: int) -> None:
    missing = _plan({**BAG, "source": {"kind": "bag", "bag": "bags/nope"}}, tmp_path)
    assert check_plan(missing)[0].startswith("key 'source.bag' = 'bags/nope': no such bag")
    port = _plan(
        {
            "fingertip": "paper",
            "source": {"kind": "hardware", "load_cell": {"port": "/dev/ttyNOPE9"}},
            "outputs": {"detector": True},
        },
        tmp_path,
    )
    assert "key 'source.load_cell.port' = '/dev/ttyNOPE9': no such serial port" in check_plan(port)[0]
    assert port_free("127.0.0.1", taken_port) is not None
    view = _plan({**BAG, "outputs": {"detector": True, "live_view": {"port": taken_port}}}, tmp_path)
    assert any(
        f"key 'outputs.live_view.port' = {taken_port}: 127.0.0.1:{taken_port} is taken" in p
        for p in check_plan(view)
    )


def test_a_node_that_is_not_installed_is_refused(tmp_path: Path) -> None:
    plan = _plan({**BAG, "outputs": {"detector": True, "model": True}}, tmp_path)
    assert check_plan(plan, prefixes=[str(ROOT / "install/fingertip_sensors")]) == [MODEL_MISSING]


def test_the_shipped_hardware_file_is_valid_and_refused_here_for_its_ports(tmp_path: Path) -> None:
    plan = plan_session(load_run_file(SESSIONS / "hardware.yaml"), tmp_path, cwd=ROOT)
    problems = check_plan(plan)
    for key, port in (("micro_sensor", "/dev/ttyACM0"), ("load_cell", "/dev/ttyUSB0")):
        if not Path(port).exists():
            assert any(p.startswith(f"key 'source.{key}.port' = '{port}'") for p in problems), problems


def test_run_file_names_its_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**BAG, "outputs": {"detector": True, "recrd": True}}))
    with pytest.raises(RunFileError, match=r"run file '.*bad.yaml': key 'outputs.recrd' = True"):
        load_run_file(bad)


def test_shipped_layout_is_the_one_the_sdk_builds() -> None:
    shipped = (ROOT / "src/fingertip_sensors/layouts/fingertip.json").read_text()
    assert shipped == suite_layout()
    text = json.dumps(json.loads(shipped))
    for topic in ("/fingertip/load_cell/wrench", "/fingertip/model/contact", "/fingertip/slip_warning"):
        assert topic in text


def test_outcome_warned_ahead_late_and_no_slip() -> None:
    truth = [{"stamp": 2.0, "kind": 1}, {"stamp": 2.0, "kind": 2}]
    late = outcome([{"stamp": 2.03, "kind": KIND_GROSS_SLIP}], truth)
    assert not late.ahead and late.gross_delay == pytest.approx(0.03)
    ahead = outcome(
        [{"stamp": 1.6, "kind": KIND_CENTRE_ZONE_SLIP}, {"stamp": 2.02, "kind": KIND_GROSS_SLIP}], truth
    )
    assert ahead.ahead and ahead.lead == pytest.approx(0.4)
    none = outcome([], [])
    assert not none.ahead and none.false_alarms == 0
    assert outcome([{"stamp": 1.0, "kind": 2}], []).false_alarms == 1


def test_scripted_stage_loops_with_the_emulators_grid() -> None:
    scene = load_scene("paper")
    stage = ScriptedStage(scene, 100.0)
    assert stage.samples_per_pass == 300
    t, s, depth = stage.sample(150)
    assert t == pytest.approx(1.5) and s == pytest.approx(1.5 * scene.velocity) and depth == scene.depth
    assert stage.sample(300) == stage.sample(0)
    assert ScriptedStage(scene, 100.0, loop=False).sample(1000)[0] == pytest.approx(2.99)
