"""Node names back in the graph after an outage longer than the participants' lease.

The rmw keeps the node names of a remote process apart from its endpoints: each process
publishes its nodes and their endpoints on ``ros_discovery_info`` (reliable, transient local,
keep last 1) whenever one of its entities is created or destroyed, and a process drops what it
holds of a remote one when that participant's lease runs out. Once the link is back, the
endpoints return through DDS discovery, but the node names do not: Fast DDS's reader of
``ros_discovery_info`` keeps, for a writer it lost by lease, the sequence number it last
delivered (``RTPSReader::may_remove_history_record`` refuses when ``removed_by_lease``), so the
remote writer's one stored sample, delivered before the outage, is taken as received and not
delivered again. Until that process creates or destroys an entity, its endpoints show with the
node name ``_NODE_NAME_UNKNOWN_``.

``GraphRepair`` answers that from the other side: when a process sees a node appear, by its
``/rosout`` or ``/parameter_events`` publisher (every rclpy and rclcpp node has them), it creates
and destroys a hidden publisher, which makes its rmw publish its own entities again with a new
sequence number, which every matched reader takes, also one that still holds the old record.
After a cut each host sees the other's nodes appear again, so each republishes its own: both
views are whole again. (Waiting instead until a view shows unnamed publishers races: the other
host's republication can repair this view before this process has looked twice, and then
nothing repairs the other one.) It cannot help a view of a process that does not run it, nor a
host that dropped the other while the other did not drop it.
"""

from __future__ import annotations

import time

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.timer import Timer
from std_msgs.msg import Empty

__all__ = ["GraphRepair", "node_publishers"]

# Every node publishes on these: a new publisher there is a node that appeared.
_EVERY_NODE = ("/rosout", "/parameter_events")
# Hidden (a name part starting with _): left out of topic lists and of recorders' "all".
_REFRESH_TOPIC = "/_fingertip/graph_refresh"


def node_publishers(node: Node) -> set[bytes]:
    """The gids of the ``/rosout`` and ``/parameter_events`` publishers in ``node``'s view."""
    return {bytes(info.endpoint_gid) for topic in _EVERY_NODE
            for info in node.get_publishers_info_by_topic(topic)}


class GraphRepair:
    """Republish this process's entities when ``node`` sees another node appear.

    Looked at every ``period_s`` (the first look only sets what is there: a process that starts
    is announced anyway); republications are at least ``min_interval_s`` apart, and nodes that
    appear meanwhile are answered by the next one.
    """

    def __init__(self, node: Node, period_s: float = 0.2, min_interval_s: float = 0.5) -> None:
        self._node = node
        self._interval_ns = round(min_interval_s * 1e9)
        self._seen: set[bytes] | None = None
        self._pending = False
        self._next_ns = 0
        self.republished = 0
        # The steady clock: with use_sim_time a ROS-time timer would stand still without /clock.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer: Timer = node.create_timer(period_s, self.check, clock=steady)

    def check(self) -> None:
        """One look at the graph; republish when a node appeared and the interval allows."""
        now_seen = node_publishers(self._node)
        if self._seen is not None and now_seen - self._seen:
            self._pending = True
        self._seen = now_seen
        now = time.monotonic_ns()
        if not self._pending or now < self._next_ns:
            return
        self._pending = False
        self._next_ns = now + self._interval_ns
        publisher = self._node.create_publisher(Empty, _REFRESH_TOPIC, 1)
        self._node.destroy_publisher(publisher)
        self.republished += 1
