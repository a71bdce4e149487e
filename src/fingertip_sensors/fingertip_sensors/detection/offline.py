"""``fingertip-detect``: the detector core run over a bag, as fast as it reads.

    fingertip-detect BAG --fingertip FINGERTIP.yaml --out FILE.jsonl

Samples are fed in stamp order, the order the node's reorder window hands them to the core in,
so the live node fed by ``bag_replay`` of the same bag raises the same warnings. Each warning is one JSON
line: ``{"stamp", "kind", "source", "lead_time", "confidence", "evidence"}`` (stamp: the
evidence sample's header stamp in seconds on the bag's clock; lead_time null when unknown).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from pathlib import Path

from fingertip_sensors.bags.reader import BagError
from fingertip_sensors.detection.bag_streams import BagSample, read_bag
from fingertip_sensors.detection.core import DetectorConfig, DetectorWarning, SlipDetector
from fingertip_sensors.detection.fingertip import Fingertip, FingertipError, load_fingertip

__all__ = ["detect_samples", "main"]


def detect_samples(
    samples: Iterable[BagSample], fingertip: Fingertip, config: DetectorConfig | None = None
) -> tuple[list[DetectorWarning], SlipDetector]:
    """Run a fresh detector over samples in order; return its warnings and the detector."""
    detector = SlipDetector(fingertip, config)
    warnings: list[DetectorWarning] = []
    feed = {"micro": detector.micro, "load": detector.load}
    for sample in samples:
        if sample.role == "stage":
            warnings += detector.stage(sample.stamp, *sample.values)
        elif sample.role in feed:
            warnings += feed[sample.role](sample.stamp, *sample.values)
    return warnings, detector


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fingertip-detect", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")
    parser.add_argument(
        "--fingertip",
        type=Path,
        required=True,
        help="the fingertip as you believe it is (YAML: name, radius, dr, dr0, l0, youngs_modulus, density)",
    )
    parser.add_argument("--out", type=Path, required=True, help="JSON lines file, one warning a line")
    args = parser.parse_args(argv)
    try:
        fingertip = load_fingertip(args.fingertip)
        read = read_bag(args.bag)
    except (FingertipError, BagError, OSError) as error:
        print(f"fingertip-detect: {error}", file=sys.stderr)
        return 2
    missing = [r for r in ("stage",) if r not in read.roles]
    if missing or not ({"micro", "load"} & read.roles.keys()):
        print(
            f"fingertip-detect: {args.bag}: needs the stage topic and at least one force topic; "
            f"it has {sorted(read.roles.values())}",
            file=sys.stderr,
        )
        return 2
    # Stamp order, as the node's reorder window takes them (stable: the bag's order breaks ties).
    samples = sorted(read.samples, key=lambda smp: smp.stamp)
    warnings, detector = detect_samples(samples, fingertip)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", encoding="utf-8") as out:
        for w in warnings:
            out.write(json.dumps(w.to_json(), allow_nan=False) + "\n")
    can, cannot = detector.capabilities(micro="micro" in read.roles, load="load" in read.roles)
    print(
        f"fingertip-detect: {args.bag}: {len(warnings)} warnings -> {args.out}; can raise: {'; '.join(can)}"
        + (f"; cannot: {'; '.join(cannot)}" if cannot else ""),
        file=sys.stderr,
    )
    bad = {k: v for k, v in detector.counters.items() if v}
    if read.undecodable or bad:
        print(f"fingertip-detect: dropped: {bad}, undecodable messages {read.undecodable}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
