"""Registry adapter: ``simulate(scene, solver="stepper", dt=...)`` runs the OnlineStepper offline.

The whole run happens in one compiled call (``OnlineStepper.advance``); the result is recorded
every ``record_every`` steps (by default every step, thinned to at most ``_MAX_SAMPLES``
samples for small steps). First-slip and gross-slip times are the stepper's own online values
(resolution dt), not read off the thinned record.
"""

from __future__ import annotations

import math

import numpy as np

from fingertip_model._jit import Backend
from fingertip_model.chain import Chain
from fingertip_model.energy import EnergyBalance, stored_energy
from fingertip_model.result import Result
from fingertip_model.scene import Scene
from fingertip_model.solvers import register
from fingertip_model.stepper import OnlineStepper

__all__ = ["solve_stepper"]

_MAX_SAMPLES = 200_000


def _steps_for(duration: float, dt: float) -> int:
    steps = round(duration / dt)
    if steps < 1 or not math.isclose(steps * dt, duration, rel_tol=1e-9, abs_tol=1e-15):
        steps = math.ceil(duration / dt - 1e-9)
    return max(int(steps), 1)


@register("stepper")
def solve_stepper(
    scene: Scene,
    /,
    *,
    dt: float = 1e-3,
    theta: float = 1.0,
    duration: float | None = None,
    record_every: int | None = None,
    backend: Backend | None = None,
) -> Result:
    """Moreau-Jean fixed-step solution of a scene (see fingertip_model.stepping).

    Options: ``dt`` [s], ``theta`` in [0.5, 1] (1: backward Euler on velocities, L-stable;
    0.5: energy-conserving, undamped high modes), ``duration`` [s] (default the scene's),
    ``record_every`` (steps between samples), ``backend`` ("numba" or "python").
    """
    t_end = scene.duration if duration is None else float(duration)
    if not (math.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"duration = {t_end!r} s: must be finite and > 0")
    chain = Chain.from_scene(scene)
    motion = scene.base_motion()
    stepper = OnlineStepper(chain, dt, theta=theta, backend=backend,
                            base_position=float(motion.position(0.0)),
                            base_velocity=float(motion.velocity(0.0)))
    steps = _steps_for(t_end, dt)
    stride = record_every if record_every is not None else max(1, math.ceil(steps / _MAX_SAMPLES))
    t_steps = (np.arange(steps) + 1) * stepper.dt
    s = motion.position(t_steps)
    sd = motion.velocity(t_steps)
    # The kernel writes the result arrays themselves (row 0: the initial state, at rest and
    # all stuck); nothing below copies them.
    rec = stepper.advance(s, sd, record_every=stride)
    idx = np.arange(stride - 1, steps, stride)
    if idx.size == 0 or idx[-1] != steps - 1:
        idx = np.append(idx, steps - 1)  # the kernel records the last step too
    time = np.concatenate([[0.0], t_steps[idx]])
    base_position = np.concatenate([motion.position(np.zeros(1)), s[idx]])
    base_velocity = np.concatenate([motion.velocity(np.zeros(1)), sd[idx]])
    elastic, kinetic = stored_energy(chain, base_position, rec.position, rec.velocity)
    flows = rec.energy
    energy = EnergyBalance(work=flows[:, 0], elastic=elastic, kinetic=kinetic,
                           friction_dissipation=flows[:, 1], damping_dissipation=flows[:, 2])
    return Result(
        solver="stepper", chain=chain, time=time, base_position=base_position,
        base_velocity=base_velocity, position=rec.position, velocity=rec.velocity,
        friction=rec.friction, stuck=rec.stuck, first_slip_time=stepper.first_slip_time,
        gross_slip_time=stepper.gross_slip_time, energy=energy,
        stats={"dt": stepper.dt, "theta": stepper.theta, "steps": steps, "record_every": stride,
               "linear_solves": stepper.solves, "backend": stepper.backend},
    )
