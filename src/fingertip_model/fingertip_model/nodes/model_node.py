"""``model_node``: the cantilever-chain model run in step with the stage (core: fingertip_model.online).

Wiring only: stage samples go to ``OnlineModel.feed`` (the model advances on their stamps, never on
a wall timer), load-cell samples to ``MuTracker`` when ``mu:=auto``, and the model's state to the
output topics, each computed only while someone subscribes. The README's "model_node" section is
the user's documentation.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.serialization import deserialize_message
from rclpy.timer import Timer
from std_srvs.srv import Trigger

from fingertip_model import topics
from fingertip_model.node_cdr import ChainCdr, ContactCdr, WrenchCdr, read_point_stamped, read_wrench_stamped
from fingertip_model.online import MU_TOLERANCE, FeedOutcome, OnlineConfig, OnlineModel, SlipEventRecord
from fingertip_model.online_mu import MuTracker
from fingertip_model.ros import qos
from fingertip_model.ros.entry import StartupError, run_node
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec
from fingertip_model.ros.polling import Polled, spin_inputs, take_waiting
from fingertip_model.scene import Scene, SceneError, load_scene
from fingertip_msgs.msg import ChainState, ContactSummary, SlipEvent

NODE_NAME = "model_node"
# Stage and load cell: best effort as sensor-data consumers subscribe (REP 2003), with a history
# deep enough for a second of a 1 kHz stream, so that a node held up takes its backlog instead of
# losing it.
INPUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
# Geometry and the scripted motion are the fingertip's and the experiment's: fixed for a run.
_SCENE_FIXED = ("radius", "depth", "dr", "dr0", "l0", "inertia", "velocity", "duration",
                "base_motion_times", "base_motion_positions")
_SCENE_TUNABLE = ("youngs_modulus", "density", "damping_ratio", "mu_s", "mu_k")
_SCENE_KEYS = _SCENE_FIXED + _SCENE_TUNABLE
_SUBSCRIBER_REFRESH_S = 0.2
# Input samples taken per topic and wake at most.
_DRAIN_MAX = 1000
# Output messages held back in a batch at most (a wake's worth at 1 kHz): a backlog taken in one
# wake still goes out spread over its processing, not as one burst into the writers' histories.
_OUTBOX_MAX = 16
_STICK, _SLIP = ChainState.STATE_STICK, ChainState.STATE_SLIP


def _mu_choice(value: Any) -> str | None:
    """What the mu parameter allows, when ``value`` breaks it."""
    if value in ("auto", "scene"):
        return None
    try:
        mu = float(value)
    except ValueError:
        return "auto, scene or a number 0..10"
    return None if math.isfinite(mu) and 0.0 <= mu <= 10.0 else "auto, scene or a number 0..10"


class _MuSpec(ParameterSpec):
    """mu takes a word or a number: a number given on the command line (``mu:=0.12``) arrives as a
    double and is kept as its text, so that the parameter has one type."""

    def coerce(self, value: Any) -> Any:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return repr(float(value))
        return value


def _specs(scene: Scene) -> list[ParameterSpec]:
    inf = math.inf
    return [
        ParameterSpec("scene", "paper", "Scene [-]: a shipped name (paper) or a YAML file path, the format "
                      "fingertip-sim reads; its values are the defaults of the scene parameters",
                      check=lambda v: None if v else "a scene name or path"),
        ParameterSpec("radius", scene.radius, "Fingertip radius r [m]", low=1e-4, high=1.0),
        ParameterSpec("depth", scene.depth, "Pressing depth d_n of the scripted motion [m]; a stage "
                      "sample's depth overrides it", low=1e-9, high=1.0),
        ParameterSpec("dr", scene.dr, "Cantilever cross-section radius dr [m]", low=1e-7, high=0.1),
        ParameterSpec("dr0", scene.dr0, "Link-spring cross-section radius dr0 [m] (0: no links)",
                      low=0.0, high=0.1),
        ParameterSpec("l0", scene.l0, "Cantilever spacing l0 [m]", low=1e-7, high=0.1),
        ParameterSpec("inertia", scene.inertia, "Second moment of area [-]: paper (pi dr^4) or circular "
                      "(pi dr^4 / 4)", choices=("paper", "circular")),
        ParameterSpec("velocity", scene.velocity, "Drag velocity v of the scripted ramp s = v t [m/s]",
                      low=-1.0, high=1.0),
        ParameterSpec("duration", scene.duration, "Length of the scripted motion [s]", low=1e-3, high=1e6),
        ParameterSpec("base_motion_times", list(scene.trajectory_times), "Scripted recorded motion: "
                      "times from 0 [s], strictly increasing (empty: the ramp)",
                      value_type=Parameter.Type.DOUBLE_ARRAY),
        ParameterSpec("base_motion_positions", list(scene.trajectory_positions), "Scripted recorded "
                      "motion: base positions s at those times [m]", value_type=Parameter.Type.DOUBLE_ARRAY),
        ParameterSpec("youngs_modulus", scene.youngs_modulus, "Young's modulus E [Pa]", False,
                      low=1.0, high=1e12),
        ParameterSpec("density", scene.density, "Density rho [kg/m^3]", False, low=1.0, high=1e5),
        ParameterSpec("damping_ratio", scene.damping_ratio, "Viscous damping ratio zeta [-]", False,
                      low=0.0, high=10.0),
        ParameterSpec("mu_s", scene.mu_s, "Static friction coefficient [-], used with mu:=scene", False,
                      low=0.0, high=10.0),
        ParameterSpec("mu_k", scene.mu_k, "Kinetic friction coefficient [-], used with mu:=scene", False,
                      low=0.0, high=10.0),
        _MuSpec("mu", "auto", "Friction coefficient [-]: auto (estimated online from the load cell and "
                "the stage), scene (mu_s, mu_k) or a number (mu_s = mu_k)", False, check=_mu_choice),
        ParameterSpec("dt", 1e-3, "Fixed step of the model [s], a whole number of ns", low=1e-6, high=0.1),
        ParameterSpec("theta", 1.0, "Moreau-Jean theta [-] (1: L-stable)", low=0.5, high=1.0),
        ParameterSpec("motion", "auto", "Base motion [-]: stage (the stage topic), scene (the scene's "
                      "scripted motion on the node's clock) or auto (scripted until a stage publisher "
                      "appears)",
                      choices=("auto", "stage", "scene")),
        ParameterSpec("script_rate", 100.0, "Rate of the scripted motion's samples [Hz]",
                      low=1.0, high=10000.0),
        ParameterSpec("chain_state_rate", 10.0, "Rate of chain_state in model time [Hz] (0: off)", False,
                      low=0.0, high=10000.0),
        ParameterSpec("prediction_rate", 20.0, "Refresh rate of time_to_gross_slip in model time [Hz] "
                      "(0: off, NaN)", False, low=0.0, high=10000.0),
        ParameterSpec("prediction_dt", 5e-3, "Step of the look-ahead copy of the chain [s]",
                      low=1e-5, high=1.0),
        ParameterSpec("prediction_horizon", 2.0, "How far the look-ahead runs [s]", low=1e-3, high=1000.0),
        ParameterSpec("max_gap", 0.1, "Longest stage gap stepped at dt [s]; longer ones are bridged",
                      low=1e-3, high=3600.0),
        ParameterSpec("max_speed", 0.5, "Fastest possible stage motion along the drag [m/s]",
                      low=1e-9, high=1000.0),
        ParameterSpec("max_depth_speed", 0.5, "Fastest possible change of the pressing depth [m/s]",
                      low=1e-9, high=1000.0),
        ParameterSpec("depth_tolerance", 1e-6, "Depth change that re-derives the contact [m]",
                      low=0.0, high=0.01),
        ParameterSpec("resync_after", 10, "Stage jumps in a row after which the run restarts there [1]",
                      low=1, high=inf),
        ParameterSpec("max_lag", 0.1, "Lag behind the clock that counts as not keeping up [s]", False,
                      low=1e-4, high=3600.0),
        ParameterSpec("diagnostics_period", 1.0, "Period of /diagnostics reports (wall clock) [s]",
                      low=0.05, high=60.0),
        ParameterSpec("input_period", 0.01, "Stage and load-cell samples are taken from their queues this "
                      "often, all waiting ones at once (wall clock) [s]; 0: each as it arrives",
                      low=0.0, high=1.0),
    ]


class ModelNode(Node):
    """The model node; see the module docstring and the package README."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        overrides: dict[str, Parameter[Any]] = getattr(self, "_parameter_overrides", {})
        source = overrides["scene"].value if "scene" in overrides else "paper"
        try:
            base = load_scene(str(source))
        except SceneError as error:
            raise StartupError(f"parameter scene={source!r} refused: {error}") from error
        self._ready = False
        self._candidate: Scene | None = None
        # The inputs are taken on the node's own loop while the executor serves parameters, the
        # service and the timers in another thread (spin); this keeps them apart.
        self._lock = threading.RLock()
        # Registered before the ParameterSet's own check, which rclpy then calls first (it puts
        # each new callback in front): a value of the wrong type or range is refused there
        # before the scene as a whole is checked here.
        self.add_on_set_parameters_callback(self._check_scene)
        self.params = ParameterSet(self, _specs(base))
        p = self.params
        try:
            self._scene = self._scene_from({k: p[k] for k in _SCENE_KEYS}, base)
            config = OnlineConfig(
                dt=p["dt"], theta=p["theta"], max_gap=p["max_gap"], max_speed=p["max_speed"],
                max_depth_speed=p["max_depth_speed"], depth_tolerance=p["depth_tolerance"],
                resync_after=p["resync_after"], prediction_dt=p["prediction_dt"],
                prediction_horizon=p["prediction_horizon"])
        except (SceneError, ValueError) as error:
            raise StartupError(f"parameters refused: {error}") from error
        self.model = OnlineModel(self._scene, config)
        self.tracker = MuTracker()
        self._motion = self._scene.base_motion()
        self.params.on_change = self._on_parameter

        # Reliable as the drivers publish; each publisher's QoS can be overridden the standard way
        # (-p qos_overrides./fingertip/model/contact.publisher.reliability:=best_effort): a reliable
        # publish to another process cost ~130 us here against ~25 us best effort.
        out, overridable = qos.SENSOR_PUBLISHER, QoSOverridingOptions.with_default_policies()
        self._pub_contact = self.create_publisher(ContactSummary, topics.CONTACT, out,
                                                  qos_overriding_options=overridable)
        self._pub_chain = self.create_publisher(ChainState, topics.CHAIN_STATE, out,
                                                qos_overriding_options=overridable)
        self._pub_micro = self.create_publisher(WrenchStamped, topics.MODEL_MICRO_SENSOR, out,
                                                qos_overriding_options=overridable)
        self._pub_load = self.create_publisher(WrenchStamped, topics.MODEL_LOAD_CELL, out,
                                               qos_overriding_options=overridable)
        self._pub_events = self.create_publisher(SlipEvent, topics.MODEL_SLIP_EVENTS, qos.EVENTS)
        self._pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._wanted = {"contact": True, "chain": True, "micro": True, "load": True}
        self._wanted_at = -math.inf
        # What the samples of one wake read, looked up once per wake (_begin_samples).
        self._mu_auto = False
        self._want_contact = self._want_wrench = True
        self._prediction_rate = self._chain_rate = 0.0
        self._polled = Polled() if p["input_period"] > 0.0 else None
        self._stage_sub = None
        if p["motion"] != "scene":
            self._stage_sub = self.create_subscription(PointStamped, topics.STAGE, self._on_stage, INPUT_QOS,
                                                       callback_group=self._polled)
        self._load_sub: Any = None
        self._apply_mu()
        self.create_service(Trigger, "~/reset", self._on_reset)

        # The scripted motion runs on the node's clock (simulated time with use_sim_time).
        self._script_start: int | None = None
        self._script_last = 0
        self._script_done = False
        self._stage_seen = False
        self._script_timer = None
        if p["motion"] != "stage":
            self._script_timer = self.create_timer(1.0 / p["script_rate"], self._on_script)

        self._chain_key = -1
        self._prediction_key = -1
        # Per-sample messages go out serialised (node_cdr): a typed publish converts them field
        # by field, the largest cost per sample; the publisher's handle takes the bytes as they are.
        self._contact_cdr = ContactCdr("model")
        # A wake's output bytes are published together after its samples are processed: the
        # model's Python and the DDS's sends each run faster in a run of their own (the paper
        # scene's node went from 19-24 % to 14-16 % of a core with it; the package README).
        self._outbox: list[tuple[Any, bytes]] = []
        self._batching = False
        self._chain_cdr = ChainCdr("model")
        self._micro_cdr = WrenchCdr("micro_sensor")
        self._load_cdr = WrenchCdr("load_cell")
        self._reset_counters()
        self._report_prev = self._snapshot()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(p["diagnostics_period"], self._report, clock=steady)
        self._input_timer: Timer | None = None
        if self._polled is not None:
            self._input_timer = self.create_timer(p["input_period"], self._take_inputs, clock=steady)
        self._ready = True
        sc = self._scene
        self.get_logger().info(
            f"scene {sc.name}: r {sc.radius:g} m, l0 {sc.l0:g} m, dt {config.dt:g} s, mu {p['mu']}, motion "
            f"{p['motion']}; advancing on the stamps of {self.resolve_topic_name(topics.STAGE)}")

    # -- parameters ---------------------------------------------------------------------------
    @staticmethod
    def _scene_from(values: dict[str, Any], base: Scene) -> Scene:
        changes = {k: v for k, v in values.items() if not k.startswith("base_motion_")}
        times = tuple(float(t) for t in values["base_motion_times"])
        positions = tuple(float(x) for x in values["base_motion_positions"])
        return base.replace(**changes, trajectory_times=times, trajectory_positions=positions)

    def _check_scene(self, parameters: list[Parameter[Any]]) -> SetParametersResult:
        """A run-time change of scene values: the scene as a whole must stay valid."""
        with self._lock:
            return self._check_scene_locked(parameters)

    def _check_scene_locked(self, parameters: list[Parameter[Any]]) -> SetParametersResult:
        if not self._ready:
            return SetParametersResult(successful=True)
        changes = {q.name: q.value for q in parameters if q.name in _SCENE_KEYS}
        if not changes:
            return SetParametersResult(successful=True)
        values = {k: self.params[k] for k in _SCENE_KEYS} | changes
        try:
            self._candidate = self._scene_from(values, self._scene)
        except SceneError as error:
            self._candidate = None
            name = next(iter(changes))
            return SetParametersResult(successful=False, reason=(
                f"parameter {name}={changes[name]!r} refused: {error}; the scene is kept as it was"))
        return SetParametersResult(successful=True)

    def _on_parameter(self, name: str, value: Any) -> None:
        with self._lock:
            self._apply_parameter(name, value)

    def _apply_parameter(self, name: str, value: Any) -> None:
        if name in _SCENE_KEYS and self._candidate is not None:
            self._scene, self._candidate = self._candidate, None
            self.model.set_scene(self._scene)
            self._apply_mu()
            self.get_logger().info(
                f"scene changed ({name}={value!r}): contact re-derived, state carried over")
        elif name == "mu":
            self._apply_mu(changed=True)

    def _apply_mu(self, *, changed: bool = False) -> None:
        mode = self.params["mu"]
        auto = mode == "auto"
        if auto and self._load_sub is None:
            self.tracker.reset()
            self._load_sub = self.create_subscription(
                WrenchStamped, topics.LOAD_CELL, self._on_load, INPUT_QOS, callback_group=self._polled)
        elif not auto and self._load_sub is not None:
            self.destroy_subscription(self._load_sub)
            self._load_sub = None
        if auto:
            if changed:
                self.model.set_mu(None)
            self._apply_estimate()
        elif mode == "scene":
            self.model.set_mu((self._scene.mu_s, self._scene.mu_k))
        else:
            self.model.set_mu((float(mode), float(mode)))

    def _apply_estimate(self) -> None:
        mu = self.tracker.mu
        if mu is not None and self.model.propose_mu((mu, mu), tolerance=MU_TOLERANCE):
            self.get_logger().info(f"mu estimate {mu:.5g} applied: the run so far replayed with it")

    # -- inputs --------------------------------------------------------------------------------
    def _on_load(self, msg: WrenchStamped) -> None:
        stamp = msg.header.stamp
        self.tracker.add_load(stamp.sec + stamp.nanosec * 1e-9, msg.wrench.force.x, msg.wrench.force.z)

    def _on_stage(self, msg: PointStamped) -> None:
        """A stage sample as the executor delivers it (input_period 0)."""
        with self._lock:
            t0 = time.perf_counter()
            self._begin_samples()
            self._stage_msg(msg)
            self._busy_s += time.perf_counter() - t0

    def _stage_msg(self, msg: PointStamped) -> None:
        stamp = msg.header.stamp
        self._stage_sample(stamp.sec * 1_000_000_000 + stamp.nanosec, msg.point.x, msg.point.z)

    def spin(self, executor: Executor) -> int:
        """Run the node (``run_node`` calls this): the inputs on this thread's own ``input_period``
        loop, the executor in a second thread for parameters, ``~/reset`` and the timers.

        An rclpy timer spun by the executor builds a wait set in Python on every wake, which cost
        more than the model's own work per wake here (the package README's cost section), so the
        executor only wakes for what is rare.
        """
        timer, self._input_timer = self._input_timer, None
        return spin_inputs(self, executor, timer, self.params["input_period"], self._take_inputs,
                           name=NODE_NAME)

    def _take_inputs(self) -> None:
        """Every waiting load-cell, then stage sample, taken raw (input_period > 0)."""
        with self._lock:
            self._take_waiting()

    def _take_waiting(self) -> None:
        t0 = time.perf_counter()
        self._batching = True
        try:
            self._take_batch()
        finally:
            self._batching = False
            self._flush()
            self._busy_s += time.perf_counter() - t0

    def _flush(self) -> None:
        if not self._outbox:
            return
        outbox, self._outbox = self._outbox, []
        for pub, data in outbox:
            pub.publish(data)

    def _take_batch(self) -> None:
        load, stage = self._load_sub, self._stage_sub
        if load is not None:
            for data in take_waiting(load, _DRAIN_MAX):
                wrench = read_wrench_stamped(data)
                if wrench is None:
                    self._on_load(deserialize_message(data, WrenchStamped))
                else:
                    self.tracker.add_load(wrench[0] * 1e-9, wrench[1][0], wrench[1][2])
        if stage is not None:
            taken = take_waiting(stage, _DRAIN_MAX)
            if taken:
                self._begin_samples()
                sample = self._stage_sample
                for data in taken:
                    point = read_point_stamped(data)
                    if point is None:
                        self._stage_msg(deserialize_message(data, PointStamped))
                    else:
                        sample(point[0], point[1], point[3])

    def _begin_samples(self) -> None:
        """Look up what the samples about to be processed read: the subscribers (refreshed every
        0.2 s) and the rates and mu mode, which change only in callbacks that hold the lock."""
        self._refresh_wanted()
        wanted, p = self._wanted, self.params
        self._mu_auto = p["mu"] == "auto"
        self._want_contact = wanted["contact"]
        self._want_wrench = wanted["micro"] or wanted["load"]
        self._prediction_rate = p["prediction_rate"] if wanted["contact"] else 0.0
        self._chain_rate = p["chain_state_rate"] if wanted["chain"] else 0.0

    def _stage_sample(self, stamp_ns: int, s: float, depth: float) -> None:
        if not self._stage_seen:
            self._stage_seen = True
            if self._script_timer is not None:
                # motion:=auto: the stage takes over from the scripted motion, on its own time axis.
                self.destroy_timer(self._script_timer)
                self._script_timer = None
                if self._script_start is not None:
                    self._restart()
        self._process(stamp_ns, s, depth)

    def _on_script(self) -> None:
        with self._lock:
            self._script_step()

    def _script_step(self) -> None:
        if self._script_timer is None or self._script_done:
            return
        if self.params["motion"] == "auto" and self.count_publishers(topics.STAGE) > 0:
            return  # a stage is there: wait for its samples
        now = self.get_clock().now().nanoseconds
        if now == 0:
            return  # simulated time has not started
        if self._script_start is None or now < self._script_last:
            self._script_start = now
        self._script_last = now
        tau = (now - self._script_start) * 1e-9
        duration = self._scene.duration
        if tau >= duration:
            self._script_done = True
            now, tau = self._script_start + round(duration * 1e9), duration
        t0 = time.perf_counter()
        self._begin_samples()
        self._process(now, float(self._motion.position(tau)), self._scene.depth)
        self._busy_s += time.perf_counter() - t0
        if self._script_done:
            self.get_logger().info(f"scripted motion finished after {duration:g} s; ~/reset plays it again")

    # -- the model and its outputs ------------------------------------------------------------
    def _process(self, stamp_ns: int, s: float, depth: float) -> None:
        """One sample into the model and its outputs into the outbox (after _begin_samples; run at
        every stage sample, so what is the same for a wake's samples is looked up there)."""
        t0 = time.perf_counter()
        model = self.model
        before = model.time
        out = model.feed(stamp_ns, s, depth)
        self._feed_s += time.perf_counter() - t0
        if not out.accepted:
            self.get_logger().warning(
                f"stage sample dropped ({out.reason}): s={s!r} m, depth={depth!r} m at {stamp_ns} ns",
                throttle_duration_sec=5.0)
            return
        if out.what != "advanced":  # start, reset, resync
            self._on_new_run(out)
        else:
            self._advanced += model.time - before
        self._newest_ns = stamp_ns
        if self._mu_auto:
            self.tracker.add_stage(stamp_ns * 1e-9, s)
            self._apply_estimate()
        if out.events:
            self._publish_events(out.events)
        self._publish_outputs()
        if not self._batching or len(self._outbox) >= _OUTBOX_MAX:
            self._flush()

    def _publish_events(self, events: tuple[SlipEventRecord, ...]) -> None:
        for event in events:
            msg = SlipEvent()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(event.stamp_ns, 1_000_000_000)
            msg.header.frame_id = "model"
            msg.kind = event.kind
            msg.cantilever = event.cantilever
            self._pub_events.publish(msg)

    def _on_new_run(self, out: FeedOutcome) -> None:
        self.get_logger().info(f"new run from the stage sample at {self.model.epoch_ns} ns")
        if out.what != "start":
            self.get_logger().warning(
                "stage stamp went back: the chain starts again" if out.what == "reset"
                else "stage jumped repeatedly: the chain starts again at the new position")
            if self.params["mu"] == "auto":
                self.tracker.reset()
                self.model.set_mu(None)
        self._chain_key = self._prediction_key = -1

    def _restart(self) -> None:
        self.model.reset()
        self.tracker.reset()
        if self.params["mu"] == "auto":
            self.model.set_mu(None)
        self._chain_key = self._prediction_key = -1

    def _refresh_wanted(self) -> None:
        now = time.monotonic()
        if now - self._wanted_at > _SUBSCRIBER_REFRESH_S:
            self._wanted_at = now
            self._wanted = {"contact": self._pub_contact.get_subscription_count() > 0,
                            "chain": self._pub_chain.get_subscription_count() > 0,
                            "micro": self._pub_micro.get_subscription_count() > 0,
                            "load": self._pub_load.get_subscription_count() > 0}

    def _publish_outputs(self) -> None:
        model = self.model
        now = model.time
        if self._want_contact:
            rate = self._prediction_rate
            if rate > 0.0:
                key = math.floor(now * rate + 1e-9)
                if key != self._prediction_key:
                    self._prediction_key = key
                    t0 = time.perf_counter()
                    model.predict()
                    self._predict_s += time.perf_counter() - t0
            self._publish_contact()
        rate = self._chain_rate
        if rate > 0.0:
            key = math.floor(now * rate + 1e-9)
            if key != self._chain_key:
                self._chain_key = key
                self._publish_chain()
        if self._want_wrench:
            wanted = self._wanted
            micro, load = model.readings()
            stamp = model.stamp_ns
            nan = math.nan  # axes the 3-axis sensors do not measure
            for want, pub, cdr, reading in ((wanted["micro"], self._pub_micro, self._micro_cdr, micro),
                                            (wanted["load"], self._pub_load, self._load_cdr, load)):
                if want:
                    force = (float(reading.force_x), nan, float(reading.force_z))
                    self._outbox.append((pub, cdr.encode(stamp, force, (nan, float(reading.torque_y), nan))))

    def _publish_contact(self) -> None:
        (stamp, friction, normal, moment, ratio, stuck, slipping, centre_stuck, shear, centre_normal,
         gross, ahead) = self.model.contact()
        self._outbox.append((self._pub_contact, self._contact_cdr.encode(
            stamp, friction, normal, moment, ratio, stuck, slipping, _STICK if centre_stuck else _SLIP,
            shear, centre_normal, gross, ahead)))

    def _publish_chain(self) -> None:
        prof = self.model.profile()
        codes = np.where(prof.stuck, ChainState.STATE_STICK, ChainState.STATE_SLIP)
        self._outbox.append((self._pub_chain, self._chain_cdr.encode(
            prof.stamp_ns, prof.base_position, prof.base_velocity, prof.index, prof.rest_position,
            prof.position, prof.velocity, prof.friction, prof.normal_force, codes, prof.first_slip_time)))

    # -- service -------------------------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            return self._reset_run(response)

    def _reset_run(self, response: Trigger.Response) -> Trigger.Response:
        self.get_logger().info(f"~/reset at model stamp {self.model.stamp_ns} ns")
        self._restart()
        self._script_start = None
        self._script_done = False
        response.success = True
        staged = self._stage_seen or self.params["motion"] == "stage"
        response.message = ("model reset: the next stage sample starts a new run" if staged
                            else "model reset: the scripted motion starts again")
        return response

    # -- diagnostics ---------------------------------------------------------------------------
    def _reset_counters(self) -> None:
        self._feed_s = 0.0
        self._busy_s = 0.0
        self._predict_s = 0.0
        self._advanced = 0.0
        self._newest_ns = 0

    def _snapshot(self) -> dict[str, float]:
        st = self.model.stats
        return {"wall": time.monotonic(), "cpu": time.process_time(), "feed": self._feed_s,
                "busy": self._busy_s, "predict": self._predict_s, "advanced": self._advanced,
                "steps": st.steps, "predictions": st.predictions, "dropped": st.dropped_total,
                "bridged": st.bridged_gaps, "resets": st.resets + st.resyncs}

    def _report(self) -> None:
        with self._lock:
            self._publish_report()

    def _publish_report(self) -> None:
        now, prev = self._snapshot(), self._report_prev
        self._report_prev = now
        d = {k: now[k] - prev[k] for k in now}
        wall = max(d["wall"], 1e-9)
        model, st, p = self.model, self.model.stats, self.params
        est = self.tracker.estimate
        busy = d["busy"] / wall
        lag_stamp = (self._newest_ns - model.stamp_ns) * 1e-9 if model.started else math.nan
        now_ns = self.get_clock().now().nanoseconds
        lag_clock = (now_ns - model.stamp_ns) * 1e-9 if model.started else math.nan
        clock_ok = math.isfinite(lag_clock) and abs(lag_clock) < 86400.0
        contact = model.contact()
        values = {
            "motion": "stage" if self._stage_seen else (
                "scripted" if self._script_timer is not None else "none"),
            "scene": self._scene.name,
            "contact": "yes" if model.chain is not None else "no",
            "cantilevers": str(0 if model.chain is None else model.chain.n),
            "model_time_s": f"{model.time:.6f}",
            "real_time_factor": f"{d['advanced'] / wall:.3f}",
            "cpu_share": f"{d['cpu'] / wall:.3f}",
            "busy_share": f"{busy:.3f}",
            "step_cost_us": f"{d['feed'] / d['steps'] * 1e6:.2f}" if d["steps"] else "n/a",
            "steps_per_s": f"{d['steps'] / wall:.1f}",
            "prediction_cost_ms": (f"{d['predict'] / d['predictions'] * 1e3:.3f}" if d["predictions"]
                                   else "n/a"),
            "predictions_per_s": f"{d['predictions'] / wall:.1f}",
            "time_to_gross_slip_s": f"{contact.time_to_gross_slip:.4f}",
            "lag_behind_newest_stamp_s": f"{lag_stamp:.6f}",
            "lag_behind_clock_s": f"{lag_clock:.6f}" if clock_ok else "n/a (stamps not on this node's clock)",
            "mu_mode": str(p["mu"]),
            "mu": f"{model.mu[1]:.6g}" if model.mu is not None else "unknown",
            "mu_estimate": f"{est.value:.6g}",
            "mu_std": f"{est.std:.3g}",
            "mu_lower_bound": f"{est.lower_bound:.6g}",
            "mu_source": est.source,
            "mu_since_s": f"{est.since:.6f}",
            "load_cell_blocks": str(self.tracker.stats.blocks),
            "accepted": str(st.accepted),
            "dropped": str(st.dropped_total),
            **{f"dropped_{reason}": str(count) for reason, count in st.dropped.items()},
            "resets": str(st.resets),
            "resyncs": str(st.resyncs),
            "bridged_gaps": str(st.bridged_gaps),
            "bridged_time_s": f"{st.bridged_time:.6f}",
            "longest_gap_s": f"{st.longest_gap:.6f}",
            "depth_changes": str(st.depth_changes),
            "lift_offs": str(st.lift_offs),
            "strokes": str(st.strokes),
            "mu_replays": str(st.replays),
            "mu_replayed_steps": str(st.replayed_steps),
        }
        problems = []
        if busy > 0.9 or (clock_ok and lag_clock > p["max_lag"]):
            problems.append(f"cannot keep up: busy {busy:.0%} of the time"
                            + (f", {lag_clock:.3f} s behind the clock" if clock_ok else ""))
        if d["dropped"]:
            problems.append(f"{int(d['dropped'])} stage samples dropped")
        if d["bridged"]:
            problems.append(f"{int(d['bridged'])} stage gaps bridged")
        if d["resets"]:
            problems.append(f"{int(d['resets'])} restarts (stamps went back or the stage jumped)")
        status = DiagnosticStatus()
        status.name = f"{self.get_fully_qualified_name()}: cantilever-chain model"
        status.hardware_id = "model"
        status.level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        status.message = "; ".join(problems) if problems else (
            "running" if model.started else "waiting for stage samples")
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._pub_diag.publish(msg)


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(ModelNode, args, name=NODE_NAME))


if __name__ == "__main__":
    main()
