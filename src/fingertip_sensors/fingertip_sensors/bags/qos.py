"""QoS between bags and the graph: the suite's choices (``fingertip_model.topics``) as the profiles
a bag stores, and the choice a replay or a recording makes from the profiles a bag or the graph
offers. Pure Python; ``fingertip_model.ros.qos.profile`` makes rclpy profiles of the choices.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import yaml
from fingertip_model.topics import QosChoice
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

__all__ = [
    "REPLAY_FALLBACK",
    "load_qos_overrides",
    "publisher_choice",
    "rosbags_qos",
    "subscription_choice",
]

# What a replay offers for a topic whose bag recorded no usable history: the suite's sensor-driver
# profile, deep enough for a second of two 1 kHz streams, because a reliable keep-last writer drops
# what a slow reader has not acknowledged once its history is full.
REPLAY_FALLBACK: Final = QosChoice("reliable", 1000)

_NO_TIME = QosTime(0, 0)


def rosbags_qos(choice: QosChoice) -> Qos:
    """The profile a bag stores for a publisher that made ``choice`` (no deadline, lifespan or lease)."""
    return Qos(
        QosHistory.KEEP_ALL if choice.depth == 0 else QosHistory.KEEP_LAST,
        choice.depth,
        QosReliability.RELIABLE if choice.reliability == "reliable" else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if choice.durability == "transient_local" else QosDurability.VOLATILE,
        _NO_TIME,
        _NO_TIME,
        QosLiveliness.AUTOMATIC,
        _NO_TIME,
        False,
    )


def publisher_choice(offer: Qos | None) -> QosChoice:
    """What a replay offers for a topic recorded with ``offer`` (None: the bag recorded none).

    Reliability and durability are replayed as recorded; a best-available policy, which for a
    publisher means the stricter one, is replayed as that. Deadline, lifespan and liveliness are
    left at their defaults, as rosbag2 does, since they do not decide whether a message is
    delivered. The graph does not carry history and depth, so a bag recorded from discovery data
    holds UNKNOWN/0 there (rosbag2 records the same): such topics get ``REPLAY_FALLBACK``'s depth.
    """
    if offer is None:
        return REPLAY_FALLBACK
    if offer.history == QosHistory.KEEP_ALL:
        depth = 0
    elif offer.history == QosHistory.KEEP_LAST and offer.depth >= 1:
        depth = offer.depth
    else:
        depth = REPLAY_FALLBACK.depth
    best_effort = offer.reliability == QosReliability.BEST_EFFORT
    transient = offer.durability in (QosDurability.TRANSIENT_LOCAL, QosDurability.BEST_AVAILABLE)
    return QosChoice("best_effort" if best_effort else "reliable", depth,
                     "transient_local" if transient else "volatile")


def subscription_choice(offers: Sequence[Qos], depth: int) -> QosChoice:
    """What a recorder requests from the publishers' ``offers``, keeping the last ``depth``.

    As rosbag2 does: reliable, or transient local, only when every publisher offers it, so that
    every publisher matches.
    """
    reliable = all(o.reliability == QosReliability.RELIABLE for o in offers)
    transient = all(o.durability == QosDurability.TRANSIENT_LOCAL for o in offers)
    return QosChoice("reliable" if reliable else "best_effort", depth,
                     "transient_local" if transient else "volatile")


# --- QoS override files (``--qos-profile-overrides-path`` of ros2 bag play and record) -----------

_ENUMS: Final[dict[str, dict[str, Any]]] = {
    "history": {"keep_last": QosHistory.KEEP_LAST, "keep_all": QosHistory.KEEP_ALL,
                "system_default": QosHistory.SYSTEM_DEFAULT},
    "reliability": {"reliable": QosReliability.RELIABLE, "best_effort": QosReliability.BEST_EFFORT,
                    "system_default": QosReliability.SYSTEM_DEFAULT},
    "durability": {"volatile": QosDurability.VOLATILE, "transient_local": QosDurability.TRANSIENT_LOCAL,
                   "system_default": QosDurability.SYSTEM_DEFAULT},
    "liveliness": {"automatic": QosLiveliness.AUTOMATIC, "manual_by_topic": QosLiveliness.MANUAL_BY_TOPIC,
                   "system_default": QosLiveliness.SYSTEM_DEFAULT},
}
_TIMES: Final = ("deadline", "lifespan", "liveliness_lease_duration")
# What a key left out of an override takes: rclcpp's default profile (keep last 10, reliable,
# volatile), as rosbag2 starts from it.
_OVERRIDE_BASE: Final = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
                            _NO_TIME, _NO_TIME, QosLiveliness.AUTOMATIC, _NO_TIME, False)


def load_qos_overrides(path: str | Path) -> dict[str, Qos]:
    """Per-topic profiles from a rosbag2 QoS override file; raise ``ValueError`` naming the file,
    the topic, the key and what is allowed.

    The file maps absolute topic names to profiles with the keys of rosbag2's files: ``history``,
    ``depth``, ``reliability``, ``durability``, ``deadline``, ``lifespan``, ``liveliness``,
    ``liveliness_lease_duration`` (``{sec: S, nsec: N}``) and ``avoid_ros_namespace_conventions``.
    """
    file = Path(path)
    try:
        data = yaml.safe_load(file.read_text())
    except OSError as err:
        raise ValueError(f"QoS override file {str(file)!r} cannot be read: {err.strerror}") from err
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ValueError(f"QoS override file {str(file)!r} is not YAML{where}") from err
    if not isinstance(data, dict):
        raise ValueError(f"QoS override file {str(file)!r}: expected a mapping of topic names to profiles")
    out: dict[str, Qos] = {}
    for topic, profile in data.items():
        where = f"QoS override file {str(file)!r}, topic {topic!r}"
        if not isinstance(topic, str) or not topic.startswith("/"):
            raise ValueError(f"{where}: expected an absolute topic name")
        if not isinstance(profile, dict):
            raise ValueError(f"{where}: expected a mapping of QoS keys")
        out[topic] = _override(where, profile)
    return out


def _override(where: str, profile: dict[str, Any]) -> Qos:
    known = {*_ENUMS, *_TIMES, "depth", "avoid_ros_namespace_conventions"}
    if unknown := sorted(set(profile) - known):
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed are {', '.join(sorted(known))}")
    values: dict[str, Any] = _OVERRIDE_BASE._asdict()
    for key, choices in _ENUMS.items():
        if key in profile:
            value = str(profile[key]).lower()
            if value not in choices:
                raise ValueError(f"{where}: {key}={profile[key]!r}; allowed is one of {', '.join(choices)}")
            values[key] = choices[value]
    if "depth" in profile:
        depth = profile["depth"]
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
            raise ValueError(f"{where}: depth={depth!r}; allowed is an integer >= 0")
        values["depth"] = depth
    for key in _TIMES:
        if key in profile:
            value = profile[key]
            ok = isinstance(value, dict) and set(value) <= {"sec", "nsec"} and all(
                isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value.values())
            if not ok:
                raise ValueError(
                    f"{where}: {key}={value!r}; allowed is {{sec: S, nsec: N}} with integers >= 0")
            values[key] = QosTime(value.get("sec", 0), value.get("nsec", 0))
    if "avoid_ros_namespace_conventions" in profile:
        flag = profile["avoid_ros_namespace_conventions"]
        if not isinstance(flag, bool):
            raise ValueError(f"{where}: avoid_ros_namespace_conventions={flag!r}; allowed is true or false")
        values["avoid_ros_namespace_conventions"] = flag
    return Qos(**values)
