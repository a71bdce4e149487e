"""A separate ROS process for the message round-trip test.

    python _msg_peer.py pub      publish each sample once (transient local) and keep serving
    python _msg_peer.py sub      print each received message as one JSON line {type, cdr_hex}

The subscriber prints the raw CDR bytes it received, so the test decodes them itself and
compares every field against the sample it built in its own process.
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from _msg_samples import samples
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
DEADLINE_S = 30.0


def main() -> int:
    role = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node(f"msg_roundtrip_{role}")
    msgs = samples()
    start = time.monotonic()
    if role == "pub":
        pubs = {name: node.create_publisher(type(m), f"roundtrip/{name}", QOS) for name, m in msgs.items()}
        for name, m in msgs.items():
            pubs[name].publish(m)
        while time.monotonic() - start < DEADLINE_S:
            rclpy.spin_once(node, timeout_sec=0.1)
        return 0
    got: set[str] = set()

    def make_cb(name: str):  # type: ignore[no-untyped-def]
        def cb(raw: bytes) -> None:
            if name not in got:
                got.add(name)
                print(json.dumps({"type": name, "cdr_hex": raw.hex()}), flush=True)
        return cb

    subs = [node.create_subscription(type(m), f"roundtrip/{name}", make_cb(name), QOS, raw=True)
            for name, m in msgs.items()]
    while len(got) < len(msgs) and time.monotonic() - start < DEADLINE_S:
        rclpy.spin_once(node, timeout_sec=0.1)
    del subs
    node.destroy_node()
    rclpy.shutdown()
    return 0 if len(got) == len(msgs) else 1


if __name__ == "__main__":
    sys.exit(main())
