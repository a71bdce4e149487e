"""``run_scene`` / ``fingertip-run``: run sessions from run files, with only the nodes each needs.

    ros2 run fingertip_sensors run_scene --ros-args -p file:=RUN.yaml [-p out:=DIR] [-p duration:=S]
    fingertip-run RUN.yaml|NAME... [--out DIR] [--duration S] [--without OUTPUT]

Every run file is read, planned (``session.plan``) and checked against this machine
(``session.checks``) before any node starts; a refusal is one line naming the key and the value,
exit status 2. Then each session in turn: its nodes start as processes (``ros2 run``'s
executables, found through the ament index), the runner waits until each one answers on its
parameter service (it is spinning), starts the source last (the bag replay, or the emulated
rig's synchronised start), prints each slip warning as it arrives, ends the session (the bag has
played, the duration is over, or SIGINT/SIGTERM) and stops the nodes (SIGINT, then SIGTERM, then
SIGKILL for one that does not end). ``<out>/<session>/session.json`` keeps the plan, what started
and how it ended, the warnings, the bag's truth and the model's outputs for the report; each
node's log is ``<out>/<session>/logs/<node>.log``.

Processes rather than one process: the detector and the model are CPU-bound Python, and in one
process they would share one interpreter lock on a 2-core machine; a node that hangs or crashes
is stopped or reported without taking the others down; and every node keeps its own main and
exit statuses (``ros2 run`` of it alone behaves as in a session).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from fingertip_model.ros.qos import EVENTS, LATCHED
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from fingertip_model import topics
from fingertip_msgs.msg import ContactSummary, SlipWarning
from fingertip_sensors.bags.reader import BagError, open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore, register_bag_types
from fingertip_sensors.session.checks import check_plan, find_executable
from fingertip_sensors.session.outcome import describe_warning, outcome
from fingertip_sensors.session.plan import NodeLaunch, SessionPlan, fingertip_yaml, plan_session
from fingertip_sensors.session.runfile import RunFile, RunFileError, load_run_file
from fingertip_sensors.session.shipped import resolve_run_file, sessions_dir

READY_TIMEOUT_S = 90.0  # a node's start (imports, a scene simulated at start) on a loaded machine
STOP_GRACE_S = 5.0
LINGER_S = 0.5  # after the replay: the detector's last warnings on their way
SETTLE_MAX_S = 5.0
_RECEIVE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def _num(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


class SessionError(RuntimeError):
    pass


def _bag_truth(path: Path) -> tuple[float, list[dict[str, Any]]]:
    """The bag's first stamp [s] (the session's time origin) and its true slip events."""
    name = topics.absolute(topics.GROUND_TRUTH)
    with open_bag(path) as bag:
        t0 = bag.start_ns * 1e-9
        if name not in bag.topics:
            return t0, []
        store = make_typestore(interface_dirs())
        register_bag_types(store, bag)
        msgtype = bag.topics[name].msgtype
        events = []
        for m in bag.messages([name]):
            e = store.deserialize_cdr(m.data, msgtype)
            events.append({"stamp": _stamp(e.header), "kind": int(e.kind), "cantilever": int(e.cantilever)})
    return t0, events


class Capture:
    """What one session's runner hears: warnings, the bag's truth, the model's outputs."""

    def __init__(self, t0: float, printer: Callable[[str], None]) -> None:
        self.t0 = t0
        self.print = printer
        self.lock = threading.Lock()
        self.warnings: list[dict[str, Any]] = []
        self.truth: list[dict[str, Any]] = []
        self.contact: list[list[float | None]] = []
        self.model_micro: list[list[float | None]] = []
        self.model_load: list[list[float | None]] = []
        self.connected: set[str] = set()
        self.detector_state: dict[str, str] = {}
        self.since = -math.inf  # model outputs stamped before this are of an earlier run


class RunnerNode(Node):
    """The runner's own node: hears the session's warnings and outputs, asks nodes if they spin."""

    def __init__(self, context: rclpy.Context) -> None:
        super().__init__("run_scene", context=context)
        self.capture: Capture | None = None
        self.create_subscription(SlipWarning, topics.SLIP_WARNING, self._on_warning, EVENTS)
        self.create_subscription(ContactSummary, topics.CONTACT, self._on_contact, _RECEIVE_QOS)
        self.create_subscription(
            WrenchStamped, topics.MODEL_MICRO_SENSOR, lambda m: self._on_model(m, "model_micro"), _RECEIVE_QOS
        )
        self.create_subscription(
            WrenchStamped, topics.MODEL_LOAD_CELL, lambda m: self._on_model(m, "model_load"), _RECEIVE_QOS
        )
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, 10)
        self.create_subscription(DiagnosticStatus, topics.SLIP_STATE, self._on_state, LATCHED)

    def _on_warning(self, msg: SlipWarning) -> None:
        cap = self.capture
        if cap is None:
            return
        w = {
            "stamp": _stamp(msg.header),
            "kind": int(msg.kind),
            "source": int(msg.source),
            "lead_time": _num(msg.lead_time),
            "confidence": _num(msg.confidence),
            "evidence": {n: _num(v) for n, v in zip(msg.evidence_names, msg.evidence_values, strict=False)},
        }
        with cap.lock:
            cap.warnings.append(w)
        cap.print("  warning " + describe_warning(w, cap.t0))

    def _on_contact(self, msg: ContactSummary) -> None:
        cap = self.capture
        if cap is not None and _stamp(msg.header) >= cap.since:
            with cap.lock:
                cap.contact.append(
                    [
                        _stamp(msg.header),
                        _num(msg.total_friction),
                        _num(msg.total_normal_force),
                        _num(msg.stick_ratio),
                        _num(msg.time_to_gross_slip),
                        float(msg.gross_slip),
                    ]
                )

    def _on_model(self, msg: WrenchStamped, field: str) -> None:
        cap = self.capture
        if cap is not None and _stamp(msg.header) >= cap.since:
            f = msg.wrench.force
            with cap.lock:
                getattr(cap, field).append([_stamp(msg.header), _num(f.x), _num(f.z)])

    def _on_state(self, msg: DiagnosticStatus) -> None:
        cap = self.capture
        if cap is not None:
            with cap.lock:
                cap.detector_state = {kv.key: kv.value for kv in msg.values}

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        cap = self.capture
        if cap is None:
            return
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            # "opened": the link is open but the emulator is still silent, as it is until the start.
            if values.get("connection") in ("opened", "connected"):
                cap.connected.add(status.name.split(":")[0].lstrip("/"))

    def call(self, client: Any, request: Any, timeout: float) -> Any:
        """The reply of ``client``'s service, or None when it does not come within ``timeout``.

        Clients are made when a node's process starts (``Child``), so that their discovery runs
        while the node starts up rather than after it.
        """
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            return None
        return future.result()


def _bool_parameters(values: dict[str, bool]) -> SetParameters.Request:
    request = SetParameters.Request()
    request.parameters = [
        ParameterMsg(name=k, value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v))
        for k, v in values.items()
    ]
    return request


def _shown(path: Path) -> str:
    """A shipped run file by its name, another by its path."""
    if path.absolute().parent.resolve() == sessions_dir().resolve():
        return f"{path.name}, shipped"
    return str(path)


def _cpu_seconds(children: Sequence[Child]) -> float | None:
    """User + system CPU time of the children's processes so far (Linux /proc), None elsewhere."""
    total = 0.0
    tick = os.sysconf("SC_CLK_TCK")
    for c in children:
        try:
            fields = Path(f"/proc/{c.process.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            if c.alive():
                return None
            continue
        total += (int(fields[11]) + int(fields[12])) / tick
    return total


class Child:
    """One node process of a session."""

    def __init__(self, launch: NodeLaunch, exe: Path, log: Path, runner: RunnerNode) -> None:
        self.launch = launch
        self.runner = runner
        # Answered once the node spins: the readiness probe. The set_parameters client is for the
        # emulated rig's synchronised start, the resume client for the paused replay.
        self.get_parameters = runner.create_client(GetParameters, f"/{launch.name}/get_parameters")
        self.set_parameters = runner.create_client(SetParameters, f"/{launch.name}/set_parameters")
        self.resume = runner.create_client(Trigger, f"/{launch.name}/resume")
        self.reset = runner.create_client(Trigger, f"/{launch.name}/reset")
        self.log_path = log
        self.log: IO[str] = log.open("w", encoding="utf-8")
        self.argv = [str(exe), *launch.arguments()]
        self.started = time.monotonic()
        self.process = subprocess.Popen(
            self.argv,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        self.ready_s: float | None = None
        self.cpu_s: float | None = None  # CPU time it used, read just before it is stopped
        self.ended_by = ""

    def alive(self) -> bool:
        return self.process.poll() is None

    def tail(self, lines: int = 8) -> str:
        self.log.flush()
        text = self.log_path.read_text(encoding="utf-8", errors="replace").splitlines()
        return "\n".join("      " + line for line in text[-lines:])

    def record(self) -> dict[str, Any]:
        return {
            "name": self.launch.name,
            "package": self.launch.package,
            "executable": self.launch.executable,
            "role": self.launch.role,
            "why": self.launch.why,
            "argv": self.argv,
            "pid": self.process.pid,
            "ready_s": self.ready_s,
            "cpu_s": None if self.cpu_s is None else round(self.cpu_s, 2),
            "exit": self.process.returncode,
            "ended_by": self.ended_by,
            "log": str(self.log_path),
        }


def _stop(children: Sequence[Child]) -> None:
    """SIGINT to every node (the source first), SIGTERM after the grace time, SIGKILL after that."""
    for sig, name, grace in (
        (signal.SIGINT, "SIGINT", STOP_GRACE_S),
        (signal.SIGTERM, "SIGTERM", 2.0),
        (signal.SIGKILL, "SIGKILL", 2.0),
    ):
        living = [c for c in children if c.alive()]
        if not living:
            break
        for c in living:
            c.ended_by = name
            with contextlib.suppress(ProcessLookupError):
                c.process.send_signal(sig)
        deadline = time.monotonic() + grace
        for c in living:
            with contextlib.suppress(subprocess.TimeoutExpired):
                c.process.wait(max(0.0, deadline - time.monotonic()))
    for c in children:
        c.log.close()


class Session:
    def __init__(
        self, plan: SessionPlan, runner: RunnerNode, printer: Callable[[str], None], stop: threading.Event
    ) -> None:
        self.plan = plan
        self.runner = runner
        self.print = printer
        self.stop = stop
        self.children: list[Child] = []
        self.problems: list[str] = []
        self.phases: dict[str, float] = {}  # seconds from the session's start: where its time went

    def _header(self) -> None:
        p, run = self.plan, self.plan.run
        src = run.source
        what = {
            "bag": f"bag {src.bag} at {src.rate:g}x real time",
            "emulator": "the emulated rig (ptys)",
            "hardware": "live hardware",
            "none": f"the model alone, scene {run.fingertip!r}",
        }[src.kind]
        self.print(
            f"== session {run.session}: {what}" + (f" (run file {_shown(run.path)})" if run.path else "")
        )
        self.print(f"   starts: {', '.join(p.started)}")
        skipped: dict[str, list[str]] = {}
        for s in p.skipped:
            skipped.setdefault(s.reason, []).append(s.executable)
        for reason, exes in skipped.items():
            self.print(f"   not started: {', '.join(exes)} ({reason})")
        if p.node("slip_detector") is not None:
            self.print(f"   detector can raise: {'; '.join(p.can_raise) or 'nothing'}")
            if p.cannot_raise:
                self.print(f"   detector cannot raise: {'; '.join(p.cannot_raise)}")
        for note in p.notes:
            self.print(f"   note: {note}")

    def _start(self, launch: NodeLaunch) -> Child:
        exe = find_executable(launch.package, launch.executable)
        if exe is None:
            raise SessionError(f"{launch.package} {launch.executable} is not installed")
        child = Child(launch, exe, self.plan.out_dir / "logs" / f"{launch.name}.log", self.runner)
        self.children.append(child)
        return child

    def _wait_ready(self, children: Sequence[Child]) -> None:
        deadline = time.monotonic() + READY_TIMEOUT_S
        for child in children:
            while child.ready_s is None:
                if self.stop.is_set():
                    raise SessionError("stopped by a signal while starting")
                if not child.alive():
                    raise SessionError(
                        f"{child.launch.name} exited with status {child.process.returncode} "
                        f"while starting:\n{child.tail()}"
                    )
                if time.monotonic() > deadline:
                    raise SessionError(
                        f"{child.launch.name} did not come up within {READY_TIMEOUT_S:g} s:\n{child.tail()}"
                    )
                if self.runner.call(child.get_parameters, GetParameters.Request(), 0.2) is not None:
                    child.ready_s = round(time.monotonic() - child.started, 3)

    def _wait_subscribers(self, streams: Sequence[str]) -> None:
        """Every consumer's subscription to ``streams`` is discovered, and a publisher of each,
        before data flows (the replay plays, the emulated rig starts)."""
        wanted: dict[str, int] = {}
        for n in self.plan.nodes:
            for t in n.inputs:
                wanted[t] = wanted.get(t, 0) + 1
        deadline = time.monotonic() + 20.0
        for topic in streams:
            need = wanted.get(topic, 0)
            while time.monotonic() < deadline and (
                self.runner.count_subscribers(topic) < need or self.runner.count_publishers(topic) < 1
            ):
                time.sleep(0.02)
        # The runner has seen both ends of every stream; the nodes' own matching is a hand-shake
        # behind that.
        time.sleep(0.3)

    def _settle(self) -> float:
        """Wait (at most SETTLE_MAX_S) until the nodes' start-up work is done: their CPU use over
        the last 0.1 s below a fifth of a core. A node still importing or compiling (numba) when
        the replay starts takes the CPU from the detector, whose best-effort queues then drop
        samples; measured here, that changed the detector's warnings on a loaded machine."""
        start = time.monotonic()
        before = _cpu_seconds(self.children)
        while time.monotonic() - start < SETTLE_MAX_S:
            time.sleep(0.1)
            now = _cpu_seconds(self.children)
            if now is None or before is None:
                return time.monotonic() - start
            if now - before < 0.02:
                break
            before = now
        return time.monotonic() - start

    def _wait_gone(self, timeout: float = 3.0) -> None:
        """Until the session's nodes have left the graph (the next session's must not meet them)."""
        names = {c.launch.name for c in self.children}
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not names & {n for n, _ in self.runner.get_node_names_and_namespaces()}:
                return
            time.sleep(0.05)

    def _restart_script(self, model: Child) -> None:
        """The model alone plays its scene's drag from the node's start; once every consumer of its
        outputs is subscribed, ``~/reset`` plays it again from the start, all of it heard."""
        wanted: dict[str, int] = {}
        for n in self.plan.nodes:
            for t in n.inputs:
                wanted[t] = wanted.get(t, 0) + 1
        contact = topics.absolute(topics.CONTACT)
        need = wanted.get(contact, 0) + 1  # and the runner's own subscription
        deadline = time.monotonic() + 20.0
        while self.runner.count_subscribers(contact) < need and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.3)  # the model's side of the matching, as for the replay
        before = time.time()
        reply = self.runner.call(model.reset, Trigger.Request(), 10.0)
        if reply is None or not reply.success:
            raise SessionError("model_node did not answer ~/reset within 10 s")
        cap = self.runner.capture
        assert cap is not None
        with cap.lock:
            # What the model said before the reset belongs to the drag it began at its start.
            cap.t0 = before
            for rows in (cap.contact, cap.model_micro, cap.model_load):
                rows[:] = [r for r in rows if r[0] is not None and r[0] >= before]
            cap.since = before

    def _resume_replay(self, replay: Child) -> None:
        reply = self.runner.call(replay.resume, Trigger.Request(), 10.0)
        if reply is None or not reply.success:
            raise SessionError("bag_replay did not answer ~/resume within 10 s")

    def _synchronised_start(self) -> None:
        """The emulated rig: drivers on their links and their consumers subscribed, then both
        emulators and the stage at once."""
        self._wait_subscribers(
            [
                topics.absolute(t)
                for t in (topics.MICRO_SENSOR, topics.LOAD_CELL, topics.STAGE)
                if any(topics.absolute(t) in n.inputs for n in self.plan.nodes)
            ]
        )
        drivers = [c.launch.name for c in self.children if c.launch.role == "driver"]
        deadline = time.monotonic() + 30.0
        assert self.runner.capture is not None
        while not set(drivers) <= self.runner.capture.connected:
            if time.monotonic() > deadline:
                missing = sorted(set(drivers) - self.runner.capture.connected)
                raise SessionError(f"{', '.join(missing)} did not open the emulated link within 30 s")
            time.sleep(0.05)
        starters = [(c, {"silent": False}) for c in self.children if c.launch.role == "emulator"]
        starters += [(c, {"running": True}) for c in self.children if c.launch.role == "stage"]
        for c, _ in starters:
            if not c.set_parameters.wait_for_service(timeout_sec=10.0):
                raise SessionError(f"{c.launch.name} offers no set_parameters service")
        # Sent back to back, not one after the other's reply: the three start within a millisecond or so.
        futures = [c.set_parameters.call_async(_bool_parameters(values)) for c, values in starters]
        deadline = time.monotonic() + 10.0
        while not all(f.done() for f in futures) and time.monotonic() < deadline:
            time.sleep(0.005)
        for (c, _), f in zip(starters, futures, strict=True):
            if not f.done() or not all(r.successful for r in f.result().results):
                raise SessionError(f"{c.launch.name} did not take its start parameters")

    def run(self) -> dict[str, Any]:
        plan = self.plan
        out = plan.out_dir
        if out.exists():
            shutil.rmtree(out)
        (out / "logs").mkdir(parents=True)
        if plan.fingertip is not None and plan.fingertip_file is not None:
            plan.fingertip_file.write_text(fingertip_yaml(plan.fingertip), encoding="utf-8")
        t0 = time.time()
        bag_path = plan.run.source.bag
        replay = plan.node("bag_replay")
        truth: list[dict[str, Any]] = []
        if replay is not None:
            try:
                t0, truth = _bag_truth(Path(replay.parameter("bag") or ""))
            except BagError as error:
                raise SessionError(str(error)) from error
        capture = Capture(t0, self.print)
        capture.truth = truth
        self.runner.capture = capture
        self._header()
        started = time.monotonic()
        started_at = time.time()
        ok = True
        try:
            # The replay starts paused with the rest, so that its discovery overlaps their start-up.
            self._wait_ready([self._start(n) for n in plan.nodes])
            self.phases["up"] = time.monotonic() - started
            if plan.synchronised_start:
                self._synchronised_start()
                capture.t0 = time.time()
            model = next((c for c in self.children if c.launch.role == "model"), None)
            if model is not None and model.launch.parameter("motion") == "scene":
                self._restart_script(model)
            source: Child | None = None
            if replay is not None:
                self._wait_subscribers((replay.parameter("topics") or "[]").strip("[]").split(","))
                self.phases["settled"] = self._settle()
                source = next(c for c in self.children if c.launch is replay)
                self._resume_replay(source)
            self.phases["playing"] = time.monotonic() - started
            self.print(
                f"   all {len(plan.nodes)} nodes up after {time.monotonic() - started:.1f} s"
                + ("; playing the bag" if replay is not None else "; running")
            )
            t_run = time.monotonic()
            self._wait_end(source, t_run)
            self.phases["source_ended"] = time.monotonic() - started
        except SessionError as error:
            ok = False
            self.problems.append(str(error))
            self.print(f"   FAILED: {error}")
        finally:
            self.runner.capture = None
            for c in self.children:
                c.cpu_s = _cpu_seconds([c])
            order = sorted(self.children, key=lambda c: c.launch.role != "source")
            _stop(order)
            self._wait_gone()
            self.phases["stopped"] = time.monotonic() - started
        stop_notes: list[str] = []
        for c in self.children:
            # A node that had to be stopped harder than SIGINT is said (the session's data had
            # all been handled by then); one that ended with an error status fails the session.
            if c.ended_by in ("SIGTERM", "SIGKILL"):
                stop_notes.append(
                    f"{c.launch.name} did not end on SIGINT within {STOP_GRACE_S:g} s ({c.ended_by} ended it)"
                )
            elif c.process.returncode not in (0, -signal.SIGINT) and c.ended_by != "":
                self.problems.append(f"{c.launch.name} ended with status {c.process.returncode}")
        with capture.lock:
            result = outcome(capture.warnings, capture.truth)
            manifest = {
                "session": plan.run.session,
                "run_file": str(plan.run.path) if plan.run.path else None,
                "source": plan.run.source.kind,
                "bag": str(bag_path) if bag_path else None,
                "rate": plan.run.source.rate if replay is not None else None,
                "fingertip": plan.run.fingertip,
                "sensors": list(plan.run.sensors),
                "t0": capture.t0,
                "started": [c.record() for c in self.children],
                "not_started": [{"executable": s.executable, "reason": s.reason} for s in plan.skipped],
                "can_raise": list(plan.can_raise),
                "cannot_raise": list(plan.cannot_raise),
                "warnings": list(capture.warnings),
                "truth": list(capture.truth),
                "model": {
                    "contact": list(capture.contact),
                    "micro": list(capture.model_micro),
                    "load": list(capture.model_load),
                },
                "detector_state": dict(capture.detector_state),
                "ok": ok and not self.problems,
                "stop_notes": stop_notes,
                "problems": self.problems,
                "wall_s": round(time.monotonic() - started, 3),
                "wall_clock": [started_at, time.time()],
                "phases_s": {k: round(v, 3) for k, v in self.phases.items()},
            }
        n = len(manifest["warnings"])
        signalled = self.stop.is_set()
        manifest["stopped_by_signal"] = signalled
        self.print(
            f"   ended after {manifest['wall_s']:.1f} s"
            + (" (stopped by a signal)" if signalled else "")
            + f": {n} warning{'s' * (n != 1)}"
            + (f"; {result.line(capture.t0)}" if replay is not None and not signalled else "")
        )
        for problem in self.problems if ok else []:
            self.print(f"   problem: {problem}")
        for note in stop_notes:
            self.print(f"   note: {note}")
        (out / "session.json").write_text(json.dumps(manifest, indent=1), encoding="utf-8")
        return manifest

    def _wait_end(self, source: Child | None, t_run: float) -> None:
        plan = self.plan
        while not self.stop.is_set():
            if source is not None and not source.alive():
                if source.process.returncode != 0:
                    raise SessionError(
                        f"bag_replay exited with status {source.process.returncode}:\n{source.tail()}"
                    )
                source.ended_by = "end of bag"
                time.sleep(LINGER_S)
                return
            if plan.end == "duration" and time.monotonic() - t_run >= plan.duration:
                return
            for c in self.children:
                if c is not source and not c.alive():
                    raise SessionError(
                        f"{c.launch.name} exited with status {c.process.returncode}:\n{c.tail()}"
                    )
            time.sleep(0.05)


def prepare(
    files: Sequence[str],
    *,
    out: Path | None,
    duration: float | None,
    without: Sequence[str],
    rate: float | None = None,
) -> list[SessionPlan]:
    """Read, plan and check every run file; RunFileError with one line per refusal."""
    plans: list[SessionPlan] = []
    problems: list[str] = []
    names: set[str] = set()
    for name in files:
        try:
            run = load_run_file(resolve_run_file(name))
            run = _override(run, duration, without, rate)
            if run.session in names:
                raise RunFileError(
                    f"run file {name!r}: key 'session' = {run.session!r} is used by another "
                    "run file of this command"
                )
            names.add(run.session)
            folder = (
                (out / run.session) if out is not None else (run.output or Path("out/sessions") / run.session)
            )
            plan = plan_session(run, folder.absolute())
        except RunFileError as error:
            problems.append(str(error))
            continue
        problems += [f"run file {str(run.path)!r}: {p}" for p in check_plan(plan)]
        plans.append(plan)
    if problems:
        raise RunFileError("\n".join(problems))
    return plans


def _override(run: RunFile, duration: float | None, without: Sequence[str], rate: float | None) -> RunFile:
    changes: dict[str, Any] = {output: None for output in without}
    if rate is not None and run.source.kind == "bag":
        if not 0.001 <= rate <= 1000.0:
            raise RunFileError(f"option --rate {rate!r}: must be in 0.001..1000")
        changes["source"] = replace(run.source, rate=rate)
    if duration is not None:
        changes["duration"] = duration
    return replace(run, **changes) if changes else run


def run_sessions(plans: Sequence[SessionPlan], printer: Callable[[str], None] | None = None) -> int:
    """Run each session in turn; 0 when all ran as planned, 1 otherwise."""
    say = printer or (lambda line: print(line, flush=True))
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    runner = RunnerNode(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(runner)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    status = 0
    try:
        for plan in plans:
            if stop.is_set():
                break
            manifest = Session(plan, runner, say, stop).run()
            status |= 0 if manifest["ok"] else 1
    finally:
        executor.shutdown()
        spinner.join(5.0)
        runner.destroy_node()
        rclpy.try_shutdown(context=context)
        for s, handler in previous.items():
            signal.signal(s, handler)
    return status


def _ros_parameters(argv: Sequence[str]) -> dict[str, str]:
    """``-p name:=value`` pairs after ``--ros-args`` (read before any node exists)."""
    params: dict[str, str] = {}
    inside = False
    it = iter(argv)
    for arg in it:
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif inside and arg in ("-p", "--param"):
            name, sep, value = next(it, "").partition(":=")
            if not sep:
                raise RunFileError(f"parameter {name!r}: expected -p name:=value")
            params[name] = value
    return params


def main(args: list[str] | None = None) -> None:
    """``ros2 run fingertip_sensors run_scene --ros-args -p file:=RUN.yaml [-p out:=DIR]``."""
    argv = sys.argv[1:] if args is None else args
    try:
        params = _ros_parameters(argv)
        unknown = sorted(set(params) - {"file", "out", "duration"})
        if unknown:
            raise RunFileError(f"parameter {unknown[0]!r} refused: run_scene takes file, out, duration")
        if not params.get("file"):
            raise RunFileError(
                "parameter 'file' refused: give the run file, -p file:=RUN.yaml (or a shipped name)"
            )
        duration = float(params["duration"]) if params.get("duration") else None
        plans = prepare(
            [params["file"]],
            out=Path(params["out"]) if params.get("out") else None,
            duration=duration,
            without=(),
        )
    except (RunFileError, ValueError) as error:
        for line in str(error).splitlines():
            print(f"run_scene: cannot start: {line}", file=sys.stderr)
        sys.exit(2)
    sys.exit(run_sessions(plans))


def cli(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fingertip-run", description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="+", help="run files, or names of shipped ones (fingertip-run --list)")
    parser.add_argument(
        "--out",
        type=Path,
        help="folder for the sessions' folders (default: each run "
        "file's output, else out/sessions/<session>)",
    )
    parser.add_argument("--duration", type=float, help="run each session this long [s] (overrides the files)")
    parser.add_argument("--rate", type=float, help="replay bags at this speed factor (overrides source.rate)")
    parser.add_argument(
        "--without",
        action="append",
        default=[],
        choices=("detector", "model", "record", "live_view"),
        help="leave this output out of every session",
    )
    if argv is None:
        argv = sys.argv[1:]
    if argv == ["--list"]:
        from fingertip_sensors.session.shipped import shipped_run_files  # noqa: PLC0415

        for path in shipped_run_files():
            print(path.stem)
        return 0
    args = parser.parse_args(argv)
    try:
        plans = prepare(
            args.files, out=args.out, duration=args.duration, without=args.without, rate=args.rate
        )
    except RunFileError as error:
        for line in str(error).splitlines():
            print(f"fingertip-run: cannot start: {line}", file=sys.stderr)
        return 2
    return run_sessions(plans)


def console_main() -> None:
    sys.exit(cli())


if __name__ == "__main__":
    main()
