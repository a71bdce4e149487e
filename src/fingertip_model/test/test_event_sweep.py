"""The event solver's compiled sweep and the modal pieces it stands on."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fingertip_model.chain import Chain
from fingertip_model.scene import load_scene
from fingertip_model.solvers.event import EventSolver
from fingertip_model.solvers.event import sweep as event_sweep
from fingertip_model.solvers.event.modes import conjugate_half

_TIME_TOL = 1e-13


def _sweep(fn: object, a0: np.ndarray, a1: np.ndarray, z: np.ndarray, lam: np.ndarray,  # noqa: PLR0917
           tol: np.ndarray, step: float, horizon: float, skip: bool = True
           ) -> tuple[float, np.ndarray, np.ndarray]:
    lo, hi = event_sweep.grid_tables(lam, step)
    at_zero = np.zeros(len(a0), dtype=np.bool_)
    counts = np.zeros(2, dtype=np.int64)
    tau = fn(a0, a1, np.ascontiguousarray(z, dtype=np.complex128), lam.astype(np.complex128), tol,  # type: ignore[operator]
             step, horizon, lo, hi, 64, 1024, _TIME_TOL, skip, at_zero, counts)
    return float(tau), at_zero, counts


def test_the_sweep_finds_the_first_crossing_of_a_cosine() -> None:
    # g = a + b cos(omega tau) first reaches zero at arccos(-a / b) / omega.
    omega, a, b = 40.0, 0.3, 1.0
    tau, at_zero, counts = _sweep(event_sweep.kernel(), np.array([a]), np.array([0.0]),
                                  np.array([[b]]), np.array([1j * omega]), np.array([1e-12]),
                                  2 * math.pi / (16 * omega), 1.0)
    assert tau == pytest.approx(math.acos(-a / b) / omega, abs=2e-13)
    assert at_zero.tolist() == [True]
    assert counts[0] > 0


def test_a_dip_between_two_samples_is_found_and_one_above_tolerance_is_not() -> None:
    # The minimum of a + b cos(omega tau) is a - b: 1e-9 b below zero, the crossing lasts about
    # 1e-4 of a period, far less than the sampling step, so only the dip bounds can find it.
    omega, b = 40.0, 1.0
    step = 2 * math.pi / (16 * omega)
    for a, expect in ((b * (1 - 1e-9), math.acos(-(1 - 1e-9)) / omega), (b * (1 + 1e-6), None)):
        tau, _at_zero, _counts = _sweep(event_sweep.kernel(), np.array([a]), np.array([0.0]),
                                        np.array([[b]]), np.array([1j * omega]), np.array([1e-12]),
                                        step, 1.0)
        if expect is None:
            assert tau == -1.0
        else:
            assert tau == pytest.approx(expect, abs=1e-9)
            assert step * math.floor(tau / step) < tau < step * math.ceil(tau / step)


def test_the_compiled_sweep_is_the_python_one() -> None:
    rng = np.random.default_rng(11)
    found = 0
    for _ in range(60):
        m, rows = int(rng.integers(1, 6)), int(rng.integers(1, 8))
        lam = -np.abs(rng.normal(0, 0.5, m)) * rng.choice([0.0, 1.0]) + 1j * rng.uniform(5, 60, m)
        z = (rng.normal(0, 1, (rows, m)) + 1j * rng.normal(0, 1, (rows, m))) * 0.3
        a0 = rng.uniform(0.0, 2.0, rows)
        a1 = rng.uniform(-1.0, 0.5, rows)
        tol = np.full(rows, 1e-12)
        step = 2 * math.pi / (16 * float(np.max(np.abs(lam))))
        compiled = _sweep(event_sweep.kernel(), a0, a1, z, lam, tol, step, 2.0)
        plain = _sweep(event_sweep.first_event, a0, a1, z, lam, tol, step, 2.0)
        assert compiled[0] == pytest.approx(plain[0], abs=1e-15)
        np.testing.assert_array_equal(compiled[1], plain[1])
        np.testing.assert_array_equal(compiled[2], plain[2])
        found += compiled[0] >= 0.0
    assert 10 < found < 60  # both outcomes were exercised


def test_the_sweep_samples_only_rows_that_can_reach_zero() -> None:
    # Row 0 stays far above zero (bound never fails), row 1 crosses: turning the bound off
    # samples more and finds the same root.
    omega = 30.0
    a0 = np.array([5.0, 0.5])
    z = np.array([[1.0], [1.0]], dtype=np.complex128)
    args = (a0, np.array([0.0, 0.0]), z, np.array([1j * omega]), np.full(2, 1e-12),
            2 * math.pi / (16 * omega), 3.0)
    with_bound = _sweep(event_sweep.kernel(), *args)
    without = _sweep(event_sweep.kernel(), *args, skip=False)
    assert with_bound[0] == without[0] == pytest.approx(math.acos(-0.5) / omega, abs=2e-13)
    assert event_sweep.safe_times(*args[:5], args[6])[0] == math.inf


@pytest.mark.parametrize("damping_ratio", [0.0, 0.05])
def test_the_modal_form_of_each_free_set_reproduces_its_system(damping_ratio: float) -> None:
    # Undamped the modes come from the symmetric problem, damped from the general one: either
    # way Vm Lambda Vm^-1 must be the free set's first-order matrix.
    scene = load_scene("paper").replace(damping_ratio=damping_ratio)
    solver = EventSolver(Chain.from_scene(scene), scene.base_motion(), scene.duration)
    n = solver.chain.n
    for mask in (1 << n) - 1, 0b1010110101011, 0b11, 1 << 6:
        mode = solver.modes.mode(mask)
        spec = solver.modes.spectral(mode)
        assert (mode.sym is not None) == (damping_ratio == 0.0)
        np.testing.assert_allclose(spec.vinv @ spec.vec, np.eye(len(spec.lam)), atol=1e-10)
        rebuilt = (spec.vec * spec.lam[None, :]) @ spec.vinv
        scale = np.max(np.abs(mode.a_mat))
        np.testing.assert_allclose(rebuilt.real, mode.a_mat, atol=1e-10 * scale)
        assert np.max(np.abs(rebuilt.imag)) < 1e-10 * scale
        half, weight = conjugate_half(spec.lam)
        assert float(np.sum(weight)) == len(spec.lam)
        assert np.all(spec.lam[half].imag >= 0.0)


def test_every_free_sets_frequency_is_under_the_whole_chains() -> None:
    # The tie decisions use the whole chain's frequency as a bound for any free set's
    # (Cauchy interlacing); a free set above it would decide a tie on a wrong tolerance.
    scene = load_scene("paper")
    solver = EventSolver(Chain.from_scene(scene), scene.base_motion(), scene.duration)
    rng = np.random.default_rng(3)
    n = solver.chain.n
    for mask in [int(rng.integers(1, 1 << n)) for _ in range(40)] + [(1 << n) - 1]:
        assert 1.0 / solver.modes.step_of(mask) <= solver.modes.omega_bound
        assert solver.modes.step_of(mask) == pytest.approx(solver.modes.mode(mask).step, rel=1e-12)


def test_the_energies_do_not_depend_on_which_grid_was_sampled_first() -> None:
    # The first sample() chains each segment's energy from the one before; a later sample on
    # another grid must read the same energies as a first sample on that grid would.
    scene = load_scene("paper").replace(duration=1.0)
    chain = Chain.from_scene(scene)
    coarse, fine = np.linspace(0.0, 1.0, 11), np.sort(np.random.default_rng(5).uniform(0.0, 1.0, 200))

    def solved() -> EventSolver:
        solver = EventSolver(chain, scene.base_motion(), scene.duration)
        solver.run()
        return solver

    first = solved()
    first.sample(coarse)
    later = first.sample(fine).energy
    direct = solved().sample(fine).energy
    scale = float(np.max(np.abs(direct.work)))
    for a, b in ((later.work, direct.work), (later.friction_dissipation, direct.friction_dissipation),
                 (later.elastic, direct.elastic), (later.kinetic, direct.kinetic)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * scale)
    assert later.relative_residual < 1e-12
