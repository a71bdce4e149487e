"""Benchmark of bag_replay against its targets; prints figures, asserts nothing.

``python -m fingertip_sensors.benchmark.replay`` (inside ``. scripts/env.sh``): replays a fresh bag
of two 1 kHz WrenchStamped streams into the probe (``benchmark.probe``) in another process, once at
rate 1 (timing error of each arrival against the recording) and once at each higher rate (loss,
order).
"""

from __future__ import annotations

import argparse
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from fingertip_model import topics
from fingertip_sensors.bags.qos import rosbags_qos
from fingertip_sensors.bags.reader import open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore, message_definition
from fingertip_sensors.bags.writer import McapBagWriter
from fingertip_sensors.benchmark.drivers import installed_executable
from fingertip_sensors.device.wrench_cdr import WrenchCdr

_WRENCH = "geometry_msgs/msg/WrenchStamped"
_STREAMS = (topics.absolute(topics.MICRO_SENSOR), topics.absolute(topics.LOAD_CELL))
_START_NS = 1_700_000_000_000_000_000
_PERIOD_NS = 1_000_000


def _write_bag(path: Path, seconds: float) -> None:
    """Two 1 kHz WrenchStamped streams, the second a quarter period after the first (two
    free-running devices); the values count the samples."""
    msgdef, digest = message_definition(make_typestore(interface_dirs()), _WRENCH)
    encoders = [WrenchCdr(frame, ("force.x", "force.z", "torque.y")) for frame in ("micro", "load")]
    with McapBagWriter(path) as writer:
        for topic in _STREAMS:
            writer.add_topic(topic, _WRENCH, msgdef, digest, [rosbags_qos(topics.SENSOR_PUBLISHER)])
        for i in range(round(seconds * 1e9 / _PERIOD_NS)):
            stamp = _START_NS + i * _PERIOD_NS
            for k, (topic, encoder) in enumerate(zip(_STREAMS, encoders, strict=True)):
                value = (1 - 3 * k) * 1e-3 * i
                writer.write(topic, stamp + k * _PERIOD_NS // 4, encoder.encode(stamp, (value, 1.0, value)))


def _run(bag: Path, tmp: Path, rate: float, expect: int) -> list[tuple[str, int, bytes]]:
    out = tmp / f"probe_{rate}.pkl"
    listen = [arg for topic in _STREAMS for arg in ("--topic", f"{topic}={_WRENCH}")]
    probe = subprocess.Popen(
        [sys.executable, "-m", "fingertip_sensors.benchmark.probe", "--expect", str(expect),
         "--timeout", "60", "--out", str(out), *listen]
    )
    subprocess.run(
        [
            str(installed_executable("bag_replay")),
            "--ros-args",
            "-p",
            f"bag:={bag}",
            "-p",
            f"rate:={rate}",
            "-p",
            "wait_for_subscribers:=30.0",
            "-p",
            f"topics:=[{', '.join(_STREAMS)}]",
        ],
        check=True,
        capture_output=True,
    )
    probe.wait(timeout=90)
    return list(pickle.loads(out.read_bytes()))


def main(argv: list[str] | None = None) -> int:
    """Print timing error at rate 1 and loss at higher rates."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=5.0, help="bag length [s]")
    parser.add_argument("--rates", type=float, nargs="*", default=[20.0, 40.0])
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        bag = tmp / "two_streams"
        _write_bag(bag, args.seconds)
        with open_bag(bag) as b:
            recorded = [(m.topic, m.timestamp, m.data) for m in b.messages()]
        for rate in [1.0, *args.rates]:
            got = _run(bag, tmp, rate, len(recorded))
            per_topic_ok = all(
                [x[2] for x in got if x[0] == t] == [x[2] for x in recorded if x[0] == t]
                for t in _STREAMS
            )
            line = (
                f"rate {rate:5.1f}: published {len(recorded)}, received {len(got)}, "
                f"lost {len(recorded) - len(got)}, "
                f"per-topic order and bytes identical: {per_topic_ok}"
            )
            if rate == 1.0 and len(got) == len(recorded):
                arrival = np.array([g[1] for g in got], dtype=np.float64)
                stamp = np.array([r[1] for r in recorded], dtype=np.float64)
                rel = (arrival - arrival[0]) - (stamp - stamp[0])
                offset = (arrival - stamp) - np.median(arrival - stamp)
                line += (
                    f"\n  timing error vs first message [ms]: median |e| {np.median(np.abs(rel)) / 1e6:.3f}, "
                    f"p99 {np.percentile(np.abs(rel), 99) / 1e6:.3f}, max {np.abs(rel).max() / 1e6:.3f}"
                    "\n  timing error, constant latency removed [ms]: "
                    f"median |e| {np.median(np.abs(offset)) / 1e6:.3f}, "
                    f"p99 {np.percentile(np.abs(offset), 99) / 1e6:.3f}, max {np.abs(offset).max() / 1e6:.3f}"
                )
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
