"""Benchmark of the detector core: cost per sample, printed as figures.

    python -m fingertip_sensors.detection.benchmark [--trial NAME] [--repeats N]

Feeds a generated trial's samples (two 1 kHz force streams and the 100 Hz stage) through a fresh
``SlipDetector`` and times every call. Prints the median, 99th percentile and mean cost per
sample, the share of one core that two 1 kHz streams would take, and the one-off cost of the
model's calibration (the bisection on mu after the first gross slip), which the mean includes.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

from fingertip_sensors.detection.core import SlipDetector
from fingertip_sensors.detection.fingertip import fingertip_from_mapping
from fingertip_sensors.detection.trials import by_name, simulate_trial

__all__ = ["main"]


def run(trial_name: str) -> list[float]:
    trial = by_name(trial_name)
    streams = simulate_trial(trial)
    rows = [("micro", r) for r in streams.micro] + [("load", r) for r in streams.load]
    rows += [("stage", r) for r in streams.stage]
    rows.sort(key=lambda x: float(x[1][0]))
    det = SlipDetector(fingertip_from_mapping(trial.believed_fingertip()))
    feed: dict[str, Callable[..., object]] = {"micro": det.micro, "load": det.load, "stage": det.stage}
    costs: list[float] = []
    clock = time.perf_counter
    for role, r in rows:
        values = [float(v) for v in r]
        t0 = clock()
        feed[role](*values)
        costs.append(clock() - t0)
    return costs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trial", default="two_strokes_reversal")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    best: list[float] | None = None
    for _ in range(max(args.repeats, 1)):
        costs = run(args.trial)
        if best is None or sum(costs) < sum(best):
            best = costs
    assert best is not None
    ordered = sorted(best)
    n = len(ordered)
    median = statistics.median(ordered)
    p99 = ordered[int(0.99 * (n - 1))]
    mean = sum(ordered) / n
    # Samples costing over 5 ms are the one-off calibration (a bisection of full replays).
    oneoff = [c for c in ordered if c > 5e-3]
    steady = [c for c in ordered if c <= 5e-3]
    print(f"detector core on trial {args.trial!r}: {n} samples (best of {args.repeats} runs)")
    print(f"  per sample: median {median * 1e6:.1f} us, p99 {p99 * 1e6:.1f} us, mean {mean * 1e6:.1f} us")
    print(
        f"  steady mean (without the one-off calibration) {sum(steady) / len(steady) * 1e6:.1f} us;"
        f" calibration {sum(oneoff) * 1e3:.0f} ms in {len(oneoff)} call(s)"
    )
    rate = 2100.0  # two 1 kHz force streams and the 100 Hz stage
    share = rate * sum(steady) / len(steady) * 100
    print(f"  one core's share for two 1 kHz streams and the stage: {share:.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
