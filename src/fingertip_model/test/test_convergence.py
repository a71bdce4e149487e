"""Solvers 2 (stepper) and 4 (solve_ivp) converge to the event-driven reference (solver 1)."""

import itertools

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
    # theta = 1/2 carries the undamped vibrations without numerical damping.
    errs = [_errors(simulate(scene, solver="stepper", dt=dt, theta=0.5), ref, grid)
            for dt in (1e-3, 1e-4, 1e-5)]
    for coarse, fine in itertools.pairwise(errs):
        assert fine[0] < 0.5 * coarse[0]
        assert fine[2] < 0.5 * coarse[2]
    first, t_a, fric = errs[-1]
    assert first < 2e-4 and t_a < 1e-4 and fric < 1e-4
    # theta = 1 (the online default) damps them numerically: close, converging slowly.
    first, t_a, fric = _errors(simulate(scene, solver="stepper", dt=1e-5), ref, grid)
    assert first < 5e-4 and t_a < 5e-4 and fric < 5e-4


def test_solve_ivp_converges_to_the_event_solver_as_rtol_shrinks() -> None:
    scene = load_scene("paper").replace(depth=0.5e-3, mu=0.05, damping_ratio=0.1, duration=1.0)
    ref = simulate(scene, solver="event")
    grid = np.linspace(0.0, 1.0, 101)
    coarse = _errors(simulate(scene, solver="radau", rtol=1e-5, record_dt=1e-3), ref, grid)
    fine = _errors(simulate(scene, solver="radau", rtol=1e-10, record_dt=1e-3), ref, grid)
    assert fine[0] < 1e-6 and fine[1] < 1e-6
    assert fine[0] <= coarse[0] and fine[2] < 1e-4


def test_default_stepper_converges_at_first_order_where_vibrations_are_damped() -> None:
    # Backward Euler (theta = 1, the online default) adds numerical damping ~ omega dt; once the
    # physics damps the vibrations itself, that difference vanishes with dt and theta = 1 converges.
    scene = load_scene("paper").replace(damping_ratio=0.3, duration=2.5)
    ref = simulate(scene, solver="event")
    # t = 0 is left off the grid: the stepper's friction is a step's mean impulse, undefined before
    # the first step, while the event solver reports the dashpot force c_b v that the jump of the
    # base velocity puts on the stuck ends at t = 0+.
    grid = np.linspace(0.0, scene.duration, 251)[1:]
    errs = [_errors(simulate(scene, solver="stepper", dt=dt), ref, grid) for dt in (1e-3, 1e-4, 1e-5)]
    for coarse, fine in itertools.pairwise(errs):
        assert fine[0] < coarse[0] and fine[2] < coarse[2]
    # First order once asymptotic (dt <= 1e-4 here): ten times smaller step, ~ten times smaller error.
    assert errs[2][0] < 0.3 * errs[1][0] and errs[2][2] < 0.3 * errs[1][2]
    assert errs[-1][0] < 5e-5 and errs[-1][1] < 1e-5 and errs[-1][2] < 5e-6
