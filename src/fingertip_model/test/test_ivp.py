"""solve_ivp (Radau, BDF, LSODA) with stick/slip events."""

import dataclasses
import math

import numpy as np
import pytest
from fingertip_model.chain import Chain
from fingertip_model.scene import Scene, load_scene
from fingertip_model.solvers.ivp import solve_ivp_events

from fingertip_model import simulate


def _single(**kw: float) -> Scene:
    base = {"radius": 0.010, "depth": 4e-5, "mu_s": 0.5, "mu_k": 0.5, "duration": 0.6}
    base.update(kw)
    return Scene(**base)  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["radau", "bdf", "lsoda"])
def test_single_end_matches_the_closed_form(method: str) -> None:
    scene = _single()
    chain = Chain.from_scene(scene)
    kb, m, fn, v = chain.bending_stiffness[0], chain.mass[0], chain.normal_force[0], scene.velocity
    t_break = 0.5 * fn / (kb * v)
    r = simulate(scene, solver=method, rtol=1e-10, record_dt=1e-3)
    assert r.first_slip_time[0] == pytest.approx(t_break, abs=1e-9)
    omega = math.sqrt(kb / m)
    after = r.time > t_break
    tau = r.time[after] - t_break
    exact = v * tau - v / omega * np.sin(omega * tau)
    np.testing.assert_allclose(r.position[after, 0], exact, rtol=0, atol=1e-6 * v * 0.6)
    assert r.energy.relative_residual < 1e-6


def test_static_above_kinetic() -> None:
    scene = _single(mu_s=0.6, mu_k=0.4)
    chain = Chain.from_scene(scene)
    kb, fn, v = chain.bending_stiffness[0], chain.normal_force[0], scene.velocity
    r = simulate(scene, solver="radau")
    assert r.first_slip_time[0] == pytest.approx(0.6 * fn / (kb * v), abs=1e-9)
    slipping = ~r.stuck[:, 0]
    np.testing.assert_allclose(r.friction[slipping, 0], 0.4 * fn, rtol=1e-12)
    assert np.all(np.abs(r.friction[~slipping, 0]) <= 0.6 * fn * (1 + 1e-9))
    assert r.stats["events"] >= 2  # it re-sticks and breaks loose again


@pytest.mark.slow
def test_methods_agree_and_symmetry_holds_on_a_small_scene() -> None:
    # d_n = 0.5 mm: N = 3; damped so the run has few switches.
    scene = load_scene("paper").replace(depth=0.5e-3, mu=0.05, damping_ratio=0.1, duration=1.0)
    runs = [simulate(scene, solver=m, rtol=1e-9, record_dt=1e-2) for m in ("radau", "bdf", "lsoda")]
    for r in runs:
        np.testing.assert_allclose(r.first_slip_time, runs[0].first_slip_time, atol=1e-6)
        np.testing.assert_allclose(r.first_slip_time, r.first_slip_time[::-1], atol=1e-6)
        assert math.isfinite(r.gross_slip_time)
        assert r.energy.relative_residual < 1e-5
    grid = np.linspace(0.0, 1.0, 21)
    f0 = runs[0].sample(grid).total_friction
    for r in runs[1:]:
        np.testing.assert_allclose(r.sample(grid).total_friction, f0, rtol=0, atol=1e-5 * np.abs(f0).max())


def test_massless_chain_bad_method_and_unknown_options_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    want = (r"^radau solver: unknown option 'tol' = 0\.001; allowed: rtol, atol, record_dt, duration, "
            r"max_events, max_step$")
    with pytest.raises(ValueError, match=want):
        simulate(_single(), solver="radau", tol=1e-3)
    with pytest.raises(ValueError, match=r"^method = 'rk45': allowed \['bdf', 'lsoda', 'radau'\]$"):
        solve_ivp_events(_single(), method="rk45")
    # A scene's density is > 0: the massless chain (a DAE) is given to the solver directly.
    chain = Chain.from_scene(_single())
    massless = dataclasses.replace(chain, mass=np.zeros(chain.n))
    monkeypatch.setattr(Chain, "from_scene", staticmethod(lambda _scene: massless))
    with pytest.raises(ValueError, match=r"^radau: every mass must be > 0 \(the massless chain is a DAE; "
                                         r"use 'stepper' or 'quasistatic'\)$"):
        simulate(_single(), solver="radau")
