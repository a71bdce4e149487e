"""The multi-host tests' observer: one rclpy node in a lab namespace that logs what it sees.

    python _peer.py --name NAME --out FILE [--count TOPIC --qos best_effort|keep_all [--poll S]]
                    [--talk TOPIC --rate HZ] [--warnings] [--expect-nodes N1,N2]
                    [--expect-subscriber TOPIC] [--expect-publisher TOPIC] [--graph-period S]
                    [--repair-graph]

* ``--count``: every WrenchStamped of TOPIC (raw, so cheap at 1 kHz): arrival (CLOCK_MONOTONIC
  [ns], shared by every namespace of the machine) and header stamp [ns]; ``--work-us`` makes it a
  slow consumer that spends that long on each. With ``--poll S`` the peer takes the waiting
  messages itself every S seconds instead of one executor wake per message (which cost this
  machine a fifth of a core per 1 kHz stream, as much as the slip detector it measures), and
  each one's arrival is the time DDS received it and ``sources_ns`` the time its writer sent it
  (the rmw's message info, both CLOCK_REALTIME, logged as CLOCK_MONOTONIC), exact however late
  the peer takes it.
* ``--talk``: publishes a WrenchStamped on TOPIC at HZ (reliable, keep last 100), stamped with
  the wall clock.
* ``--warnings``: every ``fingertip/slip_warning``: arrival (monotonic [ns]: when DDS received it,
  from the rmw's message info), stamp, kind, source.
* ``--expect-*``: the graph is "whole" while every named node is visible and the topics have a
  subscriber / publisher; each change of that is logged with its monotonic time, polled every
  ``--graph-period`` (5 ms).
* ``--repair-graph``: runs ``fingertip_model.ros.graph.GraphRepair`` as the suite's nodes do (the
  count of its republications goes to FILE).

Progress (counts, whole) is rewritten to FILE.status every 0.1 s; everything goes to FILE at
SIGINT/SIGTERM, then the peer exits 0.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import time
from pathlib import Path
from typing import Any

import rclpy
from fingertip_model.ros.graph import GraphRepair
from fingertip_model.ros.polling import Polled
from fingertip_model.ros.qos import EVENTS
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from fingertip_model import topics
from fingertip_msgs.msg import SlipWarning

QOS = {
    "best_effort": QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                              history=HistoryPolicy.KEEP_LAST),
    "keep_all": QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL),
    # Only the newest: what it takes is fresh even when the loaded machine holds this process up.
    "latest": QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST),
}


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--name", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--count")
    parser.add_argument("--qos", default="best_effort", choices=sorted(QOS))
    parser.add_argument("--work-us", type=float, default=0.0)
    parser.add_argument("--poll", type=float, default=0.0)
    parser.add_argument("--graph-period", type=float, default=0.005)
    parser.add_argument("--talk")
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--warnings", action="store_true")
    parser.add_argument("--expect-nodes", default="")
    parser.add_argument("--expect-subscriber", default="")
    parser.add_argument("--expect-publisher", default="")
    parser.add_argument("--repair-graph", action="store_true")
    args = parser.parse_args()

    stop = False

    def on_signal(signum: int, frame: Any) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node(args.name)
    repair = GraphRepair(node) if args.repair_graph else None
    arrivals: list[int] = []
    stamps: list[int] = []
    sources: list[int] = []
    # The rmw's message info is CLOCK_REALTIME; the logs are CLOCK_MONOTONIC, which every namespace
    # and the test share. The offset does not move over a test's minute (no clock is stepped here).
    realtime_to_monotonic = time.monotonic_ns() - time.time_ns()
    warnings: list[dict[str, Any]] = []
    graph: list[tuple[int, bool, str]] = []
    unpack = struct.Struct("<iI").unpack_from

    work_s = args.work_us * 1e-6
    if args.count:
        def on_wrench(data: bytes) -> None:
            arrivals.append(time.monotonic_ns())
            sec, nsec = unpack(data, 4)  # after the 4-byte CDR encapsulation: header.stamp
            stamps.append(sec * 1_000_000_000 + nsec)
            if work_s:
                time.sleep(work_s)  # a slow consumer

        if args.poll > 0:
            polled = node.create_subscription(WrenchStamped, args.count, on_wrench, QOS[args.qos], raw=True,
                                              callback_group=Polled())

            def take_counted() -> None:
                with polled.handle:
                    while (taken := polled.handle.take_message(polled.msg_type, True)) is not None:
                        data, info = taken
                        arrivals.append(info["received_timestamp"] + realtime_to_monotonic)
                        sources.append(info["source_timestamp"] + realtime_to_monotonic)
                        sec, nsec = unpack(data, 4)
                        stamps.append(sec * 1_000_000_000 + nsec)

            node.create_timer(args.poll, take_counted)
        else:
            node.create_subscription(WrenchStamped, args.count, on_wrench, QOS[args.qos], raw=True)
    if args.warnings:
        def on_warning(msg: SlipWarning, info: Any) -> None:
            warnings.append({"arrival_ns": info["received_timestamp"] + realtime_to_monotonic,
                             "stamp_ns": msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                             "kind": int(msg.kind), "source": int(msg.source)})

        node.create_subscription(SlipWarning, topics.SLIP_WARNING, on_warning, EVENTS)

    if args.talk:
        publisher = node.create_publisher(WrenchStamped, args.talk, 100)

        def talk() -> None:
            msg = WrenchStamped()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = "talk"
            publisher.publish(msg)

        node.create_timer(1.0 / args.rate, talk)

    expected_nodes = [n for n in args.expect_nodes.split(",") if n]

    def missing() -> str:
        """What keeps the graph from being whole ("" when it is)."""
        names = {name for name, _ in node.get_node_names_and_namespaces()}
        absent = [n for n in expected_nodes if n not in names]
        if args.expect_subscriber and not node.get_subscriptions_info_by_topic(args.expect_subscriber):
            absent.append(f"subscriber of {args.expect_subscriber}")
        if args.expect_publisher and not node.get_publishers_info_by_topic(args.expect_publisher):
            absent.append(f"publisher of {args.expect_publisher}")
        return ", ".join(absent)

    watch = bool(expected_nodes or args.expect_subscriber or args.expect_publisher)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    out = Path(args.out)
    status = out.with_name(out.name + ".status")
    next_graph = next_status = time.monotonic()
    while not stop:
        executor.spin_once(timeout_sec=min(args.graph_period, 0.02) if watch else 0.02)
        now = time.monotonic()
        if watch and now >= next_graph:
            next_graph = now + args.graph_period
            lack = missing()
            if not graph or graph[-1][2] != lack:
                graph.append((time.monotonic_ns(), not lack, lack))
        if now >= next_status:
            next_status = now + 0.1
            tmp = status.with_suffix(".tmp")
            tmp.write_text(json.dumps({"count": len(arrivals), "warnings": len(warnings),
                                       "whole": graph[-1][1] if graph else None}))
            os.replace(tmp, status)
    if args.count and args.poll > 0:
        take_counted()  # what came since the last tick
    out.write_text(json.dumps({"arrivals_ns": arrivals, "stamps_ns": stamps, "sources_ns": sources,
                               "warnings": warnings,
                               "graph": graph, "republished": repair.republished if repair else None}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
