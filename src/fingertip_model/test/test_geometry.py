"""Geometry and constants of the chain against MODEL.md and the Inoue-Hirai continuum."""

import math

import numpy as np
import pytest
from fingertip_model.chain import Chain, contact_count
from fingertip_model.scene import Scene, load_scene


def test_paper_scene_has_thirteen_cantilevers_in_contact() -> None:
    chain = Chain.from_scene(load_scene("paper"))
    assert contact_count(0.010, 0.002, 0.001) == 6
    assert list(chain.index) == list(range(-6, 7))
    assert chain.height == pytest.approx(0.008)


def test_lengths_normal_forces_and_stiffnesses_follow_model_md() -> None:
    scene = load_scene("paper")
    chain = Chain.from_scene(scene)
    x = chain.index * 1e-3
    length = np.sqrt(0.010**2 - x**2)
    np.testing.assert_allclose(chain.length, length, rtol=1e-14)
    area = math.pi * 1e-6
    np.testing.assert_allclose(chain.normal_force, 0.2032e6 * area * (length - 0.008) / length,
                               rtol=1e-12, atol=1e-15)
    assert chain.normal_force[6] == chain.normal_force.max()  # highest at the centre
    assert chain.normal_force[0] == pytest.approx(0.0, abs=1e-15)  # zero at the contact edge
    np.testing.assert_allclose(chain.bending_stiffness, 3 * 0.2032e6 * math.pi * 1e-12 / length**3)
    assert chain.link_stiffness == pytest.approx(0.2032e6 * math.pi * 1e-6 / 1e-3)
    np.testing.assert_allclose(chain.mass, 1100.0 * area * length)
    circular = Chain.from_scene(scene.replace(inertia="circular"))
    np.testing.assert_allclose(chain.bending_stiffness / circular.bending_stiffness, 4.0)


def test_stiffness_matrix_is_restoring_not_the_papers_sign() -> None:
    chain = Chain.from_scene(load_scene("paper"))
    k = chain.stiffness_matrix()
    assert np.all(np.linalg.eigvalsh(k) > 0.0)
    assert k[0, 0] == pytest.approx(chain.bending_stiffness[0] + chain.link_stiffness)
    assert k[3, 3] == pytest.approx(chain.bending_stiffness[3] + 2 * chain.link_stiffness)
    assert k[3, 4] == pytest.approx(-chain.link_stiffness)


def test_no_link_springs_without_dr0() -> None:
    chain = Chain.from_scene(load_scene("paper").replace(dr0=0.0))
    assert chain.link_stiffness == 0.0
    np.testing.assert_array_equal(chain.stiffness_matrix(), np.diag(chain.bending_stiffness))


def test_full_depth_leaves_out_the_zero_length_ends() -> None:
    chain = Chain.from_scene(Scene(radius=0.010, depth=0.010, l0=0.001))
    assert chain.left_out == (-10, 10)
    assert list(chain.index) == list(range(-9, 10))
    assert np.all(chain.length > 0) and np.all(np.isfinite(chain.bending_stiffness))


@pytest.mark.parametrize("l0", [0.5e-3, 0.25e-3, 0.1e-3])
def test_total_normal_force_matches_the_inoue_hirai_integral(l0: float) -> None:
    """Sum F_n,k = (A / l0) * int_{-a}^{a} E (1 - h / sqrt(r^2 - x^2)) dx, to O(l0^2)."""
    r, dn, e, dr = 0.010, 0.002, 0.2032e6, 0.1e-3
    chain = Chain.from_scene(Scene(radius=r, depth=dn, l0=l0, dr=dr, dr0=dr, youngs_modulus=e))
    h = r - dn
    a = math.sqrt(r * r - h * h)
    integral = e * (2 * a - 2 * h * math.asin(a / r))
    discrete = chain.normal_force.sum() * l0 / (math.pi * dr**2)
    # Midpoint-rule error for this smooth integrand; the edge cut at N l0 <= a adds O(l0^2) too.
    assert discrete == pytest.approx(integral, rel=3.0 * (l0 / a) ** 2 + 1e-6)
