"""Benchmark of model_node: its CPU share and real-time factor with a 1 kHz stage.

    . scripts/env.sh && python -m fingertip_model.benchmark.model_node_bench [--seconds 10]

For each case the node runs as its own process (the installed ``model_node``, DDS on loopback as
``scripts/env.sh`` sets it) and this process drives it: a stage stream at 1 kHz (one model step per
sample, stamps from the wall clock, so the node must keep real time), and subscriptions to the
contact summaries (one per sample, each with the look-ahead refreshed at ``--prediction-rate``) and
the chain states (at ``--chain-rate``), so that the node computes them. The drag is a slow ramp
(a tenth of the scene's velocity) so that the contact stays short of gross slip for the whole
run: every look-ahead runs its full horizon (2 s ahead), the costliest case; after gross slip the
look-ahead is free (time to gross slip 0).

Printed per case: the node's CPU share of one core (from /proc, user + system, over the
measured window after a warm-up; in all and per thread: the Python thread, Fast DDS's named
threads), the real-time factor (model time advanced per wall second,
from the contact summaries received), the rates received, the look-ahead refreshes per second and
the node's own figures from /diagnostics (step cost, look-ahead cost, busy share). ``--core``
measures the pure core alone (no ROS graph): CPU per sample and per look-ahead. ``--best-effort``
also runs each case with the two output streams overridden to best effort. ``--floor`` runs,
instead of the node, a bare rclpy node with the node's traffic and no model (``floor_node``): the
least any rclpy node here spends on it. Nothing is asserted:
the targets are the issue's (paper scene under 10 % of a core, N = 1000 in real time, the
look-ahead at 20 Hz or faster within the same budget).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fingertip_model.benchmark.scenes import cost_growth_scene
from fingertip_model.scene import Scene, load_scene

__all__ = ["main"]

_CLK_TCK = os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class Case:
    name: str
    scene: Scene


def _executable() -> Path:
    from ament_index_python.packages import get_package_prefix  # noqa: PLC0415  # a ROS install

    return Path(get_package_prefix("fingertip_model")) / "lib" / "fingertip_model" / "model_node"


def _cpu_seconds(pid: int) -> tuple[float, float, dict[str, float]]:
    """CPU time [s] of the process's main thread, of all its threads, and per thread name (the DDS
    threads are named by Fast DDS: dds.shm.* receive over shared memory, dds.ev.* run its timers,
    dds.udp.* receive over UDP)."""
    def of(stat: Path) -> float:
        fields = stat.read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / _CLK_TCK  # utime, stime

    threads: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name = "main" if task.name == str(pid) else (task / "comm").read_text().strip()
            name = name.rstrip("0123456789.") or name  # dds.shm.7001 and dds.shm.7003 together
            threads[name] = threads.get(name, 0.0) + of(task / "stat")
        except OSError:  # the thread ended meanwhile
            continue
    return of(Path(f"/proc/{pid}/task/{pid}/stat")), of(Path(f"/proc/{pid}/stat")), threads


def _scene_params(scene: Scene) -> list[str]:
    out = []
    for key in ("radius", "depth", "dr", "dr0", "l0", "youngs_modulus", "density", "mu_s", "mu_k"):
        out += ["-p", f"{key}:={float(getattr(scene, key))!r}"]
    return out


def run_case(case: Case, *, seconds: float, warmup: float, prediction_rate: float, chain_rate: float,
             rate: float, best_effort: bool = False, command: list[str] | None = None,
             input_period: float | None = None) -> dict[str, Any]:
    """One case: the node (or ``command``, a stand-in given the node's arguments after its own, that
    takes the same stage and publishes the same contact topic) driven and measured."""
    # The benchmark needs a ROS graph, the package's cores do not.
    import rclpy  # noqa: PLC0415
    from diagnostic_msgs.msg import DiagnosticArray  # noqa: PLC0415
    from geometry_msgs.msg import PointStamped  # noqa: PLC0415
    from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415
    from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: PLC0415

    from fingertip_msgs.msg import ChainState, ContactSummary  # noqa: PLC0415

    ns = f"/bench{os.getpid()}_{case.name}"
    scene = case.scene
    velocity = scene.velocity / 10.0
    node_args = [*(command or [str(_executable())]), "--ros-args", "-r", f"__ns:={ns}", *_scene_params(scene),
                 "-p", "mu:=scene", "-p", "motion:=stage", "-p", f"prediction_rate:={prediction_rate!r}",
                 "-p", f"chain_state_rate:={chain_rate!r}", "-p", "diagnostics_period:=1.0"]
    if input_period is not None:
        node_args += ["-p", f"input_period:={input_period!r}"]
    if best_effort:
        for topic in ("contact", "chain_state"):
            override = f"qos_overrides.{ns}/fingertip/model/{topic}.publisher.reliability"
            node_args += ["-p", f"{override}:=best_effort"]
    process = subprocess.Popen(node_args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("model_node_bench", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    sub_qos = QoSProfile(depth=1000, reliability=(ReliabilityPolicy.BEST_EFFORT if best_effort
                                                  else ReliabilityPolicy.RELIABLE))
    lock = threading.Lock()
    contacts: list[tuple[float, int, float]] = []  # receive time, stamp, time to gross slip
    chains: list[float] = []
    diagnostics: dict[str, str] = {}

    def on_contact(msg: Any) -> None:
        with lock:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            contacts.append((time.monotonic(), stamp, msg.time_to_gross_slip))

    def on_chain(msg: Any) -> None:
        with lock:
            chains.append(time.monotonic())

    def on_diag(msg: Any) -> None:
        for status in msg.status:
            if status.name.startswith(ns + "/"):
                diagnostics.clear()
                diagnostics.update({kv.key: kv.value for kv in status.values})
                diagnostics["status"] = status.message

    node.create_subscription(ContactSummary, f"{ns}/fingertip/model/contact", on_contact, sub_qos)
    node.create_subscription(ChainState, f"{ns}/fingertip/model/chain_state", on_chain, sub_qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    stage = node.create_publisher(PointStamped, f"{ns}/fingertip/stage/position", qos)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + 120.0
        contact_topic = f"{ns}/fingertip/model/contact"
        while stage.get_subscription_count() == 0 or node.count_publishers(contact_topic) == 0:
            if process.poll() is not None or time.monotonic() > deadline:
                err = process.stderr.read() if process.stderr else ""
                raise RuntimeError(f"model_node did not come up: {err}")
            time.sleep(0.05)
        # The stage at `rate`, paced on the monotonic clock, stamped with the wall clock.
        period = 1.0 / rate
        t0_wall = time.time_ns()
        t0 = time.monotonic()
        k = 0
        marks: dict[str, tuple[float, tuple[float, float, dict[str, float]], int, int]] = {}
        total = warmup + seconds
        while True:
            now = time.monotonic() - t0
            if now >= total:
                break
            if "start" not in marks and now >= warmup:
                with lock:
                    marks["start"] = (time.monotonic(), _cpu_seconds(process.pid), len(contacts), len(chains))
            while k * period <= now:
                msg = PointStamped()
                stamp = t0_wall + round(k * period * 1e9)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
                msg.point.x = velocity * k * period
                msg.point.z = scene.depth
                stage.publish(msg)
                k += 1
            time.sleep(max(0.0, (k * period) - (time.monotonic() - t0)))
        with lock:
            end = (time.monotonic(), _cpu_seconds(process.pid), len(contacts), len(chains))
            start = marks["start"]
            window = contacts[start[2]:end[2]]
            n_chains = end[3] - start[3]
            report = dict(diagnostics)  # the node's last report in the window
        wall = end[0] - start[0]
        cpu_share = (end[1][1] - start[1][1]) / wall
        main_share = (end[1][0] - start[1][0]) / wall
        per_thread = {name: (cpu - start[1][2].get(name, 0.0)) / wall for name, cpu in end[1][2].items()}
        received = len(window)
        rtf = math.nan
        if received > 1:
            rtf = (window[-1][1] - window[0][1]) * 1e-9 / (window[-1][0] - window[0][0])
        return {
            "case": case.name + (" (outputs best effort)" if best_effort else ""),
            "cantilevers": diagnostics.get("cantilevers", "?"),
            "cpu_share": cpu_share, "main_thread_share": main_share, "real_time_factor": rtf,
            "thread_shares": per_thread,
            "stage_sent_per_s": rate,
            "contacts_per_s": received / wall, "chain_states_per_s": n_chains / wall,
            "diagnostics": report,
            "time_to_gross_slip_last": window[-1][2] if window else math.nan,
        }
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        process.terminate()
        try:
            process.wait(20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)


def core_costs(scene: Scene, *, samples: int = 3000, rate: float = 1000.0, predictions: int = 20,
               ) -> dict[str, float]:
    """The pure core's share of the per-sample work, without ROS: CPU per stage sample of
    ``OnlineModel.feed`` + ``contact()`` + its serialisation, per look-ahead, per chain profile."""
    from fingertip_model.node_cdr import ContactCdr  # noqa: PLC0415
    from fingertip_model.online import OnlineModel  # noqa: PLC0415

    model = OnlineModel(scene, mu=(scene.mu_s, scene.mu_k))
    cdr = ContactCdr("model")
    period_ns = round(1e9 / rate)
    velocity = scene.velocity / 10.0
    epoch = 1_700_000_000 * 1_000_000_000

    def sample(k: int) -> None:
        model.feed(epoch + k * period_ns, velocity * k / rate, scene.depth)
        c = model.contact()
        cdr.encode(c.stamp_ns, c.total_friction, c.total_normal_force, c.friction_moment, c.stick_ratio,
                   c.count_stuck, c.count_slipping, 0, c.centre_shear, c.centre_normal, c.gross_slip,
                   c.time_to_gross_slip)

    for k in range(200):  # warm-up (the compiled kernel is loaded on first use)
        sample(k)
    c0 = time.process_time()
    for k in range(200, 200 + samples):
        sample(k)
    per_sample = (time.process_time() - c0) / samples
    c0 = time.process_time()
    for _ in range(predictions):
        model.predict()
    per_prediction = (time.process_time() - c0) / predictions
    c0 = time.process_time()
    for _ in range(100):
        model.profile()
    per_profile = (time.process_time() - c0) / 100
    return {"sample_us": per_sample * 1e6, "look_ahead_ms": per_prediction * 1e3,
            "profile_us": per_profile * 1e6}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="measured window [s]")
    parser.add_argument("--warmup", type=float, default=3.0, help="run before measuring [s]")
    parser.add_argument("--rate", type=float, default=1000.0, help="stage rate [Hz] (one step per sample)")
    parser.add_argument("--prediction-rate", type=float, default=20.0, help="look-ahead refresh [Hz]")
    parser.add_argument("--chain-rate", type=float, default=100.0, help="chain_state rate [Hz]")
    parser.add_argument("--cases", default="paper,n1000", help="comma-separated: paper, n1000")
    parser.add_argument("--core", action="store_true",
                        help="measure the pure core's per-sample cost only (no ROS graph)")
    parser.add_argument("--best-effort", action="store_true",
                        help="also run each case with the outputs overridden to best effort")
    parser.add_argument("--floor", action="store_true",
                        help="instead of the node, a bare rclpy node with the node's traffic and no model "
                             "(benchmark/floor_node.py), on an executor timer, on its own loop, and "
                             "receiving only")
    parser.add_argument("--input-period", type=float, default=None,
                        help="the node's input_period [s] (default: the node's own default)")
    parser.add_argument("--node-command", default=None,
                        help="run this command line instead of the installed model_node (e.g. another "
                             "version of it, for a before/after comparison); it gets the node's arguments")
    args = parser.parse_args(argv)
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        print("model_node_bench: set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (. scripts/env.sh)",
              file=sys.stderr)
        return 2
    known = {"paper": Case("paper", load_scene("paper")),
             "n1000": Case("n1000", cost_growth_scene(1000, 3.0))}
    if args.core:
        for name in args.cases.split(","):
            case = known[name]
            c = core_costs(case.scene, rate=args.rate)
            share = c["sample_us"] * 1e-6 * args.rate + c["look_ahead_ms"] * 1e-3 * args.prediction_rate
            print(f"{name} core (no ROS): {c['sample_us']:.1f} us CPU per sample (feed + contact + its "
                  f"bytes), look-ahead {c['look_ahead_ms']:.2f} ms, chain profile {c['profile_us']:.0f} us: "
                  f"{share:.1%} of a core at {args.rate:g} Hz with the look-ahead at "
                  f"{args.prediction_rate:g} Hz")
        return 0
    if args.floor:
        for mode in ("executor", "loop", "receive"):
            command = [sys.executable, "-m", "fingertip_model.benchmark.floor_node", "--mode", mode]
            result = run_case(known["paper"], seconds=args.seconds, warmup=args.warmup,
                              prediction_rate=args.prediction_rate, chain_rate=args.chain_rate,
                              rate=args.rate, command=command)
            shares = sorted(result["thread_shares"].items(), key=lambda kv: -kv[1])
            what = {"executor": "+ one reliable ContactSummary per sample, each as taken",
                    "loop": "+ the same, a wake's together", "receive": "receives only"}[mode]
            print(f"floor, {mode} ({what}): CPU {result['cpu_share']:.1%} of a core; per thread "
                  + ", ".join(f"{name} {share:.1%}" for name, share in shares if share >= 0.001)
                  + f"; received {result['contacts_per_s']:.0f} contact summaries/s")
        return 0
    runs = [(name, False) for name in args.cases.split(",")]
    if args.best_effort:
        runs += [(name, True) for name in args.cases.split(",")]
    for name, best_effort in runs:
        result = run_case(known[name], seconds=args.seconds, warmup=args.warmup,
                          prediction_rate=args.prediction_rate, chain_rate=args.chain_rate, rate=args.rate,
                          best_effort=best_effort,
                          command=args.node_command.split() if args.node_command else None,
                          input_period=args.input_period)
        d = result["diagnostics"]
        steps = max(round(1.0 / (args.rate * 1e-3)), 1)
        print(f"{result['case']}: n = {result['cantilevers']}, stage {args.rate:g} Hz, "
              f"{steps} step(s) per sample")
        print(f"  node CPU {result['cpu_share']:.1%} of a core ({result['main_thread_share']:.1%} in its "
              f"Python thread, the rest in the DDS threads), real-time factor "
              f"{result['real_time_factor']:.3f}, lag behind the clock {d.get('lag_behind_clock_s', '?')} s")
        shares = sorted(result["thread_shares"].items(), key=lambda kv: -kv[1])
        print("  per thread: " + ", ".join(f"{name} {share:.1%}" for name, share in shares if share >= 0.001))
        print(f"  received {result['contacts_per_s']:.0f} contact summaries/s, "
              f"{result['chain_states_per_s']:.0f} chain states/s; look-ahead refreshed "
              f"{d.get('predictions_per_s', '?')}/s (time to gross slip "
              f"{result['time_to_gross_slip_last']:.3f} s)")
        print(f"  node's report: step {d.get('step_cost_us', '?')} us, look-ahead "
              f"{d.get('prediction_cost_ms', '?')} ms, busy {d.get('busy_share', '?')}, dropped "
              f"{d.get('dropped', '?')}, bridged gaps {d.get('bridged_gaps', '?')}; "
              f"status: {d.get('status', '?')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
