"""The benchmark's scenes: the paper scene, the stability matrix and the cost-growth chains.

Every scene is the shipped paper scene (mu calibrated so that t_A = 2 s) with a few values
replaced, so each row of the stability matrix differs from the paper in the one property it
stresses. Scene.replace validates each one, as any user scene would be.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fingertip_model.chain import Chain, contact_half_width
from fingertip_model.scene import Scene, load_scene

__all__ = ["BenchScene", "cost_growth_scene", "paper_scene", "stability_scenes"]


@dataclass(frozen=True)
class BenchScene:
    """A named scene of the benchmark and why it is there."""

    key: str
    scene: Scene
    stresses: str


def paper_scene() -> Scene:
    return load_scene("paper")


def _centre_length(scene: Scene) -> float:
    return scene.radius


def _dr0_for_ratio(scene: Scene, ratio: float) -> float:
    """dr0 giving k_s / k_b,0 = ratio at the centre cantilever (length r), other values kept.

    k_s = E pi dr0^2 / l0 and k_b,0 = 3 E I / r^3, so the ratio is set by dr0 alone without
    changing N (l0 fixed) or the normal forces (dr fixed).
    """
    inertia = math.pi * scene.dr**4 * (1.0 if scene.inertia == "paper" else 0.25)
    kb0 = 3.0 * scene.youngs_modulus * inertia / _centre_length(scene) ** 3
    return math.sqrt(ratio * kb0 * scene.l0 / (scene.youngs_modulus * math.pi))


def _density_for_mass(scene: Scene, mass: float) -> float:
    """Density giving the centre cantilever (the heaviest) the mass ``mass`` [kg]."""
    return mass / (math.pi * scene.dr**2 * _centre_length(scene))


def refined_scene(base: Scene, big_n: int) -> Scene:
    """The paper's fingertip cut into N = big_n cantilevers per side (l0 = dr = dr0 = a / N).

    The paper sets dr = dr0 = l0; refining keeps that. Normal forces scale with dr^2 and
    bending stiffnesses with dr^4, so the drag needed to slip the ends falls with l0^2: mu is
    scaled by the centre's k_b / F_n ratio against the paper scene so that slip still starts
    and spreads within the run (t_A near the paper's 2 s; the benchmark reports the t_A each
    refined chain actually has).
    """
    a = contact_half_width(base.radius, base.depth)
    l0 = a / big_n
    scene = base.replace(l0=l0, dr=l0, dr0=l0, name=f"refined_N{big_n}")
    c0, c1 = Chain.from_scene(base), Chain.from_scene(scene)
    ratio = (c1.bending_stiffness[c1.centre] / c1.normal_force[c1.centre]) / (
        c0.bending_stiffness[c0.centre] / c0.normal_force[c0.centre])
    return scene.replace(mu_s=base.mu_s * ratio, mu_k=base.mu_k * ratio)


def cost_growth_scene(big_n: int, duration: float) -> Scene:
    base = paper_scene()
    if big_n == Chain.from_scene(base).index[-1]:
        return base.replace(duration=duration)
    return refined_scene(base, big_n).replace(duration=duration)


def stability_scenes(*, include_large: bool = True) -> list[BenchScene]:
    """The stability matrix's rows, each the paper scene with the stressed property changed."""
    p = paper_scene()
    rows: list[BenchScene] = [BenchScene("paper", p, "the paper's scene (reference case)")]
    for ratio in (1.0, 1e2, 1e4, 1e6, 1e8):
        rows.append(BenchScene(f"stiffness_1e{round(math.log10(ratio))}",
                               p.replace(dr0=_dr0_for_ratio(p, ratio), name=f"ks_over_kb_{ratio:g}"),
                               f"k_s / k_b,0 = {ratio:g} (dr0 = {_dr0_for_ratio(p, ratio):.3g} m)"))
    for mass in (1e-6, 1e-9):
        rows.append(BenchScene(f"mass_{mass:g}", p.replace(density=_density_for_mass(p, mass)),
                               f"heaviest cantilever {mass:g} kg (density scaled)"))
    rows.append(BenchScene("massless", p.replace(density=_density_for_mass(p, 1e-15)),
                           "massless limit: heaviest cantilever 1e-15 kg (density must stay > 0)"))
    rows.append(BenchScene("mu_0", p.replace(mu_s=0.0, mu_k=0.0), "mu = 0: every end slides at once"))
    rows.append(BenchScene("mu_huge", p.replace(mu_s=1e3, mu_k=1e3),
                           "mu = 1000: nothing with a normal force slips in the run"))
    rows.append(BenchScene("depth_tiny", p.replace(depth=0.04e-3),
                           "d_n = 0.04 mm: a < l0, only the centre touches (N = 0)"))
    rows.append(BenchScene("depth_r", p.replace(depth=p.radius),
                           "d_n = r: the whole half-disc (zero-length edge positions left out)"))
    for factor in (100.0, 1000.0):
        rows.append(BenchScene(f"speed_{factor:g}x",
                               p.replace(velocity=p.velocity * factor, duration=p.duration / factor),
                               f"drag {factor:g}x faster, same drag distance"))
    rows.append(BenchScene("stick_slip", p.replace(mu_s=p.mu_s, mu_k=0.5 * p.mu_s),
                           "mu_s = 2 mu_k: true stick-slip"))
    rows.append(BenchScene("overdamped", p.replace(damping_ratio=5.0), "zeta = 5: over-damped"))
    if include_large:
        for big_n in (1000, 10000):
            rows.append(BenchScene(f"N_{big_n}", refined_scene(p, big_n),
                                   f"N = {big_n} (n = {2 * big_n + 1}; l0 = dr = dr0 = a / N, "
                                   "mu scaled)"))
    return rows
