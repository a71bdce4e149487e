"""The main job's report: per bag session, warned ahead or not and by how much; one PNG each.

    python -m fingertip_sensors.session.report SESSION_DIR... --out DIR [--eval LABEL=FILE.json]...

Each session folder is one the runner wrote (``session.json``: warnings, the bag's truth, the
model's outputs). The picture puts on one time axis (the bag's, from its first message) the
sensor forces read from the bag, the model's predictions of the same readings and its time to
gross slip, the true slip events and the warnings. ``--eval`` adds the detector's figures from
``fingertip-detect-eval --json`` runs, one line per label; ``--offline`` names the run over the
sessions' own bags, and a live result that differs from the offline one on the same bag is said.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from fingertip_sensors.detection.bag_streams import read_bag
from fingertip_sensors.session.outcome import KIND_NAMES, Outcome, outcome

__all__ = ["compare_offline", "eval_line", "main", "plot_session", "session_line", "verdict"]

_WARNING_COLOURS = {0: "#9467bd", 1: "#ff7f0e", 2: "#d62728"}


def _col(rows: Sequence[Sequence[Any]], i: int) -> list[float]:
    return [math.nan if r[i] is None else float(r[i]) for r in rows]


def plot_session(manifest: Mapping[str, Any], png: Path) -> None:
    """The session's forces, model predictions, truth and warnings on one time axis."""
    import matplotlib  # noqa: PLC0415  # only the report draws

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    t0 = float(manifest["t0"])
    bag = read_bag(Path(manifest["bag"]))
    by_role: dict[str, list[Any]] = {}
    for sample in bag.samples:
        by_role.setdefault(sample.role, []).append(sample)
    model = manifest.get("model", {})
    fig, axes = plt.subplots(3, 1, figsize=(9.0, 7.5), sharex=True, constrained_layout=True)
    ax_load, ax_micro, ax_model = axes
    for ax, role, key, scale, label in (
        (ax_load, "load", "load", 1.0, "load cell force.x [N]"),
        (ax_micro, "micro", "micro", 1e3, "micro sensor force.x [mN]"),
    ):
        samples = by_role.get(role, [])
        ax.plot(
            [s.stamp - t0 for s in samples],
            [s.values[0] * scale for s in samples],
            color="#1f77b4",
            lw=0.8,
            label="measured (bag)",
        )
        rows = model.get(key, [])
        if rows:
            ax.plot(
                [r - t0 for r in _col(rows, 0)],
                [v * scale for v in _col(rows, 1)],
                color="#2ca02c",
                lw=1.4,
                ls="--",
                label="model prediction",
            )
        ax.set_ylabel(label)
    contact = model.get("contact", [])
    if contact:
        ax_model.plot(
            [r - t0 for r in _col(contact, 0)],
            _col(contact, 4),
            color="#2ca02c",
            lw=1.4,
            label="model: time to gross slip [s]",
        )
        ax_model.plot(
            [r - t0 for r in _col(contact, 0)],
            _col(contact, 3),
            color="#8c564b",
            lw=1.0,
            label="model: stick ratio [-]",
        )
        if not any(math.isfinite(v) and v > 0 for v in _col(contact, 4)):
            ax_model.text(
                0.02,
                0.5,
                "time to gross slip: unknown until a first gross slip has calibrated mu, 0 after it",
                transform=ax_model.transAxes,
                fontsize=8,
                color="#2ca02c",
            )
    else:
        ax_model.text(
            0.5,
            0.5,
            "no model output in this session",
            transform=ax_model.transAxes,
            ha="center",
            va="center",
            color="#7f7f7f",
        )
    ax_model.set_ylabel("model")
    ax_model.set_xlabel("bag time [s]")
    result = outcome(manifest["warnings"], manifest["truth"])
    for ax in axes:
        if math.isfinite(result.gross_slip):
            ax.axvline(result.gross_slip - t0, color="k", ls="--", lw=1.0, label="true gross slip")
        if math.isfinite(result.centre_slip):
            ax.axvline(result.centre_slip - t0, color="#7f7f7f", ls=":", lw=1.0, label="true centre slip")
        seen: set[int] = set()
        for w in manifest["warnings"]:
            kind = int(w["kind"])
            ax.axvline(
                float(w["stamp"]) - t0,
                color=_WARNING_COLOURS.get(kind, "r"),
                lw=1.6,
                label=None if kind in seen else f"warning {KIND_NAMES.get(kind, kind)}",
            )
            seen.add(kind)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="lower left" if ax is not ax_model else "upper right", fontsize=7)
    fig.suptitle(f"{manifest['session']}: {verdict(result, t0)}", fontsize=10)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)


def verdict(result: Outcome, t0: float) -> str:
    """Warned ahead of the true gross slip or not, and by how much."""
    if not math.isfinite(result.gross_slip):
        return "no slip to warn of" + ("; FALSE ALARM" if result.warnings else "; no warning (right)")
    at = f"true gross slip at t={result.gross_slip - t0:.3f} s"
    if result.ahead:
        return f"{at}; warned AHEAD by {result.lead * 1e3:.0f} ms"
    if math.isfinite(result.first_warning):
        kind = KIND_NAMES.get(result.first_kind or 0, "?")
        return f"{at}; not ahead: {kind} {(result.first_warning - result.gross_slip) * 1e3:.0f} ms after it"
    return f"{at}; MISSED: no warning"


def session_line(name: str, result: Outcome, t0: float) -> str:
    return f"{name:<20} {verdict(result, t0)}"


def compare_offline(result: Outcome, figures: Mapping[str, Any]) -> str | None:
    """None when the live run gave the offline detector's result on the same bag (its first gross
    warning to the millisecond, its number of warnings), else what differs: on a loaded machine
    the live graph may drop sensor samples (best-effort subscriptions), the offline run cannot."""
    delay = figures.get("median_gross_delay_s")
    live = result.gross_delay if math.isfinite(result.gross_delay) else None
    same_delay = (delay is None) == (live is None) and (delay is None or abs(delay - live) < 1.5e-3)
    if same_delay and figures.get("warnings") == result.warnings:
        return None
    offline = "no gross-slip warning" if delay is None else f"gross slip {delay * 1e3:+.0f} ms"
    return (
        f"differs from fingertip-detect offline on the same bag ({figures.get('warnings')} warnings, "
        f"{offline}): the live detector lost samples"
    )


def eval_line(label: str, figures: Mapping[str, Any]) -> str:
    def ms(v: Any) -> str:
        return "-" if v is None else f"{v * 1e3:.0f} ms"

    share = figures.get("centre_zone_warned_share")
    lead = figures.get("median_lead_over_bound")
    err = figures.get("median_lead_time_error")
    return (
        f"{label}: slipping strokes {figures['slipping_strokes']}, centre zone warned ahead "
        f"{figures['centre_zone_warned_ahead']}"
        + (f" ({share * 100:.0f} %)" if share is not None else "")
        + (f", median lead {lead * 100:.0f} % of the physical bound" if lead is not None else "")
        + f", false alarms {figures['false_alarms']}"
        + (f", lead_time error {err * 100:.1f} %" if err is not None else "")
        + f", gross slip reported median {ms(figures.get('median_gross_delay_s'))}"
        f" / max {ms(figures.get('max_gross_delay_s'))} after it, missed {figures['gross_missed']}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fingertip_sensors.session.report", description=__doc__)
    parser.add_argument("sessions", nargs="+", type=Path, help="session folders written by fingertip-run")
    parser.add_argument("--out", type=Path, required=True, help="folder for the PNGs and report.json")
    parser.add_argument("--eval", action="append", default=[], metavar="LABEL=FILE", help="figures to add")
    parser.add_argument(
        "--offline",
        type=Path,
        help="fingertip-detect-eval --json of the sessions' bags: "
        "each live result is compared with the offline one on the same bag",
    )
    args = parser.parse_args(argv)
    report: dict[str, Any] = {"sessions": {}, "detector": {}}
    print(f"{'session':<20} warned ahead of the true gross slip?")
    bad = 0
    evals = {}
    for spec in args.eval:
        label, _, file = spec.partition("=")
        evals[label] = json.loads(Path(file).read_text(encoding="utf-8"))
    offline: dict[str, Any] = {}
    if args.offline:
        offline = json.loads(args.offline.read_text(encoding="utf-8"))
    for folder in args.sessions:
        manifest = json.loads((folder / "session.json").read_text(encoding="utf-8"))
        result = outcome(manifest["warnings"], manifest["truth"])
        png = args.out / f"{manifest['session']}.png"
        plot_session(manifest, png)
        print(session_line(manifest["session"], result, float(manifest["t0"])) + f"   [{png}]")
        bag_name = Path(manifest["bag"]).name if manifest.get("bag") else ""
        if bag_name in offline:
            note = compare_offline(result, offline[bag_name])
            if note:
                print(f"{'':<20} {note}")
        if not manifest["ok"]:
            bad += 1
            print(f"{'':<20} session problems: {'; '.join(manifest['problems'])}")
        report["sessions"][manifest["session"]] = {
            "png": str(png),
            "ok": manifest["ok"],
            "gross_slip": result.gross_slip - float(manifest["t0"])
            if math.isfinite(result.gross_slip)
            else None,
            "ahead": result.ahead,
            "lead_s": result.lead if math.isfinite(result.lead) else None,
            "gross_delay_s": result.gross_delay if math.isfinite(result.gross_delay) else None,
            "warnings": result.warnings,
        }
    for label, figures in evals.items():
        total = figures["TOTAL"]
        report["detector"][label] = total
        print(eval_line(f"{label} ({len(figures) - 1})", total))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
