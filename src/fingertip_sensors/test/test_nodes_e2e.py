"""The driver nodes end to end: real processes, real DDS on loopback, the emulator on real ptys.

One driver process per sensor is shared by the whole module; the emulators run in this process so
that each test knows exactly which frames went onto the wire.
"""

from __future__ import annotations

import math
import random
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")

from _polling import wait_for  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from fingertip_sensors.device.calibration import Calibration, load_calibration  # noqa: E402
from fingertip_sensors.device.codec import make_encoder  # noqa: E402
from fingertip_sensors.emulation.emulator import Emulator, PtyLink, SentFrame  # noqa: E402
from fingertip_sensors.emulation.sources import IndexedRamp  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from fingertip_model import topics  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
EXE = ROOT / "install" / "fingertip_sensors" / "lib" / "fingertip_sensors"
CONFIG = Path(__file__).resolve().parents[1] / "config"
RATE = 1000.0
# Not sensor-data QoS: these tests count every message, so they take the driver's reliable offer
# with a deep queue rather than let a busy test process drop some.
COUNTING_QOS = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)


def _reap(process: subprocess.Popen[bytes]) -> None:
    """Wait for a terminated node; kill it if it hangs, so no test leaves a process behind."""
    try:
        process.wait(30)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(5)


@dataclass
class Sensor:
    name: str
    node: str
    topic: str
    codec: str
    calibration: Calibration
    link: PtyLink
    emulator: Emulator
    ramp: IndexedRamp
    process: subprocess.Popen[bytes]
    messages: list[WrenchStamped] = field(default_factory=list)

    def send(self, n: int) -> list[SentFrame]:
        sent = []
        for _ in range(n):
            sent.append(self.emulator.emit())
            time.sleep(1.0 / RATE)
        return sent

    def prime(self) -> None:
        """Send until messages flow, then until the last one sent has arrived (the tty is drained)."""
        for _ in range(2000):
            last = self.emulator.emit()
            time.sleep(0.002)
            if (
                self.messages
                and self.ramp.index_of(self.messages[-1].wrench.torque.y) == last.sequence % 20000
            ):
                return
        raise AssertionError(f"{self.name}: no messages came through")


class Graph:
    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("e2e_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append, 100)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def call(self, service_type: Any, name: str, request: Any, timeout_s: float = 20.0) -> Any:
        client = self.node.create_client(service_type, name)
        try:
            assert client.wait_for_service(timeout_sec=timeout_s), f"service {name} not offered"
            future = client.call_async(request)
            wait_for(future.done, f"reply of {name}", timeout_s)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def graph() -> Iterator[Graph]:
    g = Graph()
    yield g
    g.close()


def _start_sensor(graph: Graph, tmp: Path, name: str, exe: str, *, topic: str, codec: str) -> Sensor:
    calibration = load_calibration(CONFIG / f"{name}.yaml")
    link = PtyLink(tmp / name)
    link.plug()
    quantum = abs(calibration.matrix[-1][-1])
    ramp = IndexedRamp(RATE, quantum, (-0.2, 1.5))
    emulator = Emulator(
        link, make_encoder(codec, calibration.layout), calibration, ramp, rate_hz=RATE, log_size=5000
    )
    process = subprocess.Popen(
        [
            *(str(EXE / exe), "--ros-args", "-p", f"port:={link.link_path}", "-p", "diagnostics_period:=0.2"),
            # The emulator here is idle between tests: a short silence timeout would make the
            # driver close and reopen the port in those pauses, and a reopen discards the bytes
            # in flight. Silence is tested with the emulator executable below.
            *("-p", "silence_timeout:=30.0", "-p", "reconnect_backoff_max:=0.2", "-p", "tare_samples:=50"),
        ],
        # A file, not a pipe nobody reads: a full pipe would stall the driver.
        stdout=(tmp / f"{name}.log").open("wb"),
        stderr=subprocess.STDOUT,
    )
    sensor = Sensor(name, exe, topic, codec, calibration, link, emulator, ramp, process)
    graph.node.create_subscription(WrenchStamped, topic, sensor.messages.append, COUNTING_QOS)
    return sensor


@pytest.fixture(scope="module")
def sensors(graph: Graph, tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Sensor]]:
    tmp = tmp_path_factory.mktemp("ptys")
    started = {
        "pd3": _start_sensor(
            graph, tmp, "pd3", "pd3_driver", topic=topics.absolute(topics.LOAD_CELL), codec="dle"
        ),
        "micro_sensor": _start_sensor(
            graph,
            tmp,
            "micro_sensor",
            "micro_sensor_driver",
            topic=topics.absolute(topics.MICRO_SENSOR),
            codec="hexline",
        ),
    }
    try:
        for sensor in started.values():
            sensor.prime()
        yield started
    finally:
        # Also when priming failed: a driver left running would hold its pty and its domain.
        for sensor in started.values():
            sensor.process.terminate()
        for sensor in started.values():
            try:
                sensor.process.wait(30)
            except subprocess.TimeoutExpired:
                sensor.process.kill()
                sensor.process.wait(5)
            sensor.link.unplug()


def _field(msg: WrenchStamped, name: str) -> float:
    vector, axis = name.split(".")
    return float(getattr(getattr(msg.wrench, vector), axis))


@pytest.mark.parametrize("name", ["pd3", "micro_sensor"])
def test_published_si_values_match_what_the_emulator_sent(sensors: dict[str, Sensor], name: str) -> None:
    sensor = sensors[name]
    sensor.prime()
    start = len(sensor.messages)
    sent = sensor.send(300)
    expected = sum(f.delivered for f in sent)
    wait_for(lambda: len(sensor.messages) >= start + expected, f"{expected} messages")
    got = sensor.messages[start : start + expected]
    by_index = {f.sequence % 20000: f for f in sent}
    outputs = sensor.calibration.outputs
    for msg in got:
        frame = by_index[sensor.ramp.index_of(msg.wrench.torque.y)]
        for field_name, value in zip(outputs, frame.values, strict=True):
            assert _field(msg, field_name) == pytest.approx(value, rel=1e-9, abs=1e-12)
        # Quantisation: what was meant (the ramp's base) is within one count's worth.
        for field_name, meant, quantum in zip(
            outputs[:2], (-0.2, 1.5), sensor.calibration.quantum(), strict=False
        ):
            assert abs(_field(msg, field_name) - meant) <= quantum
        for unmeasured in ("force.y", "torque.x", "torque.z"):
            assert math.isnan(_field(msg, unmeasured))
        assert msg.header.frame_id == {"pd3": "load_cell", "micro_sensor": "micro_sensor"}[name]
    indices = [sensor.ramp.index_of(m.wrench.torque.y) for m in got]
    # Frames the pty refused (buffer full on a starved host) never reached the driver.
    assert indices == [f.sequence % 20000 for f in sent if f.delivered][: len(indices)]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got]
    assert stamps == sorted(stamps)


def _latest_status(graph: Graph, node: str) -> dict[str, str]:
    for array in reversed(graph.diagnostics):
        for status in array.status:
            if f"/{node}:" in status.name:
                return {
                    "level": str(int.from_bytes(status.level, "little")),
                    **{kv.key: kv.value for kv in status.values},
                }
    return {}


def test_diagnostics_report_rate_and_counters(graph: Graph, sensors: dict[str, Sensor]) -> None:
    for sensor in sensors.values():
        sensor.send(50)
        wait_for(lambda s=sensor: _latest_status(graph, s.node).get("connection") == "connected", "a report")
        status = _latest_status(graph, sensor.node)
        for key in ("rate_hz", "lost_samples", "checksum_errors", "resyncs", "saturated_samples", "connects"):
            assert key in status
        # A frame the pty refused (its buffer full while a busy host starved the driver) never
        # reached the driver and shows as lost; nothing else may.
        assert status["lost_samples"] == str(sensor.emulator.stats.undelivered)
    assert "temperature_c" in _latest_status(graph, "micro_sensor_driver")


def _messages_stamped_after(sensor: Sensor, after_ns: int, count: int) -> list[WrenchStamped]:
    """The first ``count`` messages whose header stamp is later than ``after_ns``."""

    def later() -> list[WrenchStamped]:
        return [m for m in list(sensor.messages)
                if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec > after_ns]

    wait_for(lambda: len(later()) >= count, f"{count} messages stamped after the service reply")
    return later()[:count]


def test_tare_and_reset_tare_services(graph: Graph, sensors: dict[str, Sensor]) -> None:
    sensor = sensors["pd3"]
    sensor.emulator.start()
    try:
        quantum = sensor.calibration.quantum()[1]
        reply = graph.call(Trigger, "/pd3_driver/tare", Trigger.Request())
        assert reply.success, reply.message
        assert "50 samples" in reply.message
        # DDS orders nothing across topics: messages published before the tare took effect may
        # still arrive after the reply. A sample stamped after the reply came in was read by the
        # driver after the tare (stamps never run ahead of the driver's receive time).
        for value in [m.wrench.force.z for m in _messages_stamped_after(sensor, time.time_ns(), 20)]:
            assert abs(value) <= 2 * quantum
        reply = graph.call(Trigger, "/pd3_driver/reset_tare", Trigger.Request())
        assert reply.success
        for value in [m.wrench.force.z for m in _messages_stamped_after(sensor, time.time_ns(), 20)]:
            assert value == pytest.approx(1.5, abs=quantum)
    finally:
        sensor.emulator.stop()
        sensor.emulator = Emulator(
            sensor.link,
            sensor.emulator._encoder,
            sensor.calibration,
            sensor.ramp,
            rate_hz=RATE,
            log_size=5000,
        )


def _set(graph: Graph, node: str, name: str, value: ParameterValue) -> Any:
    request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
    return graph.call(SetParameters, f"/{node}/set_parameters", request).results[0]


def test_bad_parameters_are_refused_with_a_reason(graph: Graph, sensors: dict[str, Sensor]) -> None:
    string = ParameterType.PARAMETER_STRING
    result = _set(graph, "pd3_driver", "frame_id", ParameterValue(type=string, string_value=" "))
    assert not result.successful
    assert "frame_id" in result.reason and "non-empty" in result.reason
    result = _set(graph, "pd3_driver", "tare_samples", ParameterValue(type=ParameterType.PARAMETER_INTEGER))
    assert not result.successful and "tare_samples" in result.reason
    result = _set(graph, "pd3_driver", "codec", ParameterValue(type=string, string_value="csv"))
    assert not result.successful
    assert result.reason == ("parameter codec='csv' refused: allowed only at start-up, it is read-only "
                             "(--ros-args -p codec:=...)")
    # A wrong type names the parameter (not rclpy's "expected '2' got '3'").
    double = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=5.0)
    result = _set(graph, "pd3_driver", "tare_samples", double)
    assert (result.successful, result.reason) == (
        False, "parameter tare_samples=5.0 refused: allowed is an integer")
    # An undeclared name is named, with the accepted ones (not "undeclared parameter(s): []").
    result = _set(graph, "pd3_driver", "tare_sample", double)
    assert not result.successful
    assert result.reason.startswith(
        "parameter tare_sample=5.0 refused: pd3_driver has no parameter 'tare_sample'; it accepts baud_rate,")
    sensor = sensors["pd3"]
    start = len(sensor.messages)
    result = _set(graph, "pd3_driver", "frame_id", ParameterValue(type=string, string_value="pd3_link"))
    assert result.successful
    # Frames written after the reply are read after the change. They are picked by the index their
    # values carry, not by stamp: a stamp follows the device counter, which lags the wall clock
    # after the pauses this test's emulator makes between sends.
    sent = {f.sequence % 20000 for f in sensor.send(60) if f.delivered}

    def after_change() -> list[WrenchStamped]:
        return [m for m in sensor.messages[start:] if sensor.ramp.index_of(m.wrench.torque.y) in sent]

    wait_for(lambda: len(after_change()) >= 20, "20 messages of frames sent after the change")
    assert {m.header.frame_id for m in after_change()} == {"pd3_link"}
    _set(graph, "pd3_driver", "frame_id", ParameterValue(type=string, string_value="load_cell"))


def test_unplug_and_replug_recovers(graph: Graph, sensors: dict[str, Sensor]) -> None:
    sensor = sensors["micro_sensor"]
    sensor.send(20)
    sensor.link.unplug()
    wait_for(
        lambda: (report := _latest_status(graph, sensor.node)).get("connection") == "disconnected"
        and report["level"] == "2",  # ERROR
        "the unplug report at level ERROR",
    )
    sensor.link.plug()
    sensor.prime()
    start = len(sensor.messages)
    sent = sensor.send(100)
    expected = sum(f.delivered for f in sent)
    wait_for(lambda: len(sensor.messages) >= start + expected, "messages after the replug")
    indices = [sensor.ramp.index_of(m.wrench.torque.y) for m in sensor.messages[start : start + expected]]
    assert indices == [f.sequence % 20000 for f in sent if f.delivered][: len(indices)]
    wait_for(
        lambda: _latest_status(graph, sensor.node).get("connection") == "connected", "the reconnect report"
    )
    assert int(_latest_status(graph, sensor.node)["connects"]) >= 2
    assert sensor.process.poll() is None


def test_a_bad_start_parameter_stops_the_node_with_a_reason(ros_env: dict[str, str]) -> None:
    done = subprocess.run(
        [str(EXE / "pd3_driver"), "--ros-args", "-p", "codec:=morse"],
        capture_output=True,
        text=True,
        timeout=60,
        env=ros_env,
        check=False,
    )
    assert done.returncode == 2
    assert "codec='morse'" in done.stderr and "dle, hexline, csv" in done.stderr


def _refusals(stderr: str, node: str) -> list[str]:
    """The node's start-up refusal lines (Fast DDS may log lines of its own on stderr)."""
    assert "Traceback" not in stderr, stderr
    prefix = f"{node}: cannot start: "
    return [line[len(prefix):] for line in stderr.splitlines() if line.startswith(prefix)]


@pytest.mark.parametrize(
    ("exe", "args", "expected"),
    [
        (
            "pd3_driver",
            ["sample_rate:=-1", "baud_rate:=abc", "sample_rat:=1.0"],
            [
                "parameter baud_rate='abc' refused: allowed is an integer",
                "parameter sample_rate=-1.0 refused: allowed is 1..100000",
                "parameter sample_rat=1.0 refused: pd3_driver has no parameter 'sample_rat'; it accepts "
                "baud_rate, calibration_file, codec, diagnostics_period, frame_id, history_depth, port, "
                "read_timeout, reconnect_backoff_initial, reconnect_backoff_max, sample_rate, "
                "silence_timeout, tare_on_start, tare_samples, time_source, transport, udp_host, udp_port",
            ],
        ),
        (
            "sensor_emulator",
            ["sample_rate:=0", "seed:=1.5", "link:=serial"],
            [
                "parameter link='serial' refused: allowed is one of pty, udp",
                "parameter sample_rate=0.0 refused: allowed is 1..20000",
                "parameter seed=1.5 refused: allowed is an integer",
            ],
        ),
        (
            "pd3_driver",
            ["reconnect_backoff_initial:=5", "reconnect_backoff_max:=1"],
            ["parameter reconnect_backoff_initial=5.0 refused: allowed is <= reconnect_backoff_max=1.0"],
        ),
        (
            "micro_sensor_driver",
            ["calibration_file:=BROKEN"],
            ["calibration BROKEN: not valid YAML at line 2, column 12: mapping values are not allowed here"],
        ),
        (
            "sensor_emulator",
            ["link_path:=/nonexistent-folder/pty"],
            ["parameter link_path='/nonexistent-folder/pty' refused: No such file or directory; allowed is "
             "a path in an existing, writable folder"],
        ),
    ],
)
def test_bad_start_parameters_give_one_line_each_and_exit_2(
    ros_env: dict[str, str], tmp_path: Path, exe: str, args: list[str], expected: list[str]
) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text("sensor: x\nchannels: 3: 4\n")
    overrides = [a.replace("BROKEN", str(broken)) for arg in args for a in ("-p", arg)]
    done = subprocess.run(
        [str(EXE / exe), "--ros-args", "-p", f"port:={tmp_path / 'none'}" if "driver" in exe else
         f"link_path:={tmp_path / 'pty'}", *overrides],
        capture_output=True, text=True, timeout=60, env=ros_env, check=False,
    )
    assert done.returncode == 2, done.stderr
    assert sorted(_refusals(done.stderr, exe)) == sorted(e.replace("BROKEN", str(broken)) for e in expected)


def test_an_integer_for_a_double_start_parameter_is_taken(graph: Graph, ros_env: dict[str, str],
                                                          tmp_path: Path) -> None:
    from rcl_interfaces.srv import GetParameters  # noqa: PLC0415

    process = subprocess.Popen(
        [str(EXE / "pd3_driver"), "--ros-args", "-r", "__ns:=/intrate", "-p", "sample_rate:=500",
         "-p", "read_timeout:=1", "-p", f"port:={tmp_path / 'none'}"],
        env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    try:
        reply = graph.call(GetParameters, "/intrate/pd3_driver/get_parameters",
                           GetParameters.Request(names=["sample_rate", "read_timeout"]))
        assert [(v.type, v.double_value) for v in reply.values] == [
            (ParameterType.PARAMETER_DOUBLE, 500.0), (ParameterType.PARAMETER_DOUBLE, 1.0)]
        assert process.poll() is None
    finally:
        process.terminate()
        _reap(process)


def test_emulator_executable_feeds_a_driver_over_udp(graph: Graph, ros_env: dict[str, str]) -> None:
    import socket  # noqa: PLC0415

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    received: list[WrenchStamped] = []
    subscription = graph.node.create_subscription(
        WrenchStamped, "/udp" + topics.absolute(topics.LOAD_CELL), received.append, COUNTING_QOS
    )
    udp = ["-p", "udp_host:=127.0.0.1", "-p", f"udp_port:={port}"]
    processes = [
        subprocess.Popen(
            [str(EXE / "pd3_driver"), "--ros-args", "-r", "__ns:=/udp", "-p", "transport:=udp", *udp],
            env=ros_env,
        ),
        subprocess.Popen(
            [str(EXE / "sensor_emulator"), "--ros-args", "-r", "__ns:=/udp", "-p", "link:=udp", *udp],
            env=ros_env,
        ),
    ]
    try:
        wait_for(lambda: len(received) >= 200, "200 messages over UDP")
        for msg in received[-100:]:
            # The waveform's friction opposes the +x drag (cross-talk in the matrix adds a hair).
            assert msg.wrench.force.x <= 1e-3
            assert 0.0 <= msg.wrench.force.z <= 2.0 + 1e-3
            assert math.isnan(msg.wrench.force.y)
    finally:
        graph.node.destroy_subscription(subscription)
        for process in processes:
            process.terminate()
        for process in processes:
            _reap(process)


def test_emulator_unplugged_and_silent_are_reported_and_recovered(
    graph: Graph, ros_env: dict[str, str], tmp_path: Path
) -> None:
    received: list[WrenchStamped] = []
    subscription = graph.node.create_subscription(
        WrenchStamped, "/emu" + topics.absolute(topics.MICRO_SENSOR), received.append, COUNTING_QOS
    )
    link = tmp_path / "micro"
    ns = ["--ros-args", "-r", "__ns:=/emu"]
    processes = [
        subprocess.Popen(
            [str(EXE / "sensor_emulator"), *ns, "-p", "sensor:=micro_sensor", "-p", f"link_path:={link}",
             "-p", "source:=model"],
            env=ros_env,
        ),
        subprocess.Popen(
            [str(EXE / "micro_sensor_driver"), *ns, "-p", f"port:={link}", "-p", "diagnostics_period:=0.2",
             "-p", "silence_timeout:=0.3", "-p", "reconnect_backoff_max:=0.2"],
            env=ros_env,
        ),
    ]
    boolean = ParameterType.PARAMETER_BOOL

    def status() -> dict[str, str]:
        return _latest_status(graph, "emu/micro_sensor_driver")

    def streaming() -> None:
        count = len(received)
        wait_for(lambda: len(received) > count + 100, "messages")
        wait_for(lambda: status().get("connection") == "connected", "a connected report")

    try:
        streaming()
        # The model's centre cantilever: friction resisting the +x drag reads negative.
        assert all(m.wrench.force.x <= 0.0 < m.wrench.force.z for m in received[-50:])
        for name, fault in (("plugged", False), ("silent", True)):
            result = _set(graph, "emu/sensor_emulator", name, ParameterValue(type=boolean, bool_value=fault))
            assert result.successful, result.reason
            expected = "disconnected" if name == "plugged" else "silent"
            # One report must say both: a second read could already show the next reconnect attempt.
            wait_for(
                lambda e=expected: (report := status()).get("connection") == e and report["level"] == "2",
                f"the {expected} report at level ERROR",
            )
            _set(graph, "emu/sensor_emulator", name, ParameterValue(type=boolean, bool_value=not fault))
            streaming()
        assert int(status()["connects"]) >= 3
    finally:
        graph.node.destroy_subscription(subscription)
        for process in processes:
            process.terminate()
        for process in processes:
            _reap(process)


def test_a_mute_or_babbling_device_is_never_reported_healthy(graph: Graph, tmp_path: Path) -> None:
    """The real driver over a real pty: no OK, no ``connected`` before a valid frame after a (re)open."""
    calibration = load_calibration(CONFIG / "pd3.yaml")
    link = PtyLink(tmp_path / "mute")
    link.plug()
    emulator = Emulator(
        link, make_encoder("dle", calibration.layout), calibration, IndexedRamp(RATE, 1e-3, (0.0, 1.0)),
        rate_hz=RATE,
    )
    ns = ["--ros-args", "-r", "__ns:=/mute"]
    process = subprocess.Popen(
        [str(EXE / "pd3_driver"), *ns, "-p", f"port:={link.link_path}", "-p", "diagnostics_period:=0.1",
         "-p", "silence_timeout:=0.3", "-p", "reconnect_backoff_max:=0.2"],
        stdout=(tmp_path / "mute.log").open("wb"),
        stderr=subprocess.STDOUT,
    )

    def reports(after_ns: int) -> list[tuple[int, dict[str, str]]]:
        out = []
        for array in list(graph.diagnostics):
            stamp = array.header.stamp.sec * 1_000_000_000 + array.header.stamp.nanosec
            for status in array.status:
                if "/mute/pd3_driver:" in status.name and stamp > after_ns:
                    values = {kv.key: kv.value for kv in status.values}
                    out.append((stamp, {"level": str(status.level[0]), "message": status.message, **values}))
        return out

    noise = random.Random(11)
    try:
        wait_for(lambda: len(reports(0)) >= 1, "the first report")
        # Mute, then babbling (bytes with no valid frame: a wrong baud rate or codec), 2 s each.
        for babble in (False, True):
            start = time.time_ns()
            while time.time_ns() - start < 2_000_000_000:
                if babble:
                    link.write(bytes(noise.randrange(256) for _ in range(16)))
                time.sleep(0.001)
            got = reports(start)
            assert len(got) >= 10
            assert {r["level"] for _, r in got} == {"2"}, got  # ERROR, every one
            assert {r["connection"] for _, r in got} <= {"opened", "silent"}
            assert "opened" in {r["connection"] for _, r in got}  # it was reopened meanwhile
            assert all(r["connects"] == "0" for _, r in got)
        assert int(got[-1][1]["bytes_discarded"]) > 0
        # Valid frames: connected, and OK once an interval is clean.
        emulator.start()
        wait_for(lambda: any(r["connection"] == "connected" and r["level"] == "0"
                             for _, r in reports(0)), "an OK connected report")
    finally:
        emulator.stop()
        process.terminate()
        _reap(process)
        link.unplug()
