"""Synthetic trials with ground truth, for tuning and judging the slip detector.

A trial is a scene (the true fingertip, friction, motion), the sensors that watch it (noise,
drift, bias, dropouts, saturation, a missing sensor) and the fingertip *as the user believes it
is* (which may be off). It is simulated with the model core's event-driven solver, sampled
through the sensor models at the rig's rates (both force sensors 1 kHz, the stage 100 Hz), and
the truth is taken per stroke from the solver's stick/slip states: a stroke starts when the stage
starts moving (or reverses) and the contact has stuck again; its centre-zone slip is the first
slip of a loaded end with |x| <= a/3 in that stroke, its gross slip the moment the last loaded
end has slipped.

``TRIALS`` spans what a user meets: mu 0.08-0.6, speeds 0.5-8 mm/s, depths 1-3 mm, other
fingertips, mu_s > mu_k with damping, an accelerating drag, a drag that stops before gross slip,
two strokes with a reversal, a long hold, noise up to 4x, an untared bias, drift, dropouts, a
saturated axis, a missing sensor. ``write_bag`` stores one as a rosbag2 bag with the suite's
topics and ground truth, so the offline tools can be run on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from fingertip_model.chain import contact_half_width
from fingertip_model.scene import Scene, load_scene

from fingertip_model import observation
from fingertip_sensors.emulation.sensor_model import ChannelModel, SamplingModel, sample_times

__all__ = ["TRIALS", "Streams", "Stroke", "Trial", "simulate_trial", "write_bag", "zone_indices"]

FloatArray = npt.NDArray[np.float64]

FINGERTIP_KEYS = ("radius", "dr", "dr0", "l0", "youngs_modulus", "density")


@dataclass(frozen=True)
class Noise:
    """Sensor imperfections relative to the shipped sensor models (scale 1 = as shipped)."""

    scale: float = 1.0
    drift_scale: float = 1.0
    micro_bias: float = 0.0  # untared bias of the micro sensor's shear [N]
    load_bias: float = 0.0  # untared bias of the load cell's tangential axis [N]
    drop_probability: float = 0.0
    burst_rate_hz: float = 0.0
    burst_length_s: float = 0.0
    micro_shear_range: float = 0.05  # full scale of the micro sensor's shear axis [N]
    missing: str = ""  # "", "micro" or "load"


@dataclass(frozen=True)
class Trial:
    """One synthetic recording: the true scene, its motion, its sensors, what the user believes."""

    name: str
    changes: dict[str, Any] = field(default_factory=dict)
    motion: tuple[tuple[float, float], ...] = ()  # (t [s], s [m]) knots; empty: the scene's ramp
    noise: Noise = Noise()
    believed: dict[str, float] = field(default_factory=dict)  # factors on the true fingertip keys
    seed: int = 0
    summary: str = ""

    def scene(self) -> Scene:
        scene = load_scene("paper").replace(name=self.name)
        changes = dict(self.changes)
        if "mu" in changes:
            mu = changes.pop("mu")
            changes["mu_s"] = changes["mu_k"] = mu
        if self.motion:
            changes["trajectory_times"] = tuple(t for t, _ in self.motion)
            changes["trajectory_positions"] = tuple(s for _, s in self.motion)
        return scene.replace(**changes)

    def believed_fingertip(self) -> dict[str, float | str]:
        """The fingertip file a user would write for this trial (only the fingertip keys)."""
        scene = self.scene()
        out: dict[str, float | str] = {"name": f"{self.name} (believed)"}
        for key in FINGERTIP_KEYS:
            out[key] = float(getattr(scene, key)) * float(self.believed.get(key, 1.0))
        return out


@dataclass(frozen=True)
class Stroke:
    """Truth of one stroke: when it began (contact stuck, stage moving), its centre-zone slip,
    its first loaded end's slip and its gross slip [s]; NaN where it did not happen."""

    start: float
    end: float
    direction: int
    first_loaded_slip: float
    centre_zone_slip: float
    gross_slip: float


@dataclass(frozen=True)
class Streams:
    """A trial's sampled sensor streams (the wire's axes) and its truth."""

    micro: FloatArray  # (m, 4): t, force.x, force.z, torque.y
    load: FloatArray  # (m, 4)
    stage: FloatArray  # (m, 3): t, point.x = s, point.z = depth
    strokes: tuple[Stroke, ...]
    events: tuple[tuple[float, int, int], ...]  # (t, SlipEvent kind, cantilever)
    zone: tuple[int, ...]


def zone_indices(radius: float, depth: float, l0: float, n_max: int) -> tuple[int, ...]:
    """Cantilever indices k of the centre zone |k l0| <= a / 3."""
    a = contact_half_width(radius, depth)
    return tuple(k for k in range(-n_max, n_max + 1) if abs(k * l0) <= a / 3.0 + 1e-12)


def _strokes(result: Any, zone: Sequence[int]) -> list[Stroke]:
    chain = result.chain
    t = result.time
    v = result.base_velocity
    loaded = chain.normal_force > 0
    in_zone = np.isin(chain.index, np.asarray(zone)) & loaded
    direction = np.sign(np.where(np.abs(v) > 1e-9, v, 0.0)).astype(int)
    strokes: list[Stroke] = []
    i = 0
    m = len(t)
    while i < m:
        if direction[i] == 0:
            i += 1
            continue
        d = direction[i]
        j = i
        while j < m and direction[j] == d:
            j += 1
        # The stroke counts from the moment every loaded end holds again.
        stuck_all = np.all(result.stuck[i:j][:, loaded], axis=1)
        held = np.flatnonzero(stuck_all)
        if held.size:
            h = i + int(held[0])
            slipping = ~result.stuck[h:j]
            first = np.full(chain.n, math.nan)
            for e in range(chain.n):
                hit = np.flatnonzero(slipping[:, e])
                if hit.size:
                    first[e] = t[h + int(hit[0])]
            lf = first[loaded]
            cz = float(np.nanmin(first[in_zone])) if np.any(np.isfinite(first[in_zone])) else math.nan
            gross = float(np.max(lf)) if np.all(np.isfinite(lf)) else math.nan
            strokes.append(
                Stroke(
                    float(t[h]),
                    float(t[j - 1]),
                    d,
                    float(np.nanmin(lf)) if np.any(np.isfinite(lf)) else math.nan,
                    cz,
                    gross,
                )
            )
        i = j
    return strokes


def simulate_trial(trial: Trial) -> Streams:
    """Simulate a trial and sample its sensors; deterministic for its seed."""
    import fingertip_model  # noqa: PLC0415

    scene = trial.scene()
    result = fingertip_model.simulate(scene, solver="event")
    chain = result.chain
    n_max = int(np.max(np.abs(chain.index)))
    zone = zone_indices(scene.radius, scene.depth, scene.l0, n_max)
    rng = np.random.default_rng(trial.seed)
    nz = trial.noise
    k, kd = nz.scale, nz.drift_scale

    def clock() -> SamplingModel:
        return SamplingModel(
            1000.0,
            jitter_std=20e-6,
            drop_probability=nz.drop_probability,
            burst_rate_hz=nz.burst_rate_hz,
            burst_length_s=nz.burst_length_s,
        )

    t = sample_times(clock(), 0.0, scene.duration, rng)
    r = result.sample(t)
    micro = observation.micro_sensor_reading(chain, r.base_position, r.position)
    mcols = [
        t,
        ChannelModel(5e-5 * k, 2e-5, nz.micro_shear_range, nz.micro_bias, 1e-5 * kd).apply(
            t, micro.force_x, rng
        ),
        ChannelModel(1e-4 * k, 5e-5, 0.5, 0.0, 2e-5 * kd).apply(t, micro.force_z, rng),
        ChannelModel(5e-7 * k, 2e-7, 5e-4).apply(t, micro.torque_y, rng),
    ]
    t = sample_times(clock(), 0.0, scene.duration, rng)
    r = result.sample(t)
    load = observation.load_cell_reading(chain, r.friction)
    lcols = [
        t,
        ChannelModel(2e-3 * k, 1e-3, 10.0, nz.load_bias, 5e-4 * kd).apply(t, load.force_x, rng),
        ChannelModel(2e-3 * k, 1e-3, 10.0, 0.0, 5e-4 * kd).apply(t, load.force_z, rng),
        ChannelModel(2e-5 * k, 1e-5, 0.1).apply(t, load.torque_y, rng),
    ]
    ts = sample_times(SamplingModel(100.0), 0.0, scene.duration, rng)
    stage = np.column_stack([ts, result.sample(ts).base_position, np.full(ts.shape, scene.depth)])
    strokes = _strokes(result, zone)
    events: list[tuple[float, int, int]] = []
    for i, kk in enumerate(chain.index):
        ft = float(result.first_slip_time[i])
        if math.isfinite(ft) and chain.normal_force[i] > 0:
            events.append((ft, 0, int(kk)))
            if kk == 0:
                events.append((ft, 1, 0))
    for st in strokes:
        if math.isfinite(st.gross_slip):
            events.append((st.gross_slip, 2, 0))
    empty = np.zeros((0, 4))
    return Streams(
        micro=empty if nz.missing == "micro" else np.column_stack(mcols),
        load=empty if nz.missing == "load" else np.column_stack(lcols),
        stage=stage,
        strokes=tuple(strokes),
        events=tuple(sorted(events)),
        zone=zone,
    )


def _ramp(v: float, t_start: float, duration: float) -> tuple[tuple[float, float], ...]:
    return ((0.0, 0.0), (t_start, 0.0), (duration, v * (duration - t_start)))


def _paper_travel(mu: float) -> float:
    # Gross-slip travel of the paper fingertip from rest (quasi-static scaling s_A = mu * 33.6 mm).
    return mu * 0.004 / 0.11889835551182025


def _trial(
    name: str,
    *,
    mu: float = 0.11889835551182025,
    v: float = 0.002,
    hold: float = 0.3,
    extra: float = 0.6,
    **kw: Any,
) -> Trial:
    """A ramp from rest after a hold, long enough to slip (travel to gross slip scaled by mu and
    by the depth's effect, then ``extra`` of that duration again)."""
    changes = dict(kw.pop("changes", {}))
    changes.setdefault("mu", mu)
    travel = _paper_travel(max(mu, changes.get("mu_s", mu))) * kw.pop("travel_factor", 1.0)
    duration = hold + travel / v * (1.0 + extra)
    changes["duration"] = duration
    return Trial(name, changes, _ramp(v, hold, duration), **kw)


def _make_trials() -> tuple[Trial, ...]:
    mu0 = 0.11889835551182025
    trials: list[Trial] = [
        _trial("paper_ramp", seed=11, summary="the paper's scene after a 0.3 s press"),
        _trial("mu_0p08", mu=0.08, seed=12),
        _trial("mu_0p3_fast", mu=0.3, v=0.006, seed=13),
        _trial("mu_0p6_fast", mu=0.6, v=0.008, seed=14),
        _trial("slow_0p5", mu=0.08, v=0.0005, seed=15),
        _trial("fast_8", v=0.008, seed=16),
        _trial("depth_1", changes={"depth": 0.001}, travel_factor=0.6, seed=17),
        _trial("depth_3", changes={"depth": 0.003}, travel_factor=1.45, seed=18),
        _trial(
            "tip_r8_l0p8",
            changes={"radius": 0.008, "l0": 0.0008, "dr": 0.0008, "dr0": 0.0008},
            travel_factor=1.2,
            seed=19,
        ),
        _trial(
            "tip_r15_stiff",
            changes={"radius": 0.015, "youngs_modulus": 0.5e6, "depth": 0.0025},
            travel_factor=2.0,
            seed=20,
        ),
        _trial(
            "mu_s_gt_mu_k_damped",
            changes={"mu_s": 0.15, "mu_k": 0.11, "damping_ratio": 0.2},
            mu=0.15,
            seed=21,
        ),
        _trial("noise_4x", noise=Noise(scale=4.0), seed=22),
        _trial("noise_4x_slow", mu=0.1, v=0.001, noise=Noise(scale=4.0, drift_scale=2.0), seed=23),
        _trial("untared_bias", noise=Noise(micro_bias=0.004, load_bias=0.05), seed=24),
        _trial("drift_5x", noise=Noise(drift_scale=5.0), seed=25),
        _trial(
            "dropouts", noise=Noise(drop_probability=0.03, burst_rate_hz=1.0, burst_length_s=0.08), seed=26
        ),
        _trial("saturated_shear", noise=Noise(micro_shear_range=0.005), seed=27),
        _trial("no_micro_sensor", noise=Noise(missing="micro"), seed=28),
        _trial("no_load_cell", noise=Noise(missing="load"), seed=29),
        _trial("believed_soft", believed={"youngs_modulus": 0.6, "density": 1.3}, seed=30),
        _trial("believed_radius_off", believed={"radius": 1.1}, seed=31),
    ]
    # An accelerating drag: 1 mm/s rising to 4 mm/s.
    knots = [(0.0, 0.0), (0.3, 0.0)]
    s, tt = 0.0, 0.3
    for k in range(40):
        vel = 0.001 + 0.003 * k / 39
        tt += 0.05
        s += vel * 0.05
        knots.append((tt, s))
    trials.append(Trial("accelerating", {"mu": mu0, "duration": tt}, tuple(knots), seed=32))
    # A drag that stops before gross slip, then holds.
    trials.append(
        Trial(
            "stop_before_slip",
            {"mu": mu0, "duration": 3.5},
            ((0.0, 0.0), (0.3, 0.0), (1.8, 0.003), (3.5, 0.003)),
            seed=33,
            summary="drags to 75 % of the gross-slip travel, stops and holds: no gross slip",
        )
    )
    # Two strokes: drag through gross slip, stop, reverse through gross slip again.
    trials.append(
        Trial(
            "two_strokes_reversal",
            {"mu": mu0, "duration": 8.0},
            ((0.0, 0.0), (0.3, 0.0), (3.3, 0.006), (3.8, 0.006), (7.8, -0.002), (8.0, -0.002)),
            seed=34,
            summary="+6 mm, hold, -8 mm: two gross slips",
        )
    )
    trials.append(
        Trial(
            "two_strokes_fast_mu0p2",
            {"mu": 0.2, "duration": 5.5},
            ((0.0, 0.0), (0.3, 0.0), (2.3, 0.01), (2.6, 0.01), (5.4, -0.004), (5.5, -0.004)),
            seed=35,
        )
    )
    trials.append(
        Trial(
            "two_strokes_mu_s_gt_mu_k",
            {"mu_s": 0.16, "mu_k": 0.12, "damping_ratio": 0.1, "duration": 9.0},
            ((0.0, 0.0), (0.3, 0.0), (3.8, 0.007), (4.3, 0.007), (8.8, -0.002), (9.0, -0.002)),
            seed=38,
            summary="static above kinetic friction, damped: +7 mm, hold, -9 mm",
        )
    )
    # A long press without drag, then a drag.
    trials.append(
        Trial(
            "long_hold_then_drag",
            {"mu": mu0, "duration": 9.0},
            ((0.0, 0.0), (6.0, 0.0), (9.0, 0.006)),
            seed=36,
        )
    )
    trials.append(
        Trial(
            "press_no_drag",
            {"mu": mu0, "duration": 3.0, "velocity": 0.0},
            ((0.0, 0.0), (3.0, 0.0)),
            seed=37,
            summary="a press without drag: no warning may come",
        )
    )
    return tuple(trials)


TRIALS: tuple[Trial, ...] = _make_trials()


def by_name(name: str) -> Trial:
    for trial in TRIALS:
        if trial.name == name:
            return trial
    raise KeyError(f"trial {name!r}: not one of {[t.name for t in TRIALS]}")


def write_bag(trial: Trial, out_dir: Path, streams: Streams | None = None) -> Path:
    """Write the trial as a rosbag2 bag ``out_dir/<name>`` with the believed fingertip beside it
    (``fingertip.yaml``) and the true contact's zone (``truth.yaml``)."""
    import yaml  # noqa: PLC0415

    from fingertip_sensors.detection.bag_streams import START_NS, write_streams  # noqa: PLC0415

    streams = streams or simulate_trial(trial)
    path = out_dir / trial.name
    write_streams(path, streams)
    (path / "fingertip.yaml").write_text(yaml.safe_dump(trial.believed_fingertip(), sort_keys=False))
    (path / "truth.yaml").write_text(
        yaml.safe_dump(
            {
                "zone": [int(k) for k in streams.zone],
                # On the bag's clock, as the header stamps are.
                "strokes": [
                    {
                        k: (int(v) if k == "direction" else float(v) + START_NS * 1e-9)
                        for k, v in asdict(s).items()
                    }
                    for s in streams.strokes
                ],
            },
            sort_keys=False,
        )
    )
    return path


def main(argv: list[str] | None = None) -> int:
    """``fingertip-trials --out DIR [--only NAME]``: write the generated trials as bags."""
    import argparse  # noqa: PLC0415

    parser = argparse.ArgumentParser(prog="fingertip-trials", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--only", action="append", help="only this trial (repeatable)")
    args = parser.parse_args(argv)
    names = {t.name for t in TRIALS}
    for name in args.only or []:
        if name not in names:
            parser.error(f"--only {name!r}: not a trial; allowed: {', '.join(sorted(names))}")
    args.out.mkdir(parents=True, exist_ok=True)
    for trial in TRIALS:
        if not args.only or trial.name in args.only:
            print(write_bag(trial, args.out))
    return 0
