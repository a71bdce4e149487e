"""The chain run online: advanced to the stamps of stage samples, in fixed steps, on their time axis.

``OnlineModel.feed(stamp_ns, s, depth)`` takes one stage sample (base position s [m] and pressing
depth d_n [m] at a stamp [ns]) and advances the chain to it. The model's clock is a fixed grid,
``epoch + j dt``, from the first sample on (the *epoch*); a sample advances the chain over every
grid point up to its stamp, with the base interpolated linearly between the previous sample and
this one (the segment's slope is the base velocity). So the numbers depend on the stamps and the
positions only, never on when a sample arrives: a live, a replayed and an offline run of the same
samples agree, and a run that fell behind catches up on its next sample. With samples on the grid
the base positions are those of ``np.interp`` through the samples, as the ``stepper`` solver's
recorded trajectory (``Scene.base_motion``) gives them, so ``simulate(scene, solver="stepper")`` on
the same samples gives the same first-slip times. (The base velocity at a sample is the slope of
the segment that ends there, where the offline trajectory takes the next one: it enters damping
terms only.)

Input rules (each counted in ``stats``):

* a non-finite value, a depth above the fingertip's radius, a repeated stamp, or a change of s or
  d_n faster than ``max_speed`` / ``max_depth_speed`` against the last accepted sample is dropped,
  never integrated; after ``resync_after`` jumps in a row the run restarts at the new position
  (the stage was moved, not glitched);
* a stamp before the last one (a looped bag) restarts the run: new epoch, fresh chain;
* a gap longer than ``max_gap`` is bridged on the straight line between its two samples, in at
  most ``max_gap / dt`` steps of a whole multiple of dt (Moreau-Jean with theta = 1 is stable at
  any step), and reported;
* a depth <= 0 is a lift-off: no contact, no chain, the clock runs on; the next positive depth is
  a touch-down, a fresh chain unbent under the base at that moment.

A change of depth by more than ``depth_tolerance`` (and a change of mu or of the scene) re-derives
the contact from the new depth at the sample's stamp (N, normal forces, stiffnesses, masses) and
carries the state over by cantilever index k: an end in both chains keeps its displacement X_k, its
velocity, its stick/slip state and its first-slip time, so its bending is continuous; an end that
comes into contact lands unbent under the base (X_k = s - s_ref, at rest, sticking); an end that
leaves contact is dropped with its strain. The next step solves the friction problem of the new
chain exactly, so an end whose new limit mu F_n no longer holds its strain slips in that step.

Strokes and slip events: a stroke starts with the contact (all ends stuck) and ends at the first
sample at which every loaded end (F_n > 0; the contact-edge ends carry none) sticks again after one
slipped in it (a stop, a reversal). In a stroke, each loaded end's first slip is an event
(``KIND_END_FIRST_SLIP``, and ``KIND_CENTRE_SLIP`` for k = 0), and so is gross slip, the first slip
of the last loaded end (t_A); the next stroke's events come anew. Times are the ends of the steps
in which the ends slipped, as the stepper records them; stroke ends are judged at the samples.
``stroke_events`` applies the same rule to an offline ``Result``.

mu: ``mu`` is (mu_s, mu_k) or None, unknown. While it is unknown the chain runs with a limit no
contact reaches (``STICK_MU``): it follows the stage in stick, its forces are the stick forces, and
it predicts nothing: no slip events, time to gross slip NaN. When mu becomes known, the samples since
the epoch (kept while mu is unknown, up to ``REPLAY_LIMIT`` s of them) are run again with it, so the
chain is in the state it would have reached had mu been known all along; carried over instead, the
stick state would release its excess strain at once, a slip the motion never caused. (A run longer
than that, or one whose mu was known before, carries the state over.) The stroke then running is
not a prediction (its slips are in the past, or due to the change), so its events are not
reported; the next stroke's are. ``set_mu`` applies any later change at once, carrying the state
over; ``propose_mu`` (an estimate) holds a later change back to the next stroke, when the contact
sticks again, so that a stroke and its prediction run on one mu.

Look-ahead (``predict``): a copy of the chain with a coarse step ``prediction_dt`` (theta = 1, so
stable at any step), started from the present state, with the ends that already slipped in this
stroke marked as such, driven at the current base velocity until its last loaded end slips or
``prediction_horizon`` runs out. Time to gross slip: that time less the present; 0 once the
stroke's gross slip happened; inf when it does not happen within the horizon (or the base is at
rest); NaN while mu is unknown or there is no contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final, NamedTuple

import numpy as np
import numpy.typing as npt

from fingertip_model.chain import Chain
from fingertip_model.observation import SensorReading, load_cell_reading, micro_sensor_reading
from fingertip_model.result import Result
from fingertip_model.scene import Scene
from fingertip_model.stepper import Backend, OnlineStepper

__all__ = [
    "DROP_REASONS",
    "KIND_CENTRE_SLIP",
    "KIND_END_FIRST_SLIP",
    "KIND_GROSS_SLIP",
    "MU_TOLERANCE",
    "REPLAY_LIMIT",
    "STICK_MU",
    "ChainProfile",
    "ContactValues",
    "FeedOutcome",
    "OnlineConfig",
    "OnlineModel",
    "OnlineStats",
    "SlipEventRecord",
    "stroke_events",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

# fingertip_msgs/SlipEvent kinds.
KIND_END_FIRST_SLIP: Final = 0
KIND_CENTRE_SLIP: Final = 1
KIND_GROSS_SLIP: Final = 2

DROP_REASONS: Final = ("non_finite", "depth_impossible", "duplicate", "jump")
# A friction coefficient no contact reaches: the chain sticks wherever it is loaded.
STICK_MU: Final = 1e3
# A new mu re-derives the chain only when it differs by more than this (relative): an estimate
# that moves in its fourth digit would otherwise rebuild the chain at every load-cell block.
MU_TOLERANCE: Final = 0.005
# The look-ahead copy checks for gross slip after its first call of this many steps (past the
# step where the last look-ahead found it, when it found one) and takes the rest of the horizon in
# one more call: a call costs about as much as 80 steps of the paper chain (its arrays and
# dispatch), so two calls and some steps past a near gross slip cost less than a doubling
# schedule's six calls over a whole horizon. Where the calls end changes no number: a step's time
# is t0 + k dt however the steps are split.
_LOOKAHEAD_FIRST: Final = 64
_LOOKAHEAD_MARGIN: Final = 16
# Up to this many steps per sample are taken with step(), more with one advance() call.
_STEP_CALLS: Final = 3
# The longest run (model time, s) that is replayed when mu becomes known; a longer one carries
# its stick state over instead.
REPLAY_LIMIT: Final = 30.0


@dataclass(frozen=True)
class OnlineConfig:
    """Solver and input-checking options of an online run (SI units)."""

    dt: float = 1e-3
    """Fixed step [s]; a whole number of nanoseconds."""
    theta: float = 1.0
    max_gap: float = 0.1
    """Longest gap between samples stepped at dt [s]; longer ones are bridged with coarser steps."""
    max_speed: float = 0.5
    """Fastest possible stage motion along the drag [m/s]; a faster jump is dropped."""
    max_depth_speed: float = 0.5
    """Fastest possible change of the pressing depth [m/s]."""
    depth_tolerance: float = 1e-6
    """A depth change below this [m] keeps the contact as it is."""
    resync_after: int = 10
    """Jumps in a row after which the run restarts at the new position."""
    prediction_dt: float = 5e-3
    """Step of the look-ahead copy [s]."""
    prediction_horizon: float = 2.0
    """How far the look-ahead runs [s]."""
    backend: Backend | None = None

    def __post_init__(self) -> None:
        positive = {"dt": self.dt, "max_gap": self.max_gap, "max_speed": self.max_speed,
                    "max_depth_speed": self.max_depth_speed, "prediction_dt": self.prediction_dt,
                    "prediction_horizon": self.prediction_horizon}
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} = {value!r}: must be a finite positive number")
        if abs(self.dt_ns * 1e-9 - self.dt) > 1e-12 * self.dt or self.dt_ns < 1:
            raise ValueError(f"dt = {self.dt!r} s: must be a whole number of nanoseconds")
        if not 0.5 <= self.theta <= 1.0:
            raise ValueError(f"theta = {self.theta!r}: must lie in [0.5, 1]")
        if not (math.isfinite(self.depth_tolerance) and self.depth_tolerance >= 0.0):
            raise ValueError(f"depth_tolerance = {self.depth_tolerance!r} m: must be finite and >= 0")
        if self.resync_after < 1:
            raise ValueError(f"resync_after = {self.resync_after!r}: must be >= 1")

    @property
    def dt_ns(self) -> int:
        return round(self.dt * 1e9)


@dataclass(frozen=True)
class SlipEventRecord:
    """One slip event on the model's time axis: ``stamp_ns`` and ``time`` [s since the epoch]."""

    stamp_ns: int
    time: float
    kind: int
    cantilever: int


class FeedOutcome(NamedTuple):
    """What one stage sample did (one is made per sample, hence a NamedTuple). ``what``: "start",
    "advanced", "reset" (a stamp went back), "resync" (restarted after jumps) or "dropped";
    ``reason``: the drop reason (DROP_REASONS)."""

    accepted: bool
    what: str
    reason: str = ""
    steps: int = 0
    bridged: bool = False
    events: tuple[SlipEventRecord, ...] = ()


@dataclass
class OnlineStats:
    """Counters of an online run, since it was built (``reset`` keeps them)."""

    accepted: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_REASONS, 0))
    resets: int = 0
    resyncs: int = 0
    bridged_gaps: int = 0
    bridged_time: float = 0.0
    longest_gap: float = 0.0
    depth_changes: int = 0
    lift_offs: int = 0
    touch_downs: int = 0
    mu_changes: int = 0
    strokes: int = 0
    steps: int = 0
    predictions: int = 0
    prediction_steps: int = 0
    replays: int = 0
    replayed_steps: int = 0

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())


class ContactValues(NamedTuple):
    """The fields of fingertip_msgs/ContactSummary at the model's present (see the message; a
    NamedTuple: one is made per sample).

    Counts and the stick ratio are over the loaded ends (F_n > 0). Without contact the forces are
    0, the ratio NaN and the time to gross slip NaN."""

    stamp_ns: int
    total_friction: float
    total_normal_force: float
    friction_moment: float
    stick_ratio: float
    count_stuck: int
    count_slipping: int
    centre_stuck: bool
    centre_shear: float
    centre_normal: float
    gross_slip: bool
    time_to_gross_slip: float


@dataclass(frozen=True)
class ChainProfile:
    """The fields of fingertip_msgs/ChainState. Positions are along the stage's axis: the ends'
    rest positions are ``s_ref + k l0``, s_ref the base position when the contact began."""

    stamp_ns: int
    base_position: float
    base_velocity: float
    index: npt.NDArray[np.int64]
    rest_position: FloatArray
    position: FloatArray
    velocity: FloatArray
    friction: FloatArray
    normal_force: FloatArray
    stuck: BoolArray
    first_slip_time: FloatArray


class OnlineModel:
    """One chain run on stamped stage samples; see the module docstring.

    ``scene``: geometry and material (its depth, mu and base motion are not used: the stage gives
    depth and motion, ``mu`` the friction); ``mu``: (mu_s, mu_k), or None while unknown.
    """

    def __init__(self, scene: Scene, config: OnlineConfig | None = None,
                 mu: tuple[float, float] | None = None) -> None:
        self.config = config if config is not None else OnlineConfig()
        self.stats = OnlineStats()
        self._scene = scene
        self._mu = self._checked_mu(mu)
        self._dt = self.config.dt
        self._dt_ns = self.config.dt_ns
        self._max_gap_ns = round(self.config.max_gap * 1e9)
        self._max_fine = max(self._max_gap_ns // self._dt_ns, 1)
        self._clear()

    # -- set-up and reset -------------------------------------------------------------------
    def _clear(self) -> None:
        self._epoch_ns: int | None = None
        self._j = 0  # grid steps since the epoch
        self._last_ns = 0
        self._last_s = 0.0
        self._last_depth = 0.0
        self._jumps = 0
        self._velocity = 0.0  # slope of the current segment [m/s]
        self._s_grid = 0.0  # absolute base position at the grid point j [m]
        self._s_ref = 0.0  # base position when the contact began: the chain's frame [m]
        self._chain: Chain | None = None
        self._chain_depth = 0.0
        self._centre = 0
        self._centre_stiffness = 0.0  # of the centre end [N/m]
        self._centre_normal = 0.0  # its normal force [N]
        self._n_loaded = 0
        self._total_normal = 0.0
        self._stepper: OnlineStepper | None = None
        self._lookahead: OnlineStepper | None = None
        self._loaded = np.zeros(0, dtype=np.bool_)
        # Whether the stick/slip partition may have changed since the last bookkeeping.
        self._dirty = True
        self._n_stuck = 0
        self._centre_stuck = True
        self._new_stroke_record()
        self._predicted = math.nan  # absolute model time of the predicted gross slip [s]
        self._proposed: tuple[float, float] | None = None  # an estimate for the next stroke
        self._proposed_tolerance = MU_TOLERANCE
        # Every accepted sample since the epoch, kept while mu has been unknown since then.
        self._history: list[tuple[int, float, float]] | None = [] if self._mu is None else None

    def _new_stroke_record(self) -> None:
        n = 0 if self._chain is None else self._chain.n
        self._reported = np.zeros(n, dtype=np.bool_)
        self._stroke_slipped = False
        self._gross = False
        self._stroke_predicted = self._mu is not None
        self._predicted = math.nan

    def reset(self) -> None:
        """Forget the run: the next sample starts a new one (new epoch, fresh chain)."""
        self._clear()

    @staticmethod
    def _checked_mu(mu: tuple[float, float] | None) -> tuple[float, float] | None:
        if mu is None:
            return None
        mu_s, mu_k = float(mu[0]), float(mu[1])
        if not (math.isfinite(mu_s) and math.isfinite(mu_k) and 0.0 <= mu_k <= mu_s):
            raise ValueError(f"mu = {mu!r}: allowed is finite 0 <= mu_k <= mu_s")
        return mu_s, mu_k

    # -- what the run is now ------------------------------------------------------------------
    @property
    def scene(self) -> Scene:
        return self._scene

    @property
    def mu(self) -> tuple[float, float] | None:
        return self._mu

    @property
    def started(self) -> bool:
        return self._epoch_ns is not None

    @property
    def epoch_ns(self) -> int | None:
        return self._epoch_ns

    @property
    def time(self) -> float:
        """Model time since the epoch [s] (the grid point the chain is at)."""
        return self._j * self._dt

    @property
    def stamp_ns(self) -> int:
        """The model's present as a stamp [ns] (0 before the first sample)."""
        return 0 if self._epoch_ns is None else self._epoch_ns + self._j * self._dt_ns

    @property
    def newest_stamp_ns(self) -> int:
        """Stamp of the last accepted sample [ns]."""
        return self._last_ns

    @property
    def chain(self) -> Chain | None:
        """The chain in contact now (None: no contact)."""
        return self._chain

    @property
    def stepper(self) -> OnlineStepper | None:
        return self._stepper

    @property
    def base_velocity(self) -> float:
        return self._velocity

    @property
    def in_gross_slip(self) -> bool:
        """Whether this stroke's gross slip has happened (until the contact sticks again)."""
        return self._gross

    @property
    def predicting(self) -> bool:
        """Whether the events of the stroke now running are predictions (see the module docstring)."""
        return self._stroke_predicted

    def stamp_of(self, time: float) -> int:
        """The stamp [ns] of a model time [s since the epoch] on the grid."""
        epoch = 0 if self._epoch_ns is None else self._epoch_ns
        return epoch + round(time / self._dt) * self._dt_ns

    # -- input ---------------------------------------------------------------------------------
    def feed(self, stamp_ns: int, s: float, depth: float) -> FeedOutcome:
        """One stage sample: stamp [ns], base position s [m], pressing depth d_n [m]."""
        cfg = self.config
        if not (math.isfinite(s) and math.isfinite(depth)):
            return self._drop("non_finite")
        if depth > self._scene.radius:
            return self._drop("depth_impossible")
        if self._epoch_ns is None:
            self._start(stamp_ns, s, depth)
            return FeedOutcome(True, "start")
        if stamp_ns < self._last_ns:
            self.stats.resets += 1
            self._clear()
            self._start(stamp_ns, s, depth)
            return FeedOutcome(True, "reset")
        if stamp_ns == self._last_ns:
            return self._drop("duplicate")
        span = (stamp_ns - self._last_ns) * 1e-9
        if (abs(s - self._last_s) > cfg.max_speed * span
                or abs(depth - self._last_depth) > cfg.max_depth_speed * span):
            self._jumps += 1
            if self._jumps < cfg.resync_after:
                return self._drop("jump")
            self.stats.resyncs += 1
            self._clear()
            self._start(stamp_ns, s, depth)
            return FeedOutcome(True, "resync")
        self._jumps = 0
        self.stats.accepted += 1
        if self._history is not None:
            self._remember(stamp_ns, s, depth)
        steps, bridged = self._advance_to(stamp_ns, s, span)
        self._last_ns, self._last_s = stamp_ns, s
        if depth != self._chain_depth or self._chain is None:
            self._apply_depth(depth)
        self._last_depth = depth
        events = self._bookkeep() if self._dirty else ()
        return FeedOutcome(True, "advanced", "", steps, bridged, events)

    def _remember(self, stamp_ns: int, s: float, depth: float) -> None:
        history = self._history
        if history is not None:
            if self._epoch_ns is not None and (stamp_ns - self._epoch_ns) * 1e-9 > REPLAY_LIMIT:
                self._history = None
            else:
                history.append((stamp_ns, s, depth))

    def _drop(self, reason: str) -> FeedOutcome:
        self.stats.dropped[reason] += 1
        return FeedOutcome(False, "dropped", reason)

    def _start(self, stamp_ns: int, s: float, depth: float) -> None:
        self.stats.accepted += 1
        self._remember(stamp_ns, s, depth)
        self._epoch_ns = stamp_ns
        self._j = 0
        self._last_ns, self._last_s, self._last_depth = stamp_ns, s, depth
        self._s_grid = s
        self._velocity = 0.0
        if depth > 0.0:
            self._touch_down(depth)

    # -- advancing -----------------------------------------------------------------------------
    def _advance_to(self, stamp_ns: int, s: float, span: float) -> tuple[int, bool]:
        """Step over every grid point up to the stamp; return (steps, whether the gap was bridged)."""
        assert self._epoch_ns is not None
        self.stats.longest_gap = max(self.stats.longest_gap, span)
        dt, dt_ns = self._dt, self._dt_ns
        rel_ns = stamp_ns - self._epoch_ns
        j_end = rel_ns // dt_ns
        t_prev = (self._last_ns - self._epoch_ns) * 1e-9
        t_new = rel_ns * 1e-9
        # Positions relative to the chain's frame, and the slope formed from them, as np.interp
        # forms both from a recorded trajectory taken relative to its first sample.
        p_prev = self._last_s - self._s_ref
        p_new = s - self._s_ref
        slope = (p_new - p_prev) / (t_new - t_prev)
        self._velocity = slope
        n_steps = j_end - self._j
        if n_steps <= 0:
            return 0, False
        j0 = self._j
        self._j = j_end
        end_on_sample = j_end * dt_ns == rel_ns
        self._s_grid = s if end_on_sample else self._s_ref + slope * (j_end * dt - t_prev) + p_prev
        stepper = self._stepper
        if stepper is None:
            return 0, False

        solves = stepper.solves
        bridged = False
        if n_steps == 1 and end_on_sample:
            # The common sample (a stage on the grid, one step per sample): what the loop below
            # does for it, without its set-up.
            stepper.step(p_new, slope)
            if stepper.solves - solves != 1:
                self._dirty = True
            self.stats.steps += 1
            return 1, False
        segment = (slope, t_prev, p_prev, p_new if end_on_sample else None, j_end)
        factor = -(-n_steps // self._max_fine)
        if stamp_ns - self._last_ns > self._max_gap_ns and factor > 1:
            # A long gap: the straight line across it in at most max_fine coarse steps.
            bridged = True
            self.stats.bridged_gaps += 1
            self.stats.bridged_time += span
            coarse = n_steps // factor
            bridge = OnlineStepper(self._require_chain(), factor * dt, theta=self.config.theta,
                                   backend=self.config.backend)
            self._copy_state(stepper, bridge, j0 * dt)
            js = j0 + factor * np.arange(1, coarse + 1, dtype=np.float64)
            bridge.advance(self._drive(js, segment), np.full(coarse, slope), record_every=coarse)
            j0 += factor * coarse
            self._copy_state(bridge, stepper, j0 * dt)
            self._dirty = True
        fine = j_end - j0
        if fine > _STEP_CALLS:
            js = np.arange(j0 + 1, j_end + 1, dtype=np.float64)
            stepper.advance(self._drive(js, segment), np.full(fine, slope), record_every=fine)
        else:
            # A few steps (one per sample from a 1 kHz stage): one call each costs less than the
            # arrays of one advance call. The positions are _drive()'s, formed from scalars.
            for jj in range(j0 + 1, j_end + 1):
                stepper.step(p_new if end_on_sample and jj == j_end else slope * (jj * dt - t_prev) + p_prev,
                             slope)
        # Every step solves at least once and only a pivot adds a solve: one solve per step means
        # no end changed between stick and slip, so no event can have happened.
        if stepper.solves - solves != fine:
            self._dirty = True
        self.stats.steps += n_steps
        return n_steps, bridged

    def _drive(self, js: FloatArray, segment: tuple[float, float, float, float | None, int]) -> FloatArray:
        """Base positions at the grid points js on a segment (slope, t_prev, p_prev, the sample's own
        position where its stamp is on the grid, else None, and its grid point)."""
        slope, t_prev, p_prev, p_end, j_end = segment
        pos = slope * (js * self._dt - t_prev) + p_prev
        if p_end is not None and js[-1] == j_end:
            pos[-1] = p_end
        return np.asarray(pos, dtype=np.float64)

    @staticmethod
    def _copy_state(src: OnlineStepper, dst: OnlineStepper, time: float,
                    first_slip_time: FloatArray | None = None) -> None:
        dst.set_state(src.position, src.velocity, time=time, base_position=src.base_position,
                      base_velocity=src.base_velocity, slip_direction=src.slip_direction,
                      first_slip_time=src.first_slip_time if first_slip_time is None else first_slip_time,
                      friction=src.friction)

    def _require_chain(self) -> Chain:
        assert self._chain is not None
        return self._chain

    # -- contact: touch-down, lift-off, re-derivation ----------------------------------------
    def _chain_for(self, depth: float) -> Chain:
        mu_s, mu_k = self._mu if self._mu is not None else (STICK_MU, STICK_MU)
        return Chain.from_scene(self._scene.replace(depth=depth, mu_s=mu_s, mu_k=mu_k))

    def _touch_down(self, depth: float) -> None:
        chain = self._chain_for(depth)
        self._s_ref = self._s_grid
        self._install(chain, depth)
        self._new_stroke_record()
        self.stats.strokes += 1

    def _install(self, chain: Chain, depth: float) -> None:
        self._chain = chain
        self._chain_depth = depth
        # At rest under the base, all sticking (a touch-down; a re-derivation sets its state next).
        self._stepper = OnlineStepper(chain, self._dt, theta=self.config.theta, backend=self.config.backend,
                                      base_position=0.0, base_velocity=self._velocity, time=self.time)
        self._lookahead = None
        self._loaded = np.asarray(chain.normal_force > 0.0, dtype=np.bool_)
        self._centre = chain.centre
        self._centre_stiffness = float(chain.bending_stiffness[chain.centre])
        self._centre_normal = float(chain.normal_force[chain.centre])
        self._n_loaded = int(np.count_nonzero(self._loaded))
        self._total_normal = float(np.sum(chain.normal_force))
        self._dirty = True

    def _apply_depth(self, depth: float) -> None:
        if depth <= 0.0:
            if self._chain is not None:
                self.stats.lift_offs += 1
                self._chain = None
                self._stepper = None
                self._lookahead = None
                self._loaded = np.zeros(0, dtype=np.bool_)
                self._new_stroke_record()
            return
        if self._chain is None:
            self.stats.touch_downs += 1
            self._touch_down(depth)
        elif abs(depth - self._chain_depth) > self.config.depth_tolerance:
            self.stats.depth_changes += 1
            self._rederive(depth)

    def _rederive(self, depth: float) -> None:
        """A new chain for this depth (and the current scene and mu), the state carried over by k."""
        old, stepper = self._chain, self._stepper
        assert old is not None and stepper is not None
        new = self._chain_for(depth)
        base = stepper.base_position
        # Ends that come into contact land unbent under the base, at rest and sticking.
        position = np.full(new.n, base)
        velocity = np.zeros(new.n)
        slip = np.zeros(new.n, dtype=np.int64)
        first = np.full(new.n, np.nan)
        friction = np.zeros(new.n)
        reported = np.zeros(new.n, dtype=np.bool_)
        _, i_new, i_old = np.intersect1d(new.index, old.index, assume_unique=True, return_indices=True)
        position[i_new] = stepper.position[i_old]
        velocity[i_new] = stepper.velocity[i_old]
        slip[i_new] = stepper.slip_direction[i_old]
        first[i_new] = stepper.first_slip_time[i_old]
        friction[i_new] = stepper.friction[i_old]
        reported[i_new] = self._reported[i_old]
        self._install(new, depth)
        assert self._stepper is not None
        self._stepper.set_state(position, velocity, time=self.time, base_position=base,
                                base_velocity=self._velocity, slip_direction=slip, first_slip_time=first,
                                friction=friction)
        self._reported = reported
        self._predicted = math.nan

    # -- parameters ----------------------------------------------------------------------------
    def set_scene(self, scene: Scene) -> None:
        """A new geometry or material (already validated); the contact is re-derived, state carried."""
        self._scene = scene
        if self._chain is not None:
            self._rederive(self._chain_depth)

    def set_mu(self, mu: tuple[float, float] | None, *, tolerance: float = 0.0) -> bool:
        """Set (mu_s, mu_k), or None (unknown). A known mu that moves by no more than ``tolerance``
        (relative) is not applied. Returns whether it was applied."""
        mu = self._checked_mu(mu)
        old = self._mu
        if mu == old:
            return False
        if mu is not None and old is not None and all(
                abs(a - b) <= tolerance * max(abs(b), 1e-300) for a, b in zip(mu, old, strict=True)):
            return False
        self.stats.mu_changes += 1
        history = self._history
        if old is None and mu is not None and history:
            self._replay(mu, history)
            return True
        self._mu = mu
        self._history = None
        if mu is None:
            self._stroke_predicted = False
        if self._chain is not None:
            self._rederive(self._chain_depth)
        return True

    def propose_mu(self, mu: tuple[float, float] | None, *, tolerance: float = MU_TOLERANCE) -> bool:
        """An estimate of mu (None: none yet). While mu is unknown it is applied at once (and the run
        replayed, see ``set_mu``); later estimates wait for the next stroke, the contact sticking
        again, so that one stroke and its prediction run on one mu: a refined limit applied while
        the ends slide at the old one would make them stick or slip for no cause in the motion.
        Returns whether it was applied now."""
        if mu is None:
            return False
        if self._mu is None:
            self._proposed = None
            return self.set_mu(mu)
        self._proposed = self._checked_mu(mu)
        self._proposed_tolerance = tolerance
        return False

    def _replay(self, mu: tuple[float, float], history: list[tuple[int, float, float]]) -> None:
        """mu became known: run the samples since the epoch again with it, so that the chain is in
        the state it would have reached had mu been known all along (carrying a stick state over to
        a lower limit would release its excess strain at once, a transient the motion never
        caused). The stroke then running is still not a prediction."""
        again = OnlineModel(self._scene, self.config, mu=mu)
        for stamp_ns, s, depth in history:
            again.feed(stamp_ns, s, depth)
        stats = self.stats
        stats.replays += 1
        stats.replayed_steps += again.stats.steps
        self.__dict__.update(again.__dict__)
        self.stats = stats
        self._history = None
        self._stroke_predicted = False

    # -- strokes and events -------------------------------------------------------------------
    def _bookkeep(self) -> tuple[SlipEventRecord, ...]:
        stepper = self._stepper
        if stepper is None or not self._dirty:
            return ()
        self._dirty = False
        stuck = stepper.stuck
        self._n_stuck = int(np.count_nonzero(stuck & self._loaded))
        self._centre_stuck = bool(stuck[self._centre])
        first = stepper.first_slip_time
        loaded = self._loaded
        new = loaded & np.isfinite(first) & ~self._reported
        events: list[SlipEventRecord] = []
        if new.any():
            self._reported |= new
            self._stroke_slipped = True
            if self._stroke_predicted:
                index = self._require_chain().index
                for i in np.flatnonzero(new):
                    t = float(first[i])
                    events.append(SlipEventRecord(self.stamp_of(t), t, KIND_END_FIRST_SLIP, int(index[i])))
                    if i == self._centre:
                        events.append(SlipEventRecord(self.stamp_of(t), t, KIND_CENTRE_SLIP, 0))
        if not self._gross and loaded.any() and bool(np.all(self._reported[loaded])):
            self._gross = True
            t = float(np.max(first[loaded]))
            if self._stroke_predicted:
                events.append(SlipEventRecord(self.stamp_of(t), t, KIND_GROSS_SLIP, 0))
        if self._stroke_slipped and self._n_stuck == self._n_loaded:
            self._restart_stroke()
        events.sort(key=lambda e: (e.time, e.kind))
        return tuple(events)

    def _restart_stroke(self) -> None:
        """The contact sticks again: the first-slip record starts over (edge ends that carry no
        load and are sliding now count as slipped, so that they cannot hold back gross slip)."""
        if self._proposed is not None:
            proposed, self._proposed = self._proposed, None
            self.set_mu(proposed, tolerance=self._proposed_tolerance)
        stepper = self._stepper
        assert stepper is not None
        first = np.full(stepper.n, np.nan)
        first[~self._loaded & ~stepper.stuck] = self.time
        self._copy_state(stepper, stepper, self.time, first)
        self._new_stroke_record()
        self.stats.strokes += 1

    # -- look-ahead ------------------------------------------------------------------------------
    def predict(self) -> float:
        """Run the look-ahead now; return the time to gross slip [s] (see the module docstring)."""
        self.stats.predictions += 1
        self._predicted = self._look_ahead()
        return self.time_to_gross_slip()

    def time_to_gross_slip(self) -> float:
        """From the last ``predict``: 0 after this stroke's gross slip, NaN unknown, inf none ahead."""
        if self._chain is None or self._mu is None:
            return math.nan
        if self._gross:
            return 0.0
        return max(self._predicted - self.time, 0.0) if math.isfinite(self._predicted) else self._predicted

    def _look_ahead(self) -> float:
        stepper, chain = self._stepper, self._chain
        if stepper is None or chain is None or self._mu is None:
            return math.nan
        if self._gross:
            return self.time
        v = self._velocity
        if v == 0.0:
            return math.inf
        cfg = self.config
        if self._lookahead is None:
            self._lookahead = OnlineStepper(chain, cfg.prediction_dt, theta=1.0, backend=cfg.backend)
        ahead = self._lookahead
        now = self.time
        first = stepper.first_slip_time
        first[~self._loaded] = now  # ends that carry no load cannot hold back gross slip
        ahead.copy_state(stepper, time=now, first_slip_time=first)
        s0 = stepper.base_position
        total = max(math.ceil(cfg.prediction_horizon / cfg.prediction_dt - 1e-9), 1)
        done = 0
        chunk = _LOOKAHEAD_FIRST
        last = self._predicted
        if math.isfinite(last) and last > now:
            chunk = math.ceil((last - now) / cfg.prediction_dt) + _LOOKAHEAD_MARGIN
        while done < total:
            count = min(chunk, total - done)
            chunk = total
            offsets = (done + 1 + np.arange(count)) * cfg.prediction_dt
            ahead.advance(s0 + v * offsets, np.full(count, v), record_every=count)
            done += count
            gross = ahead.gross_slip_time
            if math.isfinite(gross):
                self.stats.prediction_steps += done
                return gross
        self.stats.prediction_steps += done
        return math.inf

    # -- outputs ---------------------------------------------------------------------------------
    def contact(self) -> ContactValues:
        """The ContactSummary values now (time to gross slip from the last ``predict``)."""
        stepper, chain = self._stepper, self._chain
        if stepper is None or chain is None:
            return ContactValues(self.stamp_ns, 0.0, 0.0, 0.0, math.nan, 0, 0, True, 0.0, 0.0, False,
                                 math.nan)
        # One per sample: the values read in place and the fields given in order.
        total, base, x_centre = stepper.contact_values(self._centre)
        n_loaded, n_stuck = self._n_loaded, self._n_stuck
        return ContactValues(
            self.stamp_ns, total, self._total_normal, chain.height * total,
            n_stuck / n_loaded if n_loaded else math.nan, n_stuck, n_loaded - n_stuck, self._centre_stuck,
            self._centre_stiffness * (base - x_centre), self._centre_normal, self._gross,
            self.time_to_gross_slip())

    def profile(self) -> ChainProfile:
        """The ChainState values now (empty arrays without contact)."""
        stepper, chain = self._stepper, self._chain
        base = self._s_grid
        if stepper is None or chain is None:
            empty = np.zeros(0)
            return ChainProfile(self.stamp_ns, base, self._velocity, np.zeros(0, dtype=np.int64), empty,
                                empty, empty, empty, empty, np.zeros(0, dtype=np.bool_), empty)
        rest = chain.rest_position + self._s_ref
        return ChainProfile(
            stamp_ns=self.stamp_ns, base_position=self._s_ref + stepper.base_position,
            base_velocity=self._velocity, index=chain.index, rest_position=rest,
            position=rest + stepper.position, velocity=stepper.velocity, friction=stepper.friction,
            normal_force=chain.normal_force, stuck=stepper.stuck, first_slip_time=stepper.first_slip_time)

    def readings(self) -> tuple[SensorReading, SensorReading]:
        """What the micro sensor and the load cell would read now (fingertip_model.observation);
        zeros without contact."""
        stepper, chain = self._stepper, self._chain
        if stepper is None or chain is None:
            zero = SensorReading(np.zeros(()), np.zeros(()), np.zeros(()))
            return zero, zero
        return (micro_sensor_reading(chain, stepper.base_position, stepper.position),
                load_cell_reading(chain, stepper.friction))


def stroke_events(result: Result, check_times: npt.ArrayLike | None = None,
                  ) -> list[tuple[float, int, int]]:
    """Slip events (time [s], kind, k) of an offline result, by the rule ``OnlineModel`` applies.

    Rows of ``result.stuck`` are the states after each step. A stroke ends at a row where every
    loaded end sticks after one slipped in the stroke; rows are judged where ``check_times``
    (the stage samples' times, s since the start) fall (the last row at or before each), every row
    when None.
    """
    chain = result.chain
    loaded = np.asarray(chain.normal_force > 0.0)
    time = np.asarray(result.time)
    stuck = np.asarray(result.stuck)
    check = np.ones(time.shape, dtype=np.bool_)
    if check_times is not None:
        rows = np.searchsorted(time, np.asarray(check_times, dtype=np.float64) + 1e-12, side="right") - 1
        check = np.zeros(time.shape, dtype=np.bool_)
        check[rows[rows >= 0]] = True
    centre = chain.centre
    events: list[tuple[float, int, int]] = []
    reported = np.zeros(chain.n, dtype=np.bool_)
    slipped = gross = False
    for r in range(1, time.size):
        new = loaded & ~stuck[r] & ~reported
        if new.any():
            reported |= new
            slipped = True
            for i in np.flatnonzero(new):
                events.append((float(time[r]), KIND_END_FIRST_SLIP, int(chain.index[i])))
                if i == centre:
                    events.append((float(time[r]), KIND_CENTRE_SLIP, 0))
        if not gross and bool(np.all(reported[loaded])):
            gross = True
            events.append((float(time[r]), KIND_GROSS_SLIP, 0))
        if slipped and check[r] and bool(np.all(stuck[r][loaded])):
            reported[:] = False
            slipped = gross = False
    return sorted(events, key=lambda e: (e[0], e[1]))

