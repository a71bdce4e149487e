"""What an emulated sensor measures over time: an analytic stick-slip waveform, or a recorded bag.

A source is a callable ``t -> values`` (SI, in the calibration's ``outputs`` order); it is sampled
at the emulator's rate. ``ModelWrench`` simulates a scene with ``fingertip_model`` (what the suite
predicts the sensor sees); ``StickSlipWaveform`` is a cheap analytic stand-in with the shape of
the paper's section 3-4 results.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

Source = Callable[[float], tuple[float, ...]]

_FIELD_INDEX = {"force.x": 0, "force.y": 1, "force.z": 2, "torque.x": 3, "torque.y": 4, "torque.z": 5}


@dataclass(frozen=True)
class StickSlipWaveform:
    """A documented analytic stick-to-slip cycle, repeated every ``period_s``.

    The fingertip is pressed with ``normal_n`` (reached over ``press_s``), then dragged: the
    friction grows linearly at ``friction_rate_n_per_s`` with a decaying ripple (the free ends'
    vibration) until gross slip at ``static_mu * normal_n``, after which it falls to the kinetic
    level ``kinetic_mu * normal_n``. ``centre_share`` is the part of the load the centre cantilever
    carries; its normal force dips by ``centre_dip`` (fraction) around the centre's own slip, which
    comes ``centre_lead_s`` before gross slip (the paper's point A before B). ``lever_m`` turns the
    friction into the moment about y. The sign is the reaction as the fingertip feels it: the
    drag is towards +x, so friction reads negative.
    """

    normal_n: float = 2.0
    static_mu: float = 0.8
    kinetic_mu: float = 0.6
    friction_rate_n_per_s: float = 1.0
    press_s: float = 0.5
    period_s: float = 4.0
    ripple: float = 0.05
    ripple_hz: float = 25.0
    centre_share: float = 0.15
    centre_dip: float = 0.2
    centre_lead_s: float = 0.3
    lever_m: float = 0.02
    centre: bool = False
    """True: the micro sensor's view (centre cantilever); False: the load cell's (total)."""

    def __call__(self, t: float) -> tuple[float, ...]:
        phase = t % self.period_s
        press = min(1.0, phase / self.press_s)
        normal = self.normal_n * press
        drag_t = max(0.0, phase - self.press_s)
        slip_t = self.static_mu * self.normal_n / self.friction_rate_n_per_s
        if drag_t < slip_t:
            ripple = self.ripple * math.sin(2 * math.pi * self.ripple_hz * drag_t) * (1 - drag_t / slip_t)
            friction = self.friction_rate_n_per_s * drag_t * (1 + ripple)
        else:
            friction = self.kinetic_mu * self.normal_n
        if self.centre:
            dip_at = slip_t - self.centre_lead_s
            dip = self.centre_dip * math.exp(-(((drag_t - dip_at) / 0.1) ** 2)) if drag_t > 0 else 0.0
            normal = normal * self.centre_share * (1 - dip)
            friction *= self.centre_share
            lever = self.lever_m / 2
        else:
            lever = self.lever_m
        shear = -friction
        return (shear, normal, shear * lever)


class RecordedWrench:
    """Replays the wrench values of one topic of a rosbag2 bag, looping, with zero-order hold.

    Reads the bag with ``rosbags`` directly; ``outputs`` picks which WrenchStamped fields feed the
    emulated channels.
    """

    def __init__(self, bag: str | Path, topic: str, outputs: Sequence[str]) -> None:
        from rosbags.highlevel import AnyReader  # noqa: PLC0415  # only the bag source needs it
        from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415

        store = get_typestore(Stores.LATEST)
        times: list[float] = []
        values: list[tuple[float, ...]] = []
        try:
            reader = AnyReader([Path(bag)], default_typestore=store)
            reader.open()
        except Exception as error:  # rosbags' reader errors have no common public base
            raise ValueError(f"bag {bag} cannot be read: {error}") from error
        try:
            connections = [c for c in reader.connections if c.topic == topic]
            if not connections:
                topics = sorted({c.topic for c in reader.connections})
                raise ValueError(f"bag {bag} has no topic {topic!r}; it has {topics}")
            wrench_type = "geometry_msgs/msg/WrenchStamped"
            wrong = sorted({c.msgtype for c in connections} - {wrench_type})
            if wrong:
                raise ValueError(f"bag {bag} topic {topic!r} is {wrong[0]}; allowed is {wrench_type}")
            for connection, _, raw in reader.messages(connections=connections):
                msg: Any = reader.deserialize(raw, connection.msgtype)
                stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                wrench = (
                    msg.wrench.force.x,
                    msg.wrench.force.y,
                    msg.wrench.force.z,
                    msg.wrench.torque.x,
                    msg.wrench.torque.y,
                    msg.wrench.torque.z,
                )
                times.append(stamp)
                values.append(tuple(wrench[_FIELD_INDEX[name]] for name in outputs))
        finally:
            reader.close()
        if not times:
            raise ValueError(f"bag {bag} topic {topic!r} has no messages")
        start = times[0]
        self._times = [t - start for t in times]
        self._values = values
        self._span = max(self._times[-1], 1e-3)

    def __call__(self, t: float) -> tuple[float, ...]:
        i = bisect.bisect_right(self._times, t % self._span) - 1
        return self._values[max(i, 0)]


class ModelWrench:
    """What a sensor would read during ``fingertip_model``'s simulation of a scene, looping over its run.

    The scene (``load_scene``: a shipped name such as ``"paper"`` or a YAML path) is simulated once
    with ``solver`` and sampled exactly on the ``rate_hz`` grid. What the sensor reads is
    ``fingertip_model.observation``'s mapping, the one the bundled bags are generated with: the
    micro sensor (``centre=True``) reads the centre cantilever's base reaction, the load cell the
    totals, both as the force on the fingertip (docs/CONVENTIONS.md), so a +x drag reads negative
    on force.x and torque.y, and the normal force positive. Each loop restarts the run (a step back
    to t = 0).
    """

    def __init__(
        self,
        scene: str | Path,
        outputs: Sequence[str],
        *,
        centre: bool,
        rate_hz: float,
        solver: str = "event",
    ) -> None:
        import numpy as np  # noqa: PLC0415  # only the model source needs numpy and the model
        from fingertip_model.observation import readings_from_result  # noqa: PLC0415

        from fingertip_model import simulate  # noqa: PLC0415

        if not rate_hz > 0:
            raise ValueError(f"rate_hz={rate_hz} must be positive")
        result = simulate(scene, solver=solver)
        duration = float(result.time[-1])
        if not duration > 0:
            raise ValueError(f"scene {scene}: the simulated run is {duration} s long; it must be positive")
        times = np.arange(0.0, duration, 1.0 / rate_hz)
        micro, load = readings_from_result(result.sample(times))
        reading = micro if centre else load
        channels = {"force.x": reading.force_x, "force.z": reading.force_z, "torque.y": reading.torque_y}
        missing = [name for name in outputs if name not in channels]
        if missing:
            raise ValueError(f"the model gives {sorted(channels)}; the calibration also wants {missing}")
        columns = [[float(v) for v in channels[name]] for name in outputs]
        self._values = list(zip(*columns, strict=True))
        self._rate = rate_hz
        self.duration_s = len(self._values) / rate_hz
        self.gross_slip_time_s = float(result.gross_slip_time)

    def __call__(self, t: float) -> tuple[float, ...]:
        return self._values[round(t * self._rate) % len(self._values)]


class IndexedRamp:
    """Each sample carries its own index: the last output steps by one A/D count per sample.

    For matching received messages to sent frames in tests and benchmarks: the index is
    ``round(value / quantum) % modulus`` of the last output, which holds when that output depends
    on the last channel alone (true for both shipped calibrations). The other outputs are ``base``.
    """

    def __init__(self, rate_hz: float, quantum: float, base: Sequence[float], modulus: int = 20000) -> None:
        self._rate = rate_hz
        self._quantum = quantum
        self._base = tuple(base)
        self._modulus = modulus

    def __call__(self, t: float) -> tuple[float, ...]:
        index = round(t * self._rate) % self._modulus
        return (*self._base, index * self._quantum)

    def index_of(self, value: float) -> int:
        return round(value / self._quantum) % self._modulus
