"""The Moreau-Jean online stepper: closed forms, limits, stiffness, symmetry, energy, backends."""

import dataclasses
import math

import numpy as np
import pytest
from fingertip_model.chain import Chain
from fingertip_model.scene import Scene, load_scene
from fingertip_model.stepper import OnlineStepper, numba_available
from scipy.linalg import expm

from fingertip_model import simulate


def _single(**kw: float) -> Scene:
    # depth 0.04 mm on r = 10 mm: a < l0, so only the centre cantilever touches.
    base = {"radius": 0.010, "depth": 4e-5, "mu_s": 0.5, "mu_k": 0.5, "duration": 0.6}
    base.update(kw)
    return Scene(**base)  # type: ignore[arg-type]


def _drive(stepper: OnlineStepper, scene: Scene, steps: int) -> list[np.ndarray]:
    motion = scene.base_motion()
    out = []
    for k in range(steps):
        t = (k + 1) * stepper.dt
        stepper.step(float(motion.position(t)), float(motion.velocity(t)))
        out.append(stepper.friction)
    return out


def test_single_end_sticks_then_slips_as_the_closed_form() -> None:
    scene = _single()
    chain = Chain.from_scene(scene)
    kb, m, fn, v = chain.bending_stiffness[0], chain.mass[0], chain.normal_force[0], scene.velocity
    t_break = 0.5 * fn / (kb * v)
    omega = math.sqrt(kb / m)
    errors = []
    for dt in (1e-4, 1e-5):
        r = simulate(scene, solver="stepper", dt=dt, theta=0.5)
        assert r.first_slip_time[0] == pytest.approx(t_break, abs=1.01 * dt)
        before = r.time < t_break - dt
        assert np.all(r.stuck[before]) and np.all(r.position[before] == 0.0)
        # Sticking: friction (the step's mean) carries the bending force at mid-step exactly.
        mid = r.base_position[before][1:] - 0.5 * v * dt
        np.testing.assert_allclose(r.friction[before, 0][1:], kb * mid, rtol=1e-12)
        after = r.time > t_break + 2 * dt
        tau = r.time[after] - t_break
        exact = v * tau - v / omega * np.sin(omega * tau)
        errors.append(float(np.max(np.abs(r.position[after, 0] - exact))))
        # Slipping: kinetic friction.
        assert np.allclose(r.friction[after & ~r.stuck[:, 0], 0], 0.5 * fn, rtol=1e-9)
    assert errors[1] < 0.2 * errors[0]  # converges at least first order
    assert errors[1] < 1e-3 * v * 0.6


def test_static_above_kinetic_breaks_at_mu_s_and_slides_at_mu_k() -> None:
    scene = _single(mu_s=0.6, mu_k=0.4)
    chain = Chain.from_scene(scene)
    kb, fn, v = chain.bending_stiffness[0], chain.normal_force[0], scene.velocity
    r = simulate(scene, solver="stepper", dt=1e-5)
    assert r.first_slip_time[0] == pytest.approx(0.6 * fn / (kb * v), abs=1.01e-5)
    slipping = ~r.stuck[:, 0]
    assert slipping.any() and r.stuck[:, 0].any()
    assert np.all(np.abs(r.friction[r.stuck[:, 0], 0]) <= 0.6 * fn * (1 + 1e-12))
    np.testing.assert_allclose(r.friction[slipping, 0][1:], 0.4 * fn, rtol=1e-9)


def test_frictionless_chain_matches_the_matrix_exponential() -> None:
    scene = load_scene("paper").replace(mu=0.0, damping_ratio=0.05, duration=0.05)
    chain = Chain.from_scene(scene)
    n, v = chain.n, scene.velocity
    minv = np.diag(1 / chain.mass)
    # y' = [[0, I], [-M^-1 K, -M^-1 C]] y + [0; M^-1 (k_b v t + c_b v)], augmented with (t, 1).
    a = np.zeros((2 * n + 2, 2 * n + 2))
    a[:n, n:2 * n] = np.eye(n)
    a[n:2 * n, :n] = -minv @ chain.stiffness_matrix()
    a[n:2 * n, n:2 * n] = -minv @ chain.damping_matrix()
    a[n:2 * n, 2 * n] = minv @ (chain.bending_stiffness * v)
    a[n:2 * n, 2 * n + 1] = minv @ (chain.bending_damping * v)
    a[2 * n, 2 * n + 1] = 1.0
    y0 = np.zeros(2 * n + 2)
    y0[-1] = 1.0
    t = 0.05
    exact = (expm(a * t) @ y0)[:n]
    err = []
    for dt in (1e-4, 1e-5):
        r = simulate(scene, solver="stepper", dt=dt, theta=0.5)
        assert r.time[-1] == pytest.approx(t)
        err.append(float(np.max(np.abs(r.position[-1] - exact))))
    assert err[1] < 0.02 * err[0]  # theta = 1/2 is second order between events
    assert err[1] < 1e-6 * float(np.max(np.abs(exact)))


def test_huge_friction_keeps_every_end_stuck_with_the_static_solution() -> None:
    # d_n = 1.9 mm: N = 5 and every end has a normal force (none at the zero-force edge).
    scene = load_scene("paper").replace(depth=1.9e-3, mu=1e6, duration=0.2)
    r = simulate(scene, solver="stepper", dt=1e-3)
    assert np.all(r.chain.normal_force > 0.0)
    assert np.all(r.stuck) and np.all(r.position == 0.0)
    np.testing.assert_allclose(r.friction, r.base_position[:, None] * r.chain.bending_stiffness,
                               rtol=1e-12, atol=0)


@pytest.mark.parametrize(("scale", "tol"), [(1e-6, 1e-6), (0.0, 1e-9)])
def test_massless_limit_is_the_incremental_quasi_static_problem(scale: float, tol: float) -> None:
    scene = load_scene("paper").replace(duration=2.2)
    chain = Chain.from_scene(scene)
    light = dataclasses.replace(chain, mass=chain.mass * scale,
                                bending_damping=chain.bending_damping * 0.0,
                                link_damping=chain.link_damping * 0.0)
    heavy = OnlineStepper(chain, 1e-3)
    st = OnlineStepper(light, 1e-3)
    motion = scene.base_motion()
    for k in range(2200):
        t = (k + 1) * 1e-3
        s, sd = float(motion.position(t)), float(motion.velocity(t))
        st.step(s, sd)
        heavy.step(s, sd)
        assert np.all(np.isfinite(st.position))
        # Equilibrium every step: K u = K_b s - f (no inertia left).
        assert np.allclose(chain.stiffness_matrix() @ st.position,
                           chain.bending_stiffness * s - st.friction,
                           rtol=0, atol=tol * float(np.max(np.abs(st.friction)) + 1e-30))
    # The paper scene is slow enough for the inertia to be irrelevant to the slip times.
    np.testing.assert_allclose(st.first_slip_time, heavy.first_slip_time, atol=2.5e-3)
    assert math.isfinite(st.gross_slip_time)


def test_stiffest_links_at_one_millisecond_stay_stable_without_chatter() -> None:
    # dr = 10 um, dr0 = 1 mm: k_s / k_b ~ 1e10 (links 1e8x stiffer and more).
    scene = load_scene("paper").replace(dr=1e-5, mu=0.05, duration=1.0)
    chain = Chain.from_scene(scene)
    assert chain.link_stiffness / float(np.max(chain.bending_stiffness)) > 1e8
    r = simulate(scene, solver="stepper", dt=1e-3)
    assert np.all(np.isfinite(r.position)) and np.max(np.abs(r.position)) < 2 * scene.velocity
    flips = np.sum(r.stuck[1:] != r.stuck[:-1], axis=0)
    assert np.all(flips <= 3), flips
    # Ends at the contact edge carry no normal force, so no friction to chatter.
    loaded = chain.normal_force > 0.0
    sign_flips = np.sum(np.diff(np.sign(r.friction[:, loaded]), axis=0) != 0, axis=0)
    assert np.all(sign_flips <= 3), sign_flips


@pytest.mark.parametrize("theta", [0.5, 1.0])
def test_symmetric_scene_stays_symmetric(theta: float) -> None:
    scene = load_scene("paper")
    r = simulate(scene, solver="stepper", dt=1e-4, theta=theta)
    scale = float(np.max(np.abs(r.position)))
    np.testing.assert_allclose(r.position, r.position[:, ::-1], rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(r.stuck, r.stuck[:, ::-1])
    np.testing.assert_array_equal(r.first_slip_time, r.first_slip_time[::-1])


def test_energy_balance_exact_at_theta_half_dissipative_above() -> None:
    scene = load_scene("paper").replace(damping_ratio=0.02, duration=2.5)
    half = simulate(scene, solver="stepper", dt=1e-4, theta=0.5)
    assert half.energy.relative_residual < 1e-10
    res = []
    for dt in (1e-3, 1e-4):
        r = simulate(scene, solver="stepper", dt=dt, theta=1.0)
        # Backward Euler's numerical dissipation: work exceeds what the model accounts for.
        assert r.energy.residual[-1] > 0.0
        res.append(r.energy.relative_residual)
    assert res[1] < 0.2 * res[0]


def test_advance_equals_step_by_step() -> None:
    scene = load_scene("paper")
    chain = Chain.from_scene(scene)
    a, b = OnlineStepper(chain, 1e-3), OnlineStepper(chain, 1e-3)
    fr = _drive(a, scene, 2500)
    t = (np.arange(2500) + 1) * 1e-3
    rec, _ = b.advance(scene.base_motion().position(t), scene.base_motion().velocity(t))
    np.testing.assert_array_equal(rec[:, 2, :], np.array(fr))
    np.testing.assert_array_equal(a.first_slip_time, b.first_slip_time)
    assert a.gross_slip_time == b.gross_slip_time and math.isfinite(a.gross_slip_time)
    assert a.time == pytest.approx(2.5) and b.time == pytest.approx(2.5)


@pytest.mark.skipif(not numba_available(), reason="numba not importable")
def test_python_and_numba_backends_agree() -> None:
    scene = load_scene("paper").replace(duration=2.1)
    fast = simulate(scene, solver="stepper", dt=1e-3, backend="numba")
    slow = simulate(scene, solver="stepper", dt=1e-3, backend="python")
    np.testing.assert_allclose(fast.position, slow.position, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(fast.stuck, slow.stuck)
    np.testing.assert_array_equal(fast.first_slip_time, slow.first_slip_time)


def test_bad_arguments_are_refused() -> None:
    chain = Chain.from_scene(load_scene("paper"))
    with pytest.raises(ValueError, match="dt"):
        OnlineStepper(chain, 0.0)
    with pytest.raises(ValueError, match="theta"):
        OnlineStepper(chain, 1e-3, theta=0.3)
    with pytest.raises(ValueError, match="backend"):
        OnlineStepper(chain, 1e-3, backend="fortran")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown"):
        simulate(load_scene("paper"), solver="stepper", dtt=1e-3)
