"""The emulator's sources: a recorded bag (written here with rosbags) and fingertip_model's run."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fingertip_sensors.emulation.sources import ModelWrench, RecordedWrench

from fingertip_model import topics

OUTPUTS = ("force.x", "force.z", "torque.y")
LOAD_CELL = topics.absolute(topics.LOAD_CELL)


def _write_bag(path: Path, topic: str, samples: list[tuple[float, tuple[float, ...]]]) -> None:
    from rosbags.rosbag2 import Writer  # noqa: PLC0415
    from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415

    store = get_typestore(Stores.LATEST)
    msgtype = "geometry_msgs/msg/WrenchStamped"
    types = store.types
    with Writer(path, version=9) as writer:
        connection = writer.add_connection(topic, msgtype, typestore=store)
        other = writer.add_connection("/other", msgtype, typestore=store)
        for t, (fx, fz, ty) in samples:
            sec, nanosec = divmod(round((100.0 + t) * 1e9), 1_000_000_000)
            msg = types[msgtype](
                header=types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="f"
                ),
                wrench=types["geometry_msgs/msg/Wrench"](
                    force=types["geometry_msgs/msg/Vector3"](x=fx, y=math.nan, z=fz),
                    torque=types["geometry_msgs/msg/Vector3"](x=math.nan, y=ty, z=math.nan),
                ),
            )
            data = store.serialize_cdr(msg, msgtype)
            writer.write(connection, sec * 1_000_000_000 + nanosec, data)
            writer.write(other, sec * 1_000_000_000 + nanosec, data)


def test_bag_source_holds_each_value_and_loops(tmp_path: Path) -> None:
    samples = [(0.0, (-0.1, 1.0, -0.001)), (0.01, (-0.2, 1.1, -0.002)), (0.02, (-0.3, 1.2, -0.003))]
    _write_bag(tmp_path / "bag", LOAD_CELL, samples)
    source = RecordedWrench(tmp_path / "bag", LOAD_CELL, OUTPUTS)
    # Stamps are relative to the first message; zero-order hold between them.
    assert source(0.0) == samples[0][1]
    assert source(0.005) == samples[0][1]
    assert source(0.0101) == samples[1][1]
    # The span is first to last stamp (20 ms): then it starts again.
    assert source(0.0205) == samples[0][1]
    assert source(0.0301) == samples[1][1]
    # Outputs pick fields in the calibration's order.
    assert RecordedWrench(tmp_path / "bag", LOAD_CELL, ("torque.y", "force.x"))(0.0) == (-0.001, -0.1)


def test_bag_source_names_a_missing_topic(tmp_path: Path) -> None:
    _write_bag(tmp_path / "bag", "/a", [(0.0, (0.0, 1.0, 0.0))])
    with pytest.raises(ValueError, match=r"no topic '/missing'; it has \['/a', '/other'\]"):
        RecordedWrench(tmp_path / "bag", "/missing", OUTPUTS)


def test_bag_source_refuses_a_missing_bag_or_a_topic_of_another_type(tmp_path: Path) -> None:
    # A ValueError naming the bag (the emulator node turns it into one start-up line, exit 2).
    with pytest.raises(ValueError, match=r"^bag .*nothing cannot be read: "):
        RecordedWrench(tmp_path / "nothing", LOAD_CELL, OUTPUTS)
    from rosbags.rosbag2 import Writer  # noqa: PLC0415
    from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415

    store = get_typestore(Stores.LATEST)
    with Writer(tmp_path / "points", version=9) as writer:
        connection = writer.add_connection("/p", "geometry_msgs/msg/PointStamped", typestore=store)
        msg = store.types["geometry_msgs/msg/PointStamped"](
            header=store.types["std_msgs/msg/Header"](
                stamp=store.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="f"),
            point=store.types["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0))
        writer.write(connection, 1, store.serialize_cdr(msg, "geometry_msgs/msg/PointStamped"))
    with pytest.raises(ValueError, match=r"topic '/p' is geometry_msgs/msg/PointStamped; allowed is "
                                         r"geometry_msgs/msg/WrenchStamped$"):
        RecordedWrench(tmp_path / "points", "/p", OUTPUTS)


@pytest.fixture(scope="module")
def model_run() -> object:
    pytest.importorskip("fingertip_model")
    from fingertip_model.scene import load_scene  # noqa: PLC0415

    from fingertip_model import simulate  # noqa: PLC0415

    return simulate(load_scene("paper"), solver="event")


@pytest.mark.parametrize("centre", [True, False])
def test_model_source_gives_the_sensor_its_reaction(model_run: object, centre: bool) -> None:
    import numpy as np  # noqa: PLC0415

    source = ModelWrench("paper", OUTPUTS, centre=centre, rate_hz=1000.0)
    run = model_run.sample(np.array([0.5, 1.0, 1.5]))  # type: ignore[attr-defined]
    chain = run.chain
    for i, t in enumerate((0.5, 1.0, 1.5)):
        shear, normal, moment = source(t)
        if centre:
            assert shear == pytest.approx(-run.centre_shear[i], rel=1e-9)
            assert normal == pytest.approx(run.centre_normal[i])
            assert moment == pytest.approx(shear * chain.length[chain.centre])
        else:
            assert shear == pytest.approx(-run.total_friction[i], rel=1e-9)
            assert normal == pytest.approx(float(np.sum(run.normal_force)))
            assert moment == pytest.approx(-run.friction_moment[i], rel=1e-9)
        # The reaction to friction that resists a +x drag reads negative; normal force positive.
        assert shear < 0 < normal
    if not centre:
        # Past gross slip (2 s in the paper's scene) the friction is mu_k times the normal force.
        from fingertip_model.scene import load_scene  # noqa: PLC0415

        shear, normal, _ = source(2.5)
        assert shear == pytest.approx(-load_scene("paper").mu_k * normal, rel=1e-3)
    assert source.duration_s == pytest.approx(3.0)
    assert source(0.0) == source(source.duration_s)


def test_model_source_refuses_outputs_it_cannot_give() -> None:
    pytest.importorskip("fingertip_model")
    with pytest.raises(ValueError, match=r"also wants \['torque.z'\]"):
        ModelWrench("paper", ("force.x", "torque.z"), centre=False, rate_hz=100.0)
