"""Benchmark of bag_record's throughput; prints figures, asserts nothing.

``python -m fingertip_sensors.benchmark.record`` (inside ``. scripts/env.sh``): for each load
(1, 2 and 8 WrenchStamped topics, and ChainState-sized messages of the paper's 13-cantilever
chain on 2 topics) a publisher process sends at a total rate, stepped up until the recorder loses a
message; a fresh ``bag_record`` process records each run. Printed per run: messages sent,
recorded, lost (sent - recorded), the losses the recorder itself counted (its metadata), and the
recorder process's CPU. The lossless ceiling of a load is the highest rate with nothing lost.

The publisher is Python too (raw CDR bytes, reliable keep-last 100, the drivers' QoS), paced in
1 ms steps; it reports how many it sent and when, so a publisher that could not keep the rate is
seen in the figures, not mistaken for a recorder loss.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from fingertip_sensors.bags.reader import open_bag
from fingertip_sensors.bags.recorder import LOST_KEY
from fingertip_sensors.benchmark.drivers import installed_executable

_LOADS = {
    "wrench x1": ("wrench", 1),
    "wrench x2": ("wrench", 2),
    "wrench x8": ("wrench", 8),
    "chain_state x2": ("chain_state", 2),
}
_PREFIX = "/bench_record"


def _payload(kind: str) -> tuple[Any, bytes]:
    from rclpy.serialization import serialize_message  # noqa: PLC0415

    if kind == "wrench":
        from geometry_msgs.msg import WrenchStamped  # noqa: PLC0415

        return WrenchStamped, bytes(serialize_message(WrenchStamped()))
    from fingertip_msgs.msg import ChainState  # noqa: PLC0415

    msg = ChainState()
    n = 13  # the paper scene: N = 6, 13 cantilevers in contact
    msg.index = list(range(-6, 7))
    for name in ("rest_position", "position", "velocity", "friction", "normal_force", "first_slip_time"):
        setattr(msg, name, [0.001 * k for k in range(n)])
    msg.state = bytes(n)
    return ChainState, bytes(serialize_message(msg))


def publish(kind: str, topics: int, rate: float, seconds: float, ready: Path) -> int:
    """Publish ``rate`` messages/s in total over ``topics`` topics for ``seconds``; print a JSON line."""
    import rclpy  # noqa: PLC0415
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: PLC0415

    rclpy.init()
    node = rclpy.create_node("bench_record_publisher")
    cls, data = _payload(kind)
    profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(cls, f"{_PREFIX}/t{i}", profile) for i in range(topics)]
    deadline = time.monotonic() + 30
    while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.5)  # the reliable hand-shake of every match
    ready.write_text("go")
    total = round(rate * seconds)
    sent = 0
    start = time.monotonic()
    while sent < total:
        due = start + sent / rate
        now = time.monotonic()
        if now < due:
            time.sleep(min(due - now, 0.001))
            continue
        # Everything that is due goes out now (a late wake-up is caught up, as a driver's would).
        burst = min(total, int((now - start) * rate) + 1)
        while sent < burst:
            pubs[sent % topics].publish(data)
            sent += 1
    elapsed = time.monotonic() - start
    for p in pubs:
        p.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
    print(json.dumps({"sent": sent, "seconds": elapsed, "bytes": len(data)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_once(tmp: Path, kind: str, topics: int, rate: float, seconds: float) -> dict[str, Any]:
    """One recorder, one publisher, one rate: what was sent, recorded and lost."""
    out = tmp / f"rec_{kind}_{topics}_{int(rate)}"
    recorder = subprocess.Popen(
        [str(installed_executable("bag_record")), "--ros-args", "-p", f"output:={out}",
         "-p", f"regex:=^{_PREFIX}/", "-p", "discovery_period:=0.05"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    ready = tmp / "ready"
    ready.unlink(missing_ok=True)
    publisher = subprocess.Popen(
        [sys.executable, "-m", "fingertip_sensors.benchmark.record", "--publish", kind, str(topics),
         str(rate), str(seconds), str(ready)], stdout=subprocess.PIPE, text=True)
    while not ready.exists() and publisher.poll() is None:
        time.sleep(0.01)
    cpu0, t0 = _cpu_seconds(recorder.pid), time.monotonic()
    stdout, _ = publisher.communicate(timeout=seconds + 60)
    cpu1, t1 = _cpu_seconds(recorder.pid), time.monotonic()
    recorder.send_signal(signal.SIGINT)
    _, stderr = recorder.communicate(timeout=60)
    sent = json.loads(stdout.strip().splitlines()[-1])
    with open_bag(out) as bag:
        recorded = bag.message_count
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counted = yaml.safe_load((meta.get("custom_data") or {}).get(LOST_KEY, "{}")) or {}
    return {
        "sent": sent["sent"], "publish_seconds": sent["seconds"], "bytes": sent["bytes"],
        "recorded": recorded, "lost": sent["sent"] - recorded,
        "counted_dds": sum(v["dds"] for v in counted.values()),
        "counted_buffer": sum(v["buffer"] for v in counted.values()),
        "recorder_cpu": (cpu1 - cpu0) / (t1 - t0),
        "warned": "lost" in stderr,
    }


def main(argv: list[str] | None = None) -> int:
    """Step the rate per load until a loss; print each run and the lossless ceilings."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--publish", nargs=5, metavar=("KIND", "TOPICS", "RATE", "SECONDS", "READY"),
                        help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, default=4.0, help="publishing time per run [s]")
    parser.add_argument("--rates", type=float, nargs="*", default=[5000, 10000, 20000, 30000, 40000],
                        help="total rates to try, in order [messages/s]")
    parser.add_argument("--loads", nargs="*", default=list(_LOADS), choices=list(_LOADS))
    args = parser.parse_args(argv)
    if args.publish:
        kind, topics, rate, seconds, ready = args.publish
        return publish(kind, int(topics), float(rate), float(seconds), Path(ready))
    print(f"load average at start: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} CPUs", flush=True)
    ceilings: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        for load in args.loads:
            kind, topics = _LOADS[load]
            ceilings[load] = 0.0
            for rate in args.rates:
                r = run_once(Path(d), kind, topics, rate, args.seconds)
                achieved = r["sent"] / r["publish_seconds"]
                print(f"{load:15s} {rate:8.0f}/s ({r['bytes']} B): sent {r['sent']} at {achieved:.0f}/s, "
                      f"recorded {r['recorded']}, lost {r['lost']} (recorder counted dds {r['counted_dds']}, "
                      f"buffer {r['counted_buffer']}, warned {r['warned']}), "
                      f"recorder CPU {100 * r['recorder_cpu']:.0f} % of a core", flush=True)
                if r["lost"]:
                    break
                ceilings[load] = rate
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    for load, rate in ceilings.items():
        print(f"lossless ceiling, {load}: {rate:.0f} messages/s (highest rate tried with nothing lost)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
