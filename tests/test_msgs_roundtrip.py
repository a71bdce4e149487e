"""Each fingertip_msgs message crosses a real DDS graph on loopback between two processes intact."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest
from _msg_samples import samples
from rclpy.serialization import deserialize_message

pytestmark = pytest.mark.ros
HERE = Path(__file__).parent


def _same(a: Any, b: Any, path: str) -> list[str]:
    """Differences between two message values, NaN equal to NaN, recursing into messages."""
    if hasattr(a, "get_fields_and_field_types"):
        out: list[str] = []
        for field in a.get_fields_and_field_types():
            out += _same(getattr(a, field), getattr(b, field), f"{path}.{field}")
        return out
    if isinstance(a, str | bytes) or (not isinstance(a, Sequence) and not hasattr(a, "__len__")):
        if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
            return []
        return [] if a == b and type(a) is type(b) else [f"{path}: sent {a!r}, received {b!r}"]
    a, b = list(a), list(b)
    if len(a) != len(b):
        return [f"{path}: sent {len(a)} elements, received {len(b)}"]
    return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in _same(x, y, f"{path}[{i}]")]


def test_samples_set_every_field() -> None:
    # A field left at its default would round-trip trivially and prove nothing.
    for name, msg in samples().items():
        default = type(msg)()
        for field in msg.get_fields_and_field_types():
            differs = _same(getattr(msg, field), getattr(default, field), field)
            assert differs, f"{name}.{field} left at default"


def test_every_message_round_trips_between_processes(ros_env: dict[str, str]) -> None:
    pub = subprocess.Popen([sys.executable, str(HERE / "_msg_peer.py"), "pub"], env=ros_env, cwd=HERE)
    try:
        sub = subprocess.run(
            [sys.executable, str(HERE / "_msg_peer.py"), "sub"],
            env=ros_env, cwd=HERE, capture_output=True, text=True, timeout=60, check=False,
        )
    finally:
        pub.terminate()
        pub.wait(timeout=10)
    assert sub.returncode == 0, f"subscriber did not receive every message:\n{sub.stdout}\n{sub.stderr}"
    expected = samples()
    received = {}
    for line in sub.stdout.splitlines():
        record = json.loads(line)
        msg_type = type(expected[record["type"]])
        received[record["type"]] = deserialize_message(bytes.fromhex(record["cdr_hex"]), msg_type)
    assert set(received) == set(expected)
    for name, msg in expected.items():
        assert _same(msg, received[name], name) == []
