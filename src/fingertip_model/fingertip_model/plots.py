"""The project's versions of the paper's Figs. 4-6, and the step-refinement study.

Each figure puts the converged (event-driven) solution beside any other registered solver
(the naive paper-style scheme by default). ``python -m fingertip_model.plots --out DIR``
regenerates them all (the README lists the exact command).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fingertip_model import simulate
from fingertip_model.result import Result
from fingertip_model.scene import load_scene
from fingertip_model.solvers import available

__all__ = ["figure_first_slip", "figure_friction_one_end", "figure_total_friction", "main",
           "refinement_study", "result_figures"]


def _label(r: Result) -> str:
    dt = r.stats.get("dt")
    return f"{r.solver}" + (f", dt = {dt:g} s" if dt is not None else "")


def figure_total_friction(reference: Result, others: Sequence[Result], path: Path) -> None:
    """Fig. 4: total friction on the contact surface against time."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    axes[0].plot(reference.time, reference.total_friction * 1e3, color="k", lw=1.0)
    axes[0].axvline(reference.gross_slip_time, color="r", ls=":", lw=1)
    axes[0].set_title(f"{_label(reference)} (converged): t_A = {reference.gross_slip_time:.4f} s")
    for r in others:
        axes[1].plot(r.time, r.total_friction * 1e3, lw=0.6, label=_label(r))
    axes[1].plot(reference.time, reference.total_friction * 1e3, color="k", lw=0.8, ls="--",
                 label="event (reference)")
    axes[1].set_title("other solvers")
    axes[1].legend(fontsize=8, loc="lower right")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("total friction  sum f_k  [mN]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def figure_friction_one_end(reference: Result, others: Sequence[Result], k: int, path: Path,
                            window: tuple[float, float] | None = None) -> None:
    """Fig. 5: friction on one free end (magnified), with its displacement."""
    i = int(np.flatnonzero(reference.chain.index == k)[0])
    if window is None:
        t0 = reference.first_slip_time[i]
        window = (max(t0 - 0.02, 0.0), min(t0 + 0.08, float(reference.time[-1])))
    fig, axes = plt.subplots(2, 2, figsize=(12, 6), sharex=True)
    dense = reference.sample(np.linspace(window[0], window[1], 20001))
    lim = reference.chain.mu_s * reference.chain.normal_force[i] * 1e3
    columns: list[tuple[str, list[Result]]] = [(f"{_label(reference)} (converged)", [dense]),
                                               ("other solvers", list(others))]
    for col, (title, runs) in enumerate(columns):
        for r in runs:
            sel = (r.time >= window[0]) & (r.time <= window[1])
            axes[0, col].plot(r.time[sel], r.friction[sel, i] * 1e3, lw=0.7, label=_label(r))
            axes[1, col].plot(r.time[sel], r.position[sel, i] * 1e6, lw=0.7, label=_label(r))
        for sign in (1, -1):
            axes[0, col].axhline(sign * lim, color="r", ls=":", lw=0.8)
        axes[0, col].set_title(f"{title}: cantilever k = {k}")
        axes[1, col].set_xlabel("time [s]")
        if runs:
            axes[0, col].legend(fontsize=8)
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("friction f_k [mN]  (dotted: +-mu F_n)")
    axes[1, 0].set_ylabel("free-end displacement X_k [um]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def figure_first_slip(reference: Result, others: Sequence[Result], path: Path) -> None:
    """Fig. 6: the moment of first slip of every free end."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    ks = reference.chain.index
    axes[0].bar(ks, reference.first_slip_time, color="tab:blue")
    last = int(ks[int(np.nanargmax(reference.first_slip_time))])
    axes[0].set_title(f"{_label(reference)} (converged): last to slip k = {last}")
    width = 0.8 / max(len(others), 1)
    for j, r in enumerate(others):
        axes[1].bar(r.chain.index + (j - (len(others) - 1) / 2) * width, r.first_slip_time, width=width,
                    label=_label(r))
    axes[1].set_title("other solvers")
    if others:
        axes[1].legend(fontsize=8)
    for ax in axes:
        ax.set_xlabel("cantilever k")
        ax.set_xticks(ks)
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylabel("time of first slip [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fluctuation(run: Result, reference: Result) -> dict[str, float]:
    """How far a run's total friction strays from the reference before gross slip."""
    t_end = reference.gross_slip_time
    sel = np.isfinite(run.total_friction) & (run.time < (t_end if math.isfinite(t_end) else run.time[-1]))
    ref = reference.sample(run.time[sel]).total_friction
    dev = run.total_friction[sel] - ref
    # Step-to-step wiggle: what the eye calls fluctuation, independent of a smooth offset.
    wiggle = np.diff(run.total_friction[sel], n=2)
    return {"rms_deviation_N": float(np.sqrt(np.mean(dev**2))) if dev.size else math.nan,
            "max_deviation_N": float(np.max(np.abs(dev))) if dev.size else math.nan,
            "rms_second_difference_N": float(np.sqrt(np.mean(wiggle**2))) if wiggle.size else math.nan,
            "gross_slip_time_s": run.gross_slip_time}


def refinement_study(reference: Result, runs: Sequence[Result], path: Path) -> list[dict[str, float]]:
    """Plot and return how runs of one solver at several steps (stats["dt"]) deviate from the reference.

    The measure is each run's deviation from the converged reference (the event solver, sampled
    exactly at the run's own times), RMS and largest, on the rising part before the reference's
    t_A; the RMS second difference (step-to-step wiggle) and t_A are reported beside it. That is
    what a convergence study needs: a convergent scheme's deviation falls with the step and a
    non-convergent one's does not, and fluctuations the model really has are in the reference,
    so they count as zero error. A roughness measure of the run alone (e.g. its deviation from a
    moving average) cannot tell those apart: it charges physical fluctuations as error, depends
    on the window, and misses a smooth error of any size, such as a t_A that moves with dt.
    """
    rows = [{"dt_s": float(r.stats["dt"]), **_fluctuation(r, reference)} for r in runs]
    solver = runs[0].solver if runs else "?"
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for r in runs:
        axes[0].plot(r.time, r.total_friction * 1e3, lw=0.6, label=_label(r))
    axes[0].plot(reference.time, reference.total_friction * 1e3, "k--", lw=0.8, label="event")
    axes[0].set_xlabel("time [s]")
    axes[0].set_ylabel("total friction [mN]")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{solver}: total friction as the step shrinks")
    dt_arr = np.array([row["dt_s"] for row in rows])
    axes[1].loglog(dt_arr, [row["rms_deviation_N"] for row in rows], "o-", label="RMS |F - F_event|")
    axes[1].loglog(dt_arr, [row["rms_second_difference_N"] for row in rows], "s-",
                   label="RMS step-to-step wiggle")
    axes[1].set_xlabel("dt [s]")
    axes[1].set_ylabel("[N]")
    axes[1].set_title("before t_A of the reference")
    axes[1].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return rows


def result_figures(reference: Result, others: Sequence[Result], out: Path, k_detail: int = 3) -> list[Path]:
    """Figs. 4-6 for one set of runs into `out`; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "fig4_total_friction.png", out / "fig5_friction_one_end.png",
             out / "fig6_first_slip.png"]
    figure_total_friction(reference, others, paths[0])
    figure_friction_one_end(reference, others, k_detail, paths[1])
    figure_first_slip(reference, others, paths[2])
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Regenerate the paper figures and the refinement study.")
    parser.add_argument("scene", nargs="?", default="paper")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--compare", default="naive", help="registered solver shown beside 'event'")
    parser.add_argument("--dts", default="1e-4,1e-5,1e-6", help="steps of the compared solver [s]")
    parser.add_argument("--restick", action="store_true", help="naive option restick=True")
    args = parser.parse_args(argv)
    scene = load_scene(args.scene)
    reference = simulate(scene, solver="event", output_step=1e-4)
    dts = [float(x) for x in args.dts.split(",")]
    options: dict[str, Any] = {"restick": True} if args.restick else {}
    others: list[Result] = []
    if args.compare in available():
        others = [simulate(scene, solver=args.compare, dt=dt, **options) for dt in dts]
    result_figures(reference, others, args.out)
    report: dict[str, Any] = {"reference": reference.summary()}
    if others:
        report["refinement"] = refinement_study(reference, others,
                                                args.out / f"refinement_{args.compare}.png")
    (args.out / "figures.json").write_text(json.dumps(report, indent=1, allow_nan=False,
                                                      default=lambda o: None), encoding="utf-8")
    print(json.dumps(report.get("refinement", []), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
