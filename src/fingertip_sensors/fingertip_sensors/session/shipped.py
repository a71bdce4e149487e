"""The run files shipped with the package (share/fingertip_sensors/sessions/*.yaml)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["resolve_run_file", "sessions_dir", "shipped_run_files"]


def sessions_dir() -> Path:
    """share/fingertip_sensors/sessions of the install on AMENT_PREFIX_PATH, else the source tree's."""
    for prefix in (p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p):
        folder = Path(prefix) / "share/fingertip_sensors/sessions"
        if folder.is_dir():
            return folder
    return Path(__file__).resolve().parents[2] / "sessions"


def shipped_run_files() -> list[Path]:
    return sorted(sessions_dir().glob("*.yaml"))


def resolve_run_file(name: str) -> Path:
    """A path as given, or the shipped run file of that name (``bag_paper`` or ``bag_paper.yaml``)."""
    path = Path(name).expanduser()
    if path.exists() or "/" in name:
        return path
    shipped = sessions_dir() / (name if name.endswith(".yaml") else f"{name}.yaml")
    return shipped if shipped.is_file() else path
