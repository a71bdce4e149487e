"""Which nodes a session needs, with their parameters, and why each other node is left out.

``plan_session(run, out_dir)`` turns a checked run file into a ``SessionPlan``: the nodes to
start (package, executable, node name, ``-p`` parameters, the topics each subscribes to) and,
for every node of the suite it does not start, the reason. The rules:

* a bag session replays the bag (only the topics someone in the session consumes) and starts
  no driver and no emulator: the recorded streams stand in for them;
* the emulated rig starts one ``sensor_emulator`` per sensor on a pty in the session folder,
  the driver of each on that pty, and ``stage_emulator`` for the stage the sensors are dragged
  by; the emulators start silent and the stage paused, so that the runner starts all three at
  once and the sensors' counters and the stage share one time origin;
* live hardware starts the driver of each sensor on its port; the stage is the user's;
* model only (``source.kind none``) starts the model node alone on the scene's scripted drag;
* the detector subscribes only to the sensors the session has (``use_micro_sensor:=false``
  without the micro sensor), and says which kinds it then cannot raise;
* the model node, the recorder and the live view start only where the run file asks for them:
  no node runs where nothing consumes it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from fingertip_model.scene import Scene, SceneError, load_scene

from fingertip_model import topics
from fingertip_sensors.detection.core import DetectorConfig, SlipDetector
from fingertip_sensors.detection.fingertip import FINGERTIP_KEYS, Fingertip
from fingertip_sensors.session.runfile import RunFile, RunFileError

__all__ = [
    "LIVE_VIEW_TOPICS",
    "NodeLaunch",
    "NodeSkip",
    "SessionPlan",
    "fingertip_of",
    "plan_session",
]

Role = Literal["source", "emulator", "stage", "driver", "model", "detector", "record", "live_view"]

# What the live view forwards by default: the forces, the stage, the model and the warnings.
LIVE_VIEW_TOPICS = (
    topics.MICRO_SENSOR,
    topics.LOAD_CELL,
    topics.STAGE,
    topics.CONTACT,
    topics.MODEL_MICRO_SENSOR,
    topics.MODEL_LOAD_CELL,
    topics.MODEL_SLIP_EVENTS,
    topics.SLIP_WARNING,
    topics.SLIP_STATE,
    topics.GROUND_TRUTH,
)
_MODEL_OUTPUTS = (topics.CONTACT, topics.MODEL_MICRO_SENSOR, topics.MODEL_LOAD_CELL, topics.MODEL_SLIP_EVENTS)
_SENSOR_TOPIC = {"micro_sensor": topics.MICRO_SENSOR, "load_cell": topics.LOAD_CELL}
_DRIVER = {"micro_sensor": "micro_sensor_driver", "load_cell": "pd3_driver"}
_EMULATED = {"micro_sensor": "micro_sensor", "load_cell": "pd3"}
# bags/README.md: micro sensor shear noise 50 uN, load cell 2 mN; in counts of the shipped
# calibrations (7.45e-8 N and 3.81e-4 N per count on force.x).
_EMULATOR_NOISE_COUNTS = {"micro_sensor": 670.0, "load_cell": 5.0}


@dataclass(frozen=True)
class NodeLaunch:
    """One node to start: ``ros2 run <package> <executable> --ros-args <arguments()>``."""

    name: str  # the node's name in the graph (unique in a session)
    package: str
    executable: str
    role: Role
    why: str
    parameters: tuple[tuple[str, str], ...] = ()
    inputs: tuple[str, ...] = ()  # absolute topics it subscribes to

    def arguments(self) -> list[str]:
        out = ["--ros-args", "-r", f"__node:={self.name}"]
        for name, value in self.parameters:
            out += ["-p", f"{name}:={value}"]
        return out

    def parameter(self, name: str) -> str | None:
        return next((v for k, v in self.parameters if k == name), None)


@dataclass(frozen=True)
class NodeSkip:
    """A node of the suite this session does not start, and why."""

    executable: str
    reason: str


@dataclass(frozen=True)
class SessionPlan:
    run: RunFile
    out_dir: Path
    scene: Scene
    nodes: tuple[NodeLaunch, ...]
    skipped: tuple[NodeSkip, ...]
    fingertip: Fingertip | None  # written to fingertip_file for the detector (None: no detector)
    fingertip_file: Path | None
    can_raise: tuple[str, ...] = ()
    cannot_raise: tuple[str, ...] = ()
    synchronised_start: bool = False  # the emulated rig: un-silence the emulators, run the stage
    end: Literal["source", "duration", "signal"] = "signal"
    duration: float = 0.0  # [s] from the start, where end is "duration"
    notes: tuple[str, ...] = field(default=())

    def node(self, name: str) -> NodeLaunch | None:
        return next((n for n in self.nodes if n.name == name), None)

    @property
    def started(self) -> tuple[str, ...]:
        return tuple(n.name for n in self.nodes)


def fingertip_of(scene: Scene) -> Fingertip:
    """The believed fingertip a scene gives the detector: its geometry and material, never mu."""
    return Fingertip(
        scene.name, scene.radius, scene.dr, scene.dr0, scene.l0, scene.youngs_modulus, scene.density
    )


def fingertip_yaml(tip: Fingertip) -> str:
    """The fingertip file (seven keys, SI numbers) the detector reads."""
    lines = [f"# The believed fingertip, from scene {tip.name!r} (geometry and material; never mu)"]
    lines += [
        f"{key}: {getattr(tip, key)!r}" if key != "name" else f"name: {tip.name!r}" for key in FINGERTIP_KEYS
    ]
    return "\n".join(lines) + "\n"


def _abs(path: Path, cwd: Path) -> Path:
    return path if path.is_absolute() else cwd / path


def _float(value: float) -> str:
    text = repr(float(value))
    return text if ("." in text or "e" in text or "n" in text) else text + ".0"


def _list(items: Sequence[str]) -> str:
    return "[" + ",".join(items) + "]"


def _bool(value: bool) -> str:
    return "true" if value else "false"


def plan_session(run: RunFile, out_dir: Path, *, cwd: Path | None = None) -> SessionPlan:
    """The nodes ``run`` needs; ``out_dir`` is the session folder (logs, ptys, fingertip file)."""
    cwd = cwd or Path.cwd()
    try:
        scene = load_scene(run.fingertip)
    except SceneError as error:
        raise RunFileError(
            f"key 'fingertip' = {run.fingertip!r}: not a usable model scene ({error})"
        ) from error
    scene_arg = run.fingertip if not Path(run.fingertip).suffix else str(_abs(Path(run.fingertip), cwd))
    src = run.source
    sensors = run.sensors
    nodes: list[NodeLaunch] = []
    skipped: list[NodeSkip] = []
    notes: list[str] = []
    stage = topics.absolute(topics.STAGE)
    sensor_topics = [topics.absolute(_SENSOR_TOPIC[s]) for s in sensors]

    # --- the data source ------------------------------------------------------------------------
    if src.kind == "bag":
        why = f"source.kind bag: {src.bag} replays the recorded streams instead"
        skipped += [NodeSkip(_DRIVER[s], why) for s in ("micro_sensor", "load_cell")]
        skipped.append(NodeSkip("sensor_emulator", why))
        skipped.append(NodeSkip("stage_emulator", "the bag holds the stage"))
    elif src.kind == "emulator":
        skipped.append(NodeSkip("bag_replay", "source.kind emulator: the emulated rig is the source"))
        for sensor in sensors:
            link = out_dir / f"{sensor}.pty"
            nodes.append(
                NodeLaunch(
                    f"{sensor}_emulator",
                    "fingertip_sensors",
                    "sensor_emulator",
                    "emulator",
                    f"the emulated {sensor}: its byte protocol on a pty, values from scene {scene.name!r}",
                    (
                        ("sensor", _EMULATED[sensor]),
                        ("link", "pty"),
                        ("link_path", str(link)),
                        ("source", "model"),
                        ("model_scene", scene_arg),
                        # Noise as the bundled bags' sensor models have it: without, a plateau
                        # repeats one reading (the detector takes it for a saturated axis), and
                        # with the A/D's own 2 counts the plateau test fires at small wiggles.
                        ("noise_counts", _float(_EMULATOR_NOISE_COUNTS[sensor])),
                        ("seed", str(1 + len(nodes))),
                        ("silent", "true"),
                    ),
                )
            )
            nodes.append(
                NodeLaunch(
                    _DRIVER[sensor],
                    "fingertip_sensors",
                    _DRIVER[sensor],
                    "driver",
                    f"reads the emulated {sensor} on {link}",
                    # The emulator stays silent until the synchronised start: keep the link open meanwhile.
                    (
                        ("port", str(link)),
                        ("silence_timeout", "60.0"),
                        ("reconnect_backoff_max", "0.2"),
                        ("diagnostics_period", "0.2"),
                    ),
                )
            )
        for sensor in ("micro_sensor", "load_cell"):
            if sensor not in sensors:
                skipped.append(NodeSkip(_DRIVER[sensor], f"sensors = {list(sensors)} leaves out {sensor}"))
        nodes.append(
            NodeLaunch(
                "stage_emulator",
                "fingertip_sensors",
                "stage_emulator",
                "stage",
                f"the emulated stage: scene {scene.name!r}'s drag, started with the emulated sensors",
                (("scene", scene_arg), ("running", "false")),
            )
        )
    elif src.kind == "hardware":
        skipped.append(NodeSkip("bag_replay", "source.kind hardware: the sensors are live"))
        skipped.append(NodeSkip("sensor_emulator", "source.kind hardware: the sensors are real"))
        skipped.append(
            NodeSkip(
                "stage_emulator",
                "source.kind hardware: the stage is yours (its driver publishes fingertip/stage/position)",
            )
        )
        for sensor in ("micro_sensor", "load_cell"):
            if sensor not in sensors:
                skipped.append(NodeSkip(_DRIVER[sensor], f"sensors = {list(sensors)} leaves out {sensor}"))
                continue
            hw = src.hardware[sensor]
            params = [("port", hw.port), ("codec", hw.codec), ("baud_rate", str(hw.baud_rate))]
            if hw.calibration:
                params.append(("calibration_file", str(_abs(Path(hw.calibration), cwd))))
            nodes.append(
                NodeLaunch(
                    _DRIVER[sensor],
                    "fingertip_sensors",
                    _DRIVER[sensor],
                    "driver",
                    f"the {sensor} on {hw.port}",
                    tuple(params),
                )
            )
        notes.append("the stage is not started here: your stage driver publishes fingertip/stage/position")
    else:
        why = "source.kind none: the model alone, on the scene's scripted drag"
        skipped += [
            NodeSkip(e, why)
            for e in ("bag_replay", "micro_sensor_driver", "pd3_driver", "sensor_emulator", "stage_emulator")
        ]

    # --- the consumers ------------------------------------------------------------------------
    tip: Fingertip | None = None
    tip_file: Path | None = None
    can: tuple[str, ...] = ()
    cannot: tuple[str, ...] = ()
    if run.detector is not None:
        det = run.detector
        if det.fingertip is not None:
            tip_file = _abs(det.fingertip, cwd)
        else:
            tip, tip_file = fingertip_of(scene), out_dir / "fingertip.yaml"
        use_micro, use_load = "micro_sensor" in sensors, "load_cell" in sensors
        params = [
            ("fingertip", str(tip_file)),
            ("use_micro_sensor", _bool(use_micro)),
            ("use_load_cell", _bool(use_load)),
        ]
        if det.threshold is not None:
            params.append(("threshold", _float(det.threshold)))
        if det.cues is not None:
            params.append(("cues", _list(det.cues)))
        config = DetectorConfig(cues=det.cues) if det.cues is not None else None
        can_l, cannot_l = SlipDetector(tip or fingertip_of(scene), config).capabilities(
            micro=use_micro, load=use_load
        )
        can, cannot = tuple(can_l), tuple(cannot_l)
        # What the missing sensor takes away, kind by kind, against the detector on both sensors.
        full, _ = SlipDetector(tip or fingertip_of(scene), config).capabilities(micro=True, load=True)
        now = {entry.split(" ")[0]: entry for entry in can}
        missing = [s for s in ("micro_sensor", "load_cell") if s not in sensors]
        for entry in full:
            kind = entry.split(" ")[0]
            if now.get(kind) != entry:
                rest = now.get(kind, "nothing")
                cannot += (f"without {' and '.join(missing)}: {kind} only as {rest} (both sensors: {entry})",)
        nodes.append(
            NodeLaunch(
                "slip_detector",
                "fingertip_sensors",
                "slip_detector",
                "detector",
                f"outputs.detector: warns of slip from {', '.join(sensors)}",
                tuple(params),
                (stage, *sensor_topics),
            )
        )
    else:
        skipped.append(NodeSkip("slip_detector", "outputs.detector is off"))

    if run.model is not None:
        m = run.model
        params = [("scene", scene_arg), ("motion", run.motion), ("mu", m.mu)]
        if m.dt is not None:
            params.append(("dt", _float(m.dt)))
        inputs: list[str] = []
        if run.motion == "stage":
            inputs.append(stage)
            if m.mu == "auto":
                inputs.append(topics.absolute(topics.LOAD_CELL))
        follows = "the stage" if run.motion == "stage" else "the scene's scripted drag"
        nodes.append(
            NodeLaunch(
                "model_node",
                "fingertip_model",
                "model_node",
                "model",
                f"outputs.model: the chain model following {follows}, mu {m.mu}",
                tuple(params),
                tuple(inputs),
            )
        )
    else:
        skipped.append(NodeSkip("model_node", "outputs.model is off: nothing in this session consumes it"))

    produced = _produced(run)
    if run.record is not None:
        rec_topics = [topics.absolute(t) for t in (run.record.topics or produced)]
        path = _abs(run.record.path, cwd) if run.record.path is not None else out_dir / "record"
        nodes.append(
            NodeLaunch(
                "bag_record",
                "fingertip_sensors",
                "bag_record",
                "record",
                f"outputs.record: writes {path}",
                (("output", str(path)), ("topics", _list(rec_topics))),
                tuple(rec_topics),
            )
        )
    else:
        skipped.append(NodeSkip("bag_record", "outputs.record is off"))

    if run.live_view is not None:
        lv = run.live_view
        view = [topics.absolute(t) for t in (lv.topics or LIVE_VIEW_TOPICS)]
        nodes.append(
            NodeLaunch(
                "live_view",
                "fingertip_sensors",
                "live_view",
                "live_view",
                f"outputs.live_view: Foxglove WebSocket server on ws://{lv.host}:{lv.port}",
                (("host", lv.host), ("port", str(lv.port)), ("topics", _list(view))),
                tuple(view),
            )
        )
    else:
        skipped.append(NodeSkip("live_view", "outputs.live_view is off"))

    # --- the replay, last: it plays what the session's consumers read -----------------------------
    end: Literal["source", "duration", "signal"] = "signal"
    duration = run.duration
    if src.kind == "bag":
        assert src.bag is not None
        consumed = {t for n in nodes for t in n.inputs}
        # Only what someone in the session reads (the runner reads the bag's truth from the file).
        truth = topics.absolute(topics.GROUND_TRUTH)
        wanted = [t for t in (stage, *sensor_topics, truth) if t in consumed]
        params_r = (
            ("bag", str(_abs(src.bag, cwd))),
            ("rate", _float(src.rate)),
            ("topics", _list(wanted)),
            ("wait_for_subscribers", "30.0"),
            # The runner resumes it once every consumer spins (a slow starter misses nothing).
            ("start_paused", "true"),
        )
        nodes.append(
            NodeLaunch(
                "bag_replay",
                "fingertip_sensors",
                "bag_replay",
                "source",
                f"source.kind bag: plays {src.bag} at {src.rate:g}x",
                params_r,
            )
        )
        end = "duration" if duration > 0 else "source"
    elif duration > 0:
        end = "duration"
    elif src.kind == "none":
        # The scene's drag, and half a second for its last outputs to arrive.
        end, duration = "duration", scene.duration + 0.5
    return SessionPlan(
        run,
        out_dir,
        scene,
        tuple(nodes),
        tuple(skipped),
        tip,
        tip_file,
        can,
        cannot,
        synchronised_start=src.kind == "emulator",
        end=end,
        duration=duration,
        notes=tuple(notes),
    )


def _produced(run: RunFile) -> list[str]:
    """The topics a session's own nodes publish (what a recording keeps by default)."""
    out: list[str] = []
    if run.source.kind in ("emulator", "hardware"):
        out += [_SENSOR_TOPIC[s] for s in run.sensors]
        out.append(topics.STAGE)
    if run.model is not None:
        out += list(_MODEL_OUTPUTS)
    if run.detector is not None:
        out += [topics.SLIP_WARNING, topics.SLIP_STATE]
    return out
