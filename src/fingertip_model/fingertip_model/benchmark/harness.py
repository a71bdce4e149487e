"""Measurement harness: CPU time, isolation with a hard time cap, peak memory, machine facts.

Timing is process CPU time (``time.process_time``), not wall time: the benchmark machine is
shared, and CPU time is what a solver costs whatever else runs beside it. Each figure is the
median of repeated runs after a warm-up run that is excluded (and reported: it carries numba's
compile or cache-load time).

Every measured cell runs in a forked child so that a solver that hangs or blows up memory is
killed at its cap and reported as such ("timed out after X s") instead of stalling the run.
Fork, not spawn: the child inherits the parent's imports, compiled kernels and reference
results, so starting it costs milliseconds.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import platform
import statistics
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from importlib import metadata
from multiprocessing.connection import Connection
from typing import Any, Generic, TypeVar

from fingertip_model.benchmark.records import CpuTiming, Machine, PeakMemory

__all__ = ["Outcome", "Timing", "isolated", "isolated_many", "machine", "peak_memory", "time_cpu"]

T = TypeVar("T")


@dataclass(frozen=True)
class Timing:
    """CPU seconds of one callable: median over ``repeats`` runs after one excluded warm-up."""

    median: float
    runs: tuple[float, ...]
    warmup: float

    def to_json(self) -> CpuTiming:
        return {"median_s": self.median, "runs_s": list(self.runs), "warmup_s": self.warmup}


def time_cpu(fn: Callable[[], T], *, repeats: int = 5, budget_s: float = 5.0,
             warmup: bool = True) -> tuple[Timing, T]:
    """Run ``fn`` once to warm up, then up to ``repeats`` times within ``budget_s`` CPU seconds.

    When the warm-up alone used the budget, it is the only run and is reported as the median
    with ``runs`` empty (the report marks such a figure as a single cold run).
    """
    warm = 0.0
    if warmup:
        t0 = time.process_time()
        value = fn()
        warm = time.process_time() - t0
        if warm > budget_s:
            return Timing(warm, (), warm), value
    runs: list[float] = []
    while len(runs) < repeats and (not runs or sum(runs) < budget_s):
        t0 = time.process_time()
        value = fn()
        runs.append(time.process_time() - t0)
    return Timing(statistics.median(runs), tuple(runs), warm), value


@dataclass(frozen=True)
class Outcome(Generic[T]):
    """What an isolated call gave: status "ok" (with its value), "timeout", "error" or "crashed"."""

    status: str
    value: T | None = None
    message: str = ""
    wall_s: float = 0.0


def _child(conn: Connection, fn: Callable[[], Any]) -> None:
    try:
        value = fn()
        conn.send(("ok", value, ""))
    except BaseException as exc:  # the parent reports whatever went wrong, by name
        tb = traceback.format_exc(limit=4)
        conn.send(("error", None, f"{type(exc).__name__}: {exc}\n{tb}"))
    finally:
        conn.close()


def isolated(fn: Callable[[], T], timeout_s: float) -> Outcome[T]:
    """Call ``fn`` in a forked child, killed after ``timeout_s`` wall seconds.

    The value must be picklable (keep it small: measures and timings, not whole results).
    """
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, fn), daemon=True)
    t0 = time.perf_counter()
    proc.start()
    child.close()
    try:
        if parent.poll(timeout_s):
            try:
                status, value, message = parent.recv()
            except EOFError:
                status, value, message = "crashed", None, "child exited without a result"
        else:
            status, value, message = "timeout", None, f"timed out after {timeout_s:g} s"
    finally:
        wall = time.perf_counter() - t0
        if proc.is_alive():
            proc.kill()
        proc.join(5.0)
        parent.close()
    if status == "crashed" and proc.exitcode is not None and proc.exitcode < 0:
        message = f"child killed by signal {-proc.exitcode} (e.g. out of memory)"
    return Outcome(status, value, message, wall)


def isolated_many(tasks: Sequence[tuple[str, Callable[[], T]]], timeout_s: float,
                  workers: int) -> dict[str, Outcome[T]]:
    """Like :func:`isolated` for many calls, ``workers`` children at a time, each with its own cap."""
    ctx = mp.get_context("fork")
    pending = list(tasks)
    running: list[tuple[str, Any, Connection, float]] = []
    done: dict[str, Outcome[T]] = {}
    while pending or running:
        while pending and len(running) < max(1, workers):
            key, fn = pending.pop(0)
            parent, child = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(child, fn), daemon=True)
            proc.start()
            child.close()
            running.append((key, proc, parent, time.perf_counter()))
        time.sleep(0.01)
        still: list[tuple[str, Any, Connection, float]] = []
        for key, proc, parent, t0 in running:
            wall = time.perf_counter() - t0
            if parent.poll():
                try:
                    status, value, message = parent.recv()
                except EOFError:
                    status, value, message = "crashed", None, "child exited without a result"
            elif not proc.is_alive():
                status, value, message = "crashed", None, f"child exited with code {proc.exitcode}"
            elif wall > timeout_s:
                status, value, message = "timeout", None, f"timed out after {timeout_s:g} s"
            else:
                still.append((key, proc, parent, t0))
                continue
            if proc.is_alive():
                proc.kill()
            proc.join(5.0)
            parent.close()
            done[key] = Outcome(status, value, message, wall)
        running = still
    return done


_MEMORY_SCRIPT = r"""
import json, resource, sys, time, tracemalloc
spec = json.loads(sys.argv[1])
from fingertip_model import simulate
from fingertip_model.scene import Scene
scene = Scene(**spec["scene"])
online = spec["solver"] == "online"


def run(sc):
    if not online:
        return simulate(sc, solver=spec["solver"], **spec["options"])
    # The online node's path: one OnlineStepper, one step() per tick, nothing recorded.
    import numpy as np
    from fingertip_model.chain import Chain
    from fingertip_model.stepper import OnlineStepper
    dt = float(spec["options"].get("dt", 1e-3))
    motion = sc.base_motion()
    stepper = OnlineStepper(Chain.from_scene(sc), dt)
    steps = max(1, round(sc.duration / dt))
    t = (np.arange(steps) + 1) * dt
    pos, vel = motion.position(t).tolist(), motion.velocity(t).tolist()
    for k in range(steps):
        stepper.step(pos[k], vel[k])
    return stepper


if spec.get("warm"):
    run(scene.replace(duration=min(scene.duration, 1e-3)))
base_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
tracemalloc.start()
t0 = time.process_time()
result = run(scene)
cpu = time.process_time() - t0
_, peak = tracemalloc.get_traced_memory()
tracemalloc.stop()
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
samples = 0 if online else int(result.time.size)
print(json.dumps({"tracemalloc_peak_bytes": peak, "maxrss_kib": rss, "baseline_maxrss_kib": base_rss,
                  "cpu_s": cpu, "samples": samples}))
"""


def peak_memory(scene_fields: dict[str, Any], solver: str, options: Mapping[str, object],
                timeout_s: float, *, warm: bool = True) -> PeakMemory:
    """Peak memory of one ``simulate`` call in a fresh interpreter (``solver="online"``: an
    ``OnlineStepper`` stepped with ``step()`` over the scene, the model node's path, no record).

    Two figures, because neither alone is honest: tracemalloc's peak counts every allocation
    made through Python's allocators during the call (numpy arrays included) and nothing else;
    max RSS counts the whole process (interpreter, numpy, scipy, numba), of which the figure
    before the call is reported as the baseline. A warm-up call on a 1 ms run first loads
    compiled kernels so their cost is in the baseline, not in the solver's figure.
    """
    spec = json.dumps({"scene": scene_fields, "solver": solver, "options": options, "warm": warm})
    try:
        proc = subprocess.run([sys.executable, "-c", _MEMORY_SCRIPT, spec], capture_output=True,
                              text=True, timeout=timeout_s, check=False, env=os.environ.copy())
    except subprocess.TimeoutExpired:
        return {"status": "timeout", "message": f"timed out after {timeout_s:g} s"}
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
        return {"status": "error", "message": tail[0]}
    out: PeakMemory = json.loads(proc.stdout.strip().splitlines()[-1])
    out["status"] = "ok"
    return out


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> Machine:
    """The facts a reader needs to weigh the timings."""
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        load = os.getloadavg()
    except OSError:
        load = (float("nan"),) * 3
    mem_total = None
    try:
        with open("/proc/meminfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("MemTotal"):
                    mem_total = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    return {
        "cpu_model": _cpu_model(),
        "cores_usable": affinity,
        "cores_total": os.cpu_count(),
        "memory_bytes": mem_total,
        "load_average_at_start": list(load),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "versions": {name: _version(name) for name in ("numpy", "scipy", "numba", "matplotlib", "mujoco")},
        "thread_env": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                                       "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")},
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
