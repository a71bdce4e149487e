"""The stepper's loop-invariant shortcuts: the undamped path and the kept largest impulse limit.

Both must leave every result bitwise as the general path gives it, so these compare against
that path (forced through the stepper's packed state) rather than against a tolerance.
"""

import numpy as np
import pytest
from fingertip_model.chain import Chain
from fingertip_model.scene import Scene, load_scene
from fingertip_model.stepper import OnlineStepper, Record, numba_available
from fingertip_model.stepping import kernel


def _run(st: OnlineStepper, scene: Scene, steps: int) -> Record:
    motion = scene.base_motion()
    t = (np.arange(steps) + 1) * st.dt
    return st.advance(motion.position(t), motion.velocity(t))


@pytest.mark.parametrize("theta", [1.0, 0.5])
def test_undamped_shortcut_is_bitwise_the_damped_path(theta: float) -> None:
    scene = load_scene("paper")
    chain = Chain.from_scene(scene)
    assert not np.any(chain.bending_damping) and not np.any(chain.link_damping)
    fast, general = OnlineStepper(chain, 1e-3, theta=theta), OnlineStepper(chain, 1e-3, theta=theta)
    assert fast._isc[kernel.K_DAMPED] == 0
    general._isc[kernel.K_DAMPED] = 1  # every damping term, each an exact zero here
    a, b = _run(fast, scene, 1500), _run(general, scene, 1500)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert fast.solves == general.solves > 1500  # it pivoted


def test_kept_largest_limit_is_that_of_the_current_partition() -> None:
    # mu_s > mu_k: flips change the limits both ways, and mu_s promotions raise them in a step.
    scene = load_scene("paper").replace(mu_s=0.13, mu_k=0.1)
    # The paper's drive up to gross slip (the largest limit falls to a kinetic one), then back
    # and forth: ends stick and break loose again at every reversal.
    st = OnlineStepper(Chain.from_scene(scene), 1e-3)
    motion = scene.base_motion()
    omega = 2.0 * np.pi * 4.0
    flips = 0
    drops = 0  # steps whose largest limit fell: the kept one had to be formed again
    for k in range(4000):
        before, r_before = st.slip_direction, float(st._sc[kernel.S_RMAX])
        t = (k + 1) * st.dt
        if k < 2500:
            st.step(float(motion.position(t)), float(motion.velocity(t)))
        else:
            s0 = float(motion.position(2.5))
            st.step(s0 + 1e-3 * np.sin(omega * t), 1e-3 * omega * np.cos(omega * t))
        flips += int(np.any(st.slip_direction != before))
        rmax = float(st._sc[kernel.S_RMAX])
        assert rmax == max(0.0, float(st._work[:, kernel.W_RHO].max()))
        drops += int(rmax < r_before)
    assert flips > 10 and drops > 0


@pytest.mark.skipif(not numba_available(), reason="numba not importable")
@pytest.mark.parametrize("theta", [1.0, 0.5])
def test_damped_chain_backends_agree(theta: float) -> None:
    # The paper scene has no damping, so the backend test elsewhere runs only the shortcut.
    scene = load_scene("paper").replace(damping_ratio=0.5)
    chain = Chain.from_scene(scene)
    assert np.any(chain.bending_damping) and np.any(chain.link_damping)
    fast = OnlineStepper(chain, 1e-3, theta=theta, backend="numba")
    slow = OnlineStepper(chain, 1e-3, theta=theta, backend="python")
    a, b = _run(fast, scene, 400), _run(slow, scene, 400)
    np.testing.assert_allclose(a.position, b.position, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(a.stuck, b.stuck)
    np.testing.assert_allclose(a.energy, b.energy, rtol=1e-12, atol=0)
    assert fast._isc[kernel.K_DAMPED] == 1
