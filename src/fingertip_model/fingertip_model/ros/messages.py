"""The Python class of a ROS message type named as the graph and bags name it (``pkg/msg/Name``)."""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["message_class"]


def message_class(msgtype: str) -> Any:
    """The class of ``msgtype``; ``LookupError`` naming the type when its Python interface is missing."""
    package, _, name = msgtype.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError) as err:
        raise LookupError(f"message type {msgtype!r} has no installed Python interface ({err})") from err
