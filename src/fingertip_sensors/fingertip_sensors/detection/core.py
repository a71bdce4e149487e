"""The slip detector's core: stamped samples in, slip warnings out. No rclpy.

Fed one sample at a time (``micro``, ``load``, ``stage``; topics may interleave in any order,
a sample older than its topic's last is counted and dropped), it follows the drag stroke by
stroke and raises ``DetectorWarning``s:

* ``KIND_GROSS_SLIP`` (sensor): the contact's force stops following the stage. A plateau test
  (``plateau.PlateauTest``) per force channel; the load cell carries the total, the micro
  sensor the centre cantilever, which in the cantilever model is the last to slip, so either
  plateau means gross slip once the other agrees or is absent.
* ``KIND_CENTRE_ZONE_SLIP`` (sensor): the centre cantilever stops following while the load cell
  still does (the paper's claim of a centre that slips first: absent from the converged model,
  possible on a real fingertip), or the micro sensor's Fz minimum (``fz_minimum``).
* ``KIND_INCIPIENT`` / ``KIND_CENTRE_ZONE_SLIP`` (model): once one gross slip has calibrated mu,
  the chain of the believed fingertip (``model_cue``) runs along the stage and says when the
  first loaded end and the centre zone slip in each stroke, with the time left to gross slip.

A stroke starts when the stage starts to move or reverses; each stroke re-arms every warning.
Data that is bad (NaN, infinite, a stamp that goes backwards or repeats, a saturated axis) is
counted and never raises a warning.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from fingertip_sensors.detection.fingertip import Fingertip
from fingertip_sensors.detection.fz_minimum import FzMinimum
from fingertip_sensors.detection.model_cue import ModelCue
from fingertip_sensors.detection.plateau import PlateauResult, PlateauTest

__all__ = ["CUES", "DetectorConfig", "DetectorWarning", "SlipDetector"]

KIND_INCIPIENT, KIND_CENTRE_ZONE_SLIP, KIND_GROSS_SLIP = 0, 1, 2
SOURCE_SENSOR, SOURCE_MODEL = 0, 1
CUES = ("micro_shear", "load_stiffness", "fz_minimum", "model")


@dataclass(frozen=True)
class DetectorWarning:
    """One warning: ``stamp`` is the evidence sample's time [s] (the data's clock)."""

    stamp: float
    kind: int
    source: int
    lead_time: float
    confidence: float
    evidence: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        """The line format of ``fingertip-detect``: NaN lead time as null, evidence NaNs as null."""
        return {
            "stamp": float(self.stamp),
            "kind": int(self.kind),
            "source": int(self.source),
            "lead_time": float(self.lead_time) if math.isfinite(self.lead_time) else None,
            "confidence": float(self.confidence),
            "evidence": {k: (float(v) if math.isfinite(v) else None) for k, v in self.evidence.items()},
        }


# A channel's plateau must be confirmed by the other channel within this of its last firing [s].
_AGREE_WINDOW = 0.05


@dataclass(frozen=True)
class DetectorConfig:
    """Tuning of the detector; every value has a unit in its comment."""

    zone_fraction: float = 1.0 / 3.0  # centre zone |x| <= zone_fraction * a [-]
    cues: tuple[str, ...] = CUES
    threshold: float = 5.5  # plateau test threshold [standard deviations]
    min_speed: float = 5e-5  # the stage moves above this speed [m/s]
    stale_after: float = 0.25  # a sensor this far behind the newest stamp is silent [s]
    lead_rate: float = 20.0  # refresh of the model's time to gross slip [Hz]
    fz_k: float = 10.0  # Fz-minimum cue: drop and rise in noise deviations [-]

    def __post_init__(self) -> None:
        unknown = [c for c in self.cues if c not in CUES]
        if unknown:
            raise ValueError(f"cues: {unknown[0]!r} is not a cue; allowed: {', '.join(CUES)}")
        if not 0.0 < self.zone_fraction <= 1.0:
            raise ValueError(f"zone_fraction = {self.zone_fraction!r}: allowed (0, 1]")
        for name in ("threshold", "min_speed", "stale_after", "lead_rate", "fz_k"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} = {value!r}: allowed a finite number > 0")


@dataclass
class _Channel:
    """One tangential force channel (micro sensor shear or load-cell friction)."""

    name: str
    test: PlateauTest
    last_stamp: float = -math.inf
    ref: float = math.nan
    sign: float = 1.0
    flipped: bool = False
    fired: PlateauResult | None = None
    fired_stamp: float = math.nan
    onset: float = math.nan
    saturated: bool = False
    extreme: float = 0.0
    at_extreme: int = 0
    previous: float = math.nan
    run: int = 0  # identical readings in a row, the newest included
    pairs: int = 0  # consecutive pairs seen, and how many of them repeated a reading
    repeats: int = 0
    stamps: deque[float] = field(default_factory=lambda: deque(maxlen=300))
    recent: deque[float] = field(default_factory=lambda: deque(maxlen=20))
    samples: int = 0


class SlipDetector:
    """See the module docstring. ``fingertip`` is what the user believes; never mu."""

    def __init__(
        self,
        fingertip: Fingertip,
        config: DetectorConfig | None = None,
        on_warning: Callable[[DetectorWarning], None] | None = None,
    ) -> None:
        """``on_warning``, if given, is called with each warning the moment it is raised, before
        the rest of the call that raised it: at a first gross slip that rest is the model's
        calibration (10-40 ms of CPU), which a live node must not make the warning wait for. The
        warnings are returned as well, the same and in the same order."""
        self.config = cfg = config or DetectorConfig()
        self.on_warning = on_warning
        self.fingertip = fingertip
        self._micro = _Channel("micro", PlateauTest(cfg.threshold))
        # The load cell's total softens a little as slip spreads and its bias drifts more than
        # the micro sensor's: a shorter memory and a higher threshold keep it from firing early.
        self._load = _Channel("load", PlateauTest(cfg.threshold + 2.5, forget=400.0))
        self._fz = FzMinimum(k=cfg.fz_k)
        self._model = ModelCue(fingertip, zone_fraction=cfg.zone_fraction) if "model" in cfg.cues else None
        self.counters: dict[str, int] = {}
        # Enough stage history to place a force sample that arrives late (0.64 s at 100 Hz).
        self._stage: deque[tuple[float, float]] = deque(maxlen=64)
        # Force samples newer than the newest stage sample wait for it (see _force).
        self._pending: list[tuple[float, int, str, float, float]] = []
        self._seq = 0
        self._stage_last = -math.inf
        self._depth = math.nan
        self._moving = False
        self._direction = 0
        self._last_direction = 0
        self._contact_strokes = 0
        self._still_count = 0
        self.stroke = 0
        self._stroke_start = math.nan
        self._stroke_s0 = 0.0
        self._emitted: set[tuple[int, int]] = set()
        self._gross = False
        self._newest = -math.inf
        self._lead = math.nan
        self._lead_stamp = -math.inf
        self._peak_ratio = 0.0
        self._load_zero = math.nan
        self._load_abs = 0.0
        self._load_k0 = math.nan
        self._load_normal = math.nan
        self._stroke_peak = 0.0
        self._calibrated_onset = math.nan
        self._sliding_sum = 0.0
        self._sliding_n = 0
        self._mu_k_sliding = math.nan
        self._model_centre_zone = True
        self.gross_slips = 0
        self._stage_count = 0

    # -- bookkeeping ----------------------------------------------------------------------
    def _count(self, what: str) -> None:
        self.counters[what] = self.counters.get(what, 0) + 1

    def _fresh(self, topic: str, stamp: float, last: float, values: Iterable[float]) -> bool:
        if not all(math.isfinite(v) for v in (stamp, *values)):
            self._count(f"{topic}_nonfinite")
            return False
        if stamp == last:
            self._count(f"{topic}_duplicate")
            return False
        if stamp < last:
            self._count(f"{topic}_out_of_order")
            return False
        self._newest = max(self._newest, stamp)
        return True

    def capabilities(self, *, micro: bool, load: bool) -> tuple[list[str], list[str]]:
        """(kinds it can raise, kinds it cannot, each with the reason) for the sensors present."""
        cues = self.config.cues
        can, cannot = [], []
        micro_shear = micro and "micro_shear" in cues
        load_cue = load and "load_stiffness" in cues
        if micro_shear or load_cue:
            can.append(
                "GROSS_SLIP ("
                + ", ".join(
                    n
                    for n, ok in (("micro shear plateau", micro_shear), ("load-cell plateau", load_cue))
                    if ok
                )
                + ")"
            )
        else:
            cannot.append("GROSS_SLIP: no tangential force input (micro sensor or load cell)")
        centre = []
        if micro and "fz_minimum" in cues:
            centre.append("micro Fz minimum")
        if micro_shear and load_cue:
            centre.append("centre plateau ahead of the load cell")
        if self._model is not None and (micro_shear or load_cue):
            centre.append("model, after a first gross slip has calibrated mu")
        if centre:
            can.append("CENTRE_ZONE_SLIP (" + ", ".join(centre) + ")")
        else:
            cannot.append("CENTRE_ZONE_SLIP: needs the micro sensor or the model cue")
        if self._model is not None and (micro_shear or load_cue):
            can.append("INCIPIENT (model, after a first gross slip has calibrated mu)")
        else:
            cannot.append("INCIPIENT: needs the model cue and a force sensor to calibrate it")
        return can, cannot

    # -- stage ----------------------------------------------------------------------------
    def _travel(self, stamp: float) -> float:
        """Stage position at ``stamp`` from the samples received so far (extrapolated up to
        two stage periods past the newest, then held)."""
        st = self._stage
        if not st:
            return math.nan
        t1, s1 = st[-1]
        if len(st) < 2:
            return s1
        t0, s0 = st[-2]
        if stamp >= t1:
            dt = min(stamp - t1, 2.0 * (t1 - t0))
            return s1 + (s1 - s0) / (t1 - t0) * dt
        for (ta, sa), (tb, sb) in zip(list(st)[-2::-1], list(st)[::-1], strict=False):
            if ta <= stamp <= tb:
                return sa + (sb - sa) * (stamp - ta) / (tb - ta)
        return math.nan  # older than the history kept

    def _stage_stale(self, stamp: float) -> bool:
        st = self._stage
        if len(st) < 2:
            return True
        period = st[-1][0] - st[-2][0]
        return stamp - st[-1][0] > 2.5 * max(period, 1e-3)

    def velocity(self) -> float:
        st = self._stage
        if len(st) < 2:
            return 0.0
        t1, s1 = st[-1]
        for t0, s0 in reversed(st):
            if t1 - t0 >= 0.025:
                return (s1 - s0) / (t1 - t0)
        t0, s0 = st[0]
        return (s1 - s0) / (t1 - t0) if t1 > t0 else 0.0

    def stage(self, stamp: float, position: float, depth: float) -> list[DetectorWarning]:
        if not self._fresh("stage", stamp, self._stage_last, (position, depth)):
            return []
        if depth < 0.0 or depth > self.fingertip.radius:
            self._count("stage_impossible_depth")
            return []
        self._stage_last = stamp
        self._stage_count += 1
        out: list[DetectorWarning] = []
        if (
            depth == 0.0
            or (math.isfinite(self._depth) and abs(depth - self._depth) > 0.02 * self._depth)
            or math.isnan(self._depth)
        ):
            self._new_contact(depth, stamp, position)
        self._stage.append((stamp, position))
        # The model hears the stage first, so that a gross slip found in the force samples
        # flushed below is calibrated on a history that covers it, whichever order the topics
        # arrived in.
        if self._model is not None and depth > 0:
            self._model.stage(stamp, position)
        # Force samples up to this stamp belong to the motion as it was until now.
        out += self._flush(stamp)
        v = self.velocity()
        moving = abs(v) > self.config.min_speed
        direction = (1 if v > 0 else -1) if moving else 0
        if moving and (not self._moving or direction != self._direction):
            self._start_stroke(stamp, position, direction)
        if moving:
            self._still_count = 0
        else:
            self._still_count += 1
        self._moving = moving or (self._moving and self._still_count < 2)
        if not self._moving:
            self._direction = 0
        out += self._model_warnings(stamp)
        return out

    def _new_contact(self, depth: float, stamp: float, position: float) -> None:
        self._depth = depth
        self._contact_strokes = 0
        self._model_centre_zone = True
        self._mu_k_sliding = math.nan
        self._peak_ratio = 0.0
        self._load_zero = math.nan
        if self._model is not None and depth > 0:
            self._model.set_depth(depth, stamp, position)

    def _start_stroke(self, stamp: float, position: float, direction: int) -> None:
        # A drag that stopped short of gross slip and goes on the same way resumes the same line
        # of force against travel: the tests carry on (a fresh fit would need a few hundred
        # samples of the resumed stroke before it could judge, and come late on a short one).
        resume = direction == self._last_direction and not self._gross and self._contact_strokes > 0
        self.stroke += 1
        self._contact_strokes += 1
        self._direction = self._last_direction = direction
        self._stroke_start = stamp
        self._emitted = set()
        self._gross = False
        if self._model is not None:
            self._model.new_stroke(stamp)
        if resume:
            self._count("strokes_resumed")
            for ch in (self._micro, self._load):
                ch.fired = None
                ch.recent.clear()
            return
        self._stroke_s0 = position
        for ch in (self._micro, self._load):
            ch.test.reset()
            ch.fired = None
            # The reference only sets the zero of the load along the drag (the plateau test fits
            # its own intercept): the mean at rest before a stroke from rest, else the first sample.
            ch.ref = sum(ch.recent) / len(ch.recent) if ch.recent and not self._moving else math.nan
            if ch is self._load and math.isnan(self._load_zero) and math.isfinite(ch.ref):
                self._load_zero = ch.ref  # the tangential zero of this contact, at rest
            ch.recent.clear()
            ch.saturated = False
        self._load_k0 = math.nan
        self._stroke_peak = 0.0
        self._fz.reset_stroke()

    # -- forces ---------------------------------------------------------------------------
    def micro(self, stamp: float, fx: float, fz: float, my: float = 0.0) -> list[DetectorWarning]:
        ch = self._micro
        if not self._fresh("micro", stamp, ch.last_stamp, (fx, fz)):
            return []
        ch.last_stamp = stamp
        return self._force("micro", stamp, fx, fz)

    def load(self, stamp: float, fx: float, fz: float, my: float = 0.0) -> list[DetectorWarning]:
        ch = self._load
        if not self._fresh("load", stamp, ch.last_stamp, (fx, fz)):
            return []
        ch.last_stamp = stamp
        return self._force("load", stamp, fx, fz)

    def _force(self, role: str, stamp: float, fx: float, fz: float) -> list[DetectorWarning]:
        """Process a force sample once the stage covers its stamp, so that its travel is always
        interpolated, never guessed: the result then does not depend on how the topics
        interleave on arrival (the node and ``fingertip-detect`` agree). A sample waits at most
        for the next stage sample; with the stage silent it is taken as it is."""
        if self._stage and stamp <= self._stage[-1][0]:
            return self._flush(stamp) + self._process(role, stamp, fx, fz)
        heapq.heappush(self._pending, (stamp, self._seq, role, fx, fz))
        self._seq += 1
        if self._stage and stamp - self._stage[-1][0] > self.config.stale_after:
            return self._flush(math.inf)
        return []

    def _flush(self, until: float) -> list[DetectorWarning]:
        out: list[DetectorWarning] = []
        pending = self._pending
        while pending and pending[0][0] <= until:
            stamp, _, role, fx, fz = heapq.heappop(pending)
            out += self._process(role, stamp, fx, fz)
        return out

    def _process(self, role: str, stamp: float, fx: float, fz: float) -> list[DetectorWarning]:
        if role == "micro":
            return self._process_micro(stamp, fx, fz)
        return self._process_load(stamp, fx, fz)

    def _process_micro(self, stamp: float, fx: float, fz: float) -> list[DetectorWarning]:
        ch = self._micro
        out: list[DetectorWarning] = []
        if "fz_minimum" in self.config.cues and self._moving:
            hit = self._fz.update(stamp, fz, self._moving)
            if hit is not None and not self._gross:
                out += self._emit(
                    stamp,
                    KIND_CENTRE_ZONE_SLIP,
                    SOURCE_SENSOR,
                    0.6,
                    {"fz_minimum_time_s": hit[0], "fz_drop_N": hit[1]},
                )
        elif "fz_minimum" in self.config.cues:
            self._fz.update(stamp, fz, False)
        if "micro_shear" in self.config.cues:
            out += self._tangential(ch, stamp, fx)
        return out

    def _process_load(self, stamp: float, fx: float, fz: float) -> list[DetectorWarning]:
        ch = self._load
        self._load_normal = fz
        out: list[DetectorWarning] = []
        if "load_stiffness" in self.config.cues:
            out += self._tangential(ch, stamp, fx)
            if math.isfinite(self._load_zero) and fz > 0:
                # |T| / N smoothed over about 20 samples: friction never exceeds mu N, so its
                # largest value is a lower bound on mu (the only thing a stick phase says of it).
                self._load_abs += 0.05 * (abs(fx - self._load_zero) - self._load_abs)
                self._peak_ratio = max(self._peak_ratio, self._load_abs / fz)
                self._stroke_peak = max(self._stroke_peak, self._load_abs)
                out += self._kinetic(stamp)
            if ch.test.armed and math.isfinite(ch.test.stiffness) and math.isnan(self._load_k0):
                self._load_k0 = ch.test.stiffness
        return out

    def _saturated(self, ch: _Channel, value: float) -> bool:
        """An axis that cannot tell: pinned at its range (the same extreme reading several times
        running) or stuck (one reading repeated far longer than this channel's own rate of
        repeats makes likely)."""
        a = abs(value)
        if a > ch.extreme:
            ch.extreme, ch.at_extreme = a, 1
        elif a == ch.extreme and a > 0:
            ch.at_extreme += 1
        else:
            ch.at_extreme = 0
        ch.pairs += 1
        if value == ch.previous:
            ch.run += 1
            ch.repeats += 1
        else:
            ch.run = 1
        ch.previous = value
        if ch.run < 6 and ch.at_extreme < 8:
            return False  # shorter than any limit below
        # The share of repeats outside the run now under test: quantised, dithered readings
        # repeat often, unquantised ones never; at least 200 pairs before it is trusted.
        others = ch.pairs - ch.run
        if others < 200:
            stuck_limit, pinned_limit = 30, 8
        else:
            log_share = math.log(min(max((ch.repeats - ch.run + 1) / others, 1e-3), 0.99))
            stuck_limit = min(max(math.ceil(math.log(1e-9) / log_share), 6), 200)
            # Pinned at the range: a run at the extreme as unlikely as one in a million (a hold
            # at the peak force or a plateau repeat their top reading by chance).
            pinned_limit = max(8, math.ceil(math.log(1e-6) / log_share))
        if ch.run >= stuck_limit:
            if not ch.saturated:
                self._count(f"{ch.name}_stuck")
            return True
        return ch.at_extreme >= pinned_limit

    def _tangential(self, ch: _Channel, stamp: float, fx: float) -> list[DetectorWarning]:
        ch.samples += 1
        ch.stamps.append(stamp)
        if self._saturated(ch, fx):
            if not ch.saturated:
                self._count(f"{ch.name}_saturated_strokes")
            ch.saturated = True
        if not self._moving:
            ch.recent.append(fx)
            return []
        if math.isnan(ch.ref):
            ch.ref = fx
        if ch.saturated or self._gross:
            return []  # nothing left to decide in this stroke
        s = self._travel(stamp)
        if math.isnan(s):
            return []
        if self._stage_stale(stamp):
            # Without a recent stage sample the travel is a guess; a guess fed into the line fit
            # would bend it, so the sample is left out of the test (and counted).
            self._count(f"{ch.name}_without_stage")
            return []
        travel = self._direction * (s - self._stroke_s0)
        load = ch.sign * self._direction * (ch.ref - fx)
        result = ch.test.update(travel, load)
        if ch.test.armed and ch.test.stiffness_z < -ch.test.min_stiffness_z and not ch.flipped:
            # The channel grows against the drag: its sign is the opposite of the convention.
            ch.sign, ch.flipped = -ch.sign, True
            ch.test.reset()
            self._count(f"{ch.name}_sign_flipped")
            return []
        if result is None:
            if ch.fired is not None and stamp - ch.fired_stamp > _AGREE_WINDOW and not self._gross:
                # A plateau the other channel did not confirm while it lasted is let go: agreement
                # has to be contemporaneous, not a chance excursion of the other channel later on.
                ch.fired = None
                self._count(f"{ch.name}_plateau_unconfirmed")
            return self._maybe_gross(stamp)
        if ch.fired is None:
            lag = ch.test.onset_lag()
            idx = max(len(ch.stamps) - lag, 0)
            ch.onset = ch.stamps[idx] if ch.stamps else stamp
        ch.fired = result
        ch.fired_stamp = stamp
        return self._maybe_gross(stamp)

    def _load_mostly_sliding(self) -> bool:
        """The load cell no longer follows the stage as it did at the stroke's start (its recent
        slope under half its stick stiffness): most of the contact slides already, so its last
        step to a plateau at gross slip is too small to show, and it cannot veto the micro
        sensor's plateau (a small, stiff fingertip whose centre lets go last)."""
        k0 = self._load_k0
        if not (math.isfinite(k0) and k0 > 0):
            return False
        slope = self._load.test.recent_slope()
        return math.isfinite(slope) and slope < 0.5 * k0

    def _maybe_gross(self, stamp: float) -> list[DetectorWarning]:
        micro, load = self._micro, self._load
        if self._gross:
            return []
        # A channel can tell only once its test is armed in this stroke: one that has not seen
        # enough of the stroke yet (a short stroke, a slow sensor) neither confirms nor vetoes.
        micro_on = (
            "micro_shear" in self.config.cues
            and micro.samples > 0
            and not micro.saturated
            and micro.test.armed
            and stamp - micro.last_stamp < self.config.stale_after
        )
        load_on = (
            "load_stiffness" in self.config.cues
            and load.samples > 0
            and not load.saturated
            and load.test.armed
            and stamp - load.last_stamp < self.config.stale_after
        )
        gross: _Channel | None = None
        # Either channel's plateau is gross slip once the other agrees (its statistic on the way
        # up) or cannot tell (absent, silent, saturated): one channel alone can be fooled by its
        # own drift, two rarely are at once.
        if (
            load_on
            and load.fired is not None
            and (not micro_on or micro.test.last_statistic > 3.0 or micro.fired is not None)
        ):
            gross = load
        elif micro_on and micro.fired is not None:
            if not load_on or load.test.last_statistic > 2.0 or self._load_mostly_sliding():
                gross = micro
            elif (KIND_CENTRE_ZONE_SLIP, SOURCE_SENSOR) not in self._emitted:
                return self._emit(
                    stamp,
                    KIND_CENTRE_ZONE_SLIP,
                    SOURCE_SENSOR,
                    0.6,
                    {
                        "micro_shear_plateau": micro.fired.statistic,
                        "load_stiffness_statistic": load.test.last_statistic,
                        "onset_s": micro.onset,
                    },
                )
        if gross is None:
            return []
        self._gross = True
        self.gross_slips += 1
        result = gross.fired
        assert result is not None
        evidence = {
            f"{gross.name}_plateau_statistic": result.statistic,
            "onset_s": gross.onset,
            f"{gross.name}_stick_stiffness_N_per_m": result.stiffness,
            "stroke": float(self.stroke),
            "travel_m": abs(self._travel(stamp) - self._stroke_s0),
        }
        if self._peak_ratio > 0:
            evidence["mu_lower_bound"] = self._peak_ratio
        other = load if gross is micro else micro
        if other.samples:
            evidence[f"{other.name}_plateau_statistic"] = other.test.last_statistic
        out = self._emit(
            stamp,
            KIND_GROSS_SLIP,
            SOURCE_SENSOR,
            min(0.99, 0.6 + 0.05 * (result.statistic - self.config.threshold)),
            evidence,
        )
        # Calibrate on the detection itself, which is after the true gross slip: a mu fitted too
        # high only delays the model's warnings, one fitted too low raises them early (an onset
        # estimate, or a fixed allowance before the detection, fell before the truth whenever the
        # detection was quick, and the model's centre-zone warnings came 23-33 ms early).
        self._calibrate(stamp)
        return out

    def _calibrate(self, onset: float) -> None:
        model = self._model
        if model is None or model.calibrated:
            return
        if model.calibrate(onset):
            self._calibrated_onset = onset
            self._sliding_sum, self._sliding_n = 0.0, 0
        else:
            self._count("model_calibration_failed")

    def _kinetic(self, stamp: float) -> list[DetectorWarning]:
        """After the calibrating gross slip, the sliding force over the normal force is mu_k.
        Where it is clearly below the peak before the slip (static friction above kinetic), the
        chain of the believed fingertip, which has neither the real damping nor the real
        break-away dynamics, cannot time the next strokes' centre-zone slip: tried on generated
        trials, calibrating mu_k from the slide still put it up to 60 % of the physical lead too
        early. The model cue then keeps its incipient warnings and lead times but stands down
        from centre-zone warnings, and says so (``model_centre_zone_off``)."""
        onset = self._calibrated_onset
        model = self._model
        if model is None or math.isnan(onset) or not self._gross or not self._moving:
            return []
        since = stamp - onset
        if since < 0.1:
            return []
        if since < 0.4:
            if self._load_normal > 0:
                self._sliding_sum += self._load_abs / self._load_normal
                self._sliding_n += 1
            return []
        self._calibrated_onset = math.nan  # decided once
        if self._sliding_n < 50:
            return []
        mu_k = self._sliding_sum / self._sliding_n
        self._mu_k_sliding = mu_k
        if mu_k < 0.97 * self._peak_ratio:
            self._model_centre_zone = False
            self._count("model_centre_zone_off")
        return []

    # -- model ----------------------------------------------------------------------------
    def _model_warnings(self, stamp: float) -> list[DetectorWarning]:
        model = self._model
        if model is None or not model.calibrated or not self._moving:
            return []
        out: list[DetectorWarning] = []
        if stamp - self._lead_stamp >= 1.0 / self.config.lead_rate:
            self._lead = model.lead_time(stamp, self.velocity())
            self._lead_stamp = stamp
        st = model.stroke
        evidence = {"mu_s": model.mu_s, "mu_k": model.mu_k, "stroke": float(self.stroke)}
        if math.isfinite(st.first_loaded_slip) and not self._gross:
            out += self._emit(
                stamp,
                KIND_INCIPIENT,
                SOURCE_MODEL,
                0.7,
                {**evidence, "model_first_loaded_slip_s": st.first_loaded_slip},
            )
        if math.isfinite(st.centre_zone_slip) and not self._gross and self._model_centre_zone:
            out += self._emit(
                stamp,
                KIND_CENTRE_ZONE_SLIP,
                SOURCE_MODEL,
                0.7,
                {**evidence, "model_centre_zone_slip_s": st.centre_zone_slip},
            )
        return out

    def _emit(
        self, stamp: float, kind: int, source: int, confidence: float, evidence: dict[str, float]
    ) -> list[DetectorWarning]:
        key = (kind, source)
        if key in self._emitted:
            return []
        self._emitted.add(key)
        lead = 0.0 if kind == KIND_GROSS_SLIP else self._lead
        warning = DetectorWarning(stamp, kind, source, lead, confidence, evidence)
        if self.on_warning is not None:
            self.on_warning(warning)
        return [warning]

    # -- assessment -----------------------------------------------------------------------
    def assessment(self) -> dict[str, float]:
        """The current state, for the latched state topic and diagnostics."""
        model = self._model
        out = {
            "stroke": float(self.stroke),
            "moving": float(self._moving),
            "gross_slip": float(self._gross),
            "micro_plateau_statistic": self._micro.test.last_statistic,
            "load_plateau_statistic": self._load.test.last_statistic,
            "load_stick_stiffness_N_per_m": self._load.test.stiffness,
            "micro_stick_stiffness_N_per_m": self._micro.test.stiffness,
            "mu_lower_bound": self._peak_ratio,
            "mu_k_sliding": self._mu_k_sliding,
            "load_stick_ratio": self._load.test.stiffness / self._load_k0
            if math.isfinite(self._load_k0) and self._load_k0 > 0
            else math.nan,
            "lead_time_s": self._lead,
            "mu_s": model.mu_s if model is not None else math.nan,
            "mu_k": model.mu_k if model is not None else math.nan,
            "gross_slips": float(self.gross_slips),
            "micro_samples": float(self._micro.samples),
            "load_samples": float(self._load.samples),
            "stage_samples": float(self._stage_count),
        }
        for name, ch in (("micro", self._micro), ("load", self._load)):
            out[f"{name}_silent"] = float(
                ch.samples == 0 or self._newest - ch.last_stamp > self.config.stale_after
            )
        return out
