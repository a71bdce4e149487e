"""The core as a live node drives it: a warning handed over the moment it is raised."""

from __future__ import annotations

from pathlib import Path

from fingertip_sensors.detection.bag_streams import read_bag
from fingertip_sensors.detection.core import KIND_GROSS_SLIP, DetectorWarning, SlipDetector
from fingertip_sensors.detection.fingertip import Fingertip

ROOT = Path(__file__).resolve().parents[3]
PAPER = Fingertip(name="paper", radius=0.01, dr=0.001, dr0=0.001, l0=0.001, youngs_modulus=0.2032e6,
                  density=1100.0)


def test_a_gross_slip_is_handed_over_before_the_model_is_calibrated_on_it() -> None:
    samples = sorted(read_bag(ROOT / "bags" / "paper").samples, key=lambda s: s.stamp)
    handed: list[tuple[DetectorWarning, bool]] = []
    detector = SlipDetector(PAPER)
    model = detector._model
    assert model is not None
    detector.on_warning = lambda w: handed.append((w, model.calibrated))
    returned: list[DetectorWarning] = []
    feed = {"stage": detector.stage, "micro": detector.micro, "load": detector.load}
    for sample in samples:
        if sample.role in feed:
            returned += feed[sample.role](sample.stamp, *sample.values)
    assert [w for w, _ in handed] == returned
    gross = [calibrated for w, calibrated in handed if w.kind == KIND_GROSS_SLIP]
    assert gross, "no gross slip on bags/paper"
    # The first gross slip calibrates the model; its warning left before that work began.
    assert gross[0] is False
    assert model.calibrated
