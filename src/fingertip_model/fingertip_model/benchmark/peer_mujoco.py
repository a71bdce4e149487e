# ruff: noqa: PLC0415 - mujoco is an optional benchmark dependency, imported only when used
"""Peer: the same cantilever chain in MuJoCo (benchmark dependency only, never a runtime one).

Mapping of the chain onto MJCF:

* each free end is a body on a slide joint along x (its coordinate is X_k, the displacement
  from its rest position), mass m_k, no gravity, no contacts;
* the base is one more slide joint. A fixed tendon ``X_k - s`` with ``stiffness = k_b,k``
  (and ``damping = c_b,k``) is the bending spring; a fixed tendon ``X_{k+1} - X_k`` with
  ``stiffness = k_s`` is the link spring. Fixed tendons are linear in the joint coordinates,
  so these are exactly the model's springs;
* Coulomb friction on the ground is the joint's ``frictionloss = mu F_n,k`` (MuJoCo has one
  coefficient: mu_s = mu_k is required, a scene with mu_s > mu_k is refused);
* the base follows s = v t: it carries an armature of 1e12 kg and starts at v, so the
  springs' reactions (below 1 N) change its speed by less than 1e-12 m/s over the run. This
  keeps the whole run inside ``mj_step`` (no Python in the loop), the fair way to time it.

Friction is a soft constraint in MuJoCo. To hold stiction at all, the benchmark uses
``solreffriction`` at its minimum time constant (2 timesteps with refsafe on, the smallest
MuJoCo accepts), ``solimpfriction`` with the impedance at its maximum 0.9999, and the
``noslip`` post-solver, which re-solves the friction rows without regularisation. The
friction force is read from ``qfrc_constraint`` (only frictionloss rows act on the ends) and
the stick state from ``efc_state`` (QUADRATIC: inside the friction bound, i.e. stuck).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fingertip_model.chain import Chain
from fingertip_model.energy import energy_from_samples
from fingertip_model.result import Result, first_slip_times, gross_slip_time
from fingertip_model.scene import Scene
from fingertip_model.solvers.naive import stability_limit

__all__ = ["MujocoSettings", "mujoco_available", "mujoco_version", "solve_mujoco"]

FloatArray = NDArray[np.float64]

_BASE_ARMATURE = 1e12


@dataclass(frozen=True)
class MujocoSettings:
    timestep: float = 1e-5
    integrator: str = "implicitfast"
    solver: str = "Newton"
    iterations: int = 100
    tolerance: float = 1e-12
    noslip_iterations: int = 50
    noslip_tolerance: float = 1e-12
    solreffriction: tuple[float, float] = (0.0, 1.0)   # 0: use 2 * timestep, MuJoCo's minimum
    solimpfriction: tuple[float, float, float, float, float] = (0.9999, 0.9999, 0.001, 0.5, 2.0)
    record_interval: float = 5e-4  # a divisor of the 1 ms comparison grid

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        if self.solreffriction[0] == 0.0:
            out["solreffriction"] = [2.0 * self.timestep, self.solreffriction[1]]
        return out


def mujoco_available() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def mujoco_version() -> str | None:
    try:
        import mujoco
    except ImportError:
        return None
    return str(mujoco.__version__)


def build_mjcf(chain: Chain, settings: MujocoSettings) -> str:
    """The chain as an MJCF document."""
    tc = settings.solreffriction[0] or 2.0 * settings.timestep
    solref = f"{tc:.17g} {settings.solreffriction[1]:.17g}"
    solimp = " ".join(f"{x:.17g}" for x in settings.solimpfriction)
    lines = [
        '<mujoco model="cantilever_chain">',
        f'  <option timestep="{settings.timestep:.17g}" integrator="{settings.integrator}" '
        f'solver="{settings.solver}" iterations="{settings.iterations}" '
        f'tolerance="{settings.tolerance:.17g}" noslip_iterations="{settings.noslip_iterations}" '
        f'noslip_tolerance="{settings.noslip_tolerance:.17g}" gravity="0 0 0">',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <worldbody>",
        f'    <body name="base"><joint name="base" type="slide" axis="1 0 0" '
        f'armature="{_BASE_ARMATURE:.17g}"/>'
        '<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>',
    ]
    limits = chain.mu_k * chain.normal_force
    for i in range(chain.n):
        lines.append(
            f'    <body name="end{i}" pos="{chain.rest_position[i]:.17g} 0 0">'
            f'<joint name="x{i}" type="slide" axis="1 0 0" frictionloss="{limits[i]:.17g}" '
            f'solreffriction="{solref}" solimpfriction="{solimp}"/>'
            f'<inertial pos="0 0 0" mass="{chain.mass[i]:.17g}" diaginertia="1e-12 1e-12 1e-12"/></body>')
    lines += ["  </worldbody>", "  <tendon>"]
    for i in range(chain.n):
        lines.append(
            f'    <fixed name="bend{i}" stiffness="{chain.bending_stiffness[i]:.17g}" '
            f'damping="{chain.bending_damping[i]:.17g}" springlength="0">'
            f'<joint joint="x{i}" coef="1"/><joint joint="base" coef="-1"/></fixed>')
    for i in range(chain.n - 1):
        lines.append(
            f'    <fixed name="link{i}" stiffness="{chain.link_stiffness:.17g}" '
            f'damping="{chain.link_damping[i]:.17g}" springlength="0">'
            f'<joint joint="x{i + 1}" coef="1"/><joint joint="x{i}" coef="-1"/></fixed>')
    lines += ["  </tendon>", "</mujoco>"]
    return "\n".join(lines)


def solve_mujoco(scene: Scene, settings: MujocoSettings | None = None, *,
                 per_step_states: bool = False) -> Result:
    """Simulate the scene's chain in MuJoCo.

    The full state is recorded every ``record_every`` steps, stepping in C in between
    (``mj_step(..., nstep)``): that is the run to time. With ``per_step_states`` the stick
    state is also read after every single step (a Python loop, so not the run to time) until
    every end has slipped once, which gives first-slip times at step resolution; MuJoCo is
    deterministic, so both runs follow the same trajectory.
    """
    import mujoco

    settings = settings or MujocoSettings()
    if scene.mu_s != scene.mu_k:
        raise ValueError(f"mujoco peer: mu_s = {scene.mu_s!r} != mu_k = {scene.mu_k!r}; "
                         "MuJoCo's frictionloss has one coefficient")
    if scene.trajectory_times:
        raise ValueError("mujoco peer: only the ramp base motion s = v t is mapped")
    chain = Chain.from_scene(scene)
    model = mujoco.MjModel.from_xml_string(build_mjcf(chain, settings))
    data = mujoco.MjData(model)
    n = chain.n
    v_drag = scene.velocity
    data.qvel[0] = v_drag
    steps = max(1, round(scene.duration / settings.timestep))
    stride = max(1, round(settings.record_interval / settings.timestep))
    chunks = -(-steps // stride)
    time = np.zeros(chunks + 1)
    base = np.zeros(chunks + 1)
    base_v = np.full(chunks + 1, v_drag)
    pos = np.zeros((chunks + 1, n))
    vel = np.zeros((chunks + 1, n))
    fric = np.zeros((chunks + 1, n))
    stuck = np.ones((chunks + 1, n), dtype=bool)
    first = np.full(n, np.nan)
    quadratic = int(mujoco.mjtConstraintState.mjCNSTRSTATE_QUADRATIC)
    friction_dof = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)

    def stick_state() -> NDArray[np.bool_]:
        # An end without a friction row (F_n = 0) is never stuck.
        state = np.zeros(n, dtype=bool)
        rows = data.efc_type[: data.nefc] == friction_dof
        dofs = data.efc_id[: data.nefc][rows]
        ok = dofs >= 1
        state[dofs[ok] - 1] = data.efc_state[: data.nefc][rows][ok] == quadratic
        return state

    done = 0
    last = 0
    for c in range(chunks):
        k = min(stride, steps - done)
        # Once every end has slipped, the per-step reads can change nothing more: step in C.
        if per_step_states and np.isnan(first).any():
            for _ in range(k):
                mujoco.mj_step(model, data)
                new = ~stick_state() & np.isnan(first)
                if new.any():
                    first[new] = data.time
        else:
            mujoco.mj_step(model, data, nstep=k)
        done += k
        last = c + 1
        time[last] = data.time
        base[last] = data.qpos[0]
        base_v[last] = data.qvel[0]
        pos[last] = data.qpos[1:]
        vel[last] = data.qvel[1:]
        fric[last] = -data.qfrc_constraint[1:]
        stuck[last] = stick_state()
        if not np.all(np.isfinite(data.qpos)):
            break
    time, base, base_v = time[: last + 1], base[: last + 1], base_v[: last + 1]
    pos, vel, fric, stuck = pos[: last + 1], vel[: last + 1], fric[: last + 1], stuck[: last + 1]
    if not per_step_states:
        first = first_slip_times(time, stuck)
    energy = energy_from_samples(chain, time, base, base_v, pos, vel, fric)
    return Result(solver="mujoco", chain=chain, time=time, base_position=base, base_velocity=base_v,
                  position=pos, velocity=vel, friction=fric, stuck=stuck, first_slip_time=first,
                  gross_slip_time=gross_slip_time(first), energy=energy,
                  stats={"dt": settings.timestep, "steps": steps, "record_every": stride,
                         "stability_limit": stability_limit(chain),
                         "first_slip_resolution_steps": 1 if per_step_states else stride,
                         "mujoco": mujoco_version() or ""})
