"""The refinement study measures each run's distance to the converged reference."""

import math
from pathlib import Path

import pytest
from fingertip_model.plots import refinement_study
from fingertip_model.scene import load_scene

from fingertip_model import simulate


@pytest.mark.slow
def test_refinement_study_shrinks_for_a_convergent_scheme_and_not_for_the_naive_one(tmp_path: Path) -> None:
    scene = load_scene("paper").replace(duration=0.6)
    reference = simulate(scene, solver="event")
    stepper = [simulate(scene, solver="stepper", dt=dt, theta=0.5) for dt in (1e-3, 1e-4, 1e-5)]
    rows = refinement_study(reference, stepper, tmp_path / "stepper.png")
    assert (tmp_path / "stepper.png").stat().st_size > 0
    assert [r["dt_s"] for r in rows] == [1e-3, 1e-4, 1e-5]
    rms = [r["rms_deviation_N"] for r in rows]
    # theta = 1/2 converges; each tenth of the step takes off well over a factor 4 here.
    assert rms[0] > 4 * rms[1] > 16 * rms[2] > 0.0
    assert all(r["max_deviation_N"] >= r["rms_deviation_N"] for r in rows)
    naive = [simulate(scene, solver="naive", dt=dt) for dt in (1e-4, 1e-5)]
    chatter = refinement_study(reference, naive, tmp_path / "naive.png")
    # The paper-style scheme does not converge: its deviation stays of the size of the signal.
    friction = float(abs(reference.total_friction).max())
    assert min(r["rms_deviation_N"] for r in chatter) > 0.05 * friction
    assert chatter[1]["rms_deviation_N"] > 0.2 * chatter[0]["rms_deviation_N"]
    assert rows[2]["rms_deviation_N"] < 1e-4 * friction
    # ... and it reports a gross slip the model does not have in this run.
    assert math.isnan(reference.gross_slip_time) and chatter[0]["gross_slip_time_s"] < 0.6
