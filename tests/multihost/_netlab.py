"""Two "hosts" on one machine: network namespaces joined by a veth pair, and suite processes in them.

Every namespace, link and process here is created by a ``Lab`` and removed by its ``close()``
(the tests call it in a ``finally``, so also after a failure). Host a and host b are namespaces
whose only interfaces are their loopback and one end of a veth pair, 10.77.0.1/24 and
10.77.0.2/24; the other ends are in a third namespace w, the "switch" (no addresses), so a
process started in a or b with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` can reach nothing but the
other host. ``Lab.start`` checks that before anything runs. The switch is either

* ``bridge``: a Linux bridge; the kernel carries every packet, or
* ``emulated``: ``_linkemu.py`` forwarding the frames between the two ports, dropping and delaying
  them as ``tc netem`` would. Loss and delay need it because the kernel here has no ``sch_netem``
  (``tc qdisc add ... netem`` answers "Specified qdisc kind is unknown").

A cut takes the switch's port to a down: both hosts lose carrier while their interfaces, addresses
and routes stay, as when a cable is pulled. (Taking host a's own interface down and up instead,
in a trial here with a 5 s lease, left host b without host a's discovery announcements after a
2 s cut: the lease ran out 3 s after the link was back. The cause was not pinned down; a pulled
cable does not do it.)

Fast DDS can share memory between processes through /dev/shm, which the namespaces share, and so
carry traffic around the link. Every lab process therefore loads the shipped profile
``config/fastdds_two_hosts.xml`` (UDPv4 only, no data sharing);
``test_a_cut_stops_the_traffic_between_the_hosts`` shows that a cut then
stops everything.

Needs root (CAP_NET_ADMIN and CAP_SYS_ADMIN for ``ip netns``) and iproute2's ``ip``; ``unavailable()``
says why a machine cannot, and the tests skip with that reason.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXE = ROOT / "install/fingertip_sensors/lib/fingertip_sensors"
PROFILE = ROOT / "src/fingertip_sensors/config/fastdds_two_hosts.xml"
HERE = Path(__file__).resolve().parent
SUBNET = "10.77.0"
ADDRESSES = {"a": f"{SUBNET}.1", "b": f"{SUBNET}.2"}


# Runs that only give a figure to compare with (a clean link, Fast DDS's default announcement
# period): left out of CI for time, run with FINGERTIP_MULTIHOST_COMPARE=1.
comparison = pytest.mark.skipif(
    os.environ.get("FINGERTIP_MULTIHOST_COMPARE") != "1",
    reason="a comparison run for the README's figures; FINGERTIP_MULTIHOST_COMPARE=1 runs it",
)


class Registry(Protocol):
    """What the root conftest offers: the namespaces whose processes may leave loopback."""

    def register(self, namespace: str, ip_path: str) -> None: ...

    def unregister(self, namespace: str) -> None: ...


def ip_path() -> str | None:
    return shutil.which("ip")


def unavailable() -> str | None:
    """Why this machine cannot run the multi-host tests, or None when it can."""
    if os.geteuid() != 0:
        return "needs root (CAP_NET_ADMIN, CAP_SYS_ADMIN) to create network namespaces"
    ip = ip_path()
    if ip is None:
        return "needs iproute2's ip command to create network namespaces"
    probe = f"ftprobe{os.getpid()}"
    done = subprocess.run([ip, "netns", "add", probe], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        return f"ip netns add failed here: {done.stderr.strip()}"
    subprocess.run([ip, "netns", "del", probe], capture_output=True, check=False)
    if not PROFILE.is_file():
        return f"the Fast DDS profile {PROFILE} is missing"
    if not (EXE / "pd3_driver").exists():
        return "the workspace is not built (scripts/setup)"
    return None


def netem_available() -> bool:
    """Whether the kernel has the netem qdisc (checked in a throw-away namespace)."""
    ip = ip_path()
    if ip is None or os.geteuid() != 0:
        return False
    probe = f"ftnetem{os.getpid()}"
    if subprocess.run([ip, "netns", "add", probe], capture_output=True, check=False).returncode != 0:
        return False
    try:
        subprocess.run([ip, "-n", probe, "link", "set", "lo", "up"], capture_output=True, check=False)
        done = subprocess.run(
            [ip, "netns", "exec", probe, "tc", "qdisc", "add", "dev", "lo", "root", "netem", "delay", "1ms"],
            capture_output=True,
            check=False,
        )
        return done.returncode == 0
    finally:
        subprocess.run([ip, "netns", "del", probe], capture_output=True, check=False)


def lab_env(extra: dict[str, str] | None = None, profile: Path | None = PROFILE) -> dict[str, str]:
    """The environment of a process in a lab namespace: this session's domain, SUBNET discovery and
    the two-hosts profile (``profile=None``: Fast DDS's defaults, shared memory included). The root
    conftest lets SUBNET through only for ``ip netns exec`` of a registered namespace; anywhere
    else it would be turned back into LOCALHOST."""
    env = dict(os.environ)
    env.update({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "PYTHONUNBUFFERED": "1"})
    for key in ("ROS_STATIC_PEERS", "FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE",
                "RMW_FASTRTPS_USE_QOS_FROM_XML", "FASTDDS_BUILTIN_TRANSPORTS"):
        env.pop(key, None)
    if profile is not None:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile)
    if extra:
        env.update(extra)
    return env


@dataclass
class Process:
    """A process the lab started in one of its namespaces; output goes to ``log``."""

    name: str
    host: str
    popen: subprocess.Popen[bytes]
    log: Path

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def running(self) -> bool:
        return self.popen.poll() is None

    def stop(self, timeout: float = 20.0) -> int:
        """SIGINT, then SIGKILL after ``timeout``: the exit status (negative: killed by that signal)."""
        if self.popen.poll() is None:
            # ``ip netns exec`` execs the command, so the pid is the suite process itself.
            with contextlib.suppress(ProcessLookupError):
                self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(10)
        return int(self.popen.returncode)


@dataclass
class Lab:
    """Namespaces ``<tag>a`` and ``<tag>b`` (and ``<tag>w`` for the emulated wire) and their link."""

    registry: Registry
    workdir: Path
    wire: str = "bridge"
    profile: Path = PROFILE
    tag: str = field(default_factory=lambda: f"ft{os.getpid() % 100000}")
    processes: list[Process] = field(default_factory=list)
    _ip: str = ""
    _created: list[str] = field(default_factory=list)
    _emu: subprocess.Popen[str] | None = None

    def __post_init__(self) -> None:
        if self.wire not in ("bridge", "emulated"):
            raise ValueError(f"wire={self.wire!r}; allowed are 'bridge' and 'emulated'")
        ip = ip_path()
        if ip is None:
            raise RuntimeError("iproute2's ip command is not on PATH")
        self._ip = ip

    # --- names --------------------------------------------------------------------------------
    def ns(self, host: str) -> str:
        return f"{self.tag}{host}"

    def dev(self, host: str) -> str:
        """The host's end of its link (interface names are at most 15 characters)."""
        return f"{self.tag}v{host}"

    def port(self, host: str) -> str:
        """The wire's end of a host's link (``br``: the bridge) in namespace w."""
        return f"{self.tag}w{host}"

    # --- set-up and tear-down -----------------------------------------------------------------
    def _run(self, *args: str) -> str:
        done = subprocess.run([self._ip, *args], capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"ip {' '.join(args)} failed: {done.stderr.strip()}")
        return done.stdout

    def _add_namespace(self, host: str) -> str:
        name = self.ns(host)
        self._run("netns", "add", name)
        self._created.append(name)
        self.registry.register(name, self._ip)
        self._run("-n", name, "link", "set", "lo", "up")
        # No IPv6: the only addresses in a lab namespace are 127.0.0.1 and its 10.77.0.x.
        self._sysctl(name, "net/ipv6/conf/all/disable_ipv6", "1")
        self._sysctl(name, "net/ipv6/conf/default/disable_ipv6", "1")
        return name

    def _sysctl(self, namespace: str, key: str, value: str) -> None:
        # /proc/sys/net under `ip netns exec` is the namespace's own.
        subprocess.run(
            [self._ip, "netns", "exec", namespace, "sh", "-c", f"echo {value} > /proc/sys/{key}"],
            capture_output=True,
            check=True,
        )

    def start(self) -> Lab:
        self.workdir.mkdir(parents=True, exist_ok=True)
        try:
            a, b = self._add_namespace("a"), self._add_namespace("b")
            w = self._add_namespace("w")
            for host, ns in (("a", a), ("b", b)):
                # Created inside the namespaces: no lab interface ever exists in the host's own.
                self._run("link", "add", self.dev(host), "netns", ns, "type", "veth",
                          "peer", "name", self.port(host), "netns", w)
            if self.wire == "bridge":
                self._run("-n", w, "link", "add", self.port("br"), "type", "bridge")
                self._run("-n", w, "link", "set", self.port("br"), "up")
                for host in ("a", "b"):
                    self._run("-n", w, "link", "set", self.port(host), "master", self.port("br"))
            for host in ("a", "b"):
                self._run("-n", w, "link", "set", self.port(host), "promisc", "on", "up")
            for host, ns in (("a", a), ("b", b)):
                self._run("-n", ns, "addr", "add", f"{ADDRESSES[host]}/24", "dev", self.dev(host))
                self._run("-n", ns, "link", "set", self.dev(host), "up")
                # Fast DDS announces on 239.255.0.1: multicast leaves through the link, not by a
                # default route (there is none).
                self._run("-n", ns, "route", "add", "224.0.0.0/4", "dev", self.dev(host))
            self._check_isolated()
            if self.wire == "emulated":
                self._start_wire()
            self._wait_link_up()
        except BaseException:
            self.close()
            raise
        return self

    def _check_isolated(self) -> None:
        """Each host namespace holds its loopback and its link end, with only the lab's addresses."""
        for host in ("a", "b"):
            links = json.loads(self._run("-j", "-n", self.ns(host), "link", "show"))
            names = sorted(link["ifname"] for link in links)
            if names != sorted(["lo", self.dev(host)]):
                raise RuntimeError(f"namespace {self.ns(host)} has interfaces {names}")
            addrs = json.loads(self._run("-j", "-n", self.ns(host), "addr", "show"))
            found = sorted(
                f"{info['local']}/{info['prefixlen']}" for link in addrs for info in link.get("addr_info", [])
            )
            if found != sorted(["127.0.0.1/8", f"{ADDRESSES[host]}/24"]):
                raise RuntimeError(f"namespace {self.ns(host)} has addresses {found}")

    def _start_wire(self) -> None:
        log = (self.workdir / "wire.log").open("w")
        self._emu = subprocess.Popen(
            [self._ip, "netns", "exec", self.ns("w"), sys.executable, str(HERE / "_linkemu.py"),
             self.port("a"), self.port("b")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=log,
            text=True,
            env=dict(os.environ),
        )
        line = self._emu.stdout.readline() if self._emu.stdout else ""
        if not line.startswith("ready"):
            raise RuntimeError(f"the emulated wire did not start: {line!r}; see {self.workdir / 'wire.log'}")

    def _wait_link_up(self, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            states = [
                json.loads(self._run("-j", "-n", self.ns(h), "link", "show", self.dev(h)))[0]["operstate"]
                for h in ("a", "b")
            ]
            if all(s == "UP" for s in states):
                return
            time.sleep(0.01)
        raise RuntimeError(f"the lab link did not come up: {states}")

    def close(self) -> None:
        """Stop every process, then delete the namespaces (which removes their links)."""
        for process in reversed(self.processes):
            process.stop(timeout=10.0)
        if self._emu is not None:
            with contextlib.suppress(OSError, ValueError):
                if self._emu.stdin:
                    self._emu.stdin.close()
            try:
                self._emu.wait(5)
            except subprocess.TimeoutExpired:
                self._emu.kill()
                self._emu.wait(5)
            self._emu = None
        for name in reversed(self._created):
            subprocess.run([self._ip, "netns", "del", name], capture_output=True, check=False)
            self.registry.unregister(name)
        self._created.clear()

    def leftovers(self) -> list[str]:
        """Namespaces or interfaces of this lab still present on the machine (none after close)."""
        def ip(*args: str) -> str:
            return subprocess.run([self._ip, *args], capture_output=True, text=True, check=False).stdout

        names, links = ip("netns", "list"), ip("-o", "link", "show")
        return [w.split()[0] for w in names.splitlines() if w.startswith(self.tag)] + [
            w for w in links.split() if w.startswith(self.tag)
        ]

    # --- the link -----------------------------------------------------------------------------
    def cut(self) -> int:
        """Pull a's cable at the switch: the wire's port to a goes down, so both hosts lose carrier
        while their own interfaces (and routes) stay configured, as with a real cable. The
        monotonic time [ns] at which the command returned."""
        self._run("-n", self.ns("w"), "link", "set", self.port("a"), "down")
        return time.monotonic_ns()

    def restore(self) -> int:
        """Plug it back; the monotonic time [ns] at which the command returned (the link is up by
        then; this returns only once both hosts' ends report it)."""
        self._run("-n", self.ns("w"), "link", "set", self.port("a"), "up")
        back = time.monotonic_ns()
        self._wait_link_up()
        return back

    def impair(self, loss: float = 0.0, delay_s: float = 0.0, jitter_s: float = 0.0, reorder: bool = True,
               seed: int = 1) -> dict[str, Any]:
        """Loss (per packet, each direction) and delay uniform in delay +- jitter, as ``tc netem
        delay D J loss L`` on both ends would (``reorder=False``: the order kept, as netem with a
        rate); only on the emulated wire."""
        return self._wire_command({"loss": loss, "delay": delay_s, "jitter": jitter_s, "reorder": reorder,
                                   "seed": seed})

    def wire_stats(self) -> dict[str, Any]:
        """Frames the emulated wire forwarded and dropped, per direction."""
        return self._wire_command({"stats": True})

    def wire_cpu_s(self) -> float | None:
        """CPU time the emulated wire has used so far [s] (None for a bridge)."""
        return cpu_seconds(self._emu.pid) if self._emu is not None else None

    def _wire_command(self, command: dict[str, Any]) -> dict[str, Any]:
        if self._emu is None or self._emu.stdin is None or self._emu.stdout is None:
            raise RuntimeError("only the emulated wire takes impairments; this lab's is a bridge")
        self._emu.stdin.write(json.dumps(command) + "\n")
        self._emu.stdin.flush()
        return dict(json.loads(self._emu.stdout.readline()))

    # --- processes ----------------------------------------------------------------------------
    def spawn(self, host: str, name: str, argv: Sequence[str], env: dict[str, str] | None = None,
              shared_memory: bool = False) -> Process:
        """Start ``argv`` in host ``host``'s namespace with ``lab_env()`` (plus ``env``); with
        ``shared_memory`` on Fast DDS's default transports instead of the lab's profile."""
        log = self.workdir / f"{host}-{name}.log"
        handle = log.open("wb")
        popen = subprocess.Popen(
            [self._ip, "netns", "exec", self.ns(host), *argv],
            stdout=handle,
            stderr=subprocess.STDOUT,
            env=lab_env(env, None if shared_memory else self.profile),
        )
        handle.close()
        process = Process(name, host, popen, log)
        self.processes.append(process)
        return process

    def node(self, host: str, exe: str, params: Iterable[str] = (), name: str | None = None) -> Process:
        """A suite executable (``install/.../lib/fingertip_sensors/<exe>``) with ``-p`` parameters."""
        args = [str(EXE / exe), "--ros-args"]
        for p in params:
            args += ["-p", p]
        return self.spawn(host, name or exe, args)

    def peer(self, host: str, name: str, out: Path, *args: str, shared_memory: bool = False) -> Process:
        """The test's own observer node (``_peer.py``) in host ``host``, logging to ``out``."""
        return self.spawn(host, name, [sys.executable, str(HERE / "_peer.py"), "--name", name,
                                       "--out", str(out), *args], shared_memory=shared_memory)


# --- reading what the processes left -----------------------------------------------------------
def peer_status(out: Path) -> dict[str, Any]:
    """The progress a ``_peer.py`` writing ``out`` last reported ({} before its first report)."""
    try:
        return dict(json.loads(out.with_name(out.name + ".status").read_text()))
    except (OSError, ValueError):
        return {}


def peer_result(out: Path) -> dict[str, Any]:
    """Everything a stopped ``_peer.py`` logged."""
    return dict(json.loads(out.read_text()))


def wait_peer(out: Path, key: str, at_least: int, process: Process, timeout: float = 90.0) -> None:
    """Until the peer's ``key`` count reaches ``at_least``; fails with the peer's log otherwise."""
    deadline = time.monotonic() + timeout
    while peer_status(out).get(key, 0) < at_least:
        if time.monotonic() > deadline or not process.running():
            raise AssertionError(f"{process.name}: {key} stayed at {peer_status(out).get(key)} "
                                 f"(wanted {at_least}); its log:\n{process.text()[-3000:]}")
        time.sleep(0.05)


def stamp_ns(cdr: bytes) -> int:
    """header.stamp of a serialised stamped message (it follows the 4-byte CDR encapsulation)."""
    sec, nsec = struct.unpack_from("<iI", cdr, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system) process ``pid`` has used so far [s]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return round((int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK"), 2)


def rss_kib(process: Process) -> int:
    """Resident memory of a lab process [KiB]."""
    for line in Path(f"/proc/{process.popen.pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for {process.name}")
