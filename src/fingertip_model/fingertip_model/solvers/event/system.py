"""The chain as the event solver reads it: its matrices, per-end constants and the run's counters."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fingertip_model.base_motion import BaseMotion
from fingertip_model.chain import Chain

__all__ = ["ChainSystem", "ComplexArray", "FloatArray", "IntArray", "Stats", "mask_array"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]


class ChainSystem:
    """M X'' = -K X + K_b s + C_b s' - C X' - f for one chain, and the scales its tolerances use."""

    def __init__(self, chain: Chain, motion: BaseMotion) -> None:
        self.chain = chain
        self.n = chain.n
        self.k = chain.stiffness_matrix()
        self.c = chain.damping_matrix()
        self.damped = bool(np.any(self.c != 0.0))
        self.kb = chain.bending_stiffness
        self.cb = chain.bending_damping
        self.m = chain.mass
        self.cb_sum = float(np.sum(chain.bending_damping))
        self.minv = 1.0 / chain.mass
        self.limit_s = chain.mu_s * chain.normal_force
        self.limit_k = chain.mu_k * chain.normal_force
        # Ends with no friction at all cannot stick: they are free throughout.
        self.frictionless = self.limit_s == 0.0
        root_minv = np.sqrt(self.minv)
        # M^-1/2 K M^-1/2: its principal submatrices give each free set's squared frequencies.
        self.scaled_k = root_minv[:, None] * self.k * root_minv[None, :]
        slopes = [abs(motion.tail_velocity)]
        if len(motion.times) > 1:
            slopes += list(np.abs(np.diff(motion.positions) / np.diff(motion.times)))
        # The base's fastest speed: the scale of the velocity tolerances.
        self.v_scale = max(*slopes, 1e-12)

    def forces(self, x: FloatArray, v: FloatArray, s: float, w: float) -> FloatArray:
        """The elastic and viscous force on every end (friction left out)."""
        f = self.kb * (s - x) - self.k @ x + self.kb * x  # k_b(s - X) + link forces
        f = f + self.cb * w - self.c @ v
        return np.asarray(f, dtype=np.float64)


@dataclass
class Stats:
    """What a run counts: segments, events by kind, modes built, sweep samples."""

    segments: int = 0
    events: dict[str, int] = field(default_factory=lambda: {
        "break": 0, "stick": 0, "reversal": 0, "touch": 0, "knot": 0, "tie_enumerations": 0,
        "fallback": 0})
    modes_built: int = 0
    samples: int = 0


def mask_array(mask: int, n: int) -> NDArray[np.bool_]:
    """The free set ``mask`` (bit i: end i is free) as a boolean array over the n ends."""
    return np.array([bool(mask >> i & 1) for i in range(n)], dtype=np.bool_)
