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

``random_trials(n, seed)`` (``fingertip-trials --random N --seed S --out DIR``) draws unseen-like
trials ``rand_<S>_<k>`` instead: fingertips (radius 5-20 mm, l0, dr, dr0, E 0.1-3 MPa, density),
mu 0.08-0.6 (sometimes mu_s > mu_k with damping), depths 1-3 mm, speeds 0.5-8 mm/s, nine motion
kinds (``MOTIONS``), the shipped faults and more (outliers, NaN samples, a frozen reading, stamp
jitter, a clock offset between the sensors, other sample rates) and a believed fingertip that is
off. Each bag gets a ``trial.yaml`` (``trial_record``) from which ``trial_from_record`` rebuilds
the trial exactly.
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

__all__ = [
    "MOTIONS",
    "TRIALS",
    "Noise",
    "Streams",
    "Stroke",
    "Trial",
    "random_trials",
    "simulate_trial",
    "trial_from_record",
    "trial_record",
    "write_bag",
    "zone_indices",
]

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
    # Faults beyond the shipped models (defaults leave a trial exactly as before; every draw for
    # them comes from a generator of their own, so the shipped streams do not change).
    micro_rate: float = 1000.0  # micro sensor sample rate [Hz]
    load_rate: float = 1000.0  # load cell sample rate [Hz]
    stage_rate: float = 100.0  # stage sample rate [Hz]
    jitter_std: float = 20e-6  # force sensors' stamp jitter [s]
    stage_jitter_std: float = 0.0  # the stage's stamp jitter [s]
    load_time_offset: float = 0.0  # added to every load-cell stamp [s] (clocks apart)
    spike_probability: float = 0.0  # per sample, an isolated outlier
    spike_size: float = 0.0  # outlier size in shipped noise deviations of the channel
    spike_sensor: str = ""  # "micro", "load" or "both"
    nan_probability: float = 0.0  # per sample, a NaN reading (all axes)
    nan_sensor: str = ""  # "micro", "load" or "both"
    freeze_start: float = 0.0  # a sensor repeats its reading of this moment [s] ...
    freeze_length: float = 0.0  # ... for this long [s] (0: never)
    freeze_sensor: str = ""  # "micro" or "load"
    micro_normal_range: float = 0.5  # full scale of the micro sensor's normal axis [N]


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
    meta: dict[str, Any] = field(default_factory=dict)  # how a random trial was drawn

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
        # The stroke counts from the moment every loaded end holds again. A stroke that resumes
        # a stopped drag in the same direction may never hold: the ends left at their friction
        # limit slide on at once. It counts from its start, those ends slipped at it.
        stuck_all = np.all(result.stuck[i:j][:, loaded], axis=1)
        held = np.flatnonzero(stuck_all)
        resumed = bool(strokes) and strokes[-1].direction == d and not held.size
        if held.size or resumed:
            h = i + int(held[0]) if held.size else i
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

    def clock(rate: float) -> SamplingModel:
        return SamplingModel(
            rate,
            jitter_std=nz.jitter_std,
            drop_probability=nz.drop_probability,
            burst_rate_hz=nz.burst_rate_hz,
            burst_length_s=nz.burst_length_s,
        )

    t = sample_times(clock(nz.micro_rate), 0.0, scene.duration, rng)
    r = result.sample(t)
    micro = observation.micro_sensor_reading(chain, r.base_position, r.position)
    mcols = [
        t,
        ChannelModel(5e-5 * k, 2e-5, nz.micro_shear_range, nz.micro_bias, 1e-5 * kd).apply(
            t, micro.force_x, rng
        ),
        ChannelModel(1e-4 * k, 5e-5, nz.micro_normal_range, 0.0, 2e-5 * kd).apply(t, micro.force_z, rng),
        ChannelModel(5e-7 * k, 2e-7, 5e-4).apply(t, micro.torque_y, rng),
    ]
    t = sample_times(clock(nz.load_rate), 0.0, scene.duration, rng)
    r = result.sample(t)
    load = observation.load_cell_reading(chain, r.friction)
    lcols = [
        t,
        ChannelModel(2e-3 * k, 1e-3, 10.0, nz.load_bias, 5e-4 * kd).apply(t, load.force_x, rng),
        ChannelModel(2e-3 * k, 1e-3, 10.0, 0.0, 5e-4 * kd).apply(t, load.force_z, rng),
        ChannelModel(2e-5 * k, 1e-5, 0.1).apply(t, load.torque_y, rng),
    ]
    ts = sample_times(SamplingModel(nz.stage_rate), 0.0, scene.duration, rng)
    stage = np.column_stack([ts, result.sample(ts).base_position, np.full(ts.shape, scene.depth)])
    micro_rows, load_rows = np.column_stack(mcols), np.column_stack(lcols)
    micro_rows, load_rows, stage = _faults(nz, trial.seed, micro_rows, load_rows, stage)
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
        micro=empty if nz.missing == "micro" else micro_rows,
        load=empty if nz.missing == "load" else load_rows,
        stage=stage,
        strokes=tuple(strokes),
        events=tuple(sorted(events)),
        zone=zone,
    )


# Shipped noise deviations of (force.x, force.z, torque.y), the unit of ``Noise.spike_size``.
_NOISE_STD = {"micro": (5e-5, 1e-4, 5e-7), "load": (2e-3, 2e-3, 2e-5)}


def _faults(
    nz: Noise, seed: int, micro: FloatArray, load: FloatArray, stage: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The faults beyond the shipped sensor models, drawn from their own generator (a trial
    without them is returned unchanged, draw for draw)."""
    rng = np.random.default_rng([seed, 0x5EED])
    rows = {"micro": micro, "load": load}

    def hit(which: str, name: str) -> bool:
        return which in (name, "both")

    for name in ("micro", "load"):
        x = rows[name]
        if nz.spike_probability > 0 and hit(nz.spike_sensor, name) and len(x):
            idx = np.flatnonzero(rng.random(len(x)) < nz.spike_probability)
            for j in idx:
                axis = 1 + int(rng.integers(0, 3)) if rng.random() < 0.3 else 1
                x[j, axis] += float(rng.choice((-1.0, 1.0))) * nz.spike_size * _NOISE_STD[name][axis - 1]
        if nz.freeze_length > 0 and nz.freeze_sensor == name and len(x):
            inside = (x[:, 0] >= nz.freeze_start) & (x[:, 0] < nz.freeze_start + nz.freeze_length)
            if inside.any():
                x[inside, 1:] = x[int(np.flatnonzero(inside)[0]), 1:]
        if nz.nan_probability > 0 and hit(nz.nan_sensor, name) and len(x):
            x[rng.random(len(x)) < nz.nan_probability, 1:] = np.nan
    if nz.stage_jitter_std > 0 and len(stage):
        stage = stage.copy()
        stage[:, 0] += rng.normal(0.0, nz.stage_jitter_std, len(stage))
    if nz.load_time_offset != 0.0 and len(load):
        load = load.copy()
        load[:, 0] += nz.load_time_offset
        load = load[load[:, 0] >= 0.0]
    return micro, load, stage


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


# -- randomized trials ------------------------------------------------------------------------
# ``random_trials(n, seed)`` draws n trials from one seeded generator, unseen-like: other
# fingertips, friction, speeds, motions, sensor faults and a believed fingertip that is off. The
# motion of each is laid out in travel: a pilot ramp of the true scene at the trial's speed finds
# the gross-slip travel s_A from rest, and the motion's strokes are multiples of it (a stop before
# slip stops at a fraction of it). Every trial's parameters go into ``trial.yaml`` beside its bag.

MOTIONS = (
    "ramp",
    "accelerating",
    "decelerating",
    "stop_before_slip",
    "stop_then_continue",
    "reversal",
    "multi_stroke",
    "long_hold",
    "press_no_drag",
)
_MOTION_WEIGHTS = (0.16, 0.1, 0.1, 0.12, 0.1, 0.12, 0.1, 0.08, 0.06)
_MICRO_SHEAR_RANGE = 0.05  # the shipped micro sensor's shear full scale [N]


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _pilot_gross_travel(changes: dict[str, Any], v: float, hold: float, guess: float) -> float:
    """Travel from rest to gross slip of the true scene on a ramp at v (NaN if none in 9 guesses)."""
    import fingertip_model  # noqa: PLC0415

    for factor in (3.0, 9.0):
        duration = hold + factor * guess / v
        trial = Trial("pilot", {**changes, "duration": duration}, _ramp(v, hold, duration))
        scene = trial.scene()
        result = fingertip_model.simulate(scene, solver="event")
        n_max = int(np.max(np.abs(result.chain.index)))
        strokes = _strokes(result, zone_indices(scene.radius, scene.depth, scene.l0, n_max))
        if strokes and math.isfinite(strokes[0].gross_slip):
            return v * (strokes[0].gross_slip - hold)
    return math.nan


def _knots_from_velocity(
    start: tuple[float, float], v0: float, v1: float, travel: float, *, dt: float = 0.02
) -> list[tuple[float, float]]:
    """Knots of a stroke whose speed changes linearly in time from v0 to v1 over ``travel``."""
    duration = 2.0 * travel / (v0 + v1)
    n = max(math.ceil(duration / dt), 1)
    t0, s0 = start
    out = []
    for i in range(1, n + 1):
        tt = duration * i / n
        out.append((t0 + tt, s0 + v0 * tt + (v1 - v0) * tt * tt / (2.0 * duration)))
    return out


def _motion(
    kind: str, rng: np.random.Generator, v: float, s_a: float, hold: float
) -> tuple[list[tuple[float, float]], dict[str, float]]:
    """The knots (t, s) of a motion kind and what was drawn for it."""
    knots: list[tuple[float, float]] = [(0.0, 0.0), (hold, 0.0)]
    info: dict[str, float] = {}

    def go(travel: float, speed: float, direction: int = 1) -> None:
        t, s = knots[-1]
        knots.append((t + travel / speed, s + direction * travel))

    def rest(seconds: float) -> None:
        t, s = knots[-1]
        knots.append((t + seconds, s))

    slide = max(0.6 * s_a, 0.6 * v)  # past gross slip: a slide long enough to see it (>= 0.6 s)
    if kind in ("ramp", "long_hold"):
        go(s_a + slide, v)
    elif kind in ("accelerating", "decelerating"):
        ratio = float(rng.uniform(0.25, 0.5))
        info["speed_ratio"] = ratio
        v0, v1 = (v * ratio, v) if kind == "accelerating" else (v, v * ratio)
        knots += _knots_from_velocity(knots[-1], v0, v1, s_a + max(0.6 * s_a, 0.6 * v1))
    elif kind == "stop_before_slip":
        f = float(rng.uniform(0.4, 0.85))
        info["stop_fraction"] = f
        go(f * s_a, v)
        rest(float(rng.uniform(1.0, 2.0)))
    elif kind == "stop_then_continue":
        f = float(rng.uniform(0.3, 0.8))
        info["stop_fraction"] = f
        go(f * s_a, v)
        rest(float(rng.uniform(0.3, 1.0)))
        v2 = v * float(rng.uniform(0.5, 1.5))
        info["v_after"] = v2
        go((1.0 - f) * s_a + slide, v2)
    elif kind == "reversal":
        go(s_a + slide, v)
        rest(float(rng.uniform(0.2, 0.8)))
        v2 = v * float(rng.uniform(0.6, 1.4))
        info["v_back"] = v2
        go(3.0 * s_a + slide, v2, -1)
        rest(0.2)
    elif kind == "multi_stroke":
        go(s_a + slide, v)
        for direction in (-1, 1):
            rest(float(rng.uniform(0.15, 0.5)))
            go(3.0 * s_a + slide, v, direction)
        rest(0.2)
    elif kind == "press_no_drag":
        rest(float(rng.uniform(1.0, 2.5)))
    else:
        raise ValueError(f"motion {kind!r}: not one of {MOTIONS}")
    return knots, info


def _random_trial(rng: np.random.Generator, name: str, seed: int) -> Trial:
    from fingertip_model.chain import Chain  # noqa: PLC0415

    kind = str(rng.choice(MOTIONS, p=np.asarray(_MOTION_WEIGHTS) / sum(_MOTION_WEIGHTS)))
    for _ in range(200):
        radius = float(rng.uniform(0.005, 0.020))
        l0 = float(rng.uniform(0.6e-3, 1.5e-3))
        dr = l0 * float(rng.uniform(0.6, 1.1))
        dr0 = dr * float(rng.uniform(0.5, 1.1))
        depth = float(rng.uniform(0.001, min(0.003, 0.35 * radius)))
        if contact_half_width(radius, depth) < 1.5 * l0:  # at least three ends in contact
            continue
        youngs = _log_uniform(rng, 0.1e6, 3.0e6)
        density = float(rng.uniform(900.0, 1500.0))
        mu_s = _log_uniform(rng, 0.08, 0.6)
        mu_k, damping = mu_s, 0.0
        if rng.random() < 0.3:
            mu_k = mu_s * float(rng.uniform(0.7, 0.95))
            damping = float(rng.uniform(0.05, 0.3))
        elif rng.random() < 0.2:
            damping = float(rng.uniform(0.0, 0.2))
        changes: dict[str, Any] = {
            "radius": radius,
            "depth": depth,
            "l0": l0,
            "dr": dr,
            "dr0": dr0,
            "youngs_modulus": youngs,
            "density": density,
            "mu_s": mu_s,
            "mu_k": mu_k,
            "damping_ratio": damping,
        }
        chain = Chain.from_scene(load_scene("paper").replace(**changes))
        normal = float(np.sum(chain.normal_force))
        centre = float(chain.normal_force[int(np.argmin(np.abs(chain.index)))])
        # What the rig's load cell can carry (10 N) and resolve (a friction of 10 shipped noise
        # deviations at least); a micro sensor rated for the centre's normal force (below).
        if normal > 8.0 or centre > 2.0 or mu_k * normal < 0.02:
            continue
        # Quasi-static guess of the gross-slip travel (the centre cantilever alone, halved).
        guess = 0.5 * mu_s * depth * radius**2 / (3.0 * dr**2)
        t_lo, t_hi = (0.4, 1.2) if kind in ("reversal", "multi_stroke") else (0.4, 3.5)
        v_lo, v_hi = max(0.0005, guess / t_hi), min(0.008, guess / t_lo)
        if v_lo > v_hi:
            continue
        v = _log_uniform(rng, v_lo, v_hi)
        hold = float(rng.uniform(3.0, 6.0)) if kind == "long_hold" else float(rng.uniform(0.2, 0.6))
        s_a = _pilot_gross_travel(changes, v, hold, guess)
        if not math.isfinite(s_a):
            continue
        v = min(max(v, s_a / t_hi, 0.0005), s_a / t_lo, 0.008)
        break
    else:
        raise RuntimeError(f"{name}: no drawable trial in 200 tries")
    knots, info = _motion(kind, rng, v, s_a, hold)
    changes["duration"] = knots[-1][0]
    if kind == "press_no_drag":
        changes["velocity"] = 0.0

    # Sensor faults: each drawn independently; a quarter of the trials has none (as shipped).
    clean = bool(rng.random() < 0.25)
    nz: dict[str, Any] = {}
    faults: list[str] = []
    if not clean and rng.random() < 0.5:
        nz["scale"] = _log_uniform(rng, 0.5, 4.0)
        faults.append(f"noise x{nz['scale']:.2g}")
    if not clean and rng.random() < 0.3:
        nz["drift_scale"] = _log_uniform(rng, 1.0, 5.0)
        faults.append(f"drift x{nz['drift_scale']:.2g}")
    if not clean and rng.random() < 0.2:
        nz["micro_bias"] = float(rng.uniform(-0.005, 0.005))
        nz["load_bias"] = float(rng.uniform(-0.1, 0.1))
        faults.append("untared bias")
    if not clean and rng.random() < 0.2:
        nz["drop_probability"] = float(rng.uniform(0.0, 0.05))
        nz["burst_rate_hz"] = float(rng.uniform(0.0, 1.5))
        nz["burst_length_s"] = float(rng.uniform(0.02, 0.1))
        faults.append("dropouts")
    # The micro sensor's shear peaks near mu_s times the centre's normal force; a stiff fingertip
    # gets a sensor matched to it (range 2.5x the peak) unless the fault is a saturated axis.
    peak_shear = 1.5 * mu_s * centre
    shear_range = max(_MICRO_SHEAR_RANGE, 2.5 * peak_shear)
    if not clean and rng.random() < 0.1:
        shear_range = peak_shear * float(rng.uniform(0.3, 0.8))
        faults.append("saturated shear")
    if shear_range != _MICRO_SHEAR_RANGE:
        nz["micro_shear_range"] = shear_range
    if 2.0 * centre > 0.5:
        nz["micro_normal_range"] = 2.0 * centre
    if not clean and rng.random() < 0.1:
        nz["missing"] = str(rng.choice(("micro", "load")))
        faults.append(f"no {nz['missing']}")
    if not clean and rng.random() < 0.2:
        nz["spike_probability"] = _log_uniform(rng, 1e-4, 3e-3)
        nz["spike_size"] = _log_uniform(rng, 20.0, 300.0)
        nz["spike_sensor"] = str(rng.choice(("micro", "load", "both")))
        faults.append("spikes")
    if not clean and rng.random() < 0.15:
        nz["nan_probability"] = _log_uniform(rng, 1e-3, 2e-2)
        nz["nan_sensor"] = str(rng.choice(("micro", "load", "both")))
        faults.append("NaN samples")
    if not clean and rng.random() < 0.15 and kind != "press_no_drag":
        t_slip = s_a / v
        nz["freeze_start"] = hold + float(rng.uniform(0.1, 1.2)) * t_slip
        nz["freeze_length"] = float(rng.uniform(0.05, 0.5))
        nz["freeze_sensor"] = str(rng.choice(("micro", "load")))
        faults.append("frozen value")
    if not clean and rng.random() < 0.25:
        nz["micro_rate"] = float(rng.choice((500.0, 1000.0, 2000.0)))
        nz["load_rate"] = float(rng.choice((500.0, 1000.0, 2000.0)))
        nz["stage_rate"] = float(rng.choice((50.0, 100.0, 200.0)))
        faults.append("rates")
    if not clean and rng.random() < 0.2:
        fastest = max(nz.get("micro_rate", 1000.0), nz.get("load_rate", 1000.0))
        nz["jitter_std"] = float(rng.uniform(0.1, 0.3)) / fastest
        nz["stage_jitter_std"] = float(rng.uniform(0.0, 0.2)) / nz.get("stage_rate", 100.0)
        faults.append("stamp jitter")
    if not clean and rng.random() < 0.2:
        nz["load_time_offset"] = float(rng.choice((-1.0, 1.0))) * float(rng.uniform(0.002, 0.03))
        faults.append("clock offset")

    believed: dict[str, float] = {}
    if rng.random() < 0.5:
        believed["youngs_modulus"] = _log_uniform(rng, 0.5, 2.0)
    if rng.random() < 0.4:
        believed["radius"] = float(rng.uniform(0.9, 1.1))
    if rng.random() < 0.3:
        believed["density"] = float(rng.uniform(0.7, 1.4))

    summary = (
        f"{kind}: r {radius * 1e3:.3g} mm, d {depth * 1e3:.3g} mm, l0 {l0 * 1e3:.3g} mm, "
        f"E {youngs / 1e6:.3g} MPa, mu_s {mu_s:.3g} mu_k {mu_k:.3g} zeta {damping:.2g}, "
        f"v {v * 1e3:.3g} mm/s, s_A {s_a * 1e3:.3g} mm"
        + (f"; {', '.join(faults)}" if faults else "")
        + (f"; believed {', '.join(f'{k} x{f:.3g}' for k, f in believed.items())}" if believed else "")
    )
    meta = {"motion_kind": kind, "speed": v, "gross_travel": s_a, "hold": hold, **info}
    return Trial(
        name,
        changes,
        tuple(knots),
        Noise(**nz),
        believed,
        seed=int(rng.integers(0, 2**31 - 1)),
        summary=summary,
        meta=meta,
    )


def random_trials(n: int, seed: int) -> tuple[Trial, ...]:
    """n randomized trials ``rand_<seed>_<k>``, the same for the same (n, seed); trial k does not
    depend on n (each has a generator of its own, spawned from the seed)."""
    return tuple(_random_trial(np.random.default_rng([seed, k]), f"rand_{seed}_{k}", seed) for k in range(n))


def trial_record(trial: Trial) -> dict[str, Any]:
    """Everything that makes the trial, as plain YAML-ready data (``trial_from_record`` reads it)."""
    return {
        "name": trial.name,
        "summary": trial.summary,
        "seed": int(trial.seed),
        "changes": {k: (float(v) if not isinstance(v, str) else v) for k, v in trial.changes.items()},
        "motion": [[float(t), float(s)] for t, s in trial.motion],
        "noise": {k: (v if isinstance(v, str) else float(v)) for k, v in asdict(trial.noise).items()},
        "believed": {k: float(v) for k, v in trial.believed.items()},
        "meta": {k: (v if isinstance(v, str) else float(v)) for k, v in trial.meta.items()},
    }


def trial_from_record(data: dict[str, Any]) -> Trial:
    return Trial(
        str(data["name"]),
        dict(data.get("changes", {})),
        tuple((float(t), float(s)) for t, s in data.get("motion", [])),
        Noise(**data.get("noise", {})),
        {k: float(v) for k, v in data.get("believed", {}).items()},
        seed=int(data.get("seed", 0)),
        summary=str(data.get("summary", "")),
        meta=dict(data.get("meta", {})),
    )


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
    if trial.meta:
        (path / "trial.yaml").write_text(yaml.safe_dump(trial_record(trial), sort_keys=False))
    return path


def main(argv: list[str] | None = None) -> int:
    """``fingertip-trials --out DIR [--only NAME]``: write the generated trials as bags."""
    import argparse  # noqa: PLC0415

    parser = argparse.ArgumentParser(prog="fingertip-trials", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--only", action="append", help="only this trial (repeatable)")
    parser.add_argument(
        "--random", type=int, metavar="N", help="instead: N randomized trials rand_<seed>_<k> (see --seed)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of --random (default 0)")
    args = parser.parse_args(argv)
    if args.random is not None and args.random < 1:
        parser.error(f"--random {args.random}: allowed an integer >= 1")
    if args.random is not None:
        names = {f"rand_{args.seed}_{k}" for k in range(args.random)}
    else:
        names = {t.name for t in TRIALS}
    for name in args.only or []:
        if name not in names:
            parser.error(f"--only {name!r}: not a trial; allowed: {', '.join(sorted(names))}")
    args.out.mkdir(parents=True, exist_ok=True)
    if args.random is not None:
        for k in range(args.random):
            name = f"rand_{args.seed}_{k}"
            if not args.only or name in args.only:
                trial = _random_trial(np.random.default_rng([args.seed, k]), name, args.seed)
                print(f"{write_bag(trial, args.out)}  {trial.summary}")
        return 0
    for trial in TRIALS:
        if not args.only or trial.name in args.only:
            print(write_bag(trial, args.out))
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
