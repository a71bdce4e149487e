"""rclpy QoS profiles for the suite's streams (the choices themselves are ``fingertip_model.topics``)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from fingertip_model import topics

__all__ = ["EVENTS", "LATCHED", "SENSOR_PUBLISHER", "SENSOR_SUBSCRIBER", "profile"]


def profile(choice: topics.QosChoice) -> QoSProfile:
    """The rclpy profile of a QoS choice; depth 0 means keep all."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if choice.depth == 0 else HistoryPolicy.KEEP_LAST,
        depth=max(choice.depth, 1),
        reliability=(ReliabilityPolicy.RELIABLE if choice.reliability == "reliable"
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=DurabilityPolicy.TRANSIENT_LOCAL if choice.durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


SENSOR_PUBLISHER = profile(topics.SENSOR_PUBLISHER)
SENSOR_SUBSCRIBER = profile(topics.SENSOR_SUBSCRIBER)
EVENTS = profile(topics.EVENTS)
LATCHED = profile(topics.LATCHED)
