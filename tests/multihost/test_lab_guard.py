"""The root conftest's one exception to the loopback rule: it lets a process leave LOCALHOST only
when started as ``ip netns exec <a namespace the harness created and registered>``."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from typing import Any

import pytest
from _netlab import Lab, lab_env

CODE = ("import os; e = os.environ; print(e['ROS_AUTOMATIC_DISCOVERY_RANGE'], e['ROS_DOMAIN_ID'],"
        " e.get('ROS_STATIC_PEERS', '-'))")
SHOW = [sys.executable, "-c", CODE]
SHOW_IN_SHELL = f'{sys.executable} -c "{CODE}"'
WANTED = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": "0", "ROS_STATIC_PEERS": "10.77.0.2"}
LOOPBACK = ["LOCALHOST", os.environ["ROS_DOMAIN_ID"], "-"]


def seen(*args: Any, **kwargs: Any) -> list[str]:
    """What the child printed: its discovery range, domain and static peers."""
    done = subprocess.run(*args, capture_output=True, text=True, check=True, timeout=60, **kwargs)
    return done.stdout.split()


def test_only_an_argument_list_ip_netns_exec_registered_name_is_exempt(lab_namespaces: Any) -> None:
    ip, name = "/usr/sbin/ip", "ftguardtest"
    good = [ip, "netns", "exec", name, "true"]
    assert not lab_namespaces.exempt((good,), {})  # not registered
    lab_namespaces.register(name, ip)
    try:
        assert lab_namespaces.exempt((good,), {})
        assert lab_namespaces.exempt((), {"args": good})
        assert not lab_namespaces.exempt((good,), {"shell": True})
        assert not lab_namespaces.exempt((" ".join(good),), {"shell": True})
        assert not lab_namespaces.exempt((good,), {"executable": "/bin/sh"})
        assert not lab_namespaces.exempt((good, -1, "/bin/sh"), {})
        assert not lab_namespaces.exempt((["ip", "netns", "exec", name, "true"],), {})  # another ip
        assert not lab_namespaces.exempt(([ip, "netns", "exec", "other", "true"],), {})
        assert not lab_namespaces.exempt(([ip, "-n", name, "exec", "true"],), {})
        assert not lab_namespaces.exempt((["sh", "-c", " ".join(good)],), {})
        assert not lab_namespaces.exempt(([ip, "netns", "exec", name],), {})  # no command
    finally:
        lab_namespaces.unregister(name)
    assert not lab_namespaces.exempt((good,), {})
    with pytest.raises(ValueError, match="absolute path"):
        lab_namespaces.register(name, "ip")


def test_everything_else_stays_on_loopback_in_the_session_domain() -> None:
    env = {**os.environ, **WANTED}
    assert seen(SHOW, env=env) == LOOPBACK
    assert seen(SHOW_IN_SHELL, env=env, shell=True) == LOOPBACK


@pytest.mark.multihost
def test_a_registered_lab_namespace_gets_subnet_but_keeps_the_domain(
    make_lab: Callable[..., Lab], lab_namespaces: Any
) -> None:
    lab = make_lab()
    ns = lab.ns("a")
    assert ns in lab_namespaces.names
    ip = lab_namespaces._ip_of[ns]
    env = {**lab_env(), **WANTED}
    # What the lab's processes get: SUBNET (and static peers when given), this session's domain.
    subnet = ["SUBNET", os.environ["ROS_DOMAIN_ID"], "10.77.0.2"]
    assert seen([ip, "netns", "exec", ns, *SHOW], env=env) == subnet
    # The same namespace reached any other way stays on loopback.
    assert seen(["sh", "-c", f"{ip} netns exec {ns} {SHOW_IN_SHELL}"], env=env) == LOOPBACK
    assert seen([ip, "netns", "exec", ns, *SHOW], env=env, executable=ip) == LOOPBACK
    lab.close()
    assert ns not in lab_namespaces.names
    assert lab.leftovers() == []
    # Once unregistered the name is exempt no more.
    assert not lab_namespaces.exempt(([ip, "netns", "exec", ns, *SHOW],), {"env": env})
