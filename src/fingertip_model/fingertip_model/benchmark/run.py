"""The benchmark run: reference check, work-precision, online cost, cost growth, stability, peers.

Everything reported is measured here, in this run; nothing is carried over from elsewhere.
A cell that could not run says why ("timed out after X s", the error message, "not
available: ..."), and never holds a number it did not measure.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fingertip_model import simulate
from fingertip_model.benchmark import harness
from fingertip_model.benchmark.floor import explicit_floor_ns
from fingertip_model.benchmark.measures import compare, default_grid
from fingertip_model.benchmark.peer_mujoco import MujocoSettings, solve_mujoco
from fingertip_model.benchmark.peer_siconos import solve_siconos
from fingertip_model.benchmark.peers import prepare_peers
from fingertip_model.benchmark.records import (
    Cell,
    CompileEntry,
    CostGrowth,
    Explicit,
    ExplicitRow,
    Exponent,
    Facts,
    Figures,
    GrowthRow,
    Health,
    MemoryRow,
    OnlineCost,
    Options,
    Peers,
    Report,
    Stability,
    StabilityRow,
    Stats,
    WorkPrecisionRow,
)
from fingertip_model.benchmark.scenes import (
    BenchScene,
    cost_growth_scene,
    paper_scene,
    stability_scenes,
)
from fingertip_model.benchmark.verify import check_reference
from fingertip_model.chain import Chain
from fingertip_model.result import Result
from fingertip_model.scene import Scene
from fingertip_model.solvers.naive import stability_limit
from fingertip_model.stepper import OnlineStepper

__all__ = ["Config", "default_out", "health", "run_benchmark"]


@dataclass(frozen=True)
class Config:
    """What to run. ``quick`` is the reduced run of the test (few points, small N); ``install``
    lets the run install missing peers (otherwise they are skipped, with the reason)."""

    quick: bool = False
    peers: bool = True
    stability: bool = True
    growth: bool = True
    log: Callable[[str], None] = print
    solvers: tuple[str, ...] = ("event", "stepper", "naive", "radau", "bdf", "lsoda", "quasistatic")
    install: bool = False


# Isolated cells for a pool: key and the body that measures it.
_Tasks = list[tuple[str, Callable[[], Figures]]]


class _TimeoutError(Exception):
    pass


@contextmanager
def _alarm(seconds: float) -> Iterator[None]:
    """Interrupt in-process Python code after ``seconds`` (for results that must stay here)."""
    def handler(signum: int, frame: object) -> None:
        raise _TimeoutError(f"timed out after {seconds:g} s")

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def _scene_fields(scene: Scene) -> dict[str, Any]:
    return {f.name: getattr(scene, f.name) for f in dataclasses.fields(scene)}


def health(result: Result, scene: Scene) -> Health:
    """Finished, NaN-free and bounded, judged from the result itself."""
    finite = bool(np.all(np.isfinite(result.position)) and np.all(np.isfinite(result.friction)))
    finished = bool(result.time.size and result.time[-1] >= scene.duration * (1 - 1e-9) - 1e-12
                    and not (isinstance(result.stats.get("diverged_at"), float)
                             and math.isfinite(result.stats["diverged_at"])))
    travel = float(np.max(np.abs(result.base_position))) if result.base_position.size else 0.0
    bound = 10.0 * (travel + scene.l0)
    peak = float(np.nanmax(np.abs(result.position))) if np.any(np.isfinite(result.position)) else math.inf
    diverged_at = result.stats.get("diverged_at")
    return {"finished": finished, "nan": not finite, "bounded": finite and peak <= bound,
            "max_abs_position": peak if math.isfinite(peak) else None, "bound": bound,
            "diverged_at": None if diverged_at is None else float(diverged_at)}


def _small_stats(stats: dict[str, Any]) -> Stats:
    return {k: v for k, v in stats.items() if isinstance(v, int | float | str | bool)
            and not (isinstance(v, float) and not math.isfinite(v))}


def _measure_model_solver(scene: Scene, solver: str, options: Options, reference: Result | None,
                          grid: np.ndarray, *, budget_s: float, repeats: int) -> Figures:
    """Body of one cell, run in a forked child."""
    timing, result = harness.time_cpu(lambda: simulate(scene, solver=solver, **options),
                                      repeats=repeats, budget_s=budget_s)
    out: Figures = {"cpu": timing.to_json(), "health": health(result, scene),
                           "stats": _small_stats(result.stats),
                           "gross_slip_time": None if math.isnan(result.gross_slip_time)
                           else result.gross_slip_time,
                           "energy_residual": result.energy.relative_residual}
    if reference is not None:
        out["errors"] = compare(result, reference, grid).to_json()
    return out


def _cell(label: str, fn: Callable[[], Figures], cap_s: float) -> Cell:
    """``fn`` run isolated under the cap: its figures, or why there are none."""
    outcome = harness.isolated(fn, cap_s)
    cell: Cell = {"label": label, "status": outcome.status, "wall_s": outcome.wall_s}
    if outcome.status == "ok":
        if outcome.value is not None:
            cell = {**cell, **outcome.value}
    else:
        cell["message"] = outcome.message.strip().splitlines()[0] if outcome.message else outcome.status
        cell["detail"] = outcome.message
    return cell


# ---------------------------------------------------------------- reference
def _reference(scene: Scene, cap_s: float) -> tuple[Result | None, str]:
    try:
        with _alarm(cap_s):
            return simulate(scene, solver="event"), "event"
    except _TimeoutError as exc:
        return None, f"event solver: {exc}"
    except Exception as exc:
        return None, f"event solver: {type(exc).__name__}: {exc}"


def _fallback_reference(scene: Scene, cap_s: float, dt: float, record_every: int = 1
                        ) -> tuple[Result | None, str]:
    """A fine stepper run as the reference, in a forked child killed after ``cap_s`` (a compiled
    loop cannot be interrupted in this process)."""
    what = f"stepper dt={dt:g} s" + (f", recorded every {record_every} steps" if record_every > 1 else "")
    outcome = harness.isolated(lambda: simulate(scene, solver="stepper", dt=dt, record_every=record_every),
                               cap_s)
    if outcome.status == "ok":
        return outcome.value, what
    msg = outcome.message.strip().splitlines()[0] if outcome.message else outcome.status
    return None, f"stepper dt={dt:g}: {msg}"


# The run's budget: the whole report must regenerate in under 10 minutes on a 2-core machine.
# Every measured cell is killed after CELL_CAP_S wall seconds and then reads "timed out after 10 s".
CELL_CAP_S = 10.0
# CPU seconds of repeats per work-precision point: a run slower than this is timed once.
WP_BUDGET_S = 1.5
# MuJoCo's timed runs at dt = 5e-6 need about 9 s CPU on the paper scene, so its timing cells
# have their own cap; the accuracy runs (a Python loop over steps) run two at a time.
MUJOCO_BUDGET_S = 1.0
MUJOCO_TIMING_CAP_S = 30.0
MUJOCO_ACCURACY_CAP_S = 150.0

_MAX_RECORD = 300_000
_GRID_STEP = 1e-3


def _record_every(duration: float, dt: float) -> int:
    """Every step, or the smallest stride that keeps the grid's points recorded and the record small."""
    steps = round(duration / dt)
    if steps <= _MAX_RECORD:
        return 1
    per_grid = max(1, round(_GRID_STEP / dt))
    for d in range(1, per_grid + 1):
        if per_grid % d == 0 and steps / d <= _MAX_RECORD:
            return d
    return per_grid


# Largest record (samples x ends) a stability cell or a fallback reference keeps: 16 MB per
# recorded array.
_MAX_RECORD_VALUES = 2_000_000


def _thin_record(duration: float, dt: float, n: int) -> int:
    """Record stride that keeps samples x ends under _MAX_RECORD_VALUES (1 for small chains)."""
    return max(1, math.ceil(round(duration / dt) * n / _MAX_RECORD_VALUES))


# ---------------------------------------------------------------- sections
def _work_precision(cfg: Config, scene: Scene, reference: Result, grid: np.ndarray,
                    peers: Peers) -> list[WorkPrecisionRow]:
    q = cfg.quick
    plan: list[tuple[str, Options]] = [("event", {})]
    # Steps that divide the 1 ms comparison grid, so that grid points are recorded steps.
    steps = [1e-3, 1e-4] if q else [1e-3, 2e-4, 1e-4, 2e-5, 1e-5, 2e-6, 1e-6]
    # theta = 1 (the default, L-stable) and theta = 1/2 (trapezoidal, keeps the undamped
    # vibrations the reference keeps): both lines, same steps.
    for theta in (1.0, 0.5):
        plan += [("stepper", {"dt": dt, "theta": theta, "record_every": _record_every(scene.duration, dt)})
                 for dt in steps]
    naive = [1e-4] if q else [2e-4, 1e-4, 5e-5, 2e-5, 1e-5, 5e-6]
    plan += [("naive", {"dt": dt, "record_every": _record_every(scene.duration, dt)}) for dt in naive]
    # rtol = 1e-8 needs 30 to 70 s CPU per run on the paper scene, beyond the 10-minute budget
    # of the whole benchmark, so the sweep stops at 1e-7 (and the per-cell cap below stops
    # whatever cannot finish in it).
    tols = [1e-4] if q else [1e-3, 1e-4, 1e-5, 1e-6, 1e-7]
    for method in ("radau", "bdf", "lsoda"):
        plan += [(method, {"rtol": rt}) for rt in tols]
    plan.append(("quasistatic", {}))
    cap = CELL_CAP_S
    budget = 1.0 if q else WP_BUDGET_S
    repeats = 2 if q else 5
    rows: list[WorkPrecisionRow] = []
    given_up: dict[str, str] = {}
    for solver, options in plan:
        if solver not in cfg.solvers:
            continue
        label = solver + "".join(f" {k}={v:g}" for k, v in options.items() if k != "record_every")
        series = f"{solver} theta={options['theta']:g}" if "theta" in options else solver
        if series in given_up:
            rows.append({"solver": solver, "series": series, "options": options, "label": label,
                         "status": "skipped", "message": given_up[series]})
            continue
        cfg.log(f"  work-precision: {label}")
        cell = _cell(label, lambda s=solver, o=options: _measure_model_solver(  # type: ignore[misc]
            scene, s, o, reference, grid, budget_s=budget, repeats=repeats), cap)
        rows.append({**cell, "solver": solver, "series": series, "options": options})
        if cell["status"] == "timeout":
            given_up[series] = f"not run: a looser setting already {cell.get('message', 'timed out')}"
    rows += _peer_work_precision(cfg, scene, reference, grid, peers)
    return rows


def _peer_work_precision(cfg: Config, scene: Scene, reference: Result, grid: np.ndarray,
                         peers: Peers) -> list[WorkPrecisionRow]:
    rows: list[WorkPrecisionRow] = []
    if not cfg.peers:
        return rows
    for name, info in (("mujoco", peers.get("mujoco", {})), ("siconos", peers.get("siconos", {}))):
        if not info.get("available"):
            rows.append({"solver": name, "series": name, "options": {}, "label": name, "status": "skipped",
                         "message": f"skipped: {info.get('message', 'not available')}"})
    q = cfg.quick
    if peers.get("mujoco", {}).get("available"):
        steps = [1e-4] if q else [1e-4, 5e-5, 2e-5, 1e-5, 5e-6]
        mj_plan: list[tuple[str, str, float, MujocoSettings]] = [
            (f"mujoco dt={dt:g}", "mujoco", dt, MujocoSettings(timestep=dt)) for dt in steps]
        if not q:
            # The default friction settings, to show what they do to stiction.
            mj_plan.append(("mujoco dt=0.0001 default friction (no noslip, solref 0.02)",
                         "mujoco-default-friction", 1e-4,
                         MujocoSettings(timestep=1e-4, noslip_iterations=0, solreffriction=(0.02, 1.0),
                                        solimpfriction=(0.9, 0.95, 0.001, 0.5, 2.0))))
        # Timed runs one at a time (nothing else running); the untimed accuracy runs (a Python
        # loop over steps reading the stick state) two at a time afterwards.
        timed: dict[str, Cell] = {}
        for label, _solver, _dt, st in mj_plan:
            cfg.log(f"  work-precision: {label} (timing)")

            def timing_body(s: MujocoSettings = st) -> Figures:
                timing, _ = harness.time_cpu(lambda: solve_mujoco(scene, s), repeats=3,
                                             budget_s=1.0 if q else MUJOCO_BUDGET_S)
                return {"cpu": timing.to_json()}

            timed[label] = _cell(label, timing_body, MUJOCO_TIMING_CAP_S)
        cfg.log("  work-precision: mujoco accuracy runs")

        def accuracy_body(s: MujocoSettings) -> Figures:
            accurate = solve_mujoco(scene, s, per_step_states=True)
            return {"health": health(accurate, scene), "errors": compare(accurate, reference, grid).to_json(),
                    "stats": _small_stats(accurate.stats), "settings": s.to_json(),
                    "gross_slip_time": None if math.isnan(accurate.gross_slip_time)
                    else accurate.gross_slip_time}

        # Longest (smallest dt) first, so that the two workers finish close together.
        accuracy = harness.isolated_many(
            [(label, lambda s=st: accuracy_body(s))  # type: ignore[misc]
             for label, _solver, _dt, st in sorted(mj_plan, key=lambda x: x[2])
             if timed[label]["status"] == "ok"], MUJOCO_ACCURACY_CAP_S, 2)
        for label, solver, dt, _st in mj_plan:
            cell: Cell = {**timed[label]}
            o = accuracy.get(label)
            if cell["status"] == "ok" and o is not None:
                if o.status == "ok":
                    if o.value is not None:
                        cell = {**cell, **o.value}
                else:
                    cell = {"label": label, "status": o.status, "wall_s": o.wall_s,
                            "message": "accuracy run: " + (o.message.strip().splitlines()[0]
                                                            if o.message else o.status)}
            rows.append({**cell, "solver": solver, "series": solver, "options": {"dt": dt}})
    if peers.get("siconos", {}).get("available"):
        plan = [(1e-3, 1.0)] if q else [(1e-3, 1.0), (1e-3, 0.5), (2e-4, 1.0)]
        for dt, theta in plan:
            label = f"siconos dt={dt:g} theta={theta:g}"
            cfg.log(f"  work-precision: {label}")
            short = scene.replace(duration=min(scene.duration, 0.2)) if q else scene
            try:
                result, cpu = solve_siconos(short, dt=dt, theta=theta, timeout_s=60.0 if q else 150.0)
            except Exception as exc:
                rows.append({"solver": "siconos", "series": "siconos", "options": {"dt": dt, "theta": theta},
                             "label": label, "status": "error", "message": f"{type(exc).__name__}: {exc}"})
                continue
            ref = reference
            rows.append({"solver": "siconos", "series": "siconos", "options": {"dt": dt, "theta": theta},
                         "label": label, "status": "ok",
                         "cpu": {"median_s": cpu, "runs_s": [cpu], "warmup_s": 0.0},
                         "health": health(result, short),
                         "errors": compare(result, ref, grid).to_json(),
                         "stats": _small_stats(result.stats),
                         "gross_slip_time": None if math.isnan(result.gross_slip_time)
                         else result.gross_slip_time})
    return rows


def _online_cost(cfg: Config) -> dict[str, OnlineCost]:
    """CPU per call of OnlineStepper.step (the online node's path)."""
    out: dict[str, OnlineCost] = {}
    cases = [("paper", paper_scene())]
    big = 50 if cfg.quick else 1000
    cases.append((f"N_{big}", cost_growth_scene(big, 1.0)))
    for key, scene in cases:
        chain = Chain.from_scene(scene)
        dt = 1e-3
        steps = 500 if cfg.quick else 3000
        motion = scene.base_motion()
        t = (np.arange(steps) + 1) * dt
        s = motion.position(t)
        sd = motion.velocity(t)
        t0 = time.process_time()
        warm = OnlineStepper(chain, dt)
        warm.step(float(s[0]), float(sd[0]))
        first_call = time.process_time() - t0
        runs = []
        for _ in range(3 if cfg.quick else 5):
            stepper = OnlineStepper(chain, dt)
            t0 = time.process_time()
            for j in range(steps):
                stepper.step(float(s[j]), float(sd[j]))
            runs.append((time.process_time() - t0) / steps)
        out[key] = {"n": chain.n, "dt": dt, "steps": steps, "cpu_per_step_s": float(np.median(runs)),
                    "runs_per_step_s": runs, "first_call_s": first_call,
                    "cpu_per_ms_simulated_s": float(np.median(runs)) * (1e-3 / dt)}
    return out


def _first_call(code: str, cache_dir: str) -> tuple[float | None, str | None, str | None]:
    """(CPU seconds, backend, error) of ``code`` in a fresh interpreter with that numba cache."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120, check=False)
    if proc.returncode != 0:
        return None, None, (proc.stderr.strip().splitlines() or ["failed"])[-1]
    value, backend = proc.stdout.split()[-2:]
    return float(value), backend, None


def _compile_time(cfg: Config) -> dict[str, CompileEntry]:
    """numba's compile time (empty cache) and cache-load time, each in a fresh interpreter.

    Two kernels: the online stepper's (``stepper``) and the event solver's sweep (``event``),
    each timed over its first call on the paper chain.
    """
    prelude = ("import time; from fingertip_model.chain import Chain;"
               "from fingertip_model.scene import load_scene; sc=load_scene('paper');")
    codes = {
        "stepper": prelude + ("from fingertip_model.stepper import OnlineStepper;"
                              "c=Chain.from_scene(sc); t1=time.process_time(); s=OnlineStepper(c, 1e-3);"
                              "s.step(2e-6, 2e-3); print(time.process_time()-t1, s.backend)"),
        "event": prelude + ("from fingertip_model.solvers.event import EventSolver;"
                            "c=Chain.from_scene(sc); t1=time.process_time();"
                            "EventSolver(c, sc.base_motion(), 0.5).run();"
                            "from fingertip_model.stepper import numba_available;"
                            "print(time.process_time()-t1, 'numba' if numba_available() else 'python')"),
    }
    out: dict[str, CompileEntry] = {}
    with tempfile.TemporaryDirectory(prefix="fingertip-numba-") as tmp:
        # The same empty cache folder twice: the first run compiles into it, the second loads.
        for kernel, code in codes.items():
            compile_s, compiled_on, compile_error = _first_call(code, tmp)
            cached_s, cached_on, cached_error = _first_call(code, tmp)
            entry: CompileEntry = {"compile_s": compile_s, "cached_s": cached_s}
            backend = cached_on or compiled_on
            if backend is not None:
                entry["backend"] = backend
            if compile_error is not None:
                entry["compile_s_error"] = compile_error
            if cached_error is not None:
                entry["cached_s_error"] = cached_error
            out[kernel] = entry
    return out


def _cost_growth(cfg: Config) -> CostGrowth:
    q = cfg.quick
    ns = [6, 50] if q else [6, 50, 500, 1000, 5000, 10000]
    duration = 0.05 if q else 0.2
    plan: list[tuple[str, Options]] = [
        ("stepper", {"dt": 1e-3}), ("event", {}), ("quasistatic", {}),
        ("naive", {"dt": "half_limit"}), ("radau", {"rtol": 1e-6}), ("bdf", {"rtol": 1e-6}),
        ("lsoda", {"rtol": 1e-6})]
    cap = CELL_CAP_S
    rows: list[GrowthRow] = []
    stopped: dict[str, str] = {}
    for big_n in ns:
        scene = cost_growth_scene(big_n, duration)
        chain = Chain.from_scene(scene)
        for solver, options in plan:
            if solver not in cfg.solvers:
                continue
            opts = dict(options)
            if opts.get("dt") == "half_limit":
                opts["dt"] = 0.5 * stability_limit(chain)
            if solver in stopped:
                rows.append({"solver": solver, "N": big_n, "n": chain.n, "options": opts,
                             "duration": duration, "status": "skipped", "message": stopped[solver]})
                continue
            cfg.log(f"  cost growth: {solver} N={big_n}")
            cell = _cell(f"{solver} N={big_n}", lambda s=solver, o=opts, sc=scene: _measure_model_solver(  # type: ignore[misc]
                sc, s, o, None, np.zeros(0), budget_s=2.0 if not q else 0.5, repeats=3), cap)
            rows.append({"solver": solver, "N": big_n, "n": chain.n, "options": opts, "duration": duration,
                         **cell})
            if cell["status"] != "ok":
                stopped[solver] = f"not run: N={big_n} {cell.get('message', cell['status'])}"
            elif cell["cpu"]["median_s"] > cap / 6:
                stopped[solver] = (f"not run: N={big_n} took {cell['cpu']['median_s']:.3g} s CPU; the "
                                   f"next N would exceed the {cap:g} s cap")
    return {"rows": rows, "duration": duration, "exponents": _exponents(rows),
            "memory": _memory(cfg, ns, duration, rows)}


# The growth exponent is fitted where the cost per end dominates: from this chain size on when
# at least two such points finished. Below it a run's fixed cost (building the Result, numba's
# dispatch) is of the same order as the work on the ends, so that one disturbed
# millisecond-long run would swing a fit over all points.
_GROWTH_FIT_MIN_N = 1000


def _exponents(rows: list[GrowthRow]) -> dict[str, Exponent]:
    """Least-squares slope of log CPU against log n, per solver.

    Over the points with n >= _GROWTH_FIT_MIN_N when there are two, else over every point
    with CPU >= 1 ms.
    """
    out: dict[str, Exponent] = {}
    for solver in sorted({r["solver"] for r in rows}):
        pts = [(r["n"], r["cpu"]["median_s"]) for r in rows
               if r["solver"] == solver and r.get("status") == "ok" and r["cpu"]["median_s"] >= 1e-3]
        large = [p for p in pts if p[0] >= _GROWTH_FIT_MIN_N]
        if len(large) >= 2:
            pts = large
        if len(pts) < 2:
            out[solver] = {"exponent": None, "points": len(pts)}
            continue
        x = np.log([p[0] for p in pts])
        y = np.log([p[1] for p in pts])
        slope, _ = np.polyfit(x, y, 1)
        out[solver] = {"exponent": float(slope), "points": len(pts),
                       "n_range": [int(min(p[0] for p in pts)), int(max(p[0] for p in pts))]}
    return out


def _memory(cfg: Config, ns: list[int], duration: float, rows: list[GrowthRow]) -> list[MemoryRow]:
    out: list[MemoryRow] = []
    ran = {(r["solver"], r["N"]) for r in rows if r.get("status") == "ok"}
    # "online" is the stepper as the model node runs it (step() per tick, nothing kept);
    # "stepper" is simulate(), whose Result holds every recorded state (its record is data the
    # caller asked for: 25 bytes per end per sample, thinned with record_every).
    plan: list[tuple[str, Options]] = [("online", {"dt": 1e-3}), ("stepper", {"dt": 1e-3}), ("event", {}),
                                       ("quasistatic", {})]
    for solver, options in plan:
        for big_n in ns:
            if (("stepper" if solver == "online" else solver), big_n) not in ran:
                continue
            cfg.log(f"  memory: {solver} N={big_n}")
            scene = cost_growth_scene(big_n, duration)
            mem = harness.peak_memory(_scene_fields(scene), solver, options, 120.0)
            out.append({"solver": solver, "N": big_n, "n": 2 * big_n + 1, **mem})
    return out


def _explicit_comparison(cfg: Config) -> Explicit:
    """Stepper vs a compiled explicit step, per cantilever per step, in the compiled loops.

    The stepper runs ``OnlineStepper.advance`` (one compiled call for all steps, nothing
    recorded but the last step) on a stepper built before the timer starts; the floor is
    ``benchmark/floor.py``, timed the same way (its loop only). The naive scheme is timed
    through ``simulate`` on the paper chain, as a user runs it (set-up and Result included).
    """
    sizes = [6, 50] if cfg.quick else [6, 500, 5000]
    rows: list[ExplicitRow] = []
    for big_n in sizes:
        scene = cost_growth_scene(big_n, 1.0)
        chain = Chain.from_scene(scene)
        n = chain.n
        steps = max(20, min(20000, 2_000_000 // n)) if not cfg.quick else 50
        motion = scene.base_motion()
        t = (np.arange(steps) + 1) * 1e-3
        s, sd = motion.position(t), motion.velocity(t)

        # Each timed run steps a stepper built beforehand: the floor times its loop alone too, and
        # building (forming A, the first factorisation: 0.2 ms at n = 13, 1.2 ms at n = 10001)
        # is not a per-step cost.
        repeats = 5
        fresh = [OnlineStepper(chain, 1e-3) for _ in range(repeats + 1)]  # and the warm-up

        def run_stepper(a: np.ndarray = s, b: np.ndarray = sd, k: int = steps,
                        pool: list[OnlineStepper] = fresh) -> None:
            pool.pop().advance(a, b, record_every=k)

        timing, _ = harness.time_cpu(run_stepper, repeats=repeats, budget_s=3.0)
        floor = explicit_floor_ns(n, steps)
        stepper_ns = timing.median / (n * steps) * 1e9
        row: ExplicitRow = {"N": big_n, "n": n, "steps": steps, "stepper_ns": stepper_ns,
                            "floor_ns": None if floor is None else floor["ns_per_cantilever_step"]}
        if floor is not None:
            row["ratio"] = stepper_ns / floor["ns_per_cantilever_step"]
        rows.append(row)
    paper = paper_scene().replace(duration=0.2)
    dt = 1e-5
    timing, _ = harness.time_cpu(lambda: simulate(paper, solver="naive", dt=dt, record_every=20000),
                                 repeats=5, budget_s=3.0)
    steps = round(paper.duration / dt)
    return {"rows": rows, "naive_paper_ns": timing.median / (Chain.from_scene(paper).n * steps) * 1e9,
            "largest": rows[-1]}


def _stability(cfg: Config, peers: Peers, growth: CostGrowth | None = None) -> Stability:
    q = cfg.quick
    scenes = stability_scenes(include_large=not q)
    if q:
        keep = {"paper", "depth_tiny"}
        scenes = [BenchScene(b.key, b.scene.replace(duration=min(b.scene.duration, 0.3)), b.stresses)
                  for b in scenes if b.key in keep]
    # scipy at rtol = 1e-4, the loosest work-precision point: their default (1e-8) needs 20 to
    # 60 s CPU on the paper scene alone, beyond the per-cell cap of this matrix.
    solvers: list[tuple[str, str, Options]] = [
        ("event", "event", {}), ("stepper", "stepper (default dt=1e-3)", {}),
        ("naive", "naive (default dt=1e-5)", {}), ("radau", "radau rtol=1e-4", {"rtol": 1e-4}),
        ("bdf", "bdf rtol=1e-4", {"rtol": 1e-4}), ("lsoda", "lsoda rtol=1e-4", {"rtol": 1e-4}),
        ("quasistatic", "quasistatic", {})]
    solvers = [x for x in solvers if x[0] in cfg.solvers]
    cap = 8.0 if q else CELL_CAP_S
    ref_cap = cap
    workers = 2
    rows: list[StabilityRow] = []
    for bench in scenes:
        cfg.log(f"  stability: {bench.key}")
        scene = bench.scene
        n = Chain.from_scene(scene).n
        grid = default_grid(scene.duration, 601 if q else 2001)
        event_timed_out: str | None = None
        if n <= 500:
            reference, ref_note = _reference(scene, ref_cap)
            if reference is None and "timed out" in ref_note:
                event_timed_out = ref_note.removeprefix("event solver: ")
        else:
            # The event solver's dense eigenproblems (2n x 2n) would need gigabytes here, and a
            # C-level eig cannot be interrupted in this process: its cell runs isolated below.
            reference, ref_note = None, f"event solver not run in-process at n = {n} (dense 2n x 2n modes)"
        if reference is None:
            # Large chains: thinned records, so that the record (and its copy out of the child)
            # stays small.
            ref_dt = 1e-5 if n < 500 else 1e-4
            # A large chain's reference is 10x the steps of the cell it judges at n up to 20001
            # (about 9 s at N = 10000 on a 2-core machine): it gets twice the cap, so that whether it
            # exists does not hang on the machine's noise.
            fb, fallback = _fallback_reference(scene, ref_cap if n < 500 else 2.0 * ref_cap,
                                               ref_dt, _thin_record(scene.duration, ref_dt, n))
            ref_note = f"{ref_note}; reference: {fallback}" if fb is not None else \
                f"{ref_note}; no reference ({fallback})"
            reference = fb
            if fb is not None and fb.time.size < grid.size:
                # A thinned reference is compared at its own samples: a finer grid would judge
                # linear interpolation between them (and at n = 20001 the sampled results
                # would be 320 MB a field). The tested run, thinned too, is interpolated there
                # as usual, its stick state held from its last sample.
                grid = np.array(fb.time, dtype=np.float64)
        cells: dict[str, Cell] = {}
        tasks: _Tasks = []
        for solver, label, solver_options in solvers:
            skip = _growth_skip(growth, solver, n) if solver != "stepper" else None
            options = dict(solver_options)
            if solver == "stepper":
                # Thinning the record changes no step (the stepper's first-slip times are its
                # own online values); at n = 20001 a full record of 3 s would be 1.4 GB.
                options["record_every"] = _thin_record(scene.duration, 1e-3, n)
            if solver == "event" and event_timed_out is not None:
                # The same call under the same cap, just made for the reference: not repeated.
                cells[solver] = {"label": label, "status": "timeout",
                                 "message": f"{event_timed_out} (the reference run, same call and cap)"}
            elif skip is not None:
                cells[solver] = {"label": label, "status": "skipped", "message": skip}
            else:
                tasks.append((solver, lambda s=solver, o=options, sc=scene, r=reference, g=grid: (  # type: ignore[misc]
                    _measure_model_solver(sc, s, o, r, g, budget_s=0.2, repeats=1))))
        peer_labels: dict[str, str] = {}
        if cfg.peers:
            peer_tasks, peer_cells, peer_labels = _stability_peers(bench, reference, grid, peers, cap=cap)
            tasks += peer_tasks
            cells.update(peer_cells)
        # Peers run in the same pool as the model solvers (two at a time); each cell has its cap.
        outcomes = harness.isolated_many(tasks, cap, workers)
        labels = {solver: label for solver, label, _options in solvers} | peer_labels
        for key, _fn in tasks:
            o = outcomes[key]
            cell: Cell = {"label": labels[key], "status": o.status, "wall_s": o.wall_s}
            if o.status == "ok":
                if o.value is not None:
                    cell = {**cell, **o.value}
            else:
                message = o.message.strip().splitlines()[0] if o.message else o.status
                if message.startswith("TimeoutError: "):
                    cell["status"] = "timeout"
                    message = message.removeprefix("TimeoutError: ")
                cell["message"] = message
            cells[key] = cell
        order = [solver for solver, _label, _options in solvers] + ["mujoco", "siconos"]
        cells = {k: cells[k] for k in order if k in cells}
        limit = stability_limit(Chain.from_scene(scene))
        facts: Facts = {"duration_s": scene.duration, "stability_limit_s": limit,
                        "omega_max": 2.0 / limit if limit > 0.0 else math.inf}
        if reference is not None and reference.solver == "event":
            facts["reference_events"] = int(reference.stats.get("events_break", 0)
                                            + reference.stats.get("events_stick", 0))
        rows.append({"key": bench.key, "stresses": bench.stresses, "n": n, "facts": facts,
                     "reference": ref_note, "grid_points": int(grid.size),
                     "cells": cells})
    return {"rows": rows, "cap_s": cap, "workers": workers}


def _growth_skip(growth: CostGrowth | None, solver: str, n: int) -> str | None:
    """Why a solver is not run on an n-cantilever scene: it already failed a smaller chain in
    the cost-growth study of this run (a 0.2 s drag, shorter than any stability scene)."""
    if not growth:
        return None
    failed = sorted(((r["n"], r) for r in growth["rows"]
                     if r["solver"] == solver and r.get("status") != "ok"), key=lambda p: p[0])
    for n_g, r in failed:
        if n_g <= n:
            why = str(r.get("message", r.get("status")))
            if why.startswith("not run: "):
                return f"{why} (cost growth)"
            return f"not run: {why} at N={r['N']} (n={n_g}) in the cost growth, a 0.2 s drag"
    return None


def _stability_peers(bench: BenchScene, reference: Result | None, grid: np.ndarray,
                     peers: Peers, *, cap: float) -> tuple[_Tasks, dict[str, Cell], dict[str, str]]:
    """The peers' cells of one row: tasks for the pool, cells decided without running, labels."""
    tasks: _Tasks = []
    out: dict[str, Cell] = {}
    labels: dict[str, str] = {}
    scene = bench.scene
    if peers.get("mujoco", {}).get("available"):
        st = MujocoSettings(timestep=1e-4)

        def body() -> Figures:
            timing, result = harness.time_cpu(lambda: solve_mujoco(scene, st), repeats=1, budget_s=0.5,
                                              warmup=False)
            cell: Figures = {"cpu": timing.to_json(), "health": health(result, scene),
                             "stats": _small_stats(result.stats),
                             "energy_residual": result.energy.relative_residual}
            if reference is not None:
                cell["errors"] = compare(result, reference, grid).to_json()
            return cell

        tasks.append(("mujoco", body))
        labels["mujoco"] = "mujoco dt=1e-4"
    if peers.get("siconos", {}).get("available"):
        labels["siconos"] = "siconos dt=1e-3 theta=1"
        if Chain.from_scene(scene).n > 200:
            out["siconos"] = {"status": "skipped", "message": "not run: n > 200 (Python loop over "
                              "steps and a dense relay problem; over the cell cap)"}
        else:
            def siconos_body() -> Figures:
                # Its own subprocess has the cap too, so that no worker outlives a killed cell.
                try:
                    result, cpu = solve_siconos(scene, dt=1e-3 * min(1.0, scene.duration / 3.0),
                                                theta=1.0, timeout_s=cap - 0.5)
                except subprocess.TimeoutExpired:
                    raise TimeoutError(f"timed out after {cap:g} s") from None
                cell: Figures = {"cpu": {"median_s": cpu, "runs_s": [cpu]},
                                 "health": health(result, scene),
                                 "energy_residual": result.energy.relative_residual}
                if reference is not None:
                    cell["errors"] = compare(result, reference, grid).to_json()
                return cell

            tasks.append(("siconos", siconos_body))
    return tasks, out, labels


def run_benchmark(cfg: Config) -> Report:
    """Run every section and return the JSON-ready report."""
    t_start = time.perf_counter()
    cpu_start = time.process_time()
    report: Report = {"machine": harness.machine(), "quick": cfg.quick,
                              "budget": {"cell_cap_s": CELL_CAP_S, "wp_budget_s": WP_BUDGET_S,
                                         "mujoco_budget_s": MUJOCO_BUDGET_S,
                                         "mujoco_timing_cap_s": MUJOCO_TIMING_CAP_S,
                                         "mujoco_accuracy_cap_s": MUJOCO_ACCURACY_CAP_S}}
    cfg.log("peers ...")
    peers: Peers = prepare_peers(install=cfg.install, log=cfg.log) if cfg.peers else {}
    report["peers"] = peers
    scene = paper_scene()
    if cfg.quick:
        scene = scene.replace(duration=0.5)
    report["scene"] = _scene_fields(scene)
    cfg.log("reference ...")
    # Warm every compiled kernel once here so forked cells inherit them.
    for solver in ("stepper", "naive"):
        if solver in cfg.solvers:
            simulate(scene.replace(duration=2e-3), solver=solver, dt=1e-3 if solver == "stepper" else 1e-4)
    ref_timing, reference = harness.time_cpu(lambda: simulate(scene, solver="event"), repeats=3,
                                             budget_s=3.0 if cfg.quick else 10.0)
    check = check_reference(scene)
    grid = default_grid(scene.duration, 1001 if cfg.quick else 3001)
    report["reference"] = {"solver": "event", "cpu": ref_timing.to_json(), "check": check.to_json(),
                           "gross_slip_time": reference.gross_slip_time,
                           "first_slip_time": [None if math.isnan(t) else t
                                               for t in reference.first_slip_time],
                           "slip_order": [int(k) for k in reference.slip_order],
                           "energy_residual": reference.energy.relative_residual,
                           "self_errors": compare(reference, reference, grid).to_json(),
                           "grid_points": int(grid.size)}
    cfg.log("work-precision ...")
    report["work_precision"] = _work_precision(cfg, scene, reference, grid, peers)
    cfg.log("online cost ...")
    report["online"] = _online_cost(cfg)
    report["compile"] = _compile_time(cfg) if not cfg.quick else {}
    report["explicit"] = _explicit_comparison(cfg)
    if cfg.growth:
        cfg.log("cost growth ...")
        report["cost_growth"] = _cost_growth(cfg)
    if cfg.stability:
        cfg.log("stability matrix ...")
        report["stability"] = _stability(cfg, peers, report.get("cost_growth"))
    report["elapsed_wall_s"] = time.perf_counter() - t_start
    report["elapsed_cpu_parent_s"] = time.process_time() - cpu_start
    return report


def default_out() -> Path:
    """docs/benchmarks/ of the workspace this package sits in (or ./docs/benchmarks)."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "docs").is_dir() and (parent / "src").is_dir():
            return parent / "docs" / "benchmarks"
    return Path.cwd() / "docs" / "benchmarks"
