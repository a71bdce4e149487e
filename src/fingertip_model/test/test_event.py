"""The event-driven reference solver: closed forms, Coulomb consistency, energy, symmetry."""

import math

import numpy as np
import pytest
from fingertip_model.chain import Chain
from fingertip_model.scene import Scene, load_scene
from fingertip_model.solvers.event import EventSolver
from fingertip_model.solvers.event import sweep as event_sweep
from scipy.optimize import brentq

from fingertip_model import simulate


def _single(**kw: float) -> Scene:
    # depth 0.04 mm on r = 10 mm: a < l0, so only the centre cantilever touches.
    base = {"radius": 0.010, "depth": 4e-5, "mu_s": 0.5, "mu_k": 0.5, "duration": 0.6}
    base.update(kw)
    return Scene(**base)  # type: ignore[arg-type]


def test_single_end_matches_the_closed_form() -> None:
    scene = _single()
    chain = Chain.from_scene(scene)
    assert chain.n == 1
    kb, m, fn, v = chain.bending_stiffness[0], chain.mass[0], chain.normal_force[0], scene.velocity
    t_break = 0.5 * fn / (kb * v)
    result = simulate(scene)
    assert result.first_slip_time[0] == pytest.approx(t_break, abs=1e-9)
    omega = math.sqrt(kb / m)
    times = np.linspace(t_break, 0.6, 57)
    exact = v * (times - t_break) - v / omega * np.sin(omega * (times - t_break))
    got = result.sample(times).position[:, 0]
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-12 * v)
    before = result.sample(np.linspace(0, t_break * 0.999, 11))
    assert np.all(before.stuck) and np.all(before.position == 0.0)


def test_stick_slip_with_static_above_kinetic_restick_time() -> None:
    scene = _single(mu_s=0.6, mu_k=0.4)
    chain = Chain.from_scene(scene)
    kb, m, fn, v = chain.bending_stiffness[0], chain.mass[0], chain.normal_force[0], scene.velocity
    omega = math.sqrt(kb / m)
    gap = (0.6 - 0.4) * fn / kb

    def velocity(tau: float) -> float:
        return v + gap * omega * math.sin(omega * tau) - v * math.cos(omega * tau)

    tau_stick = brentq(velocity, 1e-6, 2 * math.pi / omega * 0.999)
    solver = EventSolver(chain, scene.base_motion(), scene.duration)
    solver.run()
    t_break = 0.6 * fn / (kb * v)
    starts = [s.t0 for s in solver.segments]
    assert starts[1] == pytest.approx(t_break, abs=1e-9)
    assert starts[2] == pytest.approx(t_break + tau_stick, abs=1e-9)
    assert solver.stats.events["stick"] >= 1


@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_energy_balance_closes_to_1e9_of_the_work(zeta: float) -> None:
    result = simulate(load_scene("paper").replace(damping_ratio=zeta))
    assert result.energy.work[-1] > 0
    assert result.energy.relative_residual < 1e-9
    if zeta > 0:
        assert result.energy.damping_dissipation[-1] > 0
    else:
        assert result.energy.damping_dissipation[-1] == 0


def test_coulomb_law_holds_everywhere_on_a_dense_grid() -> None:
    scene = load_scene("paper")
    result = simulate(scene)
    dense = result.sample(np.linspace(0, scene.duration, 200001))
    limit = dense.chain.mu_s * dense.chain.normal_force
    stuck = dense.stuck
    assert np.all(np.abs(dense.friction[stuck]) <= (limit * (1 + 1e-9) + 1e-15)[np.nonzero(stuck)[1]])
    assert np.all(dense.velocity[stuck] == 0.0)
    # A slipping end moves along its friction force; it never slides backwards against it.
    moving = ~stuck & (dense.friction != 0.0)
    assert np.all(dense.velocity[moving] * np.sign(dense.friction[moving]) >= -1e-12)


def test_symmetric_scene_stays_symmetric() -> None:
    result = simulate(load_scene("paper").replace(damping_ratio=0.02))
    t = result.first_slip_time
    np.testing.assert_allclose(t, t[::-1], atol=1e-9)
    np.testing.assert_allclose(result.position, result.position[:, ::-1], atol=1e-12)


def test_events_are_located_where_the_constraint_is_reached() -> None:
    scene = load_scene("paper")
    result = simulate(scene)
    chain = result.chain
    for i in range(1, chain.n - 1):
        t = result.first_slip_time[i]
        at = result.sample(np.array([t - 1e-12]))
        assert abs(at.friction[0, i]) == pytest.approx(chain.mu_s * chain.normal_force[i], rel=1e-6)


def test_sample_is_exact_against_the_run_grid() -> None:
    result = simulate(load_scene("paper"), output_step=1e-2)
    again = result.sample(result.time)
    np.testing.assert_array_equal(again.position, result.position)
    np.testing.assert_array_equal(again.stuck, result.stuck)


def test_frictionless_edge_ends_slip_at_once_and_total_friction_flat_after_gross_slip() -> None:
    result = simulate(load_scene("paper"))
    assert result.first_slip_time[0] == 0.0 and result.first_slip_time[-1] == 0.0
    after = result.time > result.gross_slip_time + 1e-3
    total = result.chain.mu_k * result.chain.normal_force.sum()
    np.testing.assert_allclose(result.total_friction[after], total, rtol=1e-12)


def test_unknown_option_is_refused() -> None:
    want = r"^event solver: unknown option 'bogus' = 1; allowed: output_step, progress$"
    with pytest.raises(ValueError, match=want):
        simulate(_single(), solver="event", bogus=1)
    with pytest.raises(ValueError, match=r"^solver: got 'no_such_solver'; allowed: \["):
        simulate(_single(), solver="no_such_solver")


def test_recorded_trajectory_with_reversal_keeps_coulomb_and_energy() -> None:
    scene = load_scene("paper").replace(trajectory_times=(0.0, 1.0, 2.5, 3.0),
                                        trajectory_positions=(0.0, 0.004, -0.001, -0.001))
    result = simulate(scene, output_step=1e-4)
    assert result.stats["events_knot"] == 2
    assert result.energy.relative_residual < 1e-9
    limit = result.chain.mu_s * result.chain.normal_force
    assert np.all(np.abs(result.friction) <= limit * (1 + 1e-9) + 1e-15)
    # After the reversal friction changes sign: the drag now pulls towards -x.
    assert result.total_friction[-1] < 0.0 < result.total_friction[len(result.time) // 3]


def test_the_sweeps_skip_bound_never_skips_a_sample_below_tolerance() -> None:
    # The sweep leaves a constraint unsampled until safe_times says it could reach zero; that
    # must be a true lower bound of g = a0 + a1 tau + Re(z exp(lam tau)), or an event is missed.
    rng = np.random.default_rng(7)
    for _ in range(200):
        m = int(rng.integers(1, 7))
        lam = rng.normal(0, 1, m) * rng.choice([0.0, 0.3]) - 1j * rng.uniform(1, 50, m)
        lam.real = -np.abs(lam.real)
        z = (rng.normal(0, 1, (5, m)) + 1j * rng.normal(0, 1, (5, m))) * rng.uniform(0.01, 1.0)
        a0 = rng.uniform(-0.5, 5.0, 5)
        a1 = rng.uniform(-3.0, 1.0, 5)
        tol = np.full(5, 1e-12)
        horizon = 4.0
        safe = event_sweep.safe_times(a0, a1, z, lam, tol, horizon)
        tau = np.linspace(0.0, horizon, 4001)
        g = a0[None, :] + np.multiply.outer(tau, a1) + np.real(np.exp(np.multiply.outer(tau, lam)) @ z.T)
        before = tau[:, None] < safe[None, :]
        assert np.all(g[before] > tol[0])


def test_the_skip_bound_changes_what_is_sampled_not_what_is_found(
        monkeypatch: pytest.MonkeyPatch) -> None:
    scene = load_scene("paper").replace(duration=1.3)
    chain = Chain.from_scene(scene)

    def run() -> EventSolver:
        solver = EventSolver(chain, scene.base_motion(), scene.duration)
        solver.run()
        return solver

    fast = run()
    monkeypatch.setattr(EventSolver, "_skip_bound", False)
    dense = run()
    assert fast.stats.samples < dense.stats.samples
    assert fast.stats.segments == dense.stats.segments
    np.testing.assert_allclose(fast.first_slip, dense.first_slip, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.event_times(), dense.event_times(), rtol=0, atol=1e-12)
