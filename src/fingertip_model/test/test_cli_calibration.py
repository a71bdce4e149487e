"""The command-line tool and the mu calibration."""

import json
from pathlib import Path

import pytest
from fingertip_model.calibration import calibrate_mu
from fingertip_model.cli import ProgressBar, main
from fingertip_model.scene import load_scene

from fingertip_model import simulate


def test_cli_writes_json_csv_and_plots(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["paper", "--solver", "quasistatic", "--out", str(out)]) == 0
    data = json.loads((out / "result.json").read_text())
    assert data["gross_slip_time"] == pytest.approx(2.0, abs=1e-3)
    assert data["energy"]["relative_residual"] < 1e-9
    assert len(data["first_slip_time"]) == 13
    header = (out / "timeseries.csv").read_text().splitlines()[0]
    assert "centre_shear_N" in header and "friction_N[0]" in header
    assert (out / "fig4_total_friction.png").stat().st_size > 1000


def test_cli_bad_scene_exits_non_zero_and_writes_nothing(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("radius: 10 mm\ndepth: 20 mm\n")
    out = tmp_path / "run"
    assert main([str(bad), "--out", str(out)]) != 0
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [bad]
    err = capsys.readouterr().err
    assert "'depth'" in err and "0.02" in err and "radius" in err


def test_cli_unknown_solver_fails_cleanly(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["paper", "--solver", "nope", "--out", str(out), "--no-plots"]) != 0
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_progress_bar_is_silent_for_short_runs_and_shows_for_long(tmp_path: Path) -> None:
    path = tmp_path / "bar.txt"
    with path.open("w") as fh:
        quiet = ProgressBar("x", stream=fh, delay=60.0)
        quiet(0.5)
        quiet.close()
        loud = ProgressBar("y", stream=fh, delay=0.0)
        loud(0.5)
        loud.close()
    text = path.read_text()
    assert "x [" not in text and "y [" in text and "50.0%" in text


def test_calibration_hits_the_target_with_the_massless_solver() -> None:
    scene = load_scene("paper")
    cal = calibrate_mu(scene, 1.5, solver="quasistatic")
    assert cal.gross_slip_time == pytest.approx(1.5, abs=1e-9)
    assert simulate(scene.replace(mu=cal.mu), solver="quasistatic").gross_slip_time == pytest.approx(1.5)


def test_shipped_paper_mu_gives_gross_slip_at_two_seconds() -> None:
    result = simulate(load_scene("paper"), solver="event", output_step=0.5)
    assert result.gross_slip_time == pytest.approx(2.0, abs=1e-9)
