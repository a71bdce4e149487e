"""The cantilevers in contact and their constants, exactly as in shared/MODEL.md.

Geometry: cantilever k sits on the equator at x_k = k l0 with natural length
l_k = sqrt(r^2 - x_k^2); the plane is at h = r - d_n; it is in contact when |x_k| <= a,
a = sqrt(r^2 - h^2). Normal force (Inoue-Hirai virtual spring) F_n = E A (l_k - h) / l_k,
bending stiffness k_b = 3 E I / l_k^3 (I = pi dr^4 as printed in the paper, or pi dr^4 / 4),
link stiffness k_s = E pi dr0^2 / l0, mass m = rho A l_k, dashpots with ratio zeta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fingertip_model.scene import Scene

__all__ = ["Chain", "contact_count", "contact_half_width"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Relative tolerance on a / l0 so that a = 6 mm, l0 = 1 mm (exact on paper, 5.999... in floats)
# gives N = 6 as the paper does.
_N_TOLERANCE = 1e-9


def contact_half_width(radius: float, depth: float) -> float:
    """a = sqrt(2 r d_n - d_n^2)."""
    return math.sqrt(max(2.0 * radius * depth - depth * depth, 0.0))


def contact_count(radius: float, depth: float, l0: float) -> int:
    """N = floor(a / l0), with a small tolerance for values that are integers on paper."""
    ratio = contact_half_width(radius, depth) / l0
    return math.floor(ratio * (1.0 + _N_TOLERANCE) + _N_TOLERANCE)


@dataclass(frozen=True)
class Chain:
    """Constants of the simulated chain; arrays are over k = index[0] .. index[-1] (-N .. N)."""

    index: IntArray
    rest_position: FloatArray
    length: FloatArray
    normal_force: FloatArray
    bending_stiffness: FloatArray
    mass: FloatArray
    link_stiffness: float
    bending_damping: FloatArray
    link_damping: FloatArray
    mu_s: float
    mu_k: float
    height: float
    # Positions |k| <= N that were left out because their natural length is zero (d_n = r).
    left_out: tuple[int, ...] = ()

    @staticmethod
    def from_scene(scene: Scene) -> Chain:
        r, dn, l0 = scene.radius, scene.depth, scene.l0
        h = r - dn
        big_n = contact_count(r, dn, l0)
        ks = np.arange(-big_n, big_n + 1, dtype=np.int64)
        x = ks * l0
        length_sq = r * r - x * x
        # Rounding can make the outermost l_k^2 a hair negative at d_n = r; those ends have
        # zero length (no mass, infinite bending stiffness), so they are not modelled.
        keep = length_sq > (1e-12 * r) ** 2
        left_out = tuple(int(k) for k in ks[~keep])
        ks, x, length_sq = ks[keep], x[keep], length_sq[keep]
        length = np.sqrt(length_sq)
        area = math.pi * scene.dr**2
        # A cantilever whose length is below h by rounding touches the plane at zero force.
        compression = np.maximum(length - h, 0.0)
        normal = scene.youngs_modulus * area * compression / length
        second_moment = math.pi * scene.dr**4 * (1.0 if scene.inertia == "paper" else 0.25)
        kb = 3.0 * scene.youngs_modulus * second_moment / length**3
        ksp = scene.youngs_modulus * math.pi * scene.dr0**2 / l0
        mass = scene.density * area * length
        zeta = scene.damping_ratio
        cb = 2.0 * zeta * np.sqrt(kb * mass)
        m_red = mass[:-1] * mass[1:] / (mass[:-1] + mass[1:]) if len(mass) > 1 else np.zeros(0)
        cl = 2.0 * zeta * np.sqrt(ksp * m_red)
        return Chain(index=ks, rest_position=np.asarray(x, dtype=np.float64), length=length,
                     normal_force=normal, bending_stiffness=kb, mass=mass, link_stiffness=ksp,
                     bending_damping=cb, link_damping=np.asarray(cl, dtype=np.float64),
                     mu_s=scene.mu_s, mu_k=scene.mu_k, height=h, left_out=left_out)

    @property
    def n(self) -> int:
        return len(self.index)

    @property
    def centre(self) -> int:
        """Array position of k = 0."""
        return int(np.flatnonzero(self.index == 0)[0])

    def stiffness_matrix(self) -> FloatArray:
        """K = diag(k_b) + k_s L, L the path Laplacian (restoring sign, not the paper's eq. 4)."""
        n = self.n
        lap = np.zeros((n, n))
        if n > 1 and self.link_stiffness > 0.0:
            i = np.arange(n - 1)
            lap[i, i] += 1.0
            lap[i + 1, i + 1] += 1.0
            lap[i, i + 1] -= 1.0
            lap[i + 1, i] -= 1.0
        return np.diag(self.bending_stiffness) + self.link_stiffness * lap

    def damping_matrix(self) -> FloatArray:
        """C = diag(c_b) + the link dashpots' weighted Laplacian."""
        c = np.diag(self.bending_damping.copy())
        for i, cl in enumerate(self.link_damping):
            c[i, i] += cl
            c[i + 1, i + 1] += cl
            c[i, i + 1] -= cl
            c[i + 1, i] -= cl
        return c

    def elastic_force(self, position: FloatArray, velocity: FloatArray,
                      base_position: float, base_velocity: float) -> FloatArray:
        """Spring and dashpot force on each free end (everything except friction)."""
        f = self.bending_stiffness * (base_position - position)
        f = f + self.bending_damping * (base_velocity - velocity)
        if self.n > 1:
            stretch = self.link_stiffness * np.diff(position) + self.link_damping * np.diff(velocity)
            f[:-1] += stretch
            f[1:] -= stretch
        return np.asarray(f, dtype=np.float64)

    def elastic_energy(self, position: FloatArray, base_position: float) -> float:
        """0.5 k_b (s - X)^2 summed, plus 0.5 k_s (X_{k+1} - X_k)^2 over the links."""
        bend = 0.5 * float(np.sum(self.bending_stiffness * (base_position - position) ** 2))
        link = 0.5 * self.link_stiffness * float(np.sum(np.diff(position) ** 2))
        return bend + link

    def kinetic_energy(self, velocity: FloatArray) -> float:
        return 0.5 * float(np.sum(self.mass * velocity**2))
