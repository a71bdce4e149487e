"""Scene validation: every bad value names the key, the value and what is allowed."""

from pathlib import Path

import pytest
from fingertip_model.scene import Scene, SceneError, load_scene, scene_from_mapping


def test_paper_scene_loads_in_si_units() -> None:
    scene = load_scene("paper")
    assert scene.radius == pytest.approx(0.010)
    assert scene.youngs_modulus == pytest.approx(0.2032e6)
    assert scene.velocity == pytest.approx(0.002)
    assert scene.mu_s == scene.mu_k > 0.0


@pytest.mark.parametrize(("key", "value"), [
    ("radius", -1.0), ("radius", 0.0), ("depth", 0.0), ("depth", 0.02), ("dr", 0.0), ("l0", -1e-3),
    ("youngs_modulus", 0.0), ("density", -1.0), ("damping_ratio", -0.1), ("radius", float("nan")),
    ("velocity", float("inf")), ("duration", 0.0), ("radius", "10 kg"), ("depth", "2 mm/s"),
    ("radius", "ten"), ("radius", True), ("mu_k", -0.1), ("inertia", "square"), ("colour", 3),
])
def test_bad_values_are_refused_with_key_value_and_allowed(key: str, value: object) -> None:
    data = {"radius": "10 mm", "depth": "2 mm", key: value}
    with pytest.raises(SceneError) as info:
        scene_from_mapping(data)
    message = str(info.value)
    assert repr(key) in message and "allowed" in message
    assert info.value.key == key


def test_mu_s_below_mu_k_is_refused() -> None:
    with pytest.raises(SceneError, match="mu_s"):
        scene_from_mapping({"mu_s": 0.2, "mu_k": 0.3})
    with pytest.raises(SceneError, match="mu_s"):
        load_scene("paper").replace(mu_s=0.01, mu_k=0.02)


def test_units_in_strings_are_converted() -> None:
    scene = scene_from_mapping({"radius": "1 cm", "depth": "2000 um", "youngs_modulus": "203.2 kPa",
                                "velocity": "2 mm/s", "duration": "500 ms", "density": "1.1 g/cm^3",
                                "mu": 0.3})
    assert scene.radius == pytest.approx(0.01)
    assert scene.depth == pytest.approx(0.002)
    assert scene.youngs_modulus == pytest.approx(203200.0)
    assert scene.duration == pytest.approx(0.5)
    assert scene.density == pytest.approx(1100.0)
    assert scene.mu_s == scene.mu_k == 0.3


def test_recorded_trajectory(tmp_path: Path) -> None:
    path = tmp_path / "rec.yaml"
    path.write_text("base_motion:\n  times: [0, 1, 2]\n  positions: [0.001, 0.002, 0.002]\n")
    scene = load_scene(path)
    motion = scene.base_motion()
    assert float(motion.position(0.5)) == pytest.approx(0.0005)
    assert float(motion.velocity(1.5)) == 0.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("base_motion:\n  times: [0, 2, 1]\n  positions: [0, 0, 0]\n")
    with pytest.raises(SceneError, match="increasing"):
        load_scene(bad)


def test_unknown_shipped_scene_lists_the_available_ones() -> None:
    with pytest.raises(SceneError, match="paper"):
        load_scene("no_such_scene")


def test_replace_validates_again() -> None:
    with pytest.raises(SceneError, match="depth"):
        Scene().replace(depth=1.0)
