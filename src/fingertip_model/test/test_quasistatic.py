"""The massless (quasi-static) limit."""

import numpy as np
import pytest
from fingertip_model.chain import Chain
from fingertip_model.scene import load_scene

from fingertip_model import simulate


def test_quasistatic_single_end_breaks_when_the_bending_force_reaches_the_limit() -> None:
    scene = load_scene("paper").replace(depth=4e-5, duration=1.0)
    chain = Chain.from_scene(scene)
    result = simulate(scene, solver="quasistatic")
    t_break = chain.mu_s * chain.normal_force[0] / (chain.bending_stiffness[0] * scene.velocity)
    assert result.first_slip_time[0] == pytest.approx(t_break, rel=1e-12)
    after = result.sample(np.array([0.9]))
    # Massless and slipping: k_b (s - X) = mu_k F_n exactly.
    shear = chain.bending_stiffness[0] * (after.base_position[0] - after.position[0, 0])
    assert shear == pytest.approx(chain.mu_k * chain.normal_force[0], rel=1e-12)


def test_quasistatic_is_the_slow_limit_of_the_dynamic_solution() -> None:
    scene = load_scene("paper")
    qs = simulate(scene, solver="quasistatic")
    ev = simulate(scene, solver="event")
    np.testing.assert_allclose(qs.first_slip_time, ev.first_slip_time, atol=2e-3)
    assert qs.energy.relative_residual < 1e-12
    assert np.all(qs.energy.kinetic == 0.0)
    # Slower drag: inertia matters less, the two agree better.
    slow = scene.replace(velocity=scene.velocity / 10, duration=scene.duration * 10)
    d_slow = np.nanmax(np.abs(simulate(slow, solver="quasistatic").first_slip_time
                              - simulate(slow, solver="event").first_slip_time)) / 10
    assert d_slow < np.nanmax(np.abs(qs.first_slip_time - ev.first_slip_time))


def test_quasistatic_gross_slip_scales_with_mu() -> None:
    scene = load_scene("paper").replace(duration=8.0)
    a = simulate(scene.replace(mu=0.1), solver="quasistatic").gross_slip_time
    b = simulate(scene.replace(mu=0.2), solver="quasistatic").gross_slip_time
    assert b == pytest.approx(2 * a, rel=1e-12)


def test_static_above_kinetic_jumps_and_balances_energy() -> None:
    result = simulate(load_scene("paper").replace(mu_s=0.15), solver="quasistatic")
    assert result.stats["events_jump"] > 0
    assert result.stats["jump_dissipation"] > 0
    assert result.energy.relative_residual < 1e-12
