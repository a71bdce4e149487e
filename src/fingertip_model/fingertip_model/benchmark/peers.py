"""Finding, and on request installing, the peers (MuJoCo, Siconos). Benchmark dependencies only.

Nothing is installed unless asked (``install=True``, the benchmark's ``--install``): a peer
that is not there is reported as skipped, with the reason and how to get it. Asked, MuJoCo
goes into the interpreter running the benchmark (the project's .venv) with pip, at the pinned
version, and Siconos comes from Debian (``apt-get install -y python3-siconos``) for the system
Python; when an install is impossible (no network, not root) the peer is skipped with the
installer's own message, and the run goes on without it.
"""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
from collections.abc import Callable

from fingertip_model.benchmark.peer_mujoco import MujocoSettings, mujoco_version
from fingertip_model.benchmark.peer_siconos import siconos_status
from fingertip_model.benchmark.records import PeerInfo, Peers

__all__ = ["MUJOCO_PIN", "prepare_peers"]

MUJOCO_PIN = "mujoco==3.3.7"


def _tail(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "no output"


def _mujoco(install: bool, log: Callable[[str], None]) -> PeerInfo:
    info: PeerInfo = {"pin": MUJOCO_PIN, "installed_now": False}
    if mujoco_version() is None and not install:
        info["message"] = f"not installed ({MUJOCO_PIN}; the benchmark installs it with --install)"
    if mujoco_version() is None and install:
        log(f"  installing {MUJOCO_PIN} into {sys.prefix} ...")
        proc = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", MUJOCO_PIN],
                              capture_output=True, text=True, check=False, timeout=600)
        if proc.returncode != 0:
            info["message"] = f"pip install {MUJOCO_PIN} failed: {_tail(proc.stderr)}"
        else:
            info["installed_now"] = True
            importlib.invalidate_caches()
    version = mujoco_version()
    info["available"] = version is not None
    info["status"] = "ok" if version is not None else "skipped"
    info["version"] = version
    if version is None and "message" not in info:
        info["message"] = "not importable after the install"
    info["settings"] = MujocoSettings().to_json()
    return info


def _siconos(install: bool, log: Callable[[str], None]) -> PeerInfo:
    info: PeerInfo = {"package": "python3-siconos (Debian)", "installed_now": False}
    ok, detail = siconos_status()
    if not ok and not install:
        info["message"] = (f"not installed ({detail}; the benchmark installs python3-siconos with "
                           "apt-get with --install)")
    if not ok and install:
        if shutil.which("apt-get") is None:
            info["message"] = "apt-get not found: python3-siconos cannot be installed here"
        elif hasattr(os, "geteuid") and os.geteuid() != 0:
            info["message"] = "not root: cannot run apt-get install -y python3-siconos"
        else:
            log("  installing python3-siconos with apt-get ...")
            proc = subprocess.run(["apt-get", "install", "-y", "python3-siconos"], capture_output=True,
                                  text=True, check=False, timeout=900,
                                  env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"})
            if proc.returncode != 0:
                info["message"] = f"apt-get install -y python3-siconos failed: {_tail(proc.stderr)}"
            else:
                info["installed_now"] = True
            ok, detail = siconos_status()
    info["available"] = ok
    info["status"] = "ok" if ok else "skipped"
    if ok:
        info["version"] = detail
    else:
        info.setdefault("message", detail)
    info["settings"] = {"integrator": "MoreauJeanOSI", "one_step_problem": "Relay (Lemke)",
                        "nonsmooth_law": "RelayNSL per end, bounds +-h mu F_n (impulses)"}
    return info


def prepare_peers(*, install: bool, log: Callable[[str], None]) -> Peers:
    """The peers' versions and settings, or why each is skipped; installs missing ones if asked."""
    return {"mujoco": _mujoco(install, log), "siconos": _siconos(install, log)}
