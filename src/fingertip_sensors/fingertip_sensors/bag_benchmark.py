"""Benchmark of bag_replay against its targets; prints figures, asserts nothing.

``python -m fingertip_sensors.bag_benchmark`` (inside ``. scripts/env.sh``): replays a fresh bag of
two 1 kHz WrenchStamped streams into ``bag_probe`` in another process, once at rate 1 (timing error
of each arrival against the recording) and once at each higher rate (loss, order).
"""

from __future__ import annotations

import argparse
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from .bag_io import open_bag
from .bag_sample import SampleTopics, write_sample_bag
from .bag_types import interface_dirs, make_typestore

_REPLAY = Path(__file__).resolve().parents[3] / "install/fingertip_sensors/lib/fingertip_sensors/bag_replay"


def _run(bag: Path, tmp: Path, rate: float, expect: int) -> list[tuple[str, int, bytes]]:
    out = tmp / f"probe_{rate}.pkl"
    wrench = "geometry_msgs/msg/WrenchStamped"
    probe = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fingertip_sensors.bag_probe",
            "--expect",
            str(expect),
            "--timeout",
            "60",
            "--out",
            str(out),
            "--topic",
            f"{SampleTopics.MICRO}={wrench}",
            "--topic",
            f"{SampleTopics.LOAD_CELL}={wrench}",
        ]
    )
    subprocess.run(
        [
            str(_REPLAY),
            "--ros-args",
            "-p",
            f"bag:={bag}",
            "-p",
            f"rate:={rate}",
            "-p",
            "wait_for_subscribers:=30.0",
            "-p",
            "topics:=[/fingertip/micro_sensor/wrench, /fingertip/load_cell/wrench]",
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
    store = make_typestore(interface_dirs())
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        bag = tmp / "two_streams"
        write_sample_bag(bag, store, duration_s=args.seconds, events=())
        with open_bag(bag) as b:
            recorded = [(m.topic, m.timestamp, m.data) for m in b.messages()]
        for rate in [1.0, *args.rates]:
            got = _run(bag, tmp, rate, len(recorded))
            per_topic_ok = all(
                [x[2] for x in got if x[0] == t] == [x[2] for x in recorded if x[0] == t]
                for t in (SampleTopics.MICRO, SampleTopics.LOAD_CELL)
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
