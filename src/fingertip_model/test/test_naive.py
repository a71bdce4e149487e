"""The naive paper-style explicit scheme: right where it can be, and failing where it must."""

import dataclasses
import math
import re

import numpy as np
import pytest
from fingertip_model.chain import Chain
from fingertip_model.scene import Scene, load_scene
from fingertip_model.solvers.naive import stability_limit

from fingertip_model import simulate


def test_stability_limit_of_the_paper_scene() -> None:
    chain = Chain.from_scene(load_scene("paper"))
    w2 = np.linalg.eigvals(np.linalg.solve(np.diag(chain.mass), chain.stiffness_matrix())).real
    assert stability_limit(chain) == pytest.approx(2 / math.sqrt(w2.max()), rel=1e-9)
    assert 2.2e-4 < stability_limit(chain) < 2.4e-4


def test_diverges_above_the_limit_and_not_below() -> None:
    scene = load_scene("paper").replace(duration=0.5)
    limit = stability_limit(Chain.from_scene(scene))
    above = simulate(scene, solver="naive", dt=1.2 * limit)
    assert math.isfinite(above.stats["diverged_at"])
    below = simulate(scene, solver="naive", dt=0.9 * limit)
    assert math.isnan(below.stats["diverged_at"])
    assert np.all(np.isfinite(below.position))


def test_single_end_sticks_exactly_then_breaks_loose() -> None:
    scene = Scene(radius=0.010, depth=4e-5, mu_s=0.5, mu_k=0.5, duration=0.6)
    chain = Chain.from_scene(scene)
    kb, fn, v = chain.bending_stiffness[0], chain.normal_force[0], scene.velocity
    r = simulate(scene, solver="naive", dt=1e-5)
    assert r.first_slip_time[0] == pytest.approx(0.5 * fn / (kb * v), abs=2e-5)
    stuck = r.stuck[:, 0]
    np.testing.assert_allclose(r.friction[stuck, 0][1:], kb * (r.base_position[stuck][1:] - v * 1e-5),
                               rtol=1e-9)


def test_broken_loose_ends_chatter_where_the_stepper_does_not() -> None:
    scene = load_scene("paper").replace(duration=1.5)
    naive = simulate(scene, solver="naive", dt=1e-5)
    good = simulate(scene, solver="stepper", dt=1e-5)
    loaded = naive.chain.normal_force > 0.0

    def flips(f: np.ndarray) -> np.ndarray:
        return np.asarray(np.sum(np.diff(np.sign(f[:, loaded]), axis=0) != 0, axis=0))

    assert flips(naive.friction).max() > 100
    assert flips(good.friction).max() <= 3


def test_symmetric_scene_stays_symmetric() -> None:
    r = simulate(load_scene("paper").replace(duration=1.0), solver="naive", dt=2e-5)
    scale = float(np.max(np.abs(r.position)))
    np.testing.assert_allclose(r.position, r.position[:, ::-1], rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(r.first_slip_time, r.first_slip_time[::-1])


def test_python_kernel_agrees() -> None:
    scene = load_scene("paper").replace(duration=0.6)
    a = simulate(scene, solver="naive", dt=1e-4)
    b = simulate(scene, solver="naive", dt=1e-4, backend="python")
    np.testing.assert_allclose(a.position, b.position, rtol=0, atol=1e-15)


def test_massless_chain_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    # A scene's density is > 0, so the massless chain (m = 0: the quasi-static limit, which the
    # explicit scheme cannot step) is given to the solver directly.
    scene = load_scene("paper").replace(duration=0.1)
    chain = Chain.from_scene(scene)
    massless = dataclasses.replace(chain, mass=np.zeros(chain.n))
    monkeypatch.setattr(Chain, "from_scene", staticmethod(lambda _scene: massless))
    want = ("naive: the explicit scheme needs every mass > 0 (use 'stepper' or 'quasistatic' for the "
            "massless limit)")
    with pytest.raises(ValueError, match=f"^{re.escape(want)}$"):
        simulate(scene, solver="naive", dt=1e-4)
    # The stepper is the tool the message names: it steps the same chain.
    assert simulate(scene, solver="stepper", dt=1e-3).time[-1] == pytest.approx(0.1)
