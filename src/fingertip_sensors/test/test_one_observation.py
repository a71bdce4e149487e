"""One model scene read by both paths: the bundled bags' generator and the emulator's model source.

Both must give each sensor the same values with the same signs (``fingertip_model.observation``);
through the emulator's A/D (the inverse calibration, then the driver's calibration) they may
differ by the quantisation only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fingertip_sensors.bags.generator import RECORDINGS, START_NS, Recording, Sensors, generate
from fingertip_sensors.bags.reader import open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore
from fingertip_sensors.device.calibration import load_calibration
from fingertip_sensors.device.codec import make_encoder
from fingertip_sensors.emulation.emulator import Emulator, PtyLink
from fingertip_sensors.emulation.sensor_model import ChannelModel, SamplingModel
from fingertip_sensors.emulation.sources import ModelWrench

from fingertip_model import topics

CONFIG = Path(__file__).resolve().parents[1] / "config"
OUTPUTS = ("force.x", "force.z", "torque.y")
RATE = 1000.0
# Sensors that change nothing: exact values on the exact 1 kHz grid.
IDEAL = Sensors(
    micro_clock=SamplingModel(RATE), micro_shear=ChannelModel(), micro_normal=ChannelModel(),
    micro_moment=ChannelModel(), load_clock=SamplingModel(RATE), load_friction=ChannelModel(),
    load_normal=ChannelModel(), load_moment=ChannelModel(),
)
SENSORS = {  # topic, the emulator's view, calibration, codec
    "micro_sensor": (topics.MICRO_SENSOR, True, "micro_sensor.yaml", "hexline"),
    "load_cell": (topics.LOAD_CELL, False, "pd3.yaml", "dle"),
}


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Any, Any]]:
    """Per sensor, the generated bag's (times [s], values (n, 3)) for the paper scene."""
    out = tmp_path_factory.mktemp("bags")
    generate(Recording("ideal", "the paper scene, ideal sensors", sensors=IDEAL), out)
    store = make_typestore(interface_dirs())
    streams = {}
    with open_bag(out / "ideal") as b:
        for name, (topic, *_) in SENSORS.items():
            msgs = [store.deserialize_cdr(m.data, "geometry_msgs/msg/WrenchStamped")
                    for m in b.messages([topics.absolute(topic)])]
            stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs]
            t = (np.array(stamps) - START_NS) * 1e-9
            w = [m.wrench for m in msgs]
            streams[name] = (t, np.array([[x.force.x, x.force.z, x.torque.y] for x in w]))
    return streams


@pytest.mark.parametrize("name", list(SENSORS))
def test_generator_and_emulator_read_the_same_values_with_the_same_signs(
    bag: dict[str, tuple[Any, Any]], name: str
) -> None:
    _, centre, calibration_file, codec = SENSORS[name]
    t, recorded = bag[name]
    assert np.allclose(t, np.arange(len(t)) / RATE, rtol=0, atol=1e-9)
    source = ModelWrench("paper", OUTPUTS, centre=centre, rate_hz=RATE)
    emulated = np.array([source(ti) for ti in t])
    assert emulated == pytest.approx(recorded, rel=1e-9, abs=1e-15)
    # One story about a +x drag: the surface holds the fingertip back, both sensors read it
    # negative along x and about y, and pressed (positive) along z.
    dragging = recorded[:, 0] != 0.0
    assert dragging.sum() > 0.9 * len(t)
    assert np.all(recorded[dragging, 0] < 0) and np.all(recorded[:, 1] > 0)
    assert np.all(np.sign(recorded[:, 2]) == np.sign(recorded[:, 0]))

    # Through the emulator's A/D: the SI values a perfect driver recovers from its frames.
    calibration = load_calibration(CONFIG / calibration_file)
    emulator = Emulator(PtyLink(Path("unused")), make_encoder(codec, calibration.layout), calibration,
                        source, rate_hz=RATE, celsius=25.0 if calibration.temperature else None)
    through_adc = np.array([emulator.frame_bytes()[1].values for _ in t])
    assert np.all(np.abs(through_adc - recorded) <= np.array(calibration.quantum()))
    assert np.all(through_adc[dragging, 0] < 0) and np.all(through_adc[:, 1] > 0)


BUNDLED = Path(__file__).resolve().parents[3] / "bags"


@pytest.mark.skipif(not (BUNDLED / "paper").is_dir(), reason="the workspace's bundled bags are not here")
def test_the_bundled_paper_bag_is_what_the_generator_writes(tmp_path: Path) -> None:
    paper = next(r for r in RECORDINGS if r.name == "paper")
    generate(paper, tmp_path)
    with open_bag(BUNDLED / "paper") as bundled, open_bag(tmp_path / "paper") as fresh:
        assert bundled.topics.keys() == fresh.topics.keys()
        for topic in bundled.topics:
            assert [(m.timestamp, m.data) for m in bundled.messages([topic])] == [
                (m.timestamp, m.data) for m in fresh.messages([topic])
            ], f"bags/paper {topic} is not what the generator writes: regenerate the bundled bags"
