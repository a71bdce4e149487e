"""What each sensor of the rig reads for a given model state: the one observation mapping.

Both sensors report the force *on the fingertip* as it feels it (docs/CONVENTIONS.md), so both
tell the same story about one drag: towards +x the surface holds the fingertip back and both
tangential readings are negative.

* Micro sensor, under the centre cantilever's fixed end: the base reaction of that cantilever.
  ``force_x = -k_b,0 (s - X_0)`` (the bent cantilever pulls its base back against the drag),
  ``force_z = F_n,0``, ``torque_y = force_x * l_0`` (the shear's moment about the base, lever the
  cantilever's natural length).
* Load cell above the fingertip: the totals. ``force_x = -sum f_k`` (the surface's friction on
  the fingertip), ``force_z = sum F_n,k``, ``torque_y = -h sum f_k`` (the friction moment about
  the equator, lever the plane's distance h).

Quasi-statically the sum of the friction forces equals the sum of the base reactions; the load
cell is given the friction sum because that is what the contact transmits, inertia included.
Every function takes scalars or arrays (a time series along the first axis).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["SensorReading", "load_cell_reading", "micro_sensor_reading", "readings_from_result"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SensorReading:
    """The three axes a 3-axis sensor of the rig measures [N, N, N m]; the others are NaN on the wire."""

    force_x: FloatArray
    force_z: FloatArray
    torque_y: FloatArray


def _centre(chain: Any) -> int:
    return int(np.flatnonzero(np.asarray(chain.index) == 0)[0])


def micro_sensor_reading(chain: Any, base_position: npt.ArrayLike, position: npt.ArrayLike) -> SensorReading:
    """The micro sensor under the centre cantilever.

    ``base_position``: s [m], scalar or (m,); ``position``: the free ends' displacements X [m],
    (n,) or (m, n), ordered as ``chain.index``.
    """
    c = _centre(chain)
    s = np.asarray(base_position, dtype=np.float64)
    x = np.asarray(position, dtype=np.float64)
    shear = float(chain.bending_stiffness[c]) * (s - x[..., c])
    force_x = -shear
    normal = np.full(np.shape(force_x), float(chain.normal_force[c]))
    return SensorReading(force_x=np.asarray(force_x, dtype=np.float64), force_z=normal,
                         torque_y=np.asarray(force_x * float(chain.length[c]), dtype=np.float64))


def load_cell_reading(chain: Any, friction: npt.ArrayLike) -> SensorReading:
    """The load cell above the fingertip, from the ends' friction forces f [N] ((n,) or (m, n))."""
    total = np.sum(np.asarray(friction, dtype=np.float64), axis=-1)
    force_x = -total
    normal = np.full(np.shape(force_x), float(np.sum(chain.normal_force)))
    return SensorReading(force_x=np.asarray(force_x, dtype=np.float64), force_z=normal,
                         torque_y=np.asarray(force_x * float(chain.height), dtype=np.float64))


def readings_from_result(result: Any) -> tuple[SensorReading, SensorReading]:
    """(micro sensor, load cell) over a ``Result``'s time grid (``result.sample(t)`` for another)."""
    chain = result.chain
    micro = micro_sensor_reading(chain, result.base_position, result.position)
    load = load_cell_reading(chain, result.friction)
    return micro, load
