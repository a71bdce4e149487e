"""Detector node benchmark: CPU share and sample-to-warning delay of ``slip_detector``.

Run from a shell with ``. scripts/env.sh`` (loopback DDS, a domain of its own)::

    python -m fingertip_sensors.benchmark.detector_node [--strokes 8] [--input-period S]

A generated back-and-forth drag (each stroke through gross slip) is published in real time from
this process: both force streams at 1 kHz and the stage at 100 Hz, each message stamped with its
time in the schedule (wall clock). The installed ``slip_detector`` runs as its own process, with
``input_period`` as given (else its default).

Printed: the node's CPU share of one core (user + system time from /proc over the run), in all
and per thread (``main`` is the node's Python thread; ``dds.*`` are Fast DDS's: ``shm`` and
``udp`` receive, ``ev`` run its timers); and, over the warnings, three delays, each to the
warning's DDS source timestamp (when the node wrote it):

- from the publication of its evidence sample (the sample whose stamp the warning carries);
- of that, the wait for the stage: from the evidence sample's publication to the publication of
  the first stage sample stamped at or after it. The core judges a force sample only once the
  stage covers its stamp (order-independence, by design), so this part is up to one stage period
  and the node cannot shorten it;
- from that stage sample's publication: the node's own part (DDS delivery, waiting to be taken,
  the core's work, the publish).

Last, the core alone on the same samples in this process, fed in stamp order as the node feeds
it: its CPU over the run's length (the part of the node's share no wiring can save) and the wall
time of the core calls that returned the warnings (the part of the node's delay that is the
core's work).

Publication times are the times ``publish`` was called here, not the stamps, so that a
publisher late under load is not counted against the node.
"""

from __future__ import annotations

import argparse
import bisect
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
import yaml
from fingertip_model.benchmark.model_node_bench import _cpu_seconds
from fingertip_model.ros.qos import EVENTS, SENSOR_PUBLISHER
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.executors import SingleThreadedExecutor

from fingertip_model import topics
from fingertip_msgs.msg import SlipWarning
from fingertip_sensors.detection.core import DetectorConfig, DetectorWarning, SlipDetector
from fingertip_sensors.detection.fingertip import load_fingertip
from fingertip_sensors.detection.trials import Streams, Trial, simulate_trial

# A warning's stamp is its evidence sample's to within this [ns].
_STAMP_SLACK_NS = 1000
ROOT = Path(__file__).resolve().parents[4]
EXE = ROOT / "install/fingertip_sensors/lib/fingertip_sensors/slip_detector"


def _trial(strokes: int) -> Trial:
    # +-6 mm at 4 mm/s: 12 mm a stroke, more than the 8 mm a reversal needs to slip again.
    knots = [(0.0, 0.0), (0.5, 0.0), (2.0, 0.006)]
    t, s = 2.0, 0.006
    for _ in range(strokes - 1):
        t += 3.0
        s = -s
        knots.append((t, s))
    return Trial("benchmark_strokes", {"mu": 0.11889835551182025, "duration": t + 0.5}, tuple(knots), seed=99)


def _stamp(msg: Any, t: float) -> None:
    sec = int(t)
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = int((t - sec) * 1e9)


def _ns(t: float) -> int:
    """A stamp as the nanoseconds its message carries (the key both sides agree on)."""
    sec = int(t)
    return sec * 1_000_000_000 + int((t - sec) * 1e9)


def _ms(values: list[float]) -> str:
    return f"median {statistics.median(values) * 1e3:.2f} ms, max {max(values) * 1e3:.2f} ms"


def _core_alone(streams: Streams, tip: Path, run: float) -> None:
    core = SlipDetector(load_fingertip(str(tip)), DetectorConfig())
    feed: dict[str, Callable[..., list[DetectorWarning]]] = {
        "micro": core.micro,
        "load": core.load,
        "stage": core.stage,
    }
    rows = [(float(r[0]), 0, "micro", r) for r in streams.micro]
    rows += [(float(r[0]), 1, "load", r) for r in streams.load]
    rows += [(float(r[0]), 2, "stage", r) for r in streams.stage]
    rows.sort(key=lambda x: (x[0], x[1]))
    warned: list[float] = []
    cpu0 = time.process_time()
    for t, _order, role, r in rows:
        values = (float(r[1]), float(r[2])) if role == "stage" else (float(r[1]), float(r[2]), float(r[3]))
        t0 = time.perf_counter()
        out = feed[role](t, *values)
        if out:
            warned.append(time.perf_counter() - t0)
    cpu = time.process_time() - cpu0
    print(
        f"  the core alone on the same samples (this process): {cpu / run * 100:.1f} % of one core over the "
        f"run, {cpu / len(rows) * 1e6:.1f} us a sample"
        + (f"; the calls that returned warnings took {_ms(warned)}" if warned else "")
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--strokes", type=int, default=8)
    parser.add_argument(
        "--input-period",
        type=float,
        default=None,
        help="the node's input_period [s] (default: the node's own default)",
    )
    parser.add_argument(
        "--node",
        default=str(EXE),
        help="command that starts the node, split as a shell would (default: the "
        "installed slip_detector); for comparing another version of it",
    )
    args = parser.parse_args(argv)
    trial = _trial(args.strokes)
    streams = simulate_trial(trial)
    tip = Path(tempfile.mkdtemp()) / "fingertip.yaml"
    tip.write_text(yaml.safe_dump(trial.believed_fingertip()))
    node_args = ["-p", f"fingertip:={tip}"]
    if args.input_period is not None:
        node_args += ["-p", f"input_period:={args.input_period!r}"]
    node_proc = subprocess.Popen(
        [*shlex.split(args.node), "--ros-args", *node_args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rclpy.init()
    node = rclpy.create_node("detector_benchmark")
    # (stamp [ns], source timestamp [s], arrival here [s])
    arrivals: list[tuple[int, float, float]] = []

    def on_warning(msg: SlipWarning, info: Any) -> None:
        arrivals.append(
            (
                msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                info["source_timestamp"] * 1e-9,
                time.time(),
            )
        )

    node.create_subscription(SlipWarning, topics.SLIP_WARNING, on_warning, EVENTS)
    micro = node.create_publisher(WrenchStamped, topics.MICRO_SENSOR, SENSOR_PUBLISHER)
    load = node.create_publisher(WrenchStamped, topics.LOAD_CELL, SENSOR_PUBLISHER)
    stage = node.create_publisher(PointStamped, topics.STAGE, SENSOR_PUBLISHER)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    deadline = time.time() + 30
    while micro.get_subscription_count() == 0 or stage.get_subscription_count() == 0:
        if time.time() > deadline:
            print("detector_node: the node did not subscribe within 30 s", file=sys.stderr)
            return 1
        time.sleep(0.1)
    rows = [(r[0], "micro", r) for r in streams.micro] + [(r[0], "load", r) for r in streams.load]
    rows += [(r[0], "stage", r) for r in streams.stage]
    rows.sort(key=lambda x: x[0])
    published: list[tuple[int, float]] = []  # (sample stamp [ns], when publish was first called [s])
    stage_at: list[tuple[int, float]] = []  # (stage stamp [ns], when publish was called [s])
    start = time.time() + 0.5
    cpu0 = _cpu_seconds(node_proc.pid)
    wall0 = time.monotonic()
    for t, role, r in rows:
        stamp = start + float(t)
        delay = stamp - time.time()
        if delay > 0:
            time.sleep(delay)
        if role == "stage":
            msg = PointStamped()
            msg.point.x, msg.point.z = float(r[1]), float(r[2])
            _stamp(msg, stamp)
            stage_at.append((_ns(stamp), time.time()))
            if not published or published[-1][0] != stage_at[-1][0]:
                published.append(stage_at[-1])
            stage.publish(msg)
        else:
            w = WrenchStamped()
            w.wrench.force.x, w.wrench.force.z, w.wrench.torque.y = float(r[1]), float(r[2]), float(r[3])
            w.wrench.force.y = w.wrench.torque.x = w.wrench.torque.z = float("nan")
            _stamp(w, stamp)
            if not published or published[-1][0] != _ns(stamp):
                published.append((_ns(stamp), time.time()))
            (micro if role == "micro" else load).publish(w)
    run = time.monotonic() - wall0
    cpu1 = _cpu_seconds(node_proc.pid)
    time.sleep(1.0)
    node_proc.terminate()
    node_proc.wait(timeout=20)
    executor.shutdown()
    spin.join(timeout=5)
    node.destroy_node()
    rclpy.try_shutdown()

    print(
        f"detector node: {len(rows)} samples in {run:.1f} s ({len(streams.strokes)} strokes), input_period "
        f"{'default' if args.input_period is None else f'{args.input_period:g} s'}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    shares = {name: (cpu - cpu0[2].get(name, 0.0)) / run for name, cpu in cpu1[2].items()}
    print(
        f"  CPU: {(cpu1[1] - cpu0[1]) / run * 100:.1f} % of one core for two 1 kHz streams and the "
        f"100 Hz stage; per thread: "
        + ", ".join(
            f"{n} {s * 100:.1f} %" for n, s in sorted(shares.items(), key=lambda kv: -kv[1]) if s >= 0.001
        )
    )
    if not arrivals:
        print("  no warning arrived")
        _core_alone(streams, tip, run)
        return 0
    stage_stamps = [s for s, _ in stage_at]
    sample_stamps = [s for s, _ in published]
    total, wait, own, here = [], [], [], []
    for stamp_ns, source, arrived in arrivals:
        # The node writes a stamp back from a float of seconds: it may differ by a nanosecond or so.
        j = bisect.bisect_left(sample_stamps, stamp_ns - _STAMP_SLACK_NS)
        i = bisect.bisect_left(stage_stamps, stamp_ns - _STAMP_SLACK_NS)
        if j == len(published) or abs(published[j][0] - stamp_ns) > _STAMP_SLACK_NS or i == len(stage_at):
            continue
        sent = published[j][1]
        covered = stage_at[i][1]
        total.append(source - sent)
        wait.append(max(covered - sent, 0.0))
        own.append(source - max(covered, sent))
        here.append(arrived - sent)
    print(f"  {len(arrivals)} warnings ({len(total)} placed on the schedule); to the warning on the wire:")
    if total:
        print(f"    from its evidence sample's publication: {_ms(total)}")
        print(f"    of that, waiting for the stage sample that covers it (by design): {_ms(wait)}")
        print(f"    from that stage sample's publication (the node's part): {_ms(own)}")
        print(f"    (evidence sample published -> warning received here: {_ms(here)})")
    _core_alone(streams, tip, run)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
