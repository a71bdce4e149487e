"""What this package's tests need when they run on their own, without the workspace's root
``conftest.py``: this folder's helpers (``_polling``, ``sample_bag``) importable, and every ROS
node a test starts held on loopback in a DDS domain of its own. Inside the workspace the root
``conftest.py`` has already claimed a free domain and guards every child process; nothing here
changes what it set.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

# Before any test module imports rclpy, which reads these once.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
os.environ.pop("ROS_STATIC_PEERS", None)


@pytest.fixture
def ros_env() -> dict[str, str]:
    """The environment for a child process that starts ROS nodes: this process's, on loopback."""
    return dict(os.environ)
