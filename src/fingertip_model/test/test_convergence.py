"""Solvers 2 (stepper) and 4 (solve_ivp) converge to the event-driven reference (solver 1)."""

import numpy as np
import pytest
from fingertip_model.result import Result
from fingertip_model.scene import Scene, load_scene

from fingertip_model import simulate


def _errors(r: Result, ref: Result, grid: np.ndarray) -> tuple[float, float, float]:
    loaded = ref.chain.normal_force > 0.0  # edge ends slip at t = 0+ in every solver
    first = float(np.max(np.abs(r.first_slip_time[loaded] - ref.first_slip_time[loaded])))
    t_a = abs(r.gross_slip_time - ref.gross_slip_time)
    f_ref = ref.sample(grid).total_friction
    fric = float(np.max(np.abs(r.sample(grid).total_friction - f_ref)) / np.max(np.abs(f_ref)))
    return first, t_a, fric


@pytest.fixture(scope="module")
def paper() -> tuple[Scene, Result]:
    scene = load_scene("paper")
    return scene, simulate(scene, solver="event")


def test_stepper_converges_to_the_event_solver_on_the_paper_scene(paper: tuple[Scene, Result]) -> None:
    scene, ref = paper
    grid = np.linspace(0.0, scene.duration, 301)
    errs = [_errors(simulate(scene, solver="stepper", dt=dt), ref, grid) for dt in (1e-3, 1e-4, 1e-5)]
    for coarse, fine in zip(errs[:-1], errs[1:], strict=True):
        assert fine[0] < 0.3 * coarse[0] + 1e-9
        assert fine[2] < 0.3 * coarse[2]
    first, t_a, fric = errs[-1]
    assert first < 3e-4 and t_a < 3e-4 and fric < 1e-3
    np.testing.assert_array_equal(simulate(scene, solver="stepper", dt=1e-5).slip_order[-1], 0)


def test_solve_ivp_converges_to_the_event_solver_as_rtol_shrinks() -> None:
    scene = load_scene("paper").replace(depth=0.5e-3, mu=0.05, damping_ratio=0.1, duration=1.0)
    ref = simulate(scene, solver="event")
    grid = np.linspace(0.0, 1.0, 101)
    coarse = _errors(simulate(scene, solver="radau", rtol=1e-5, record_dt=1e-3), ref, grid)
    fine = _errors(simulate(scene, solver="radau", rtol=1e-10, record_dt=1e-3), ref, grid)
    assert fine[0] < 1e-6 and fine[1] < 1e-6
    assert fine[0] <= coarse[0] and fine[2] < 1e-4
