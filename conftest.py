"""Test-session guard: every process a test starts stays on loopback, in a DDS domain of its own.

This file is at the repository root so that it governs every test directory. It runs before
any test module is imported, so before rclpy can read the environment.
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

_original_popen_init = subprocess.Popen.__init__


def _guarded_popen_init(self: subprocess.Popen[Any], *args: Any, **kwargs: Any) -> None:
    # A test that builds its own env= for a child must not be able to drop the loopback rule.
    env = kwargs.get("env")
    if env is not None:
        env = dict(env)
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


@pytest.fixture
def ros_env() -> dict[str, str]:
    """The environment for a child process that starts ROS nodes (loopback, this session's domain)."""
    env = dict(os.environ)
    env.update(ROS_ENV)
    return env
