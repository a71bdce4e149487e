"""Calibration of the friction coefficient: mu such that gross slip happens at a target t_A.

The paper gives no mu; it says gross slip happens at t_A = 2 s. t_A(mu) is found by a root
finder on simulated runs (mu_s = mu_k = mu, the paper's single coefficient), started from the
massless limit, in which t_A is exactly proportional to mu for the ramp.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from scipy.optimize import brentq

from fingertip_model import simulate
from fingertip_model.scene import Scene, load_scene

__all__ = ["Calibration", "calibrate_mu", "main"]


@dataclass(frozen=True)
class Calibration:
    mu: float
    gross_slip_time: float
    target: float
    solver: str
    evaluations: int


def _t_a(scene: Scene, mu: float, solver: str, horizon: float) -> float:
    run = scene.replace(mu_s=mu, mu_k=mu, duration=horizon)
    t = simulate(run, solver=solver, output_step=horizon).gross_slip_time
    return t if math.isfinite(t) else math.inf


def calibrate_mu(scene: Scene, target: float = 2.0, *, solver: str = "event",
                 xtol: float = 1e-12) -> Calibration:
    """mu with t_A(mu) = target for this scene's geometry and base motion (ramp)."""
    if not target > 0.0:
        raise ValueError(f"target: got {target!r}; allowed: > 0 s")
    horizon = 1.5 * target
    evaluations = 0

    def f(mu: float) -> float:
        nonlocal evaluations
        evaluations += 1
        return min(_t_a(scene, mu, solver, horizon), horizon) - target

    # The massless limit scales exactly with mu: one run gives the starting guess.
    probe = 0.1
    t_probe = _t_a(scene, probe, "quasistatic", 100.0 * target)
    if not math.isfinite(t_probe):
        raise ValueError("calibration: no gross slip in the massless limit; the scene cannot reach t_A")
    guess = probe * target / t_probe
    lo, hi = 0.9 * guess, 1.1 * guess
    while f(lo) > 0.0:
        lo *= 0.8
    while f(hi) < 0.0:
        hi *= 1.25
    mu = float(brentq(f, lo, hi, xtol=xtol, rtol=1e-14))
    t_final = _t_a(scene, mu, solver, horizon)
    return Calibration(mu=mu, gross_slip_time=t_final, target=target, solver=solver,
                       evaluations=evaluations + 1)


def _write_mu(path: Path, mu: float) -> None:
    text = path.read_text(encoding="utf-8")
    for key in ("mu_s", "mu_k"):
        text, count = re.subn(rf"^{key}:.*$", f"{key}: {mu!r}", text, flags=re.MULTILINE)
        if count != 1:
            raise ValueError(f"{path}: expected one '{key}:' line, found {count}")
    path.write_text(text, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Calibrate mu so that t_A hits a target.")
    parser.add_argument("scene", nargs="?", default="paper")
    parser.add_argument("--target", type=float, default=2.0, help="t_A [s] (default 2)")
    parser.add_argument("--solver", default="event")
    parser.add_argument("--write", action="store_true",
                        help="write mu into the shipped scenes/paper.yaml (scene 'paper' only)")
    args = parser.parse_args(argv)
    cal = calibrate_mu(load_scene(args.scene), args.target, solver=args.solver)
    print(f"mu = {cal.mu!r}  t_A = {cal.gross_slip_time!r} s  (target {cal.target} s, solver "
          f"{cal.solver}, {cal.evaluations} runs)")
    if args.write:
        if args.scene != "paper":
            parser.error("--write only updates the shipped paper scene")
        _write_mu(Path(str(resources.files("fingertip_model") / "scenes" / "paper.yaml")), cal.mu)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
