"""QoS between rclpy and the bag cores (shared by bag_record and bag_replay; not an executable).

The cores speak ``rosbags.interfaces.Qos`` (what a bag stores, what an override file says); rclpy
speaks ``QoSProfile``. These two functions translate every field of one into the other.
"""

from __future__ import annotations

from typing import Any

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime


def to_rosbags(profile: QoSProfile) -> Qos:
    """The profile a bag stores for an rclpy profile (as the graph reports a publisher's)."""

    def t(duration: Any) -> QosTime:
        sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(
        QosHistory(int(profile.history)),
        int(profile.depth),
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        t(profile.deadline),
        t(profile.lifespan),
        QosLiveliness(int(profile.liveliness)),
        t(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


def to_rclpy(qos: Qos) -> QoSProfile:
    """The rclpy profile of a stored or overriding profile; zero durations mean 'not set'."""

    def d(value: QosTime) -> Duration:
        return Duration(seconds=value.sec, nanoseconds=value.nsec)

    # rosbags' policies are plain enums: their values are rclpy's.
    history = HistoryPolicy(qos.history.value) if qos.history.value in (1, 2) else HistoryPolicy.KEEP_LAST
    profile = QoSProfile(
        history=history,
        depth=max(int(qos.depth), 1),
        reliability=ReliabilityPolicy(qos.reliability.value),
        durability=DurabilityPolicy(qos.durability.value),
        liveliness=LivelinessPolicy(qos.liveliness.value),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions),
    )
    if qos.deadline.sec or qos.deadline.nsec:
        profile.deadline = d(qos.deadline)
    if qos.lifespan.sec or qos.lifespan.nsec:
        profile.lifespan = d(qos.lifespan)
    if qos.liveliness_lease_duration.sec or qos.liveliness_lease_duration.nsec:
        profile.liveliness_lease_duration = d(qos.liveliness_lease_duration)
    return profile
