"""Driver benchmark: 1 kHz for a minute per driver, CPU share, frame-to-message delay, 1 % corruption.

Run from a shell with ``. scripts/env.sh`` (loopback DDS, a domain of its own)::

    python -m fingertip_sensors.benchmark.drivers [--duration 60] [--corrupt-duration 20] [--sensor pd3 ...]

Per sensor it starts the installed driver executable against an emulator on a real pty (in this
process), subscribes to the wrench topic, and prints: samples sent and received, lost samples (the
driver's own counter-based count, from /diagnostics), the driver process's CPU share of one core
(user + system time of the process over the run, from /proc), and three delays from the write of
a frame's last byte to the pty: to the DDS source timestamp of its message (the driver's writer
took it: "on the wire"), to the DDS receive timestamp in this process's reader, and to this
process's subscription callback (adds the subscriber's Python wake-up). All are CLOCK_REALTIME on
one host. Then it turns on 1 % corrupted frames and checks that exactly those are lost.

``--placement`` (default ``both``): ``pinned`` puts the driver alone on one CPU and this process
(the emulator and the subscriber) on another (``sched_setaffinity``), ``unpinned`` lets them share
every CPU; other work on the machine is not pinned, so the load average is printed with each run.
"""

from __future__ import annotations

import argparse
import bisect
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fingertip_model import topics
from fingertip_sensors.device.calibration import load_calibration, shipped_calibration
from fingertip_sensors.device.codec import make_encoder
from fingertip_sensors.emulation.emulator import Emulator, Faults, PtyLink, SentFrame
from fingertip_sensors.emulation.sources import IndexedRamp

_SENSORS = {
    "pd3": ("pd3_driver", topics.absolute(topics.LOAD_CELL), "pd3.yaml", "dle"),
    "micro_sensor": (
        "micro_sensor_driver", topics.absolute(topics.MICRO_SENSOR), "micro_sensor.yaml", "hexline"
    ),
}
_MODULUS = 20000


def installed_executable(name: str) -> Path:
    """The installed executable ``name`` of this package, found through ``AMENT_PREFIX_PATH``."""
    prefix = os.environ.get("AMENT_PREFIX_PATH", "").split(":")
    for root in prefix:
        candidate = Path(root) / "lib" / "fingertip_sensors" / name
        if candidate.exists():
            return candidate
    raise SystemExit(f"{name} is not installed in AMENT_PREFIX_PATH; run scripts/setup and . scripts/env.sh")


def _cpu_seconds(pid: int) -> float:
    """User + system time of the whole process ``pid`` (all its threads, live or ended) [s]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _thread_cpu(pid: int) -> dict[str, float]:
    """User + system time per live thread of ``pid`` [s], keyed ``name[tid]``."""
    times: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        times[f"{name}[{task.name}]"] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return times


def _pin(pid: int, cpus: set[int]) -> None:
    """Restrict every thread of process ``pid`` (and the threads they start later) to ``cpus``."""
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            os.sched_setaffinity(int(task.name), cpus)
        except OSError:  # the thread ended meanwhile
            continue


def _placements(mode: str, available: set[int]) -> list[tuple[set[int] | None, set[int]]]:
    """(the driver's CPUs, this process's CPUs) per run; the driver's None: wherever it may run.

    Pinned: the driver alone on the first CPU this process may use, this process (the emulator
    and the subscriber) on the second; unpinned: all of them share every CPU in ``available``.
    """
    cpus = sorted(available)
    unpinned: tuple[set[int] | None, set[int]] = (None, available)
    if len(cpus) < 2:
        if mode != "unpinned":
            print(f"benchmark: only CPU {cpus} available, cannot pin: running unpinned only")
        return [unpinned]
    pinned: tuple[set[int] | None, set[int]] = ({cpus[0]}, {cpus[1]})
    return {"pinned": [pinned], "unpinned": [unpinned], "both": [pinned, unpinned]}[mode]


@dataclass
class _Probe:
    node: Any
    received: list[tuple[int, int, int, float]]
    """Per message: (callback time, DDS source timestamp, DDS receive timestamp, torque.y)."""
    diagnostics: dict[str, dict[str, str]]


@contextmanager
def _probe(topic: str, reliable: bool = True) -> Iterator[_Probe]:
    import rclpy  # noqa: PLC0415  # the rest of the module is importable without ROS
    from diagnostic_msgs.msg import DiagnosticArray  # noqa: PLC0415
    from fingertip_model.ros import qos  # noqa: PLC0415
    from geometry_msgs.msg import WrenchStamped  # noqa: PLC0415
    from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("driver_benchmark", context=context)
    probe = _Probe(node, [], {})

    def on_wrench(msg: Any, info: Any) -> None:
        stamps = (time.time_ns(), info["source_timestamp"], info["received_timestamp"])
        probe.received.append((*stamps, msg.wrench.torque.y))

    def on_diagnostics(msg: Any) -> None:
        for status in msg.status:
            probe.diagnostics[status.name.split(":")[0]] = {kv.key: kv.value for kv in status.values}

    # Reliable makes the driver's reliable writer run its full protocol (heartbeats,
    # acknowledgements); best effort is what consumers are told to use (sensor-data QoS). Deep
    # either way, so that a late callback of this process is not what loses a message.
    choice = topics.QosChoice("reliable" if reliable else "best_effort", 5000)
    node.create_subscription(WrenchStamped, topic, on_wrench, qos.profile(choice))
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, 50)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield probe
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _wait(condition: Any, what: str, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise SystemExit(f"benchmark: timed out waiting for {what}")
        time.sleep(0.01)


def _delays_ms(
    sent: list[SentFrame], received: list[tuple[int, int, int, float]], ramp: IndexedRamp
) -> list[list[float]]:
    """Per received message, [to source stamp, to receive stamp, to callback] in ms from the write
    of its frame: the latest write of the message's ramp index before the message's source stamp
    (an index repeats every ``_MODULUS`` samples, 20 s at 1 kHz)."""
    writes: dict[int, list[int]] = {}
    for frame in sent:
        if frame.delivered:
            writes.setdefault(frame.sequence % _MODULUS, []).append(frame.written_ns)
    delays: list[list[float]] = [[], [], []]
    for t_callback, t_source, t_received, value in received:
        times = writes.get(ramp.index_of(value))
        if not times:
            continue
        i = bisect.bisect_right(times, t_source) - 1
        if i >= 0:
            for column, t in zip(delays, (t_source, t_received, t_callback), strict=True):
                column.append((t - times[i]) / 1e6)
    return [sorted(column) for column in delays]


def _counter(probe: _Probe, node: str, key: str) -> int:
    return int(probe.diagnostics.get(f"/{node}", {}).get(key, "0"))


def _fresh_report(probe: _Probe, node: str) -> dict[str, str]:
    probe.diagnostics.pop(f"/{node}", None)
    _wait(lambda: f"/{node}" in probe.diagnostics, f"a diagnostics report of {node}")
    return probe.diagnostics[f"/{node}"]


def bench(
    sensor: str,
    duration_s: float,
    corrupt_s: float,
    rate_hz: float,
    *,
    driver_cpus: set[int] | None = None,
    own_cpus: set[int] | None = None,
    reliable_subscriber: bool = True,
) -> None:
    """One driver's run; ``driver_cpus`` pins the driver (None: not pinned), ``own_cpus`` this
    process, i.e. the emulator and the subscriber (None: as it is)."""
    exe, topic, calibration_name, codec = _SENSORS[sensor]
    calibration = load_calibration(shipped_calibration(calibration_name))
    if own_cpus is not None:
        _pin(os.getpid(), own_cpus)  # before the emulator's and the subscriber's threads start
    ramp = IndexedRamp(rate_hz, abs(calibration.matrix[-1][-1]), (-0.2, 1.5), _MODULUS)
    with tempfile.TemporaryDirectory() as tmp, _probe(topic, reliable_subscriber) as probe:
        link = PtyLink(Path(tmp) / sensor)
        link.plug()
        capacity = int((duration_s + corrupt_s + 30) * rate_hz)
        encoder = make_encoder(codec, calibration.layout)
        emulator = Emulator(link, encoder, calibration, ramp, rate_hz=rate_hz, log_size=capacity)
        log = open(Path(tmp) / "driver.log", "wb")  # noqa: SIM115  # closed after the process ends
        args = ["--ros-args", "-p", f"port:={link.link_path}", "-p", f"sample_rate:={rate_hz}"]
        driver = subprocess.Popen(
            [str(installed_executable(exe)), *args, "-p", "diagnostics_period:=0.5"], stdout=log, stderr=log
        )
        if driver_cpus is not None:
            _pin(driver.pid, driver_cpus)  # it starts its threads later; they inherit the mask
        try:
            emulator.start()
            _wait(lambda: len(probe.received) > 100, f"messages from {exe}")
            time.sleep(1.0)  # let start-up transients pass before measuring
            report = _fresh_report(probe, exe)
            lost0 = int(report["lost_samples"])
            bad0 = int(report["checksum_errors"]) + int(report["malformed_frames"])
            sent0, received0 = len(emulator.log), len(probe.received)
            if driver_cpus is not None:
                _pin(driver.pid, driver_cpus)  # again, in case a thread started before the first call
            load0 = os.getloadavg()[0]
            threads0 = _thread_cpu(driver.pid)
            cpu0, wall0 = _cpu_seconds(driver.pid), time.monotonic()
            time.sleep(duration_s)
            cpu1, wall1 = _cpu_seconds(driver.pid), time.monotonic()
            threads1 = _thread_cpu(driver.pid)
            load1 = os.getloadavg()[0]
            sent1 = len(emulator.log)
            time.sleep(0.5)
            report = _fresh_report(probe, exe)
            lost1 = int(report["lost_samples"])
            window = list(emulator.log)[sent0:sent1]
            # Only messages of the clean window: later ones would match older writes of the same index.
            received = probe.received[received0 : received0 + len(window)]
            delays = _delays_ms(window, received, ramp)
            undelivered = sum(not f.delivered for f in window)
            cpu_share = 100.0 * (cpu1 - cpu0) / (wall1 - wall0)
            cpus = sorted(os.sched_getaffinity(0))
            placement = (
                f"unpinned: driver, emulator and subscriber share CPUs {cpus}"
                if driver_cpus is None
                else f"pinned: driver on CPU {sorted(driver_cpus)}, emulator + subscriber on CPU {cpus}"
            )
            subscriber = "reliable" if reliable_subscriber else "best effort (sensor data)"
            print(f"== {exe} ({codec}, {calibration.sensor}), {placement}, {subscriber} subscriber")
            print(f"  1-min load average: {load0:.2f} at the start, {load1:.2f} at the end of the clean run")
            rate = len(window) / (wall1 - wall0)
            print(f"  clean run: {wall1 - wall0:.1f} s, {len(window)} frames sent ({rate:.1f} Hz)")
            print(
                f"  driver read -> publish returned (driver's own figure): median "
                f"{report.get('read_to_publish_ms_median', '?')} ms, "
                f"p99 {report.get('read_to_publish_ms_p99', '?')} ms"
            )
            print(f"  frames refused by the pty (reader starved): {undelivered}")
            print(f"  lost samples (driver counter): {lost1 - lost0}")
            print(f"  driver process CPU (user + system, all threads): {cpu_share:.1f} % of one core")
            busy = sorted(((threads1[t] - threads0.get(t, 0.0), t) for t in threads1), reverse=True)
            shares = ", ".join(f"{t} {100 * c / (wall1 - wall0):.1f} %" for c, t in busy[:3] if c > 0)
            print(f"  busiest driver threads: {shares}")
            labels = ("message written by the driver", "message received by DDS here", "subscriber callback")
            for label, column in zip(labels, delays, strict=True):
                if column:
                    p99 = column[int(0.99 * (len(column) - 1))]
                    print(
                        f"  frame last byte -> {label}: median {statistics.median(column):.3f} ms, "
                        f"p99 {p99:.3f} ms, max {column[-1]:.3f} ms over {len(column)} messages"
                    )
            if corrupt_s > 0:
                corrupted0 = emulator.stats.corrupted
                lost0, bad0 = lost1, int(report["checksum_errors"]) + int(report["malformed_frames"])
                emulator.faults = Faults(corrupt_probability=0.01, seed=1)
                time.sleep(corrupt_s)
                emulator.faults = Faults()
                corrupted = emulator.stats.corrupted - corrupted0
                time.sleep(0.5)
                report = _fresh_report(probe, exe)
                lost = int(report["lost_samples"]) - lost0
                bad = int(report["checksum_errors"]) + int(report["malformed_frames"]) - bad0
                print(
                    f"  1 % corruption for {corrupt_s:.0f} s: {corrupted} frames corrupted, "
                    f"{bad} rejected by the decoder, {lost} samples lost "
                    f"({'only those' if lost == corrupted else 'MISMATCH'})"
                )
        finally:
            emulator.stop()
            driver.terminate()
            try:
                driver.wait(10)
            except subprocess.TimeoutExpired:
                driver.kill()
            log.close()
            link.unplug()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="clean run per driver [s]")
    parser.add_argument("--corrupt-duration", type=float, default=20.0, help="1 %% corruption run [s]")
    parser.add_argument("--rate", type=float, default=1000.0, help="sample rate [Hz]")
    parser.add_argument(
        "--sensor", choices=tuple(_SENSORS), action="append", help="default: both, one after the other"
    )
    parser.add_argument(
        "--placement",
        choices=("pinned", "unpinned", "both"),
        default="both",
        help="pin the driver to one CPU and this process (emulator, subscriber) to another, let the "
        "scheduler place them, or both one after the other (default)",
    )
    parser.add_argument(
        "--subscriber-qos",
        choices=("reliable", "sensor_data"),
        default="sensor_data",
        help="the benchmark's subscription, keeping the last 5000 either way: sensor_data (default: "
        "best effort, how REP 2003 has consumers subscribe to a reliable sensor publisher) or reliable "
        "(the driver's writer then also exchanges heartbeats and acknowledgements)",
    )
    options = parser.parse_args(argv)
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST" or not os.environ.get("ROS_DOMAIN_ID"):
        sys.exit("benchmark: source scripts/env.sh first (DDS must stay on loopback, in a domain of its own)")
    available = os.sched_getaffinity(0)
    load = os.getloadavg()[0]
    print(f"benchmark: CPUs {sorted(available)} of {os.cpu_count()}, 1-min load average {load:.2f}")
    for driver_cpus, own_cpus in _placements(options.placement, available):
        for sensor in options.sensor or list(_SENSORS):
            bench(
                sensor,
                options.duration,
                options.corrupt_duration,
                options.rate,
                driver_cpus=driver_cpus,
                own_cpus=own_cpus,
                reliable_subscriber=options.subscriber_qos == "reliable",
            )


if __name__ == "__main__":
    main()
