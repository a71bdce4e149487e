"""What `ros2 run PKG EXE` resolves: the ament index entry and install/<pkg>/lib/<pkg>/<exe>."""

from __future__ import annotations

import ast
import os
import subprocess
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix

ROOT = Path(__file__).resolve().parents[1]
PYTHON_PACKAGES = ["fingertip_model", "fingertip_sensors"]


def _console_scripts(package: str) -> list[str]:
    """Executable names declared in a package's setup.py (read, not imported: it calls setup())."""
    tree = ast.parse((ROOT / "src" / package / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "entry_points":
            entry_points = ast.literal_eval(node.value)
            return [spec.split("=")[0].strip() for spec in entry_points["console_scripts"]]
    raise AssertionError(f"{package}/setup.py declares no entry_points")


@pytest.mark.parametrize("package", [*PYTHON_PACKAGES, "fingertip_msgs"])
def test_package_is_in_the_ament_index(package: str) -> None:
    prefix = Path(get_package_prefix(package))
    assert prefix == ROOT / "install" / package
    assert (prefix / "share/ament_index/resource_index/packages" / package).is_file()


@pytest.mark.parametrize(
    ("package", "exe"), [(p, e) for p in PYTHON_PACKAGES for e in _console_scripts(p)]
)
def test_executable_is_installed_where_ros2_run_looks(package: str, exe: str) -> None:
    path = ROOT / "install" / package / "lib" / package / exe
    assert path.is_file(), f"{path} missing"
    assert os.access(path, os.X_OK), f"{path} not executable"


def test_ros2run_shim_resolves_through_the_index(ros_env: dict[str, str]) -> None:
    # The shim must find the executable through AMENT_PREFIX_PATH and refuse unknown names clearly.
    bad = subprocess.run([ROOT / "scripts/ros2run", "fingertip_model", "no_such_exe"], env=ros_env,
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 1
    assert "has no executable 'no_such_exe'" in bad.stderr and "fingertip-sim" in bad.stderr
    missing = subprocess.run([ROOT / "scripts/ros2run", "no_such_pkg", "x"], env=ros_env,
                             capture_output=True, text=True, check=False)
    assert missing.returncode == 1 and "not found in the ament index" in missing.stderr
