"""Writers: results.json, the PNG plots and README.md, all from the report of one run."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from fingertip_model.benchmark.records import (
    Cell,
    CostGrowth,
    Facts,
    MemoryRow,
    Report,
    Stats,
    Target,
    WorkPrecisionRow,
)
from fingertip_model.jsonsafe import json_safe

__all__ = ["targets", "write_all"]

_AXES = [("first_slip", "max first-slip time error [s]"), ("gross_slip", "t_A error [s]"),
         ("friction_rms", "RMS total-friction error (rel.)"), ("trajectory", "max trajectory error (rel.)"),
         ("energy_residual", "energy residual (rel.)"), ("wrong_state", "fraction of time in wrong state"),
         ("events", "missing + extra stick/slip events"), ("creep", "creep of held ends [m]")]
_FLOOR = 1e-16  # where an error of exactly 0 is drawn on a log axis


C = TypeVar("C", bound=Cell)


def _num(x: object) -> float:
    """A figure as a float: None (NaN as JSON writes it) is NaN, "inf" is inf."""
    if x is None:
        return math.nan
    if isinstance(x, str | int | float):
        return float(x)
    raise TypeError(f"not a figure: {x!r}")


def _fmt(x: object, digits: int = 3) -> str:
    v = _num(x)
    if math.isnan(v):
        return "n/a"
    if math.isinf(v):
        return "inf"
    if v == 0.0:
        return "0"
    return f"{v:.{digits}g}"


def _err(cell: Cell, axis: str) -> float:
    e = cell.get("errors")
    if e is None:
        return math.nan
    if axis == "events":
        return float(e["missing_events"] + e["extra_events"])
    figures: Mapping[str, object] = e
    return _num(figures.get(axis))


def _ok_rows(rows: Sequence[C]) -> list[C]:
    return [r for r in rows if r.get("status") == "ok" and "cpu" in r]


def _series(cell: WorkPrecisionRow) -> str:
    """The line a work-precision row belongs to (the solver, or e.g. 'stepper theta=0.5')."""
    return str(cell.get("series") or cell["solver"])


def _cpu(cell: Cell) -> float:
    return float(cell["cpu"]["median_s"])


def _cost_at(rows: list[WorkPrecisionRow], solver: str, axis: str, level: float
             ) -> tuple[float | None, str]:
    """CPU to reach error <= level: log-log interpolation between the two bracketing runs."""
    pts = sorted((_cpu(r), _err(r, axis)) for r in _ok_rows(rows) if _series(r) == solver
                 and math.isfinite(_err(r, axis)))
    if not pts:
        return None, "no finished run"
    hits = [p for p in pts if p[1] <= level]
    if not hits:
        best = min(pts, key=lambda p: p[1])
        return None, f"not reached (best {best[1]:.3g} at {best[0]:.3g} s)"
    cheapest = min(hits)
    worse = [p for p in pts if p[0] < cheapest[0] and p[1] > level]
    if worse and cheapest[1] > 0:
        w = max(worse)
        la, lb = math.log(w[1]), math.log(cheapest[1])
        frac = (la - math.log(level)) / (la - lb) if la != lb else 1.0
        cost = math.exp(math.log(w[0]) + frac * (math.log(cheapest[0]) - math.log(w[0])))
        return cost, "interpolated"
    return cheapest[0], "measured"


def targets(report: Report) -> list[Target]:
    """Each target of the issue with the measured figure and met / not met."""
    out: list[Target] = []
    wp = report.get("work_precision", [])
    ref = report.get("reference", {})
    ev = [r for r in _ok_rows(wp) if r["solver"] == "event"]
    scipy_rows = [r for r in _ok_rows(wp) if r["solver"] in ("radau", "bdf", "lsoda")
                  and math.isfinite(_err(r, "first_slip"))]
    if ev and scipy_rows:
        # "At equal error": the event solver has one setting, whose first-slip error is far below
        # every scipy run's, so its cost at any scipy run's error is at most its measured cost.
        # The comparison that is at (or beyond) equal error for scipy is at scipy's most
        # accurate run; the looser runs are listed beside it, with what their error is.
        ev_cpu = _cpu(ev[0])
        speedups = [(_cpu(r) / ev_cpu, r["label"], _err(r, "first_slip")) for r in scipy_rows]
        best_scipy = min(scipy_rows, key=lambda r: _err(r, "first_slip"))
        ev_err = _num(ref.get("check", {}).get("max_event_time_error"))
        at_best = _cpu(best_scipy) / ev_cpu
        worst = min(speedups)
        met = at_best >= 100.0 and ev_err < _err(best_scipy, "first_slip")
        out.append({"target": "event-driven >= 100x faster than scipy solve_ivp at equal first-slip error, "
                              "and reaches errors scipy cannot",
                    "measured": f"event {ev_cpu:.3g} s CPU, first-slip error <= {ev_err:.2g} s (independent "
                                "check); scipy's most accurate run: "
                                f"{best_scipy['label']}, first-slip error "
                                f"{_err(best_scipy, 'first_slip'):.3g} s "
                                f"in {_cpu(best_scipy):.3g} s: {at_best:.3g}x there. Every scipy run: "
                                + ", ".join(f"{lab} {x:.3g}x (error {e:.2g} s)" for x, lab, e in speedups)
                                + f"; the smallest, {worst[0]:.3g}x, is against a run whose error is "
                                f"{worst[2] / max(ev_err, 1e-300):.2g} times the event solver's",
                    "met": met})
    else:
        out.append({"target": "event-driven >= 100x faster than scipy", "measured": "not available: "
                    "no finished event or scipy run", "met": False})
    level = 1e-6
    # Every stepper setting benchmarked (theta = 1, the default, and theta = 1/2): the best one
    # that reaches the level is the stepper's figure, and the report says which.
    st_series = sorted({_series(r) for r in _ok_rows(wp) if r["solver"] == "stepper"})
    st_costs = {k: _cost_at(wp, k, "trajectory", level) for k in st_series}
    reached = {k: v for k, v in st_costs.items() if v[0] is not None}
    others = "; ".join(f"{k}: {v[1] if v[0] is None else f'{v[0]:.3g} s ({v[1]})'}"
                       for k, v in st_costs.items())
    st_key = min(reached, key=lambda k: reached[k][0] or math.inf) if reached else \
        (st_series[0] if st_series else "stepper")
    st_cost, st_note = st_costs.get(st_key, (None, "no finished run"))
    mj_cost, mj_note = _cost_at(wp, "mujoco", "trajectory", level)
    mj_peer = report.get("peers", {}).get("mujoco", {})
    if mj_cost is None and mj_peer and not mj_peer.get("available"):
        mj_note = f"skipped: {mj_peer.get('message', 'not available')}"
    if st_cost is not None and mj_cost is not None:
        ratio = mj_cost / st_cost
        out.append({"target": "online stepper >= 10x faster than MuJoCo at trajectory error 1e-6",
                    "measured": f"best stepper setting {st_key}: {st_cost:.3g} s ({st_note}), MuJoCo "
                                f"{mj_cost:.3g} s ({mj_note}): {ratio:.3g}x (every stepper line: {others})",
                    "met": ratio >= 10.0})
    else:
        # Compare at the best error both reached instead, and say so.
        mj_rows = [r for r in _ok_rows(wp) if r["solver"] == "mujoco"]
        detail = ""
        if mj_rows:
            best = min(mj_rows, key=lambda r: _err(r, "trajectory"))
            lvl = _err(best, "trajectory")
            c2, n2 = _cost_at(wp, st_key, "trajectory", lvl)
            if c2 is not None:
                detail = (f"; at MuJoCo's best trajectory error {lvl:.3g} ({best['label']}, "
                          f"{_cpu(best):.3g} s) "
                          f"{st_key} needs {c2:.3g} s ({n2}): {_cpu(best) / c2:.3g}x")
        out.append({"target": "online stepper >= 10x faster than MuJoCo at trajectory error 1e-6",
                    "measured": f"stepper ({others}); MuJoCo: "
                                f"{mj_note if mj_cost is None else f'{mj_cost:.3g} s'}{detail}",
                    "met": False})
    ex = report.get("explicit")
    if ex is not None and ex["largest"].get("floor_ns"):
        r1 = ex["largest"]["ratio"]
        per_n = "; ".join(f"n = {r['n']}: {r['stepper_ns']:.3g} vs {r['floor_ns']:.3g} ns ({r['ratio']:.3g}x)"
                          for r in ex["rows"] if r.get("floor_ns"))
        out.append({"target": "stepper cost per cantilever per step within 3x of an explicit step",
                    "measured": f"stepper vs compiled explicit floor, per cantilever per step: {per_n}; "
                                f"(naive scheme via simulate, n = 13: {ex['naive_paper_ns']:.3g} ns)",
                    "met": r1 <= 3.0})
    onl = report.get("online", {})
    if "paper" in onl:
        v = onl["paper"]["cpu_per_ms_simulated_s"]
        out.append({"target": "stepper: paper scene, 1 ms simulated in < 20 us CPU",
                    "measured": f"{v * 1e6:.3g} us per OnlineStepper.step at dt = 1 ms "
                                f"(n = {onl['paper']['n']})", "met": v < 20e-6})
    big_key = next((k for k in onl if k.startswith("N_")), None)
    if big_key is not None:
        v = onl[big_key]["cpu_per_ms_simulated_s"]
        out.append({"target": "stepper: N = 1000, 1 ms simulated in < 200 us CPU",
                    "measured": f"{v * 1e6:.3g} us per OnlineStepper.step at dt = 1 ms ({big_key}, "
                                f"n = {onl[big_key]['n']})",
                    "met": v < 200e-6 and onl[big_key]["n"] >= 2001})
    cg = report.get("cost_growth")
    if cg is not None:
        out += _growth_targets(cg)
    stab = report.get("stability")
    if stab:
        bad = [r["key"] for r in stab["rows"] if not _passes(r["cells"].get("stepper"))]
        out.append({"target": "online stepper has no failing cell at its default step",
                    "measured": "failing: " + (", ".join(bad) if bad else "none")
                                + f" (of {len(stab['rows'])} scenes)", "met": not bad})
    return out


def _growth_targets(cg: CostGrowth) -> list[Target]:
    """The targets the cost-growth study measures: the stepper's exponent and its memory."""
    out: list[Target] = []
    exp = cg["exponents"].get("stepper")
    if exp is not None and exp["exponent"] is not None:
        out.append({"target": "stepper cost linear in N",
                    "measured": f"fitted exponent {exp['exponent']:.3g} over n = {exp['n_range'][0]}.."
                                f"{exp['n_range'][1]} (CPU of a {cg['duration']:g} s run at dt = 1 ms)",
                    "met": exp["exponent"] <= 1.15})
    online = _memory_target_rows(cg, "online")
    recorded = _memory_target_rows(cg, "stepper")
    if online or recorded:
        main_rows = online or recorded
        big: MemoryRow = max(main_rows, key=lambda m: m["N"])
        peak = big["tracemalloc_peak_bytes"] / 2**20
        rss = (big["maxrss_kib"] - big["baseline_maxrss_kib"]) / 1024
        slope = _memory_exponent(main_rows)
        what = "OnlineStepper.step loop (the model node's path)" if online else "stepper via simulate"
        text = (f"{what}, N = {big['N']} (n = {big['n']}): tracemalloc peak {peak:.3g} MiB, max-RSS "
                f"growth over the loaded interpreter {rss:.3g} MiB, whole process "
                f"{big['maxrss_kib'] / 1024:.3g} MiB; fitted memory exponent "
                f"{'n/a' if slope is None else f'{slope:.3g}'}")
        if online and recorded:
            rb = max(recorded, key=lambda m: m["N"])
            rslope = _memory_exponent(recorded)
            text += (f". simulate() with its Result (every state of {rb['samples']} samples recorded) at "
                     f"N = {rb['N']}: tracemalloc peak {rb['tracemalloc_peak_bytes'] / 2**20:.3g} MiB, "
                     f"exponent {'n/a' if rslope is None else f'{rslope:.3g}'}")
        out.append({"target": "memory linear in N; N = 10^4 under 100 MB", "measured": text,
                    "met": big["N"] >= 10000 and peak < 100 and (slope is None or slope <= 1.15)})
    return out


def _memory_target_rows(cg: CostGrowth, solver: str) -> list[MemoryRow]:
    return [m for m in cg["memory"] if m["solver"] == solver and m.get("status") == "ok"]


def _memory_exponent(rows: list[MemoryRow]) -> float | None:
    """Slope of log peak memory on log n over the chains with n >= 100 (None if under 2)."""
    pts = [(m["n"], m["tracemalloc_peak_bytes"]) for m in rows if m["n"] >= 100]
    if len(pts) < 2:
        return None
    return float(np.polyfit(np.log([p[0] for p in pts]), np.log([p[1] for p in pts]), 1)[0])


def _passes(cell: Cell | None) -> bool:
    """Ok, finished, NaN-free and bounded (a cell that was not run does not pass)."""
    if cell is None:
        return False
    h = cell.get("health")
    return (cell.get("status") == "ok" and h is not None and h["finished"] and not h["nan"]
            and h["bounded"])


def _step_over_limit(stats: Stats) -> tuple[float, float] | None:
    """(dt, 2 / omega_max) of an explicit run whose step is above its stability limit."""
    dt, limit = stats.get("dt"), stats.get("stability_limit")
    if isinstance(dt, int | float) and isinstance(limit, int | float) and dt and limit and dt > limit:
        return float(dt), float(limit)
    return None


def _why(cell: Cell) -> str:
    """One line explaining a failing cell."""
    if cell.get("status") in ("timeout", "skipped", "error", "crashed"):
        return str(cell.get("message", cell.get("status")))
    h: Mapping[str, object] = cell.get("health") or {}
    over = _step_over_limit(cell.get("stats") or {})
    if over is not None:
        diverged = h.get("diverged_at")
        return (f"explicit step {over[0]:.3g} s above 2/omega_max = {over[1]:.3g} s"
                + (f"; diverged at t = {diverged:.3g} s" if isinstance(diverged, float) else ""))
    if h.get("nan"):
        return "NaN in the solution"
    if not h.get("bounded"):
        return f"blew up: max |X| = {_fmt(h.get('max_abs_position'))} m > bound {_fmt(h.get('bound'))} m"
    if not h.get("finished"):
        return "stopped before the end of the run"
    return ""


def _cause(solver: str, cell: Cell, facts: Facts) -> str:
    """Why a solver fails a scene, from the scene's facts (appended to ``_why``'s one line)."""
    msg = str(cell.get("message", ""))
    status = cell.get("status")
    if msg.startswith("not run") or status == "skipped":
        return ""
    omega = facts.get("omega_max")
    dur = facts.get("duration_s")
    if solver == "event" and status == "timeout" and omega and dur:
        samples = dur * _SWEEP_PER_PERIOD * omega / (2.0 * math.pi)
        period = 2.0 * math.pi / omega
        return (f". Cause: the event sweep samples each constraint that can reach zero at 1/16 of the "
                f"shortest free period; here omega_max = {omega:.3g} rad/s (period {period:.3g} s), "
                f"up to {samples:.2g} samples over the {dur:g} s run (paper scene: 7e4). The fast modes are "
                "undamped, so the method must resolve them wherever a constraint is near zero: the "
                "stepper (L-stable) or the quasi-static solver are the tools for such a scene")
    if solver == "mujoco":
        if "mjMINVAL" in msg:
            return (". Cause: MuJoCo refuses bodies lighter than mjMINVAL (1e-15): its dynamics are "
                    "M qacc = f, so the massless (quasi-static) limit cannot be expressed")
        if "frictionloss" in msg:
            return ""
        if _step_over_limit(cell.get("stats") or {}) is not None:
            return (". Cause: implicitfast integrates only velocity-dependent forces implicitly; the "
                    "tendon stiffness stays explicit (semi-implicit Euler), so the explicit limit "
                    "applies and the run diverges")
        if status == "timeout" and dur:
            return (f". Cause: {dur / 1e-4:.3g} steps of dt = 1e-4 s, each a Newton solve over every "
                    "friction row plus the noslip iterations, do not fit the cap at this size")
    if solver == "lsoda" and "different signs" in msg:
        return (". Cause: scipy's event location runs brentq on LSODA's dense output between the last "
                "two steps; that interpolant is inaccurate inside the step (scipy issues #14480, "
                "PR #14552), so it can miss the sign change the step's end values showed")
    events = int(facts.get("reference_events", 0))
    restarts = (f"; and solve_ivp restarts after every stick/slip event ({events} in the reference)"
                if events else "")
    if solver in ("bdf", "lsoda") and status == "timeout":
        return (". Cause: the chain's fast modes are (nearly) undamped, eigenvalues near the imaginary "
                "axis, where BDF of order 3 to 5 is not stable (A(alpha)-stable only, alpha = 86, 73, 51 "
                "degrees: a textbook property, not measured here), which limits the steps of BDF and of "
                "LSODA in its stiff mode" + restarts)
    if solver == "radau" and status == "timeout":
        return (". Cause: Radau must resolve the undamped vibrations to its tolerance" + restarts)
    if solver == "quasistatic" and status == "timeout":
        return (". Cause: its cost grows faster than n (see the cost-growth exponent) and the 3 s run "
                "has 15x the 0.2 s cost-growth drag")
    return ""


_SWEEP_PER_PERIOD = 16


def _stability_cell(cell: Cell | None) -> str:
    if not cell:
        return "not run"
    if not _passes(cell):
        return "FAIL: " + _why(cell)
    e = cell.get("errors")
    order = "n/a" if not e else ("=" if e["slip_order_equal"] else "≠")
    return (f"ok, {_fmt(cell['cpu']['median_s'], 2)} s, E {_fmt(cell.get('energy_residual'), 1)}, "
            f"order {order}")


# ------------------------------------------------------------------ plots
def _plots(report: Report, out: Path) -> list[str]:
    # matplotlib loads only here, and its Agg backend must be chosen before pyplot imports.
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    files: list[str] = []
    wp = _ok_rows(report.get("work_precision", []))
    solvers = sorted({_series(r) for r in wp})
    check = report.get("reference", {}).get("check", {})

    def draw(ax: Any, axis: str, label: str) -> None:
        for solver in solvers:
            pts = sorted((_cpu(r), _err(r, axis)) for r in wp if _series(r) == solver)
            if solver == "event":
                # The reference's error against itself is 0 by definition; what is plotted is the
                # independent check's bound where one exists for this axis.
                bound = {"first_slip": check.get("max_event_time_error"),
                         "gross_slip": check.get("max_event_time_error"),
                         "trajectory": check.get("max_position_deviation")}.get(axis)
                if bound is None:
                    continue
                pts = [(p[0], max(_num(bound), _FLOOR)) for p in pts]
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "k*", ms=12,
                        label="event (reference; independent check)")
                continue
            pts = [(c, max(e, _FLOOR)) for c, e in pts if math.isfinite(e)]
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=solver)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("CPU time, median [s]")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)

    fig, ax = plt.subplots(figsize=(7, 5))
    draw(ax, "first_slip", "max first-slip time error [s]")
    ax.set_title("Work-precision, paper scene (3 s): first-slip times")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "work_precision_first_slip.png", dpi=110)
    plt.close(fig)
    files.append("work_precision_first_slip.png")

    fig, axes = plt.subplots(2, 4, figsize=(18, 8))
    for ax, (axis, label) in zip(axes.ravel(), _AXES, strict=True):
        draw(ax, axis, label)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Work-precision, every error axis (errors of exactly 0 drawn at {_FLOOR:g})")
    fig.tight_layout()
    fig.savefig(out / "work_precision_all.png", dpi=90)
    plt.close(fig)
    files.append("work_precision_all.png")

    cg = report.get("cost_growth")
    rows = _ok_rows(cg["rows"]) if cg is not None else []
    if cg is not None and rows:
        fig, ax = plt.subplots(figsize=(7, 5))
        for solver in sorted({r["solver"] for r in rows}):
            pts = sorted((r["n"], _cpu(r)) for r in rows if r["solver"] == solver)
            fit = cg["exponents"].get(solver)
            e = fit["exponent"] if fit is not None else None
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-",
                    label=f"{solver}" + (f" (slope {e:.2f})" if e is not None else ""))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("cantilevers in contact n = 2N + 1")
        ax.set_ylabel(f"CPU time of a {cg['duration']:g} s run [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title("Cost growth")
        fig.tight_layout()
        fig.savefig(out / "cost_growth.png", dpi=110)
        plt.close(fig)
        files.append("cost_growth.png")
    return files


# ------------------------------------------------------------------ markdown
def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(c.replace("|", "/").replace("\n", " ") for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _readme(report: Report, files: list[str], command: str) -> str:
    m = report["machine"]
    ref = report["reference"]
    chk = ref["check"]
    v = m["versions"]
    parts: list[str] = []
    parts.append("# Work-precision, cost growth and stability of the cantilever-chain solvers\n")
    parts.append("Generated by the benchmark command; every number below was measured in that run "
                 "(`results.json` holds all of them). Do not edit by hand: rerun.\n")
    parts.append(f"```\n{command}\n```\n")
    parts.append(f"- Machine: {m['cpu_model']}, {m['cores_usable']} usable cores of {m['cores_total']}, "
                 f"{_fmt((m.get('memory_bytes') or 0) / 2**30)} GiB RAM, {m['platform']}; load "
                 f"average at start "
                 f"{', '.join(_fmt(x, 2) for x in m['load_average_at_start'])}.")
    parts.append(f"- Python {m['python']}, numpy {v.get('numpy')}, scipy {v.get('scipy')}, numba "
                 f"{v.get('numba')}, "
                 f"matplotlib {v.get('matplotlib')}, mujoco {v.get('mujoco')}; Siconos: "
                 f"{report.get('peers', {}).get('siconos', {}).get('version', 'not available')}.")
    total = report.get("elapsed_command_wall_s", report["elapsed_wall_s"])
    parts.append(f"- Run {m['date_utc']}. **Total run time "
                 f"{total:.0f} s wall ({total / 60:.1f} min)** from the start of the command to the "
                 "end of the measurements (writing these files not included; the issue's budget: "
                 "under 10 minutes on this machine).")
    b = report.get("budget")
    if b:
        parts.append(f"- Budget of the run: every measured cell runs in a forked child killed after "
                     f"{b['cell_cap_s']:g} s wall (work-precision, cost growth, stability matrix; such a "
                     f"cell reads \"timed out after {b['cell_cap_s']:g} s\", and a solver's tighter "
                     "settings or larger N after it are not run); MuJoCo's work-precision timing runs "
                     "are capped at "
                     f"{b['mujoco_timing_cap_s']:g} s (dt = 5e-6 needs about 9 s CPU) and its untimed "
                     f"per-step accuracy runs at {b['mujoco_accuracy_cap_s']:g} s, two at a time. Repeats "
                     f"of one work-precision point stop after {b['wp_budget_s']:g} s CPU in all "
                     f"(MuJoCo {b['mujoco_budget_s']:g} s): a run slower than that is timed once.")
    parts.append("- Timing: process CPU time (`time.process_time`), median of up to 5 runs after "
                 "one excluded "
                 "warm-up run (fewer when a run is slow: the runs are listed in results.json). The machine "
                 "can be **shared** (2 cores; the load average at the start is above), so CPU time, not "
                 "wall time, is what is reported, and it carries some noise from cache and memory "
                 "contention when other work runs. BLAS threads are pinned to 1.")
    s = report["scene"]
    parts.append(f"- Scene: the shipped paper scene (r = {s['radius']:g} m, d_n = {s['depth']:g} m, "
                 f"l0 = {s['l0']:g} m, E = {s['youngs_modulus']:g} Pa, density {s['density']:g} kg/m^3 "
                 f"(assumed), mu = {s['mu_k']:.6g} (calibrated), v = {s['velocity']:g} m/s, "
                 f"{s['duration']:g} s), 13 cantilevers.\n")

    parts.append("## Reference and its independent confirmation\n")
    parts.append(f"The reference is the event-driven solver (exact between events, event location to "
                 f"1e-13 s; it has no tolerance to tighten). CPU {ref['cpu']['median_s']:.3g} s. t_A = "
                 f"{_fmt(ref['gross_slip_time'], 15)} s; slip order (k) {ref['slip_order']}; energy residual "
                 f"{_fmt(ref['energy_residual'])}.\n")
    parts.append("Independent check (`benchmark/verify.py`): the run is re-integrated from t = 0 with the "
                 "matrix exponential of the augmented system (Padé scaling-and-squaring, not the "
                 "reference's eigendecomposition), taking only the reference's discrete decisions, and "
                 "every stick/slip condition is re-checked on a grid of 1/8 of the shortest period:\n")
    parts.append(_md_table(["figure", "value"], [
        ["segments / check samples", f"{chk['segments']} / {chk['samples']}"],
        ["max position deviation / max |X|", _fmt(chk["max_position_deviation"])],
        ["max velocity deviation / (v + max |V|)", _fmt(chk["max_velocity_deviation"])],
        ["stuck end over its limit (rel. to max mu F_n; > 0 is a violation)", _fmt(chk["max_stuck_excess"])],
        ["free end against its slip direction (rel. to v)", _fmt(chk["max_direction_violation"])],
        ["residual of the condition ending each segment", _fmt(chk["max_event_residual"])],
        ["event-time error estimate (residual / rate) [s]", _fmt(chk["max_event_time_error"])],
        ["reference vs itself through the harness (all measures)",
         "all 0" if all((x in (0, 0.0, True) or k == "energy_residual")
                        for k, x in ref["self_errors"].items()) else json.dumps(ref["self_errors"])],
    ]))
    parts.append("")

    parts.append("## Targets of the issue\n")
    parts.append(_md_table(["target", "measured", "met"],
                           [[t["target"], t["measured"], "met" if t["met"] else "**not met**"]
                            for t in report["targets"]]))
    parts.append("")

    parts.append("## Work-precision (paper scene)\n")
    if "work_precision_first_slip.png" in files:
        parts.append("![work-precision, first-slip times](work_precision_first_slip.png)\n")
        parts.append("All error axes: [work_precision_all.png](work_precision_all.png). The event solver's "
                     "point is its independent check's bound (its error against itself is 0 by "
                     "definition).\n")
    parts.append("Errors against the reference on a fixed grid of "
                 f"{ref['grid_points']} points (first-slip and t_A absolute, others relative; E: energy "
                 "residual max|W - ΔE - D| / max|W| of the solver's own bookkeeping; events: missing/extra "
                 "stick-slip transitions; wrong: fraction of (time, end) in the wrong state; creep: "
                 "largest motion of an end the reference holds).\n")
    rows: list[list[str]] = []
    for r in report["work_precision"]:
        if r.get("status") != "ok":
            rows.append([r["label"], "—", r.get("message", r.get("status", "")), "", "", "", "", "", "", ""])
            continue
        e = r.get("errors", {})
        flag = "" if _passes(r) else " (FAIL: " + _why(r) + ")"
        nruns = len(r["cpu"].get("runs_s", [])) or 1
        rows.append([r["label"] + flag, f"{_fmt(r['cpu']['median_s'])} ({nruns})", _fmt(e.get("first_slip")),
                     _fmt(e.get("gross_slip")), _fmt(e.get("friction_rms")), _fmt(e.get("trajectory")),
                     _fmt(e.get("energy_residual")),
                     f"{e.get('missing_events')}/{e.get('extra_events')}", _fmt(e.get("wrong_state")),
                     _fmt(e.get("creep"))])
    parts.append(_md_table(["solver / setting", "CPU s (runs)", "first slip [s]", "t_A [s]", "friction RMS",
                            "trajectory", "E", "events miss/extra", "wrong", "creep [m]"], rows))
    parts.append("")

    parts.append("## Online stepper: CPU per step, compile time, cost per cantilever\n")
    onl = report.get("online", {})
    parts.append(_md_table(["chain", "n", "CPU per OnlineStepper.step (dt = 1 ms) [us]", "first call [s]"],
                           [[k, str(v["n"]), _fmt(v["cpu_per_step_s"] * 1e6), _fmt(v["first_call_s"])]
                            for k, v in onl.items()]))
    comp = report.get("compile", {})
    if comp:
        what = "; ".join(f"{name} kernel: compile with an empty cache {_fmt(k.get('compile_s'))} s, "
                         f"load from the cache {_fmt(k.get('cached_s'))} s"
                         for name, k in comp.items())
        parts.append(f"\nnumba, fresh interpreter, first call on the paper chain: {what}. "
                     "These are excluded from every timing in this report (warm-up).\n")
    ex = report.get("explicit", {})
    if ex:
        parts.append("\nPer cantilever per step, compiled loops only (stepper: "
                     "`OnlineStepper.advance` on a stepper built before the timer starts, nothing "
                     "recorded; floor: `benchmark/floor.py`, semi-implicit Euler with sign friction "
                     "in one pass, dt / m formed beforehand):\n")
        parts.append(_md_table(["N", "n", "steps", "stepper [ns]", "explicit floor [ns]", "ratio"],
                               [[str(r["N"]), str(r["n"]), str(r["steps"]), _fmt(r["stepper_ns"]),
                                 _fmt(r.get("floor_ns")), _fmt(r.get("ratio"))] for r in ex["rows"]]))
        parts.append(f"\nNaive explicit scheme through `simulate` (paper chain, dt = 1e-5): "
                     f"{_fmt(ex.get('naive_paper_ns'))} ns per cantilever per step.\n")

    cg = report.get("cost_growth")
    if cg:
        parts.append("## Cost growth\n")
        parts.append(f"Chains refined from the paper's fingertip (l0 = dr = dr0 = a / N, mu scaled so slip "
                     f"still happens), a {cg['duration']:g} s drag each; CPU median. Exponent: least-squares "
                     "slope of log CPU on log n over the chains with n >= 1000 where two of them "
                     "finished (below that a run's fixed cost is of the order of the work on the "
                     "ends), else over every point of at least 1 ms; the range is in the "
                     "targets table.\n")
        if "cost_growth.png" in files:
            parts.append("![cost growth](cost_growth.png)\n")
        ns = sorted({r["N"] for r in cg["rows"]})
        solvers = list(dict.fromkeys(r["solver"] for r in cg["rows"]))
        table = []
        for solver in solvers:
            line = [solver]
            for big_n in ns:
                cell = next((r for r in cg["rows"] if r["solver"] == solver and r["N"] == big_n), None)
                if cell is None:
                    line.append("")
                elif cell.get("status") == "ok":
                    line.append(_fmt(cell["cpu"]["median_s"]))
                else:
                    line.append(cell.get("message", cell.get("status", "")))
            fit = cg["exponents"].get(solver)
            ex_ = fit["exponent"] if fit is not None else None
            line.append(_fmt(ex_) if ex_ is not None else "n/a")
            table.append(line)
        parts.append(_md_table(["solver"] + [f"N={x} (n={2 * x + 1})" for x in ns] + ["exponent"], table))
        mem = cg.get("memory", [])
        if mem:
            parts.append("\nPeak memory of one run, each in a fresh interpreter (tracemalloc: "
                         "allocations during "
                         "the call; RSS: whole-process max RSS, and its growth over the interpreter with "
                         "everything imported and the kernels loaded):\n")
            parts.append("`online`: an OnlineStepper stepped with `step()` for the whole run, nothing "
                         "kept (what the model node does); the others: `simulate()`, whose Result keeps "
                         "every recorded sample (column 'samples').\n")
            parts.append(_md_table(["solver", "N", "n", "samples", "tracemalloc peak [MiB]", "max RSS [MiB]",
                                    "RSS growth [MiB]"],
                                   [[m["solver"], str(m["N"]), str(m["n"]), str(m.get("samples", "")),
                                     _fmt(m["tracemalloc_peak_bytes"] / 2**20) if m.get("status") == "ok"
                                     else m.get("message", ""),
                                     _fmt(m["maxrss_kib"] / 1024) if m.get("status") == "ok" else "",
                                     _fmt((m["maxrss_kib"] - m["baseline_maxrss_kib"]) / 1024)
                                     if m.get("status") == "ok" else ""] for m in mem]))
        parts.append("")

    stab = report.get("stability")
    if stab:
        parts.append("## Stability matrix\n")
        parts.append(f"Each solver at its default setting, CPU capped at {stab['cap_s']:g} s wall per cell "
                     f"(one run, no repeat; {stab.get('workers', 1)} cells at a time, peers included). A "
                     "solver that already failed a smaller chain in this run's cost-growth study is not "
                     "run on a larger scene (its cell says where it failed); where the event solver timed "
                     "out as the row's reference, that run is its cell. Cell: ok (finished, no NaN, max |X| "
                     "within 10x (drag "
                     "travel + l0)), "
                     "CPU s, energy residual E, order of first slip equal (=) or not (≠) to the reference "
                     "(ends slipping within 0.1 % of the run of each other count as ties); FAIL "
                     "with the reason "
                     "otherwise.\n")
        cols = list(dict.fromkeys(k for r in stab["rows"] for k in r["cells"]))
        table = [[f"{r['key']} "
                  f"(n={r['n']})", r["stresses"]] + [_stability_cell(r["cells"].get(c)) for c in cols]
                 for r in stab["rows"]]
        parts.append(_md_table(["scene", "what it stresses", *cols], table))
        parts.append("\nReference per scene (a thinned reference is compared at its own samples, where "
                     "the tested run, thinned too, is interpolated and its stick state held from its "
                     "last sample; a fallback stepper reference at n >= 500 is capped at twice the "
                     "cell's cap): " + "; ".join(
                         f"{r['key']}: {r['reference']}"
                         + (f" ({r['grid_points']} points)" if r.get("grid_points") else "")
                         for r in stab["rows"]) + "\n")

    peers = report.get("peers", {})
    parts.append("## Peers and their settings\n")
    mj = peers.get("mujoco", {})
    if mj.get("available"):
        parts.append(f"- MuJoCo {mj['version']} "
                     f"({mj['pin']}{', installed by this run' if mj.get('installed_now') else ''}): "
                     "free ends on slide joints, bending and link springs as fixed tendons with stiffness, "
                     "`frictionloss = mu F_n`, the base a slide joint with armature 1e12 started at v. "
                     f"Settings that make the comparison fair: {json.dumps(mj['settings'])} "
                     f"(solreffriction's time "
                     "constant is 2 timesteps, the minimum MuJoCo accepts; impedance 0.9999, the "
                     "maximum; noslip "
                     "post-solver on). Without them (the row 'default friction') stiction does not "
                     "hold. Timed "
                     "runs step in C (`mj_step(nstep)`); the accuracy run reads the stick state after every "
                     "step (`efc_state`, QUADRATIC = inside the friction bound) until every end has slipped "
                     "once, on the same deterministic trajectory.")
    else:
        parts.append(f"- MuJoCo: skipped: {mj.get('message', 'not tried')}")
    sc = peers.get("siconos", {})
    if sc.get("available"):
        parts.append(f"- Siconos ({sc['version']}), system Python in a subprocess: LagrangianLinearTIDS, "
                     "MoreauJeanOSI(theta), one LagrangianLinearTIR + RelayNSL per end with bounds ±h mu F_n "
                     "(impulses), Relay one-step problem with Lemke. CPU is the worker's stepping loop "
                     "(Python drives each step, as Siconos' Python users do).")
    else:
        parts.append(f"- Siconos: skipped: {sc.get('message', 'not tried')}")
    parts.append("- scipy `solve_ivp` (Radau, BDF, LSODA) with events: the model's `radau`/`bdf`/`lsoda` "
                 "solvers, rows above.\n")
    fails = [(w["label"], _why(w) + _cause(w["solver"], w, {"duration_s": 3.0}))
             for w in report.get("work_precision", []) if not _passes(w)]
    if stab:
        for row in stab["rows"]:
            for c, measured in row["cells"].items():
                if not _passes(measured):
                    fails.append((f"{row['key']} / {c}", _why(measured) + _cause(c, measured, row["facts"])))
    parts.append("## Every failure, explained\n")
    parts.append("\n".join(f"- {a}: {b}" for a, b in fails) if fails else "None.")
    parts.append("")
    return "\n".join(parts) + "\n"


HEADLINE_START = "<!-- benchmark headline: written by python -m fingertip_model.benchmark -->"
HEADLINE_END = "<!-- end of benchmark headline -->"


def update_headline(readme: Path, report: Report) -> bool:
    """Replace the text between the headline markers of ``readme`` with the targets table.

    Lets a package README show the run's headline numbers without anyone typing them in; a
    README without both markers is left alone (returns False).
    """
    text = readme.read_text(encoding="utf-8")
    a, b = text.find(HEADLINE_START), text.find(HEADLINE_END)
    if a < 0 or b < a:
        return False
    m = report.get("machine", {})
    table = _md_table(["target", "measured", "met"],
                      [[t["target"], t["measured"], "met" if t["met"] else "**not met**"]
                       for t in report.get("targets", [])])
    body = (f"{HEADLINE_START}\n\nRun {m.get('date_utc', '')}, {m.get('cpu_model', '')}, "
            f"{m.get('cores_usable', '')} cores; the whole report: docs/benchmarks/README.md.\n\n"
            f"{table}\n\n")
    readme.write_text(text[:a] + body + text[b:], encoding="utf-8")
    return True


def write_all(report: Report, out: Path, command: str) -> list[str]:
    """Write results.json, the plots and README.md into ``out``; return the file names."""
    out.mkdir(parents=True, exist_ok=True)
    report["targets"] = targets(report)
    files = _plots(report, out)
    text = json.dumps(json_safe(report), indent=1, sort_keys=True, allow_nan=False)
    (out / "results.json").write_text(text + "\n", encoding="utf-8")
    (out / "README.md").write_text(_readme(report, files, command), encoding="utf-8")
    return ["results.json", "README.md", *files]
