"""rosbag2 bags without rosbag2 and without ROS: reading (MCAP and sqlite3, salvage of truncated
MCAP), writing (incremental MCAP), message types, playback planning, QoS between bags and the
graph, and the generator of the bundled synthetic bags (``python -m fingertip_sensors.bags.generator``)."""

from fingertip_sensors.bags.playback import PlaybackClock, select_topics
from fingertip_sensors.bags.reader import Bag, BagError, open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore
from fingertip_sensors.bags.writer import McapBagWriter

__all__ = [
    "Bag",
    "BagError",
    "McapBagWriter",
    "PlaybackClock",
    "interface_dirs",
    "make_typestore",
    "open_bag",
    "select_topics",
]
