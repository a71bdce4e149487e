"""Energy bookkeeping: work of the base = elastic + kinetic + friction and damping dissipation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fingertip_model.chain import Chain

__all__ = ["EnergyBalance", "energy_from_samples", "stored_energy"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class EnergyBalance:
    """Energy bookkeeping [J] on the result's time grid; residual = work - everything else."""

    work: FloatArray
    elastic: FloatArray
    kinetic: FloatArray
    friction_dissipation: FloatArray
    damping_dissipation: FloatArray

    @property
    def residual(self) -> FloatArray:
        stored = self.elastic + self.kinetic + self.friction_dissipation + self.damping_dissipation
        return np.asarray(self.work - stored, dtype=np.float64)

    @property
    def relative_residual(self) -> float:
        """max |residual| / max |work| over the run (0 when no work was done)."""
        scale = float(np.max(np.abs(self.work))) if self.work.size else 0.0
        if scale == 0.0:
            return 0.0
        return float(np.max(np.abs(self.residual))) / scale

    def interpolate(self, time: FloatArray, times: FloatArray) -> EnergyBalance:
        def f(a: FloatArray) -> FloatArray:
            return np.asarray(np.interp(times, time, a), dtype=np.float64)

        return EnergyBalance(f(self.work), f(self.elastic), f(self.kinetic),
                             f(self.friction_dissipation), f(self.damping_dissipation))



# Elements per block of rows in stored_energy: its (rows, n) temporaries stay a few MiB
# whatever the record's size (a 0.2 s record of n = 20001 ends at 1 ms is 32 MB per array).
_ENERGY_BLOCK = 1 << 16


def stored_energy(chain: Chain, base_position: FloatArray, position: FloatArray,
                  velocity: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(elastic, kinetic) for arrays over time: base_position (m,), position/velocity (m, n).

    Summed over blocks of rows; each row depends on that row only, so the blocks give bitwise
    the values of one pass.
    """
    m = position.shape[0]
    block = max(1, _ENERGY_BLOCK // max(chain.n, 1))
    if m <= block:
        return _stored_energy_rows(chain, base_position, position, velocity)
    elastic = np.empty(m)
    kinetic = np.empty(m)
    for a in range(0, m, block):
        rows = slice(a, min(a + block, m))
        elastic[rows], kinetic[rows] = _stored_energy_rows(chain, base_position[rows], position[rows],
                                                           velocity[rows])
    return elastic, kinetic


def _stored_energy_rows(chain: Chain, base_position: FloatArray, position: FloatArray,
                        velocity: FloatArray) -> tuple[FloatArray, FloatArray]:
    s = base_position[:, None]
    elastic = 0.5 * np.sum(chain.bending_stiffness * (s - position) ** 2, axis=1)
    if chain.n > 1:
        elastic = elastic + 0.5 * chain.link_stiffness * np.sum(np.diff(position, axis=1) ** 2, axis=1)
    kinetic = 0.5 * np.sum(chain.mass * velocity**2, axis=1)
    return np.asarray(elastic, dtype=np.float64), np.asarray(kinetic, dtype=np.float64)


def _cumtrapz(y: FloatArray, t: FloatArray) -> FloatArray:
    out = np.zeros_like(t)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))
    return out


def energy_from_samples(chain: Chain, time: FloatArray, base_position: FloatArray,  # noqa: PLR0917
                        base_velocity: FloatArray, position: FloatArray, velocity: FloatArray,
                        friction: FloatArray) -> EnergyBalance:
    """The balance of a sampled solution, power integrated by the trapezoid rule.

    For fixed-step solvers: the residual then measures the solver's and the quadrature's error
    together, O(dt^2) at best; the event-driven solver integrates every term in closed form.
    """
    s, sd = base_position[:, None], base_velocity[:, None]
    base_force = chain.bending_stiffness * (s - position) + chain.bending_damping * (sd - velocity)
    work = _cumtrapz(np.asarray(base_velocity * np.sum(base_force, axis=1), dtype=np.float64), time)
    friction_power = np.asarray(np.sum(friction * velocity, axis=1), dtype=np.float64)
    damping_power = np.sum(chain.bending_damping * (sd - velocity) ** 2, axis=1)
    if chain.n > 1:
        damping_power = damping_power + np.sum(chain.link_damping * np.diff(velocity, axis=1) ** 2, axis=1)
    elastic, kinetic = stored_energy(chain, base_position, position, velocity)
    return EnergyBalance(work=work, elastic=elastic, kinetic=kinetic,
                         friction_dissipation=_cumtrapz(friction_power, time),
                         damping_dissipation=_cumtrapz(np.asarray(damping_power, dtype=np.float64), time))
