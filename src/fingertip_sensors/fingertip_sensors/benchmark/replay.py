"""Benchmark of bag_replay against its targets; prints figures, asserts nothing.

``python -m fingertip_sensors.benchmark.replay`` (inside ``. scripts/env.sh``): replays a fresh bag
of two 1 kHz WrenchStamped streams into the probe (``benchmark.probe``) in another process, once at
rate 1 (timing error of each arrival against the recording) and once at each higher rate (loss,
order). At rate 1 (looped, ``--passes``) the lateness of every arrival is also measured against
when it was due: the replay reports when each pass began (``time.monotonic_ns``, the clock the
probe stamps with), so the first message of each pass is judged on its own, not against itself.
"""

from __future__ import annotations

import argparse
import json
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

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


def _run(bag: Path, tmp: Path, rate: float, expect: int, passes: int = 1
         ) -> tuple[list[tuple[str, int, bytes]], dict[str, Any]]:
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
            "-p",
            f"loop:={'true' if passes > 1 else 'false'}",
            "-p",
            f"max_passes:={passes}",
            "-p",
            f"report_path:={tmp / 'report.json'}",
        ],
        check=True,
        capture_output=True,
    )
    probe.wait(timeout=90)
    return list(pickle.loads(out.read_bytes())), json.loads((tmp / "report.json").read_text())


def _lateness(got: list[tuple[str, int, bytes]], recorded: list[tuple[str, int, bytes]],
              report: dict[str, Any], passes: int) -> str:
    """Arrival against due time (pass start + bag time since the window start), per pass and topic."""
    starts = report["pass_starts_monotonic_ns"]
    lines, all_late = [], []
    for k in range(passes):
        firsts, late_pass = [], []
        for topic in _STREAMS:
            stamps = [r[1] for r in recorded if r[0] == topic]
            n = len(stamps)
            arrivals = [g[1] for g in got if g[0] == topic][k * n:(k + 1) * n]
            due = starts[k] + np.array(stamps, dtype=np.float64) - report["window_start_ns"]
            late = (np.array(arrivals, dtype=np.float64) - due) / 1e6
            firsts.append(late[0])
            late_pass.append(late)
        late = np.concatenate(late_pass)
        all_late.append(late)
        lines.append(f"pass {k + 1}: first message of each stream {min(firsts):.3f} / {max(firsts):.3f} ms "
                     f"late, median {np.median(late):.3f}")
    late = np.concatenate(all_late)
    jitter = np.abs(late - np.median(late))
    return (
        "\n  lateness against due time [ms] (pass start taken by the replay, arrival by the probe): "
        + "; ".join(lines)
        + f"\n  all arrivals: median {np.median(late):.3f}, p99 {np.percentile(late, 99):.3f}, "
        f"max {late.max():.3f}; constant latency removed: median |e| {np.median(jitter):.3f}, "
        f"p99 {np.percentile(jitter, 99):.3f}, max {jitter.max():.3f}"
    )


def main(argv: list[str] | None = None) -> int:
    """Print timing error at rate 1 and loss at higher rates."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=5.0, help="bag length [s]")
    parser.add_argument("--rates", type=float, nargs="*", default=[20.0, 40.0])
    parser.add_argument("--passes", type=int, default=3, help="passes at rate 1 (first-message lateness)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        bag = tmp / "two_streams"
        _write_bag(bag, args.seconds)
        with open_bag(bag) as b:
            recorded = [(m.topic, m.timestamp, m.data) for m in b.messages()]
        for rate in [1.0, *args.rates]:
            passes = args.passes if rate == 1.0 else 1
            got, report = _run(bag, tmp, rate, passes * len(recorded), passes)
            expected = recorded * passes
            per_topic_ok = all(
                [x[2] for x in got if x[0] == t] == [x[2] for x in expected if x[0] == t]
                for t in _STREAMS
            )
            line = (
                f"rate {rate:5.1f}: published {len(expected)}, received {len(got)}, "
                f"lost {len(expected) - len(got)}, "
                f"per-topic order and bytes identical: {per_topic_ok}"
            )
            if rate == 1.0 and len(got) == len(expected):
                line += _lateness(got, recorded, report, passes)
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
