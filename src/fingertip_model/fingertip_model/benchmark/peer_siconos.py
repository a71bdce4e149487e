"""Peer: Siconos (Moreau-Jean time stepping with a relay law per end), in a subprocess.

Debian packages Siconos for the system Python only, so the run happens in
``/usr/bin/python3`` via :mod:`siconos_worker` (standalone) and its results come back through
an .npz file. The CPU time reported is the worker's own stepping loop (``time.process_time``
around it), which leaves out that interpreter's start-up and imports.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import TypedDict

import numpy as np

from fingertip_model.chain import Chain
from fingertip_model.energy import energy_from_samples
from fingertip_model.result import Result, gross_slip_time
from fingertip_model.scene import Scene
from fingertip_model.solvers.naive import stability_limit

__all__ = ["SYSTEM_PYTHON", "siconos_status", "solve_siconos"]

SYSTEM_PYTHON = "/usr/bin/python3"
_WORKER = Path(__file__).with_name("siconos_worker.py")


class _Job(TypedDict):
    """What the worker reads (``siconos_worker.main``): the chain, the drive and the step."""

    mass: list[float]
    stiffness: list[list[float]]
    damping: list[list[float]]
    bending_stiffness: list[float]
    bending_damping: list[float]
    limit: list[float]
    velocity: float
    dt: float
    theta: float
    duration: float
    max_samples: int


def _system_python() -> str | None:
    for candidate in (SYSTEM_PYTHON, "/usr/bin/python3.11"):
        if Path(candidate).is_file():
            return candidate
    return shutil.which("python3")


def siconos_status() -> tuple[bool, str]:
    """(usable, version or the reason it is not) for the system Python's siconos."""
    python = _system_python()
    if python is None:
        return False, "no system Python found (/usr/bin/python3)"
    proc = subprocess.run(
        [python, "-c", "import siconos.kernel, numpy; import importlib.metadata as m\n"
         "try:\n print(m.version('siconos'))\nexcept Exception:\n print('unknown')"],
        capture_output=True, text=True, timeout=60, check=False)
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines()
        return False, f"{python}: {lines[-1] if lines else 'import siconos failed'}"
    version = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else "unknown"
    deb = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "python3-siconos"],
                         capture_output=True, text=True, check=False) if shutil.which("dpkg-query") else None
    if deb is not None and deb.returncode == 0 and deb.stdout.strip():
        version = f"python3-siconos {deb.stdout.strip()}"
    return True, version


def solve_siconos(scene: Scene, *, dt: float, theta: float = 0.5, timeout_s: float = 300.0,
                  max_samples: int = 20_000) -> tuple[Result, float]:
    """(result, CPU seconds of the stepping loop) of the scene's chain in Siconos."""
    if scene.mu_s != scene.mu_k:
        raise ValueError(f"siconos peer: mu_s = {scene.mu_s!r} != mu_k = {scene.mu_k!r}; "
                         "the relay law has one bound")
    if scene.trajectory_times:
        raise ValueError("siconos peer: only the ramp base motion s = v t is mapped")
    python = _system_python()
    if python is None:
        raise RuntimeError("siconos peer: no system Python (/usr/bin/python3)")
    chain = Chain.from_scene(scene)
    job: _Job = {
        "mass": chain.mass.tolist(), "stiffness": chain.stiffness_matrix().tolist(),
        "damping": chain.damping_matrix().tolist(),
        "bending_stiffness": chain.bending_stiffness.tolist(),
        "bending_damping": chain.bending_damping.tolist(),
        "limit": (chain.mu_k * chain.normal_force).tolist(),
        "velocity": scene.velocity, "dt": dt, "theta": theta, "duration": scene.duration,
        "max_samples": max_samples,
    }
    with tempfile.TemporaryDirectory(prefix="fingertip-siconos-") as tmp:
        job_path = Path(tmp) / "job.json"
        out_path = Path(tmp) / "out.npz"
        job_path.write_text(json.dumps(job), encoding="utf-8")
        proc = subprocess.run([python, str(_WORKER), str(job_path), str(out_path)],
                              capture_output=True, text=True, timeout=timeout_s, check=False)
        if proc.returncode != 0:
            lines = proc.stderr.strip().splitlines()
            raise RuntimeError(f"siconos worker failed: {lines[-1] if lines else proc.returncode}")
        with np.load(out_path) as npz:
            data = {k: np.array(npz[k]) for k in npz.files}
    time = data["time"]
    base = scene.velocity * time
    base_v = np.full(time.shape, scene.velocity)
    energy = energy_from_samples(chain, time, base, base_v, data["position"], data["velocity"],
                                 data["friction"])
    first = data["first_slip_time"]
    result = Result(solver="siconos", chain=chain, time=time, base_position=base, base_velocity=base_v,
                    position=data["position"], velocity=data["velocity"], friction=data["friction"],
                    stuck=data["stuck"].astype(bool), first_slip_time=first,
                    gross_slip_time=gross_slip_time(first), energy=energy,
                    stats={"dt": dt, "theta": theta, "steps": int(data["steps"]),
                           "stability_limit": stability_limit(chain),
                           "record_every": int(data["stride"])})
    return result, float(data["cpu_s"])
