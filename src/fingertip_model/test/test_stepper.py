"""The Moreau-Jean online stepper: closed forms, limits, stiffness, symmetry, energy, backends."""

import dataclasses
import itertools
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


@pytest.mark.parametrize(("mu_s", "mu_k"), [(0.0, 0.0), (0.3, 0.3), (0.6, 0.3)])
def test_slipping_ends_carry_exactly_their_limit(mu_s: float, mu_k: float) -> None:
    # The impulse of a slipping end is the right-hand side its solve used, rho s, not b - A w
    # (which carries the cancellation error of a difference of two large terms): at mu = 0 its
    # friction is exactly zero, not round-off noise. With mu_s > mu_k an end that breaks loose
    # or stops within the step carries the static limit, any other the kinetic one.
    scene = load_scene("paper").replace(mu_s=mu_s, mu_k=mu_k)
    chain = Chain.from_scene(scene)
    dt = 1e-3
    st = OnlineStepper(chain, dt)
    kinetic = (dt * (mu_k * chain.normal_force)) * (1.0 / dt)
    static = (dt * (mu_s * chain.normal_force)) * (1.0 / dt)
    motion = scene.base_motion()
    slipped = at_static = 0
    for k in range(2500):
        t = (k + 1) * dt
        before = st.slip_direction
        st.step(float(motion.position(t)), float(motion.velocity(t)))
        d = st.slip_direction
        slip = d != 0
        f = st.friction
        exact = (f == kinetic * d) | ((f == static * d) & (before != d))
        assert np.all(exact[slip]), (k, f[slip], (kinetic * d)[slip])
        slipped += int(slip.sum())
        at_static += int(np.count_nonzero(slip & (f != kinetic * d)))
    assert slipped > 2500
    assert (at_static > 0) == (mu_s > mu_k)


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
    rec = b.advance(scene.base_motion().position(t), scene.base_motion().velocity(t))
    assert rec.position.shape == (2501, chain.n) and rec.energy.shape == (2501, 3)
    assert np.all(rec.stuck[0]) and np.all(rec.position[0] == 0.0)  # row 0: the state on entry
    np.testing.assert_array_equal(rec.friction[1:], np.array(fr))
    np.testing.assert_array_equal(rec.position[-1], a.position)
    assert tuple(rec.energy[-1]) == a.energy_flows
    np.testing.assert_array_equal(a.first_slip_time, b.first_slip_time)
    assert a.gross_slip_time == b.gross_slip_time and math.isfinite(a.gross_slip_time)
    assert a.time == pytest.approx(2.5) and b.time == pytest.approx(2.5)


def test_a_thinned_record_still_ends_with_the_last_step() -> None:
    # 3000 steps recorded every 31: rows after steps 31, 62, ..., 2976 and then 3000.
    scene = load_scene("paper")
    full = simulate(scene, solver="stepper", dt=1e-3)
    thin = simulate(scene, solver="stepper", dt=1e-3, record_every=31)
    assert thin.time.size == 1 + 96 + 1
    assert thin.time[-1] == pytest.approx(scene.duration) and thin.time[-2] == pytest.approx(2.976)
    np.testing.assert_array_equal(thin.position[-1], full.position[-1])
    np.testing.assert_array_equal(thin.position[1], full.position[31])
    assert thin.energy.work[-1] == full.energy.work[-1]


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
    want = (r"^stepper solver: unknown option 'dtt' = 0\.001; allowed: dt, theta, duration, record_every, "
            r"backend$")
    with pytest.raises(ValueError, match=want):
        simulate(load_scene("paper"), solver="stepper", dtt=1e-3)


@dataclasses.dataclass(frozen=True)
class _Chain:
    """A hand-made ChainLike: uneven ends, one held by large friction, one without any."""

    rest_position: np.ndarray
    normal_force: np.ndarray
    bending_stiffness: np.ndarray
    mass: np.ndarray
    bending_damping: np.ndarray
    link_damping: np.ndarray
    link_stiffness: float
    mu_s: float
    mu_k: float


def _dense_step_data(c: _Chain, dt: float, theta: float, u: np.ndarray, v: np.ndarray, *,
                     s: tuple[float, float], sd: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """A and b of one Moreau-Jean step, assembled densely and independently of the kernel."""
    n = u.size
    k = np.diag(c.bending_stiffness.astype(float))
    damp = np.diag(c.bending_damping.astype(float))
    for i in range(n - 1):
        for mat, val in ((k, c.link_stiffness), (damp, c.link_damping[i])):
            mat[i, i] += val
            mat[i + 1, i + 1] += val
            mat[i, i + 1] -= val
            mat[i + 1, i] -= val
    s_th = theta * s[1] + (1 - theta) * s[0]
    sd_th = theta * sd[1] + (1 - theta) * sd[0]
    a = np.diag(c.mass) + theta * dt * damp + (theta * dt) ** 2 * k
    b = c.mass * v + dt * (-k @ (u + theta * (1 - theta) * dt * v) + c.bending_stiffness * s_th
                           - (1 - theta) * damp @ v + c.bending_damping * sd_th)
    return a, b


def _enumerated_lcp(a: np.ndarray, b: np.ndarray, rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The friction LCP A w = b - P, P_i in rho_i Sign(w_i), by trying every partition."""
    n = b.size
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for st in itertools.product((-1, 0, 1), repeat=n):
        sv = np.array(st)
        slip = sv != 0
        w = np.zeros(n)
        if slip.any():
            w[slip] = np.linalg.solve(a[np.ix_(slip, slip)], (b - rho * sv)[slip])
        imp = b - a @ w
        # Distance from consistency, in units of the impulses in play.
        bad = max(float(np.max(np.where(slip, -sv * w * np.diag(a), np.abs(imp) - rho), initial=0.0)),
                  0.0) / (float(np.max(np.abs(b))) + float(np.max(rho)) + 1e-300)
        if best is None or bad < best[0]:
            best = (bad, sv, w)
    assert best is not None and best[0] < 1e-9, best
    return best[1], best[2]


@pytest.mark.slow
def test_segment_pivoting_agrees_with_an_enumerated_dense_lcp() -> None:
    # Four ends: the second held by large friction (it splits the chain into segments), the
    # last frictionless, mu_s > mu_k, a base shaken back and forth so that ends stick, slip
    # and reverse again and again: the partition changes in most steps, with promotions.
    c = _Chain(rest_position=np.zeros(4), normal_force=np.array([0.02, 0.5, 0.03, 0.0]),
               bending_stiffness=np.array([2.0, 3.0, 1.5, 2.5]),
               mass=np.array([1e-3, 2e-3, 0.0, 5e-4]), bending_damping=np.array([1e-3, 0.0, 2e-3, 0.0]),
               link_damping=np.array([0.0, 1e-3, 5e-4]), link_stiffness=40.0, mu_s=0.6, mu_k=0.35)
    dt, theta = 2e-3, 0.75
    st = OnlineStepper(c, dt, theta=theta, base_velocity=0.18, backend="python")
    fast = OnlineStepper(c, dt, theta=theta, base_velocity=0.18) if numba_available() else None
    u, v = np.zeros(4), np.zeros(4)
    part = np.zeros(4, dtype=int)
    lim_s, lim_k = c.mu_s * c.normal_force, c.mu_k * c.normal_force
    changes = promotions = 0
    for k in range(300):
        t0, t1 = k * dt, (k + 1) * dt
        s = (0.02 * math.sin(9.0 * t0) * (1 + t0), 0.02 * math.sin(9.0 * t1) * (1 + t1))
        sd = tuple(0.02 * (9.0 * math.cos(9.0 * t) * (1 + t) + math.sin(9.0 * t)) for t in (t0, t1))
        a, b = _dense_step_data(c, dt, theta, u, v, s=s, sd=sd)
        rho = dt * np.where(part == 0, lim_s, lim_k)
        new, w = _enumerated_lcp(a, b, rho)
        promote = (part != 0) & (new != part) & (lim_s > lim_k)
        while promote.any():  # mu_s for slipping ends that stopped or reversed in the step
            promotions += 1
            rho = np.where(promote, dt * lim_s, rho)
            new, w = _enumerated_lcp(a, b, rho)
            promote = promote | ((part != 0) & (new != part) & (lim_s > lim_k))
            if np.all(rho[promote] == dt * lim_s[promote]):
                break
        imp = b - a @ w
        changes += int(np.sum(new != part))
        part = new
        vth = (1 - theta) * v + theta * w
        u, v = u + dt * vth, w
        st.step(s[1], sd[1])
        scale = float(np.max(np.abs(v))) + 1e-30
        np.testing.assert_array_equal(st.slip_direction, part)
        np.testing.assert_allclose(st.velocity, v, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(st.position, u, rtol=0, atol=1e-9 * float(np.max(np.abs(u)) + 1e-30))
        np.testing.assert_allclose(st.friction, imp / dt, rtol=0,
                                   atol=1e-9 * float(np.max(np.abs(imp / dt)) + 1e-30))
        if fast is not None:  # the compiled kernel is the same code: equal to round-off
            fast.step(s[1], sd[1])
            np.testing.assert_array_equal(fast.slip_direction, st.slip_direction)
            np.testing.assert_allclose(fast.velocity, st.velocity, rtol=0, atol=1e-13 * scale)
    assert changes > 50 and promotions > 5, (changes, promotions)


def test_random_jolts_satisfy_the_dense_friction_law_every_step() -> None:
    # Random chains (massless ends, links up to 1e4 x stiffer) hit by random jolts of the base:
    # block pivots overshoot, new violations appear after re-solves and the single-pivot
    # fallback runs. Each step is certified against the dense LCP (its solution is unique, so
    # satisfying it is being it), and the compiled kernel must agree with the Python one.
    rng = np.random.default_rng(1)
    for _ in range(12):
        n = 6
        c = _Chain(rest_position=np.zeros(n), normal_force=rng.uniform(0, 0.5, n),
                   bending_stiffness=rng.uniform(0.5, 3, n), mass=rng.choice([0.0, 1e-3, 1e-2], n),
                   bending_damping=rng.uniform(0, 1e-3, n), link_damping=rng.uniform(0, 1e-3, n - 1),
                   link_stiffness=float(10 ** rng.uniform(0, 4)), mu_s=0.6, mu_k=0.3)
        dt, theta = 1e-3, float(rng.uniform(0.5, 1))
        st = OnlineStepper(c, dt, theta=theta, backend="python")
        fast = OnlineStepper(c, dt, theta=theta) if numba_available() else None
        lim_s, lim_k = dt * c.mu_s * c.normal_force, dt * c.mu_k * c.normal_force
        s_prev = sd_prev = 0.0
        for _ in range(150):
            s, sd = float(rng.normal(0, 0.2)), float(rng.normal(0, 50))
            a, b = _dense_step_data(c, dt, theta, st.position, st.velocity, s=(s_prev, s),
                                    sd=(sd_prev, sd))
            part = st.slip_direction
            st.step(s, sd)
            s_prev, sd_prev = s, sd
            new, w = st.slip_direction, st.velocity
            imp = b - a @ w
            tol = 1e-9 * (float(np.max(np.abs(b))) + float(np.max(lim_s)))
            must_s = (part == 0) | (new != part)  # mu_s: was sticking, or stopped/reversed
            rho_hi = lim_s
            rho_lo = np.where(must_s, lim_s, lim_k)
            assert np.all(w[new == 0] == 0.0)
            assert np.all(np.abs(imp[new == 0]) <= rho_hi[new == 0] + tol)
            slip = new != 0
            assert np.all(new[slip] * w[slip] >= -tol)
            pull = new[slip] * imp[slip]  # the impulse on a slipping end is its limit
            assert np.all((np.abs(pull - rho_lo[slip]) <= tol) | (np.abs(pull - rho_hi[slip]) <= tol))
            np.testing.assert_allclose(st.friction, imp / dt, rtol=0, atol=tol / dt)
            if fast is not None:
                fast.step(s, sd)
                np.testing.assert_array_equal(fast.slip_direction, new)
                np.testing.assert_allclose(fast.velocity, w, rtol=0,
                                           atol=1e-12 * (float(np.max(np.abs(w))) + 1e-30))
        if fast is not None:
            assert fast.solves == st.solves
