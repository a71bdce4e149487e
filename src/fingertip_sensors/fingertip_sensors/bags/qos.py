"""QoS between bags and the graph: the suite's choices (``fingertip_model.topics``) as the profiles
a bag stores. Pure Python; ``fingertip_model.ros.qos.profile`` makes rclpy profiles of the choices.
"""

from __future__ import annotations

from fingertip_model.topics import QosChoice
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

__all__ = ["rosbags_qos"]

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
