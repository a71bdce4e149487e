"""The set-up step: idempotent, and a broken environment stops it with a one-line reason.

The failure cases run a copy of scripts/setup in a scratch workspace, so the real .venv and
build are never touched.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# The few tools scripts/setup needs besides Python, for a PATH that holds no Python at all.
_TOOLS = ["bash", "flock", "sha256sum", "cut", "cat", "mkdir", "sed", "grep", "tail", "find", "sort",
          "xargs", "dirname", "tr", "echo", "env"]


def _scratch_workspace(tmp_path: Path) -> Path:
    ws = tmp_path / "ws"
    (ws / "scripts").mkdir(parents=True)
    shutil.copy2(ROOT / "scripts/setup", ws / "scripts/setup")
    shutil.copy2(ROOT / "requirements.lock", ws / "requirements.lock")
    return ws


def _run(
    cmd: list[str | Path], env: dict[str, str], timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout, check=False)


def test_second_run_does_nothing_and_says_so() -> None:
    # The test command ran the set-up before pytest started, so this is at least the second run.
    first = _run([ROOT / "scripts/setup"], dict(os.environ))
    assert first.returncode == 0, first.stderr
    second = _run([ROOT / "scripts/setup"], dict(os.environ))
    assert second.returncode == 0, second.stderr
    assert "nothing to do" in second.stdout
    assert "installing" not in second.stdout and "building" not in second.stdout


def test_no_python_311_is_named(tmp_path: Path) -> None:
    ws = _scratch_workspace(tmp_path)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in _TOOLS:
        found = shutil.which(tool)
        assert found, tool
        (bin_dir / tool).symlink_to(found)
    env = {"PATH": str(bin_dir), "HOME": str(tmp_path)}
    result = _run([str(bin_dir / "bash"), ws / "scripts/setup"], env)
    assert result.returncode == 1
    assert "setup: FAILED: no Python 3.11 found" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (ws / ".venv").exists()


def test_unreachable_registry_is_named(tmp_path: Path) -> None:
    ws = _scratch_workspace(tmp_path)
    env = dict(os.environ)
    for key in [k for k in env if k.startswith("PIP_") or k in ("VIRTUAL_ENV", "PYTHONPATH")]:
        del env[key]
    # A closed port on loopback: pip's connection is refused at once, nothing leaves the machine.
    env.update(PIP_CONFIG_FILE=os.devnull, PIP_INDEX_URL="http://127.0.0.1:9/simple",
               PIP_RETRIES="0", PIP_TIMEOUT="2", FINGERTIP_PYTHON=sys.executable)
    result = _run([ws / "scripts/setup"], env)
    assert result.returncode == 1
    assert "setup: FAILED: pip could not install requirements.lock" in result.stderr
    assert "package registry (PyPI) could not be reached" in result.stderr


@pytest.mark.slow
def test_failed_build_is_named(tmp_path: Path) -> None:
    ws = _scratch_workspace(tmp_path)
    # Reuse the real, complete venv (read only here: nothing to install, nothing to repair).
    (ws / ".venv").symlink_to(ROOT / ".venv")
    (ws / ".setup").mkdir()
    shutil.copy2(ROOT / ".setup/deps.stamp", ws / ".setup/deps.stamp")
    msgs = ws / "src/fingertip_msgs"
    shutil.copytree(ROOT / "src/fingertip_msgs", msgs)
    (msgs / "msg/SlipEvent.msg").write_text("not_a_type field_with no_syntax = = =\n")
    env = dict(os.environ)
    result = _run([ws / "scripts/setup"], env)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "setup: FAILED: colcon build failed" in result.stderr
    assert "fingertip_msgs" in result.stderr
    assert (ws / ".setup/build.log").is_file()
    assert not (ws / ".setup/build.stamp").exists()
