"""Generate the bundled synthetic bags from the model core plus explicit sensor models.

Run ``python -m fingertip_sensors.bags.generator --out bags`` (``--only NAME`` for one). Each bag
is a rosbag2 directory (metadata version 9, MCAP, zstd chunks) holding the topics of
docs/CONVENTIONS.md: what each sensor reads (``fingertip_model.observation``, the mapping the
emulator's model source uses too) during ``fingertip_model.simulate(scene, solver="event")``,
passed through the sensor models of ``emulation.sensor_model``, the stage position, and the
model's true slip events (``topics.GROUND_TRUTH``). A fixed seed per recording makes the output
reproducible. These recordings are synthetic: no real sensor produced them.
"""

from __future__ import annotations

import argparse
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from fingertip_model.observation import readings_from_result

from fingertip_model import topics
from fingertip_sensors.bags.qos import rosbags_qos
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore, message_definition
from fingertip_sensors.bags.writer import McapBagWriter
from fingertip_sensors.emulation.sensor_model import ChannelModel, SamplingModel, sample_times

__all__ = ["RECORDINGS", "Recording", "Sensors", "generate"]

# Bags record the names a node in the root namespace publishes on.
MICRO = topics.absolute(topics.MICRO_SENSOR)
LOAD_CELL = topics.absolute(topics.LOAD_CELL)
STAGE = topics.absolute(topics.STAGE)
TRUTH = topics.absolute(topics.GROUND_TRUTH)
START_NS = 1_700_000_000_000_000_000  # bag time of t = 0 (an arbitrary fixed epoch, for reproducibility)
KIND_END, KIND_CENTRE, KIND_GROSS = 0, 1, 2  # SlipEvent.KIND_*


_DEFAULT_MICRO_CLOCK = SamplingModel(1000.0, jitter_std=20e-6)
_DEFAULT_MICRO_SHEAR = ChannelModel(noise_std=5e-5, quantum=2e-5, full_scale=0.05, drift_std=1e-5)
_DEFAULT_MICRO_NORMAL = ChannelModel(noise_std=1e-4, quantum=5e-5, full_scale=0.5, drift_std=2e-5)
_DEFAULT_MICRO_MOMENT = ChannelModel(noise_std=5e-7, quantum=2e-7, full_scale=5e-4)
_DEFAULT_LOAD_CLOCK = SamplingModel(1000.0, jitter_std=10e-6)
_DEFAULT_LOAD_FRICTION = ChannelModel(noise_std=2e-3, quantum=1e-3, full_scale=10.0, drift_std=5e-4)
_DEFAULT_LOAD_NORMAL = ChannelModel(noise_std=2e-3, quantum=1e-3, full_scale=10.0, drift_std=5e-4)
_DEFAULT_LOAD_MOMENT = ChannelModel(noise_std=2e-5, quantum=1e-5, full_scale=0.1)
_DEFAULT_STAGE_CLOCK = SamplingModel(100.0)


@dataclass(frozen=True)
class Sensors:
    """The sensor models of one recording."""

    micro_clock: SamplingModel = _DEFAULT_MICRO_CLOCK
    micro_shear: ChannelModel = _DEFAULT_MICRO_SHEAR
    micro_normal: ChannelModel = _DEFAULT_MICRO_NORMAL
    micro_moment: ChannelModel = _DEFAULT_MICRO_MOMENT
    load_clock: SamplingModel = _DEFAULT_LOAD_CLOCK
    load_friction: ChannelModel = _DEFAULT_LOAD_FRICTION
    load_normal: ChannelModel = _DEFAULT_LOAD_NORMAL
    load_moment: ChannelModel = _DEFAULT_LOAD_MOMENT
    stage_clock: SamplingModel = _DEFAULT_STAGE_CLOCK


@dataclass(frozen=True)
class Recording:
    """One bundled bag: a scene variation, its sensors and the seed of its noise."""

    name: str
    summary: str
    changes: dict[str, Any] = field(default_factory=dict)
    sensors: Sensors = Sensors()
    seed: int = 0


_FAULTY = Sensors(
    micro_clock=SamplingModel(
        1000.0, jitter_std=50e-6, drop_probability=0.02, burst_rate_hz=1.0, burst_length_s=0.05
    ),
    # A shear axis set to a too-small range: it saturates before the centre slips.
    micro_shear=ChannelModel(noise_std=5e-5, quantum=2e-5, full_scale=0.005, drift_std=1e-5),
    load_clock=SamplingModel(
        1000.0, jitter_std=10e-6, drop_probability=0.01, burst_rate_hz=0.5, burst_length_s=0.1
    ),
)

RECORDINGS: tuple[Recording, ...] = (
    Recording("paper", "the paper's scene (r 10 mm, d_n 2 mm, v 2 mm/s, calibrated mu)", seed=1),
    Recording("mu_high", "paper scene, mu x 1.5, 4 s", {"mu_scale": 1.5, "duration": 4.0}, seed=2),
    Recording("depth_1p5mm", "paper scene pressed 1.5 mm deep", {"depth": 0.0015}, seed=3),
    Recording("speed_4mms", "paper scene dragged at 4 mm/s", {"velocity": 0.004, "duration": 2.0}, seed=4),
    Recording(
        "press_no_drag",
        "press to 2 mm, no drag: no slip (false-alarm test)",
        {"velocity": 0.0, "duration": 2.0},
        seed=5,
    ),
    Recording(
        "sensor_faults",
        "paper scene with dropouts, jitter and a saturated micro-sensor shear axis",
        sensors=_FAULTY,
        seed=6,
    ),
)


def generate(
    recording: Recording, out_dir: Path, simulate: Callable[..., Any] | None = None
) -> dict[str, Any]:
    """Write one recording as ``out_dir/<name>``; return a summary (counts, events, duration)."""
    import fingertip_model  # noqa: PLC0415  # imported late: only generation needs the model

    scene = fingertip_model.load_scene("paper")
    changes = dict(recording.changes)
    if "mu_scale" in changes:
        scale = changes.pop("mu_scale")
        changes["mu"] = scene.mu_s * scale
    scene = scene.replace(**changes, name=recording.name)
    result = (simulate or fingertip_model.simulate)(scene, solver="event")
    rng = np.random.default_rng(recording.seed)
    s = recording.sensors
    store = make_typestore(interface_dirs())
    path = out_dir / recording.name
    if path.exists():
        shutil.rmtree(path)
    records: list[tuple[int, str, bytes]] = []

    sensors = (  # topic, frame, its sampling, its three axes' models, which reading it takes
        (MICRO, "micro_sensor", s.micro_clock, (s.micro_shear, s.micro_normal, s.micro_moment), 0),
        (LOAD_CELL, "load_cell", s.load_clock, (s.load_friction, s.load_normal, s.load_moment), 1),
    )
    for topic, frame, clock, axes, which in sensors:
        t = sample_times(clock, 0.0, scene.duration, rng)
        reading = readings_from_result(result.sample(t))[which]
        true = (reading.force_x, reading.force_z, reading.torque_y)
        fx, fz, my = (model.apply(t, value, rng) for model, value in zip(axes, true, strict=True))
        records += [
            (_ns(ti), topic, _wrench(store, ti, frame, fx=a, fz=b, my=c))
            for ti, a, b, c in zip(t, fx, fz, my, strict=True)
        ]

    t = sample_times(s.stage_clock, 0.0, scene.duration, rng)
    r = result.sample(t)
    records += [
        (_ns(ti), STAGE, _point(store, ti, x, scene.depth)) for ti, x in zip(t, r.base_position, strict=True)
    ]

    events = _events(result)
    records += [(_ns(te), TRUTH, _event(store, te, kind, k)) for te, kind, k in events]

    records.sort(key=lambda rec: rec[0])
    with McapBagWriter(path, compression="zstd", chunk_size=512 * 1024) as writer:
        for topic, msgtype in (
            (MICRO, "geometry_msgs/msg/WrenchStamped"),
            (LOAD_CELL, "geometry_msgs/msg/WrenchStamped"),
            (STAGE, "geometry_msgs/msg/PointStamped"),
            (TRUTH, "fingertip_msgs/msg/SlipEvent"),
        ):
            msgdef, digest = message_definition(store, msgtype)
            writer.add_topic(topic, msgtype, msgdef, digest, [rosbags_qos(topics.SENSOR_PUBLISHER)])
        for stamp, topic, data in records:
            writer.write(topic, stamp, data)
    return {
        "name": recording.name,
        "counts": writer.topic_counts,
        "duration_s": scene.duration,
        "gross_slip_time_s": None
        if not np.isfinite(result.gross_slip_time)
        else float(result.gross_slip_time),
        "events": len(events),
        "size_bytes": sum(f.stat().st_size for f in path.iterdir()),
    }


def _events(result: Any) -> list[tuple[float, int, int]]:
    """True first slips of loaded ends (an end with zero normal force carries nothing to slip), the
    centre's first slip and gross slip, in time order."""
    chain = result.chain
    events: list[tuple[float, int, int]] = []
    for i, k in enumerate(chain.index):
        ts = float(result.first_slip_time[i])
        if np.isfinite(ts) and chain.normal_force[i] > 0:
            events.append((ts, KIND_END, int(k)))
            if i == chain.centre:
                events.append((ts, KIND_CENTRE, 0))
    if np.isfinite(result.gross_slip_time):
        events.append((float(result.gross_slip_time), KIND_GROSS, 0))
    return sorted(events)


def _ns(t: float) -> int:
    return START_NS + round(float(t) * 1e9)


def _header(store: Any, t: float, frame: str) -> Any:
    sec, nsec = divmod(_ns(t), 1_000_000_000)
    types = store.types
    return types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
    )


def _wrench(store: Any, t: float, frame: str, *, fx: float, fz: float, my: float) -> bytes:
    types = store.types
    vec = types["geometry_msgs/msg/Vector3"]
    nan = float("nan")  # axes the 3-axis sensors do not measure (CONVENTIONS.md)
    msg = types["geometry_msgs/msg/WrenchStamped"](
        header=_header(store, t, frame),
        wrench=types["geometry_msgs/msg/Wrench"](
            force=vec(x=float(fx), y=nan, z=float(fz)), torque=vec(x=nan, y=float(my), z=nan)
        ),
    )
    return bytes(store.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))


def _point(store: Any, t: float, x: float, depth: float) -> bytes:
    types = store.types
    msg = types["geometry_msgs/msg/PointStamped"](
        header=_header(store, t, "stage"),
        point=types["geometry_msgs/msg/Point"](x=float(x), y=0.0, z=float(depth)),
    )
    return bytes(store.serialize_cdr(msg, "geometry_msgs/msg/PointStamped"))


def _event(store: Any, t: float, kind: int, k: int) -> bytes:
    msg = store.types["fingertip_msgs/msg/SlipEvent"](
        header=_header(store, t, "ground_truth"), kind=kind, cantilever=k
    )
    return bytes(store.serialize_cdr(msg, "fingertip_msgs/msg/SlipEvent"))


def main(argv: list[str] | None = None) -> int:
    """Generate the bundled bags and print one summary line per bag."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("bags"))
    parser.add_argument("--only", action="append", help="generate only this recording (repeatable)")
    args = parser.parse_args(argv)
    chosen = [r for r in RECORDINGS if not args.only or r.name in args.only]
    args.out.mkdir(parents=True, exist_ok=True)
    for recording in chosen:
        print(generate(recording, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
