"""QoS between bags and the graph: the suite's choices (``fingertip_model.topics``) as the profiles
a bag stores, and the choice a replay or a recording makes from the profiles a bag or the graph
offers. Pure Python; ``fingertip_model.ros.qos.profile`` makes rclpy profiles of the choices.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

from fingertip_model.topics import QosChoice
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

__all__ = ["REPLAY_FALLBACK", "publisher_choice", "rosbags_qos", "subscription_choice"]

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
