"""fingertip-sim: run one scene with one solver and write JSON, CSV time series and plots.

    fingertip-sim SCENE.yaml|paper --solver event --out DIR

Everything goes to a temporary directory beside DIR first and is renamed into place at the end,
so a failed run (bad scene, solver error) exits non-zero and leaves nothing partial behind.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from fingertip_model import simulate
from fingertip_model.jsonsafe import json_safe
from fingertip_model.result import Result
from fingertip_model.scene import SceneError, load_scene
from fingertip_model.solvers import solver_options

__all__ = ["ProgressBar", "main"]


class ProgressBar:
    """A minimal progress bar on stderr that stays silent for runs shorter than `delay` seconds."""

    def __init__(self, label: str, stream: TextIO | None = None, delay: float = 1.0, width: int = 30) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.delay = delay
        self.width = width
        self._start = time.monotonic()
        self._shown = False

    def __call__(self, fraction: float) -> None:
        elapsed = time.monotonic() - self._start
        if elapsed < self.delay and not self._shown:
            return
        self._shown = True
        fraction = min(max(fraction, 0.0), 1.0)
        filled = round(self.width * fraction)
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {100 * fraction:5.1f}% {elapsed:6.1f} s")
        self.stream.flush()

    def close(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()


def _write_csv(result: Result, path: Path) -> None:
    ks = [int(k) for k in result.chain.index]
    header = ["time_s", "base_position_m", "base_velocity_m_s", "total_friction_N", "friction_moment_Nm",
              "centre_shear_N", "centre_normal_N", "energy_work_J", "energy_elastic_J", "energy_kinetic_J",
              "energy_friction_J", "energy_damping_J", "energy_residual_J"]
    for name in ("position_m", "velocity_m_s", "friction_N", "stuck"):
        header += [f"{name}[{k}]" for k in ks]
    e = result.energy
    columns = [result.time, result.base_position, result.base_velocity, result.total_friction,
               result.friction_moment, result.centre_shear, result.centre_normal, e.work, e.elastic,
               e.kinetic, e.friction_dissipation, e.damping_dissipation, e.residual]
    table = np.column_stack([*columns, result.position, result.velocity, result.friction,
                             result.stuck.astype(np.float64)])
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for row in table:
            writer.writerow([f"{v:.12g}" for v in row])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fingertip-sim", description=__doc__.splitlines()[0])
    parser.add_argument("scene", help="a scene YAML file or a shipped scene name (e.g. 'paper')")
    parser.add_argument("--solver", default="event", help="registered solver (default: event)")
    parser.add_argument("--out", type=Path, required=True, help="output directory (must not exist)")
    parser.add_argument("--output-step", type=float, default=1e-3,
                        help="time step of the CSV series for the exact solvers [s] (default 1e-3)")
    parser.add_argument("--dt", type=float, default=None, help="step of a fixed-step solver [s]")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    args = parser.parse_args(argv)
    out: Path = args.out
    if out.exists():
        print(f"fingertip-sim: --out {str(out)!r} exists; allowed: a path that does not exist yet",
              file=sys.stderr)
        return 2
    try:
        scene = load_scene(args.scene)
    except SceneError as exc:
        print(f"fingertip-sim: invalid scene: {exc}", file=sys.stderr)
        return 2
    try:
        accepted = solver_options(args.solver)
    except ValueError as exc:
        print(f"fingertip-sim: {exc}", file=sys.stderr)
        return 2
    # What the solver accepts decides which of the flags reach it; --dt always does, so that a
    # solver without a step says so.
    options: dict[str, Any] = {}
    if "output_step" in accepted:
        options["output_step"] = args.output_step
    if args.dt is not None:
        options["dt"] = args.dt
    bar = ProgressBar(f"{scene.name} ({args.solver})")
    if "progress" in accepted:
        options["progress"] = bar
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        start = time.perf_counter()
        try:
            result = simulate(scene, solver=args.solver, **options)
        finally:
            bar.close()
        wall = time.perf_counter() - start
        summary = result.summary()
        summary["scene"] = scene.to_mapping()
        summary["wall_seconds"] = wall
        (tmp / "result.json").write_text(json.dumps(json_safe(summary), indent=1, allow_nan=False),
                                         encoding="utf-8")
        _write_csv(result, tmp / "timeseries.csv")
        if not args.no_plots:
            from fingertip_model.plots import result_figures  # noqa: PLC0415 - matplotlib is slow to import

            result_figures(result, [], tmp)
        tmp.rename(out)
    except (ValueError, RuntimeError) as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        print(f"fingertip-sim: {exc}", file=sys.stderr)
        return 1
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    t_a = summary["gross_slip_time"]
    print(f"{scene.name}: solver {args.solver}, t_A = {t_a if t_a is not None else 'none'} s, "
          f"slip order {summary['slip_order']}, energy residual "
          f"{summary['energy']['relative_residual']:.2e} of the work; wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
