"""model_node end to end: the node in its own process on loopback DDS, driven by a stage topic.

The node advances on the stamps of the stage samples, so these tests drive it in lock step (each
sample is sent once the contact summary of the previous one has come back) and compare with the
core's offline run of the same motion; nothing here depends on how fast the machine is. Every test
starts its node in a namespace of its own, so that no process left over from another test can
take part.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

rclpy = pytest.importorskip("rclpy")

from _polling import wait_for  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from fingertip_model.online import KIND_GROSS_SLIP, stroke_events  # noqa: E402
from fingertip_model.scene import load_scene  # noqa: E402
from fingertip_sensors.bags.reader import open_bag  # noqa: E402
from geometry_msgs.msg import PointStamped, WrenchStamped  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from fingertip_model import simulate  # noqa: E402
from fingertip_msgs.msg import ChainState, ContactSummary, SlipEvent  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NODE = ROOT / "install/fingertip_model/lib/fingertip_model/model_node"
REPLAY = ROOT / "install/fingertip_sensors/lib/fingertip_sensors/bag_replay"
PAPER = load_scene("paper")
V = PAPER.velocity
DT = 1e-3
EPOCH = 1_700_000_000 * 1_000_000_000
RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
_NAMESPACES = itertools.count()


def _reap(process: subprocess.Popen[bytes]) -> int:
    """Stop a node and wait for it; kill it if it hangs, so no test leaves a process behind."""
    if process.poll() is None:
        process.terminate()
    try:
        return process.wait(30)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.wait(5)


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


class Graph:
    """The test's side of the graph: one node, spun in a thread, that talks to one model node."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("model_node_e2e", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 100)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def call(self, service_type: Any, name: str, request: Any, timeout_s: float = 30.0) -> Any:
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


class ModelNode:
    """One model_node process in a fresh namespace, with subscriptions to all its outputs."""

    def __init__(self, graph: Graph, tmp: Path, *params: str, stage: bool = True) -> None:
        self.graph = graph
        self.ns = f"/mn{os.getpid()}_{next(_NAMESPACES)}"
        node = graph.node
        self.contacts: list[ContactSummary] = []
        self.events: list[SlipEvent] = []
        self.chains: list[ChainState] = []
        self.micro: list[WrenchStamped] = []
        self.load: list[WrenchStamped] = []
        self._subs = [
            node.create_subscription(ContactSummary, f"{self.ns}/fingertip/model/contact",
                                     self.contacts.append, RELIABLE),
            node.create_subscription(SlipEvent, f"{self.ns}/fingertip/model/slip_events",
                                     self.events.append, RELIABLE),
            node.create_subscription(ChainState, f"{self.ns}/fingertip/model/chain_state",
                                     self.chains.append, RELIABLE),
            node.create_subscription(WrenchStamped, f"{self.ns}/fingertip/model/micro_sensor/wrench",
                                     self.micro.append, RELIABLE),
            node.create_subscription(WrenchStamped, f"{self.ns}/fingertip/model/load_cell/wrench",
                                     self.load.append, RELIABLE),
        ]
        self.stage = node.create_publisher(PointStamped, f"{self.ns}/fingertip/stage/position", RELIABLE)
        self.log = tmp / f"{self.ns[1:]}.log"
        self.process = subprocess.Popen(
            [str(NODE), "--ros-args", "-r", f"__ns:={self.ns}", "-p", "diagnostics_period:=0.2", *params],
            stdout=self.log.open("wb"), stderr=subprocess.STDOUT)
        wait_for(lambda: node.count_publishers(f"{self.ns}/fingertip/model/contact") > 0
                 or self.process.poll() is not None, "the model node's publishers", 60)
        assert self.process.poll() is None, self.log.read_text()
        if stage:
            wait_for(lambda: self.stage.get_subscription_count() > 0, "the node's stage subscription", 60)

    def close(self) -> int:
        for sub in self._subs:
            self.graph.node.destroy_subscription(sub)
        self.graph.node.destroy_publisher(self.stage)
        return _reap(self.process)

    def send(self, stamp_ns: int, s: float, depth: float = 0.002) -> None:
        msg = PointStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.header.frame_id = "stage"
        msg.point.x, msg.point.z = float(s), float(depth)
        self.stage.publish(msg)

    def step(self, stamp_ns: int, s: float, depth: float = 0.002, timeout_s: float = 30.0) -> None:
        """Send one sample and wait for its contact summary (the grid point at or before its stamp).
        A sample lost on the way (the node subscribes best effort) is sent again: the node drops a
        repeated stamp, so a copy of one that did arrive changes nothing."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.send(stamp_ns, s, depth)
            try:
                wait_for(lambda: bool(self.contacts) and _stamp(self.contacts[-1]) > stamp_ns - 1_000_000,
                         f"the contact summary at {stamp_ns}", 2.0)
                return
            except AssertionError:
                if time.monotonic() > deadline or self.process.poll() is not None:
                    raise AssertionError(f"no contact summary for the sample at {stamp_ns}: "
                                         f"{self.log.read_text()}") from None

    def prime(self) -> None:
        """Run samples on an earlier time axis until outputs flow, then reset the model: every
        subscription is matched and the node is warm, and the test's run starts fresh."""
        stamp = EPOCH - 100_000_000_000
        for k in itertools.count():
            stamp += 1_000_000
            self.send(stamp, 0.0)
            time.sleep(0.01)
            if self.contacts:
                break
            assert k < 3000 and self.process.poll() is None, self.log.read_text()
        # Nothing of the priming may reach the node after its reset (the executor may serve the
        # service before queued samples): once the summary of a last sample is back, every
        # earlier one has been taken.
        self.step(stamp + 1_000_000, 0.0)
        reply = self.graph.call(Trigger, f"{self.ns}/model_node/reset", Trigger.Request())
        assert reply.success, reply.message
        self.primed = int(self.fresh_diagnostic("accepted"))
        for outputs in (self.contacts, self.events, self.chains, self.micro, self.load):
            outputs.clear()

    def fresh_diagnostic(self, key: str) -> str:
        """The value in a report sent after this call."""
        count = len(self.graph.diagnostics)
        wait_for(lambda: len(self.graph.diagnostics) >= count + 2, "two more diagnostics reports", 30)
        value = self.diagnostic(key)
        assert value is not None, key
        return value

    def diagnostic(self, key: str) -> str | None:
        for array in reversed(self.graph.diagnostics):
            for status in array.status:
                if status.name.startswith(self.ns + "/model_node"):
                    for kv in status.values:
                        if kv.key == key:
                            return str(kv.value)
        return None

    def event_list(self) -> list[tuple[float, int, int]]:
        return sorted(((_stamp(e) - EPOCH) * 1e-9, int(e.kind), int(e.cantilever)) for e in self.events)


@pytest.fixture
def model_node(graph: Graph, tmp_path: Path) -> Iterator[Any]:
    started: list[ModelNode] = []

    def start(*params: str, stage: bool = True) -> ModelNode:
        node = ModelNode(graph, tmp_path, *params, stage=stage)
        started.append(node)
        return node

    yield start
    for node in started:
        node.close()


def offline(times: np.ndarray, positions: np.ndarray) -> Any:
    scene = PAPER.replace(trajectory_times=tuple(float(t) for t in times),
                          trajectory_positions=tuple(float(s) for s in positions), duration=float(times[-1]))
    return simulate(scene, solver="stepper", dt=DT)


def assert_events_match(got: list[tuple[float, int, int]], want: list[tuple[float, int, int]]) -> None:
    assert [e[1:] for e in got] == [e[1:] for e in want]
    for (t_got, *_), (t_want, *_) in zip(got, want, strict=True):
        assert abs(t_got - t_want) <= DT + 1e-9  # within one step


def drive(node: ModelNode, times: np.ndarray, positions: np.ndarray) -> None:
    for t, s in zip(times, positions, strict=True):
        node.step(EPOCH + round(float(t) * 1e9), float(s))


def test_ramp_first_slips_equal_the_offline_run(model_node: Any) -> None:
    node = model_node("-p", "mu:=scene", "-p", "chain_state_rate:=100.0")
    node.prime()
    times = np.arange(0, 231) * 0.01
    drive(node, times, V * times)
    want = stroke_events(offline(times, V * times), times)
    wait_for(lambda: len(node.events) >= len(want), f"{len(want)} slip events", 30)
    assert_events_match(node.event_list(), want)
    assert next(e for e in node.event_list() if e[1] == KIND_GROSS_SLIP)[0] == pytest.approx(2.0, abs=DT)
    # The summaries: one per sample, on the samples' stamps; gross slip once it happened.
    assert [_stamp(c) for c in node.contacts] == [EPOCH + round(t * 1e9) for t in times]
    last = node.contacts[-1]
    assert last.gross_slip and last.time_to_gross_slip == 0.0 and last.count_slipping == 11
    early = node.contacts[100]  # t = 1 s: one second before gross slip, predicted at 20 Hz
    assert early.time_to_gross_slip == pytest.approx(1.0, abs=0.02)
    # Model wrenches as the drivers publish them: frames, NaN on the unmeasured axes, the sign of
    # the observation mapping (the drag to +x reads negative).
    wait_for(lambda: len(node.load) == len(times) and len(node.micro) == len(times), "model wrenches")
    load, micro = node.load[-1], node.micro[-1]
    assert load.header.frame_id == "load_cell" and micro.header.frame_id == "micro_sensor"
    assert load.wrench.force.x == pytest.approx(-last.total_friction)
    assert load.wrench.force.x < 0 and micro.wrench.force.x < 0
    assert math.isnan(load.wrench.force.y) and math.isnan(micro.wrench.torque.z)
    wait_for(lambda: len(node.chains) == len(times), "chain states at 100 Hz")
    chain = node.chains[-1]
    assert list(chain.index) == list(range(-6, 7)) and chain.base_position == pytest.approx(V * times[-1])


def test_stop_reverse_drag_restick_and_second_gross_slip(model_node: Any) -> None:
    node = model_node("-p", "mu:=scene", "-p", "prediction_rate:=0.0")
    node.prime()
    times = np.arange(0, 851) * 0.01
    positions = np.interp(times, [0.0, 2.5, 3.0, 8.0, 8.5],
                          [0.0, V * 2.5, V * 2.5, V * 2.5 - V * 5.0, V * 2.5 - V * 5.0])
    drive(node, times, positions)
    want = stroke_events(offline(times, positions), times)
    wait_for(lambda: len(node.events) >= len(want), f"{len(want)} slip events", 30)
    got = node.event_list()
    assert_events_match(got, want)
    gross = [t for t, kind, _ in got if kind == KIND_GROSS_SLIP]
    assert len(gross) == 2 and 6.5 < gross[1] < 7.5
    # Re-stuck after the stop: the summary's gross-slip flag clears until the second one.
    flags = {round((_stamp(c) - EPOCH) * 1e-9, 2): c.gross_slip for c in node.contacts}
    assert flags[2.4] and not flags[4.0] and flags[7.5]
    assert math.isnan(node.contacts[-1].time_to_gross_slip)  # prediction_rate 0: not computed


def _bag_stage(bag: Path) -> tuple[np.ndarray, np.ndarray, int]:
    with open_bag(bag) as b:
        samples = [deserialize_message(m.data, PointStamped) for m in b.messages()
                   if m.topic == "/fingertip/stage/position"]
    stamps = np.array([_stamp(p) for p in samples])
    return (stamps - stamps[0]) * 1e-9, np.array([p.point.x for p in samples]), int(stamps[0])


def _replay(node: ModelNode, bag: Path, topics: list[str], *params: str) -> subprocess.CompletedProcess[str]:
    remap = ", ".join(f"'{t}:={node.ns}{t}'" for t in topics)
    args = [str(REPLAY), "--ros-args", "-p", f"bag:={bag}", "-p", f"topics:=[{', '.join(topics)}]",
            "-p", f"remap:=[{remap}]", "-p", "wait_for_subscribers:=30.0", *params]
    return subprocess.run(args, capture_output=True, text=True, timeout=120, check=False)


def test_replayed_bag_with_clock_gives_the_offline_first_slips(model_node: Any) -> None:
    bag = ROOT / "bags/paper"
    node = model_node("-p", "mu:=scene", "-p", "use_sim_time:=true")
    node.prime()
    proc = _replay(node, bag, ["/fingertip/stage/position"], "-p", "clock:=per_message", "-p", "rate:=2.0")
    assert proc.returncode == 0, proc.stderr
    times, positions, start = _bag_stage(bag)
    # One summary per sample the node took, stamped with the bag's stamps (the node subscribes best
    # effort, as sensor consumers do: a sample lost on the way is not in its motion, nor in the
    # offline run's).
    wait_for(lambda: node.diagnostic("accepted") == str(node.primed + len(node.contacts))
             and len(node.contacts) > 250, "a summary for each sample the node took", 30)
    taken = np.isin(start + np.round(times * 1e9).astype(np.int64), [_stamp(c) for c in node.contacts])
    assert taken[0] and taken.sum() == len(node.contacts)
    want = stroke_events(offline(times[taken] - times[0], positions[taken]), times[taken])
    wait_for(lambda: len(node.events) >= len(want), f"{len(want)} slip events", 30)
    got = sorted(((_stamp(e) - start) * 1e-9, int(e.kind), int(e.cantilever)) for e in node.events)
    assert_events_match(got, want)
    # The node's clock was the bag's /clock: its lag behind it is the transport's, not years.
    wait_for(lambda: (node.diagnostic("lag_behind_clock_s") or "n/a")[0] != "n", "a lag on the bag's clock")


def test_mu_auto_recovers_mu_from_the_bag(model_node: Any) -> None:
    bag = ROOT / "bags/paper"
    node = model_node("-p", "mu:=auto", "-p", "use_sim_time:=true")
    node.prime()
    # Half speed: the load cell comes at 1 kHz to a best-effort subscription, and a node starved of
    # CPU by a busy machine loses what its queue cannot hold (which the test cannot tell from a
    # fault); at half speed there is room.
    proc = _replay(node, bag, ["/fingertip/stage/position", "/fingertip/load_cell/wrench"],
                   "-p", "clock:=per_message", "-p", "rate:=0.5")
    assert proc.returncode == 0, proc.stderr
    _, _, start = _bag_stage(bag)
    wait_for(lambda: node.diagnostic("mu_source") == "sliding", "a sliding mu estimate", 30)
    mu = float(node.diagnostic("mu") or "nan")
    assert mu == pytest.approx(PAPER.mu_k, rel=0.01)
    assert float(node.diagnostic("mu_since_s") or "nan") - start * 1e-9 > 1.9  # from the plateau
    # Before the estimate the model predicts nothing; its one stroke is not a prediction either.
    wait_for(lambda: len(node.contacts) >= 300, "the summaries", 60)
    assert all(math.isnan(c.time_to_gross_slip) for c in node.contacts[:150])
    assert node.contacts[-1].gross_slip and node.contacts[-1].time_to_gross_slip == 0.0
    assert node.events == []


def _set(graph: Graph, node: ModelNode, name: str, value: float) -> Any:
    request = SetParameters.Request()
    request.parameters = [ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                        double_value=value))]
    return graph.call(SetParameters, f"{node.ns}/model_node/set_parameters", request).results[0]


def test_bad_input_is_dropped_counted_and_reported(graph: Graph, model_node: Any) -> None:
    node = model_node("-p", "mu:=scene")
    node.prime()
    for k in range(20):
        node.step(EPOCH + k * 10_000_000, V * k * 0.01)
    before = len(node.contacts)
    node.send(EPOCH + 195_000_000, math.nan)
    node.send(EPOCH + 196_000_000, V * 0.196, 0.5)  # deeper than the fingertip's radius
    node.send(EPOCH + 197_000_000, 0.5)  # half a metre in 7 ms
    node.step(EPOCH + 200_000_000, V * 0.2)
    assert len(node.contacts) == before + 1  # only the good sample was integrated
    wait_for(lambda: node.diagnostic("dropped") == "3", "three dropped samples in /diagnostics")
    assert [node.diagnostic(f"dropped_{r}") for r in ("non_finite", "depth_impossible", "jump")] == ["1"] * 3
    # A lift-off is no contact, not an error.
    node.step(EPOCH + 210_000_000, V * 0.21, 0.0)
    assert node.contacts[-1].total_normal_force == 0.0 and math.isnan(node.contacts[-1].stick_ratio)
    # A bad parameter is refused with the reason, and the last good scene is kept.
    result = _set(graph, node, "mu_k", 0.5)  # above mu_s
    assert not result.successful and "mu_k" in result.reason and "mu_s" in result.reason
    result = _set(graph, node, "youngs_modulus", -1.0)
    assert not result.successful and "youngs_modulus" in result.reason
    node.step(EPOCH + 220_000_000, V * 0.22, 0.002)
    assert node.contacts[-1].total_normal_force == pytest.approx(1.0778, rel=1e-3)  # the paper's chain
    assert _set(graph, node, "youngs_modulus", 2.5e5).successful
    node.step(EPOCH + 230_000_000, V * 0.23, 0.002)
    assert node.contacts[-1].total_normal_force == pytest.approx(1.0778 * 2.5e5 / 0.2032e6, rel=1e-3)


def test_backward_stamps_and_reset_service_start_over(graph: Graph, model_node: Any) -> None:
    node = model_node("-p", "mu:=scene")
    node.prime()
    for k in range(10):
        node.step(EPOCH + k * 10_000_000, V * k * 0.01)
    node.step(EPOCH - 1_000_000_000, 0.0)  # a looped bag
    wait_for(lambda: node.diagnostic("resets") == "1", "the reset in /diagnostics")
    reply = graph.call(Trigger, f"{node.ns}/model_node/reset", Trigger.Request())
    assert reply.success and "new run" in reply.message


def test_startup_refuses_a_bad_parameter(tmp_path: Path) -> None:
    args = [str(NODE), "--ros-args", "-r", "__ns:=/refused", "-p", "mu:=often", "-p", "dt:=-1.0"]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 2
    assert "model_node: cannot start: parameter mu='often' refused" in proc.stderr
    assert "parameter dt=-1.0 refused" in proc.stderr
    proc = subprocess.run([str(NODE), "--ros-args", "-r", "__ns:=/refused", "-p", "scene:=nowhere"],
                          capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 2 and "parameter scene='nowhere' refused" in proc.stderr


def test_scripted_motion_without_a_stage_on_its_clock(graph: Graph, model_node: Any) -> None:
    """No stage: the node plays its scene's ramp on its clock, here a simulated one the test
    advances (remapped into the node's namespace)."""
    ns_clock = f"/mnclock{os.getpid()}"
    node = model_node("-p", "motion:=scene", "-p", "mu:=scene", "-p", "velocity:=0.004",
                      "-p", "duration:=1.2", "-p", "use_sim_time:=true", "-r", f"/clock:={ns_clock}",
                      stage=False)
    clock = graph.node.create_publisher(Clock, ns_clock, 10)

    def tick(stamp: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(stamp, 1_000_000_000)
        clock.publish(msg)
        try:  # one scripted sample per tick of the script's 100 Hz timer
            wait_for(lambda: bool(node.contacts) and _stamp(node.contacts[-1]) >= stamp,
                     f"the scripted sample at {stamp}", 2.0)
        except AssertionError:
            assert node.process.poll() is None, node.log.read_text()

    try:
        wait_for(lambda: clock.get_subscription_count() > 0, "the node's clock subscription", 60)
        k = 0
        while not node.contacts:  # until the summaries flow; then the script starts again
            tick(EPOCH + k * 10_000_000)
            k += 1
            assert k < 500, "no scripted samples"
        assert graph.call(Trigger, f"{node.ns}/model_node/reset", Trigger.Request()).success
        node.events.clear()
        for j in range(k, k + 125):
            tick(EPOCH + j * 10_000_000)
    finally:
        graph.node.destroy_publisher(clock)
    # The run starts on the first tick after the reset: the last summary with an unbent centre.
    start = max(_stamp(c) for c in node.contacts if c.centre_shear == 0.0)
    want = stroke_events(simulate(PAPER.replace(velocity=0.004, duration=1.2), solver="stepper", dt=DT))
    wait_for(lambda: len(node.events) >= len(want), f"{len(want)} slip events", 30)
    # The ramp is straight, so which ticks the timer took does not matter: the offline first slips
    # within a step.
    got = sorted(((_stamp(e) - start) * 1e-9, int(e.kind), int(e.cantilever)) for e in node.events)
    assert_events_match(got, want)


def test_one_chain_state_encoder_serves_chains_of_every_length() -> None:
    """The node keeps one ChainState encoder, laid out for the chain's length: after a depth change
    or a lift-off (another length, none) its bytes still read back as the values given, at the
    length rclpy serialises (rclpy leaves its padding bytes unset, so only the length compares)."""
    from fingertip_model.node_cdr import ChainCdr  # noqa: PLC0415
    from rclpy.serialization import serialize_message  # noqa: PLC0415

    encoder = ChainCdr("model")
    rng = np.random.default_rng(7)
    names = ("rest_position", "position", "velocity", "friction", "normal_force")
    for n in (13, 0, 21, 13, 1):
        index = np.arange(n, dtype=np.int64) - n // 2
        floats = [rng.normal(size=n) for _ in names]
        stuck = rng.random(n) > 0.5
        state = np.where(stuck, ChainState.STATE_STICK, ChainState.STATE_SLIP)
        first = np.where(stuck, np.nan, rng.random(n))
        data = encoder.encode(1_700_000_000_000_000_000 + n, 0.5 * n, -0.1, index, *floats, state, first)
        ref = ChainState()
        ref.header.frame_id = "model"
        ref.index = index.astype(np.int32).tolist()
        for name, values in zip(names, floats, strict=True):
            setattr(ref, name, values.tolist())
        ref.state = state.astype(np.uint8).tobytes()
        ref.first_slip_time = first.tolist()
        assert len(data) == len(serialize_message(ref)), f"n = {n}"
        got = deserialize_message(data, ChainState)
        stamp = got.header.stamp
        assert (stamp.sec, stamp.nanosec, got.header.frame_id) == (1_700_000_000, n, "model")
        assert (got.base_position, got.base_velocity) == (0.5 * n, -0.1)
        assert list(got.index) == index.tolist()
        for name, values in zip(names, floats, strict=True):
            assert np.array_equal(np.asarray(getattr(got, name)), values), (n, name)
        assert bytes(got.state) == state.astype(np.uint8).tobytes()
        assert np.array_equal(np.asarray(got.first_slip_time), first, equal_nan=True)
