"""Test-session guard: every process a test starts stays on loopback, in a DDS domain of its own.

This file is at the repository root so that it governs every test directory. It runs before
any test module is imported, so before rclpy can read the environment. The one exception,
``LabNamespaces``, is for processes the multi-host tests start inside network namespaces they
created, where no host interface exists.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

_LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp"))
# Fast DDS maps a domain to UDP ports; 1..100 keeps every port below 32768 for any participant count.
_DOMAINS = range(1, 101)


def _claim_domain() -> tuple[int, Any]:
    """Take the first domain id no other test session on this machine holds (flock, released at exit)."""
    for domain in _DOMAINS:
        handle = open(_LOCK_DIR / f"fingertip-ros-domain-{domain}.lock", "w")  # noqa: SIM115
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {_DOMAINS.start}..{_DOMAINS.stop - 1}")


ROS_DOMAIN_ID, _domain_lock = _claim_domain()
ROS_ENV = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(ROS_DOMAIN_ID)}
os.environ.update(ROS_ENV)
os.environ.pop("ROS_STATIC_PEERS", None)

class LabNamespaces:
    """The one exception to the loopback rule: network namespaces a multi-host test created.

    ``tests/multihost`` runs suite processes on two "hosts" made of network namespaces whose only
    interfaces are their loopback and one end of a link to each other (10.77.0.0/24); discovery
    there must cross that link, so those processes may use ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
    (and ``ROS_STATIC_PEERS``). The exception holds only for a command started exactly as
    ``[<ip>, "netns", "exec", <name>, ...]`` (an argument list, no shell, no ``executable``) where
    ``<name>`` was registered by the harness after it created the namespace, with that ``ip``
    binary's path, and only until it unregisters it. Everything else keeps LOCALHOST, and every
    process keeps this session's ``ROS_DOMAIN_ID``. It guards against mistakes, not against a test
    that sets out to leave the namespace.
    """

    def __init__(self) -> None:
        self._ip_of: dict[str, str] = {}

    @property
    def names(self) -> list[str]:
        return sorted(self._ip_of)

    def register(self, namespace: str, ip_path: str) -> None:
        if not namespace or "/" in namespace or not os.path.isabs(ip_path):
            raise ValueError(
                f"namespace={namespace!r}, ip_path={ip_path!r}: expected a name and an absolute path"
            )
        self._ip_of[namespace] = ip_path

    def unregister(self, namespace: str) -> None:
        self._ip_of.pop(namespace, None)

    def exempt(self, args: tuple[Any, ...], kwargs: dict[str, Any]) -> bool:
        """Whether ``Popen(*args, **kwargs)`` runs a command in a registered lab namespace."""
        argv = args[0] if args else kwargs.get("args")
        executable = args[2] if len(args) > 2 else kwargs.get("executable")
        if kwargs.get("shell") or executable is not None:
            return False
        if not isinstance(argv, list | tuple) or len(argv) < 5:
            return False
        try:
            words = [os.fspath(a) for a in argv[:4]]
        except TypeError:
            return False
        ip, netns, verb, name = words
        return netns == "netns" and verb == "exec" and self._ip_of.get(name) == ip


LAB_NAMESPACES = LabNamespaces()

_original_popen_init = subprocess.Popen.__init__


def _guarded_popen_init(self: subprocess.Popen[Any], *args: Any, **kwargs: Any) -> None:
    # A test that builds its own env= for a child must not be able to drop the loopback rule.
    env = kwargs.get("env")
    if env is not None:
        env = dict(env)
        if LAB_NAMESPACES.exempt(args, kwargs):
            env["ROS_DOMAIN_ID"] = ROS_ENV["ROS_DOMAIN_ID"]
            env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", ROS_ENV["ROS_AUTOMATIC_DISCOVERY_RANGE"])
        else:
            env.update(ROS_ENV)
            env.pop("ROS_STATIC_PEERS", None)
        kwargs["env"] = env
    _original_popen_init(self, *args, **kwargs)


subprocess.Popen.__init__ = _guarded_popen_init  # type: ignore[method-assign]


@pytest.fixture(autouse=True)
def _ros_env_kept() -> Iterator[None]:
    """Fail any test that changes the DDS environment of the test process."""
    yield
    for key, value in ROS_ENV.items():
        assert os.environ.get(key) == value, f"test changed {key} to {os.environ.get(key)!r}"
    assert not LAB_NAMESPACES.names, f"test left lab namespaces registered: {LAB_NAMESPACES.names}"


@pytest.fixture(scope="session")
def lab_namespaces() -> LabNamespaces:
    """Where the multi-host harness registers the namespaces it creates (see ``LabNamespaces``)."""
    return LAB_NAMESPACES


@pytest.fixture
def ros_env() -> dict[str, str]:
    """The environment for a child process that starts ROS nodes (loopback, this session's domain)."""
    env = dict(os.environ)
    env.update(ROS_ENV)
    return env
