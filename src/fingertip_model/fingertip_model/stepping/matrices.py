"""The chain's matrices for one step size: Moreau-Jean's iteration matrix and the impulse limits.

For a fixed dt and theta everything the step multiplies by is constant: the tridiagonal
``A = M + theta dt C + theta^2 dt^2 K`` (diagonal and off-diagonal), the impulse limits
``rho = dt mu F_n`` (static and kinetic) and the per-row products the kernel would otherwise
form in every step. :func:`pack` forms them once, into the kernel's ``par`` layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from fingertip_model.stepping.kernel import (
    N_PAR,
    P_CB,
    P_CL,
    P_CLV,
    P_DIAG,
    P_DTCB,
    P_DTCL,
    P_KB,
    P_LK,
    P_LS,
    P_M,
    P_OFF,
    P_RK,
    P_RS,
)

__all__ = ["ChainLike", "Packed", "pack"]

FloatArray = npt.NDArray[np.float64]


class ChainLike(Protocol):
    """What the stepper reads from a chain (``fingertip_model.chain.Chain`` provides it)."""

    @property
    def rest_position(self) -> FloatArray: ...
    @property
    def normal_force(self) -> FloatArray: ...
    @property
    def bending_stiffness(self) -> FloatArray: ...
    @property
    def mass(self) -> FloatArray: ...
    @property
    def bending_damping(self) -> FloatArray: ...
    @property
    def link_damping(self) -> FloatArray: ...
    @property
    def link_stiffness(self) -> float: ...
    @property
    def mu_s(self) -> float: ...
    @property
    def mu_k(self) -> float: ...


@dataclass(frozen=True)
class Packed:
    """The chain for the kernel: ``par`` (n, N_PAR), the link stiffness, whether it is damped."""

    par: FloatArray
    link_stiffness: float
    damped: bool


def pack(chain: ChainLike, dt: float, theta: float) -> Packed:
    """The kernel's per-end constants of ``chain`` for the step ``dt`` and the weight ``theta``."""
    f64 = np.float64
    mass = np.asarray(chain.mass, dtype=f64)
    n = mass.shape[0]
    if n < 1:
        raise ValueError("chain has no cantilever in contact: nothing to step")
    kb = np.asarray(chain.bending_stiffness, dtype=f64)
    if np.any(mass < 0.0) or np.any(kb <= 0.0):
        raise ValueError("chain needs masses >= 0 and bending stiffnesses > 0")
    fn = np.asarray(chain.normal_force, dtype=f64)
    # Without any damping the kernel skips the damping terms (they would add exact zeros).
    damped = bool(np.any(np.asarray(chain.bending_damping) != 0.0)
                  or np.any(np.asarray(chain.link_damping) != 0.0))
    ks = float(chain.link_stiffness)
    par = np.zeros((n, N_PAR))
    par[:, P_M] = mass
    par[:, P_KB] = kb
    par[:, P_CB] = np.asarray(chain.bending_damping, dtype=f64)
    par[: n - 1, P_CL] = np.asarray(chain.link_damping, dtype=f64)
    par[:, P_LS] = float(chain.mu_s) * fn
    par[:, P_LK] = float(chain.mu_k) * fn
    # Each product is formed with the operations, in the order, that the kernel's expressions
    # would use, so that forming it here changes no value.
    th_dt = theta * dt
    th2_dt2 = th_dt * th_dt
    cl = par[: n - 1, P_CL]
    c_row = par[:, P_CB] + 0.0
    c_row[1:] += cl
    c_row[:-1] += cl
    k_row = kb.copy()
    k_row[1:] += ks
    k_row[:-1] += ks
    par[:, P_DIAG] = mass + th_dt * c_row + th2_dt2 * k_row
    par[: n - 1, P_OFF] = -(th_dt * cl + th2_dt2 * ks)
    par[:, P_RS] = dt * par[:, P_LS]
    par[:, P_RK] = dt * par[:, P_LK]
    par[:, P_CLV] = (1.0 - theta) * par[:, P_CL]
    par[:, P_DTCB] = dt * par[:, P_CB]
    par[:, P_DTCL] = dt * par[:, P_CL]
    return Packed(par=par, link_stiffness=ks, damped=damped)
