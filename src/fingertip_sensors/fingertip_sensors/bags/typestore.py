"""Message types for bags: a ``rosbags`` typestore holding the ROS 2 Kilted types, the suite's own
``.msg`` files and the definitions stored in a bag.

Replay needs a definition only to validate a bag (a type nobody can describe cannot be checked or
decoded); record needs one to write it into the MCAP schema so that other tools can decode the bag.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from fingertip_sensors.bags.reader import Bag, BagError

__all__ = [
    "interface_dirs",
    "make_typestore",
    "message_definition",
    "register_bag_types",
    "register_msg_files",
    "unknown_types",
]


def interface_dirs(prefixes: Iterable[str | Path] | None = None) -> list[Path]:
    """``share/<package>/msg`` folders under the ament prefixes (``AMENT_PREFIX_PATH`` when None)."""
    if prefixes is None:
        prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    found: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / "share"
        if share.is_dir():
            found.extend(sorted(d for d in share.glob("*/msg") if d.is_dir()))
    return found


def make_typestore(msg_dirs: Sequence[Path] = ()) -> Typestore:
    """The ROS 2 Kilted typestore plus every ``.msg`` file in ``msg_dirs`` it does not know yet."""
    store = get_typestore(Stores.ROS2_KILTED)
    register_msg_files(store, msg_dirs)
    return store


def register_msg_files(store: Typestore, msg_dirs: Sequence[Path]) -> list[str]:
    """Register the ``.msg`` files of ``<package>/msg`` folders; return the type names added."""
    types: dict[str, Any] = {}
    for folder in msg_dirs:
        package = folder.parent.name
        for file in sorted(folder.glob("*.msg")):
            name = f"{package}/msg/{file.stem}"
            if name not in store.fielddefs:
                types.update(get_types_from_msg(file.read_text(), name))
    return _register(store, types, "package .msg files")


def register_bag_types(store: Typestore, bag: Bag) -> list[str]:
    """Register the definitions stored in ``bag`` for types the store lacks; return the names added."""
    types: dict[str, Any] = {}
    for topic in bag.topics.values():
        if topic.msgtype in store.fielddefs or not topic.msgdef:
            continue
        try:
            if topic.msgdef_encoding == "ros2idl":
                types.update(get_types_from_idl(topic.msgdef))
            else:
                types.update(get_types_from_msg(topic.msgdef, topic.msgtype))
        except Exception as err:  # the parser raises its own error types for bad text
            raise BagError(
                f"bag {bag.path}: the stored definition of {topic.msgtype} (topic {topic.name}) "
                f"does not parse ({err}); expected ros2msg or ros2idl text"
            ) from err
    return _register(store, types, f"bag {bag.path}")


def unknown_types(store: Typestore, bag: Bag) -> dict[str, str]:
    """Topics whose type neither the store nor the bag defines, mapped to their type name."""
    return {t.name: t.msgtype for t in bag.topics.values() if t.msgtype not in store.fielddefs}


def message_definition(store: Typestore, msgtype: str) -> tuple[str, str]:
    """The rosbag2 ``ros2msg`` definition text (dependencies appended) and the RIHS01 type hash."""
    if msgtype not in store.fielddefs:
        raise BagError(
            f"message type {msgtype!r} is unknown; expected a type of ROS 2 Kilted or of a package .msg file"
        )
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)


def _register(store: Typestore, types: dict[str, Any], source: str) -> list[str]:
    new = {k: v for k, v in types.items() if k not in store.fielddefs}
    if not new:
        return []
    try:
        store.register(new)
    except Exception as err:
        raise BagError(f"cannot register message types {sorted(new)} from {source}: {err}") from err
    return sorted(new)
