"""What a session needs from this machine, checked before any of its nodes starts.

``check_plan(plan)`` returns the refusals (empty: the session can start), each naming the run
file's key, its value and what is wrong: a bag that is missing or lacks a stream the session
reads, a serial port that does not exist, a calibration or fingertip file that is missing, a
WebSocket port another program holds, a node that is not installed here, a recording folder
that exists already.
"""

from __future__ import annotations

import errno
import os
import socket
import stat
from collections.abc import Sequence
from pathlib import Path

from fingertip_model import topics
from fingertip_sensors.bags.reader import BagError, open_bag
from fingertip_sensors.detection.fingertip import FingertipError, load_fingertip
from fingertip_sensors.session.plan import SessionPlan

__all__ = ["check_plan", "find_executable", "port_free"]


def find_executable(package: str, executable: str, prefixes: Sequence[str] | None = None) -> Path | None:
    """``<prefix>/lib/<package>/<executable>`` of the first prefix whose ament index has ``package``
    (what ``ros2 run`` executes); None when it is not installed."""
    if prefixes is None:
        prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes:
        if (Path(prefix) / "share/ament_index/resource_index/packages" / package).is_file():
            exe = Path(prefix) / "lib" / package / executable
            if exe.is_file() and os.access(exe, os.X_OK):
                return exe
    return None


def port_free(host: str, port: int) -> str | None:
    """None when a TCP server can listen on host:port, else why not."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as error:
        return f"the host does not resolve ({error.strerror})"
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as sock:
        # As a server does: a connection of a previous run still in TIME_WAIT does not hold the port.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(address)
            sock.listen(1)
        except OSError as error:
            if error.errno == errno.EADDRINUSE:
                return f"{host}:{port} is taken (another program listens there)"
            return f"cannot listen on {host}:{port} ({error.strerror})"
    return None


def _bag(plan: SessionPlan) -> list[str]:
    src = plan.run.source
    assert src.bag is not None
    replay = plan.node("bag_replay")
    path = Path(replay.parameter("bag") or "") if replay is not None else src.bag
    key = f"key 'source.bag' = {str(src.bag)!r}"
    if not path.exists():
        return [f"{key}: no such bag ({path} does not exist; a rosbag2 folder or an .mcap/.db3 file)"]
    try:
        with open_bag(path) as bag:
            have = set(bag.topics)
    except BagError as error:
        return [f"{key}: cannot be read ({error})"]
    needed = {topics.absolute(topics.STAGE): "the stage"}
    for sensor, topic in (("micro_sensor", topics.MICRO_SENSOR), ("load_cell", topics.LOAD_CELL)):
        if sensor in plan.run.sensors:
            needed[topics.absolute(topic)] = f"sensors lists {sensor}"
    return [
        f"{key}: has no {topic} ({why}); it has {sorted(have)}"
        for topic, why in needed.items()
        if topic not in have
    ]


def _hardware(plan: SessionPlan) -> list[str]:
    out = []
    for sensor, hw in plan.run.source.hardware.items():
        if sensor not in plan.run.sensors:
            continue
        key = f"key 'source.{sensor}.port' = {hw.port!r}"
        try:
            mode = os.stat(hw.port).st_mode
        except OSError:
            out.append(f"{key}: no such serial port (plugged in? a udev symlink under /dev/serial/by-id?)")
            continue
        if not stat.S_ISCHR(mode):
            out.append(f"{key}: not a serial device (a character device such as /dev/ttyUSB0)")
        if hw.calibration and not Path(hw.calibration).is_file():
            out.append(f"key 'source.{sensor}.calibration' = {hw.calibration!r}: no such file")
    return out


def check_plan(plan: SessionPlan, prefixes: Sequence[str] | None = None) -> list[str]:
    """Every reason the session cannot start here (empty: it can)."""
    run = plan.run
    problems: list[str] = []
    if run.source.kind == "bag":
        problems += _bag(plan)
    if run.source.kind == "hardware":
        problems += _hardware(plan)
    if run.detector is not None and run.detector.fingertip is not None and plan.fingertip_file is not None:
        try:
            load_fingertip(plan.fingertip_file)
        except FingertipError as error:
            problems.append(f"key 'outputs.detector.fingertip' = {str(run.detector.fingertip)!r}: {error}")
    record = plan.node("bag_record")
    if record is not None:
        out = Path(record.parameter("output") or "")
        if record.parameter("topics") == "[]":
            problems.append(
                "key 'outputs.record' = true: this session publishes nothing to record; "
                "name the topics under outputs.record.topics"
            )
        if run.record is not None and run.record.path is not None and out.exists():
            problems.append(
                f"key 'outputs.record.path' = {str(run.record.path)!r}: exists already; "
                "a recording goes to a new folder"
            )
    view = run.live_view
    if view is not None:
        taken = port_free(view.host, view.port)
        if taken:
            problems.append(
                f"key 'outputs.live_view.port' = {view.port}: {taken}; pick another port or stop that program"
            )
    for node in plan.nodes:
        if find_executable(node.package, node.executable, prefixes) is None:
            key = {
                "model": "outputs.model",
                "live_view": "outputs.live_view",
                "record": "outputs.record",
                "detector": "outputs.detector",
            }.get(node.role, "source.kind")
            value = run.source.kind if key == "source.kind" else True
            problems.append(
                f"key {key!r} = {value!r}: needs {node.package} {node.executable}, which is not "
                "installed here (not in the ament index on AMENT_PREFIX_PATH)"
            )
    return problems
