"""``fingertip-detect-eval``: the detector judged against ground truth, per bag and in total.

    fingertip-detect-eval BAG_DIR... [--fingertip FINGERTIP.yaml] [--json FILE]

Each argument is a bag or a folder of bags. A bag's truth is its
``fingertip/ground_truth/slip_events`` (and, for generated trials, the per-stroke truth in
``truth.yaml`` beside it); the fingertip the detector is given is ``fingertip.yaml`` beside the
bag, else ``--fingertip``, else the paper's. The figures, as the detector's issue defines them:

* centre-zone warnings: share of slipping strokes with a CENTRE_ZONE warning before gross slip,
  and its median lead against the physical bound (t_A minus the true centre-zone slip);
* false alarms: a centre-zone warning more than 20 ms before the zone truly slipped, a
  gross-slip warning more than 20 ms before t_A (or in a stroke that never slipped), any
  warning in a recording without drag;
* lead_time error once the first loaded end has slipped (median of |predicted - true| / true);
* gross-slip delay (median and largest warning stamp minus t_A).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from fingertip_model import load_scene
from fingertip_sensors.detection.bag_streams import BagSample, read_bag
from fingertip_sensors.detection.core import KIND_CENTRE_ZONE_SLIP, KIND_GROSS_SLIP, DetectorWarning
from fingertip_sensors.detection.fingertip import Fingertip, FingertipError, load_fingertip
from fingertip_sensors.detection.offline import detect_samples
from fingertip_sensors.detection.trials import Stroke, zone_indices

__all__ = ["Score", "main", "score"]

EARLY = 0.020  # a warning this far ahead of the truth is a false alarm [s]


@dataclass
class Score:
    """The figures of one recording (or of several, summed)."""

    name: str
    slipping_strokes: int = 0
    warned_ahead: int = 0
    leads: list[float] = field(default_factory=list)  # lead / bound per warned stroke
    lead_s: list[float] = field(default_factory=list)
    false_alarms: int = 0
    lead_time_errors: list[float] = field(default_factory=list)
    gross_delays: list[float] = field(default_factory=list)
    gross_missed: int = 0
    warnings: int = 0
    notes: list[str] = field(default_factory=list)

    def add(self, other: Score) -> None:
        for f in ("slipping_strokes", "warned_ahead", "false_alarms", "gross_missed", "warnings"):
            setattr(self, f, getattr(self, f) + getattr(other, f))
        for f in ("leads", "lead_s", "lead_time_errors", "gross_delays"):
            getattr(self, f).extend(getattr(other, f))

    def figures(self) -> dict[str, Any]:
        def med(xs: list[float]) -> float | None:
            return statistics.median(xs) if xs else None

        return {
            "slipping_strokes": self.slipping_strokes,
            "centre_zone_warned_ahead": self.warned_ahead,
            "centre_zone_warned_share": self.warned_ahead / self.slipping_strokes
            if self.slipping_strokes
            else None,
            "median_lead_over_bound": med(self.leads),
            "median_lead_s": med(self.lead_s),
            "false_alarms": self.false_alarms,
            "median_lead_time_error": med(self.lead_time_errors),
            "median_gross_delay_s": med(self.gross_delays),
            "max_gross_delay_s": max(self.gross_delays) if self.gross_delays else None,
            "gross_missed": self.gross_missed,
            "warnings": self.warnings,
        }

    def line(self) -> str:
        f = self.figures()

        def fmt(v: Any, unit: str = "", scale: float = 1.0) -> str:
            return "-" if v is None else f"{v * scale:.3g}{unit}"

        share = f["centre_zone_warned_share"]
        return (
            f"{self.name}: strokes {f['slipping_strokes']}, centre-zone ahead {f['centre_zone_warned_ahead']}"
            f" ({fmt(share, ' %', 100.0)}), median lead {fmt(f['median_lead_s'], ' s')}"
            f" = {fmt(f['median_lead_over_bound'], ' %', 100.0)} of bound, false alarms {f['false_alarms']},"
            f" lead_time error {fmt(f['median_lead_time_error'], ' %', 100.0)},"
            f" gross delay median {fmt(f['median_gross_delay_s'], ' ms', 1e3)}"
            f" max {fmt(f['max_gross_delay_s'], ' ms', 1e3)}, gross missed {f['gross_missed']},"
            f" warnings {f['warnings']}"
        )


def score(
    name: str, warnings: Sequence[DetectorWarning], strokes: Sequence[Stroke], *, drag: bool = True
) -> Score:
    """Judge warnings against per-stroke truth."""
    sc = Score(name, warnings=len(warnings))
    if not drag:
        sc.false_alarms += len(warnings)
        return sc
    bounds = [s.start for s in strokes[1:]] + [math.inf]
    claimed: set[int] = set()
    for stroke, end in zip(strokes, bounds, strict=True):
        mine = [
            w for i, w in enumerate(warnings) if stroke.start - 0.05 <= w.stamp < end and i not in claimed
        ]
        claimed |= {i for i, w in enumerate(warnings) if stroke.start - 0.05 <= w.stamp < end}
        t_a, t_cz = stroke.gross_slip, stroke.centre_zone_slip
        cz = [w for w in mine if w.kind == KIND_CENTRE_ZONE_SLIP]
        gross = [w for w in mine if w.kind == KIND_GROSS_SLIP]
        for w in cz:
            if (math.isfinite(t_cz) and w.stamp < t_cz - EARLY) or not math.isfinite(t_cz):
                sc.false_alarms += 1
        for w in gross:
            if not math.isfinite(t_a) or w.stamp < t_a - EARLY:
                sc.false_alarms += 1
        if not math.isfinite(t_a):
            continue
        sc.slipping_strokes += 1
        ahead = [w for w in cz if w.stamp < t_a]
        if ahead:
            first = min(w.stamp for w in ahead)
            sc.warned_ahead += 1
            sc.lead_s.append(t_a - first)
            if math.isfinite(t_cz) and t_a > t_cz:
                sc.leads.append((t_a - first) / (t_a - t_cz))
        if gross:
            sc.gross_delays.append(min(w.stamp for w in gross) - t_a)
        else:
            sc.gross_missed += 1
        if math.isfinite(stroke.first_loaded_slip):
            for w in mine:
                remaining = t_a - w.stamp
                if w.stamp >= stroke.first_loaded_slip and remaining > 0 and math.isfinite(w.lead_time):
                    sc.lead_time_errors.append(abs(w.lead_time - remaining) / remaining)
    return sc


def _truth_from_bag(
    samples: Sequence[BagSample], bag: Path, fingertip: Fingertip
) -> tuple[list[Stroke], bool]:
    """Per-stroke truth: ``truth.yaml`` when the bag has one, else the slip events and stage."""
    stage = [s for s in samples if s.role == "stage"]
    drag = len(stage) > 1 and max(s.values[0] for s in stage) - min(s.values[0] for s in stage) > 1e-6
    truth_file = bag / "truth.yaml" if bag.is_dir() else bag.with_suffix(".truth.yaml")
    if truth_file.is_file():
        data = yaml.safe_load(truth_file.read_text(encoding="utf-8"))
        return [
            Stroke(
                float(s["start"]),
                float(s["end"]),
                int(s["direction"]),
                float(s["first_loaded_slip"]),
                float(s["centre_zone_slip"]),
                float(s["gross_slip"]),
            )
            for s in data["strokes"]
        ], drag
    events = [s for s in samples if s.role == "truth"]
    if not stage or not events:
        return [], drag
    depth = stage[0].values[1]
    n_max = max(int(abs(e.values[1])) for e in events) + 1
    zone = set(zone_indices(fingertip.radius, depth, fingertip.l0, n_max))
    ends = [(e.stamp, int(e.values[1])) for e in events if int(e.values[0]) == 0]
    gross = [e.stamp for e in events if int(e.values[0]) == 2]
    moving = [s.stamp for a, s in itertools.pairwise(stage) if abs(s.values[0] - a.values[0]) > 1e-9]
    start = moving[0] - 0.01 if moving else stage[0].stamp
    cz = min((t for t, k in ends if k in zone), default=math.nan)
    fl = min((t for t, _ in ends), default=math.nan)
    return [Stroke(start, stage[-1].stamp, 1, fl, cz, gross[0] if gross else math.nan)], drag


def evaluate_bag(bag: Path, default: Fingertip) -> Score:
    fingertip = default
    beside = (bag / "fingertip.yaml") if bag.is_dir() else None
    if beside is not None and beside.is_file():
        fingertip = load_fingertip(beside)
    read = read_bag(bag)
    warnings, _ = detect_samples(sorted(read.samples, key=lambda smp: smp.stamp), fingertip)
    strokes, drag = _truth_from_bag(read.samples, bag, fingertip)
    return score(bag.name, warnings, strokes, drag=drag)


def _bags(paths: Sequence[Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if (p / "metadata.yaml").is_file() or p.suffix == ".mcap":
            out.append(p)
        elif p.is_dir():
            out += sorted(q for q in p.iterdir() if (q / "metadata.yaml").is_file())
    return out


def paper_fingertip() -> Fingertip:
    s = load_scene("paper")
    return Fingertip("paper", s.radius, s.dr, s.dr0, s.l0, s.youngs_modulus, s.density)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fingertip-detect-eval", description=__doc__.split("\n\n")[0])
    parser.add_argument("bags", nargs="+", type=Path, help="bags, or folders of bags")
    parser.add_argument(
        "--fingertip", type=Path, help="fingertip for bags without fingertip.yaml beside them"
    )
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    args = parser.parse_args(argv)
    try:
        default = load_fingertip(args.fingertip) if args.fingertip else paper_fingertip()
    except FingertipError as error:
        print(f"fingertip-detect-eval: {error}", file=sys.stderr)
        return 2
    bags = _bags(args.bags)
    if not bags:
        print(f"fingertip-detect-eval: no bag found in {[str(p) for p in args.bags]}", file=sys.stderr)
        return 2
    total = Score("TOTAL")
    report = {}
    for bag in bags:
        sc = evaluate_bag(bag, default)
        print(sc.line())
        total.add(sc)
        report[bag.name] = sc.figures()
    print(total.line())
    report["TOTAL"] = total.figures()
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1))

    return 0


if __name__ == "__main__":
    sys.exit(main())
