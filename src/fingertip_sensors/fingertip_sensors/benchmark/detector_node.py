"""Detector node benchmark: CPU share and sample-to-warning delay of ``slip_detector``.

Run from a shell with ``. scripts/env.sh`` (loopback DDS, a domain of its own)::

    python -m fingertip_sensors.benchmark.detector_node [--strokes 8]

A generated back-and-forth drag (each stroke through gross slip) is published in real time from
this process: both force streams at 1 kHz and the stage at 100 Hz, each message stamped with the
wall-clock time it is published at. The installed ``slip_detector`` runs as its own process.
Printed: the node's CPU share of one core (user + system time from /proc over the run), and per
warning the delay from the publication of its evidence sample (its stamp) to the warning's DDS
source timestamp (on the wire) and to its arrival here. The stage is the slowest stream: the
core waits for the stage sample after a force sample before judging it, so the delay includes up
to one stage period.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import rclpy
import yaml
from fingertip_model.ros.qos import EVENTS, SENSOR_PUBLISHER
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.executors import SingleThreadedExecutor

from fingertip_model import topics
from fingertip_msgs.msg import SlipWarning
from fingertip_sensors.detection.trials import Trial, simulate_trial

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


def _stamp(msg: object, t: float) -> None:
    sec = int(t)
    msg.header.stamp.sec = sec  # type: ignore[attr-defined]
    msg.header.stamp.nanosec = int((t - sec) * 1e9)  # type: ignore[attr-defined]


def _cpu(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--strokes", type=int, default=8)
    args = parser.parse_args(argv)
    trial = _trial(args.strokes)
    streams = simulate_trial(trial)
    tip = Path(tempfile.mkdtemp()) / "fingertip.yaml"
    tip.write_text(yaml.safe_dump(trial.believed_fingertip()))
    node_proc = subprocess.Popen(
        [str(EXE), "--ros-args", "-p", f"fingertip:={tip}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rclpy.init()
    node = rclpy.create_node("detector_benchmark")
    arrivals: list[tuple[float, float, float]] = []  # (stamp, source timestamp, arrival)

    def on_warning(msg: SlipWarning, info: object = None) -> None:
        arrivals.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, time.time(), time.time()))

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
    start = time.time() + 0.5
    cpu0 = _cpu(node_proc.pid)
    for t, role, r in rows:
        now = start + float(t)
        delay = now - time.time()
        if delay > 0:
            time.sleep(delay)
        stamp = start + float(t)
        if role == "stage":
            msg = PointStamped()
            msg.point.x, msg.point.z = float(r[1]), float(r[2])
            _stamp(msg, stamp)
            stage.publish(msg)
        else:
            w = WrenchStamped()
            w.wrench.force.x, w.wrench.force.z, w.wrench.torque.y = float(r[1]), float(r[2]), float(r[3])
            w.wrench.force.y = w.wrench.torque.x = w.wrench.torque.z = float("nan")
            _stamp(w, stamp)
            (micro if role == "micro" else load).publish(w)
    run = time.time() - start
    cpu = _cpu(node_proc.pid) - cpu0
    time.sleep(1.0)
    node_proc.terminate()
    node_proc.wait(timeout=20)
    executor.shutdown()
    spin.join(timeout=5)
    node.destroy_node()
    rclpy.try_shutdown()
    delays = [a - s for s, _, a in arrivals]
    print(
        f"detector node: {len(rows)} samples in {run:.1f} s ({len(streams.strokes)} strokes), "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print(f"  CPU: {cpu / run * 100:.1f} % of one core for two 1 kHz streams and the 100 Hz stage")
    if delays:
        print(
            f"  {len(delays)} warnings; evidence sample published -> warning received here: "
            f"median {statistics.median(delays) * 1e3:.2f} ms, max {max(delays) * 1e3:.2f} ms"
        )
    else:
        print("  no warning arrived")

    return 0


if __name__ == "__main__":
    raise SystemExit(main())
