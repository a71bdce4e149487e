"""A raw subscriber in a process of its own that keeps what it receives.

Checks a replay from outside the replaying process: it subscribes raw (no deserialisation),
stamps each arrival with ``time.monotonic_ns``, and on exit writes ``(topic, arrival_ns, bytes)``
records to a pickle file. Run ``python -m fingertip_sensors.benchmark.probe --help``.
The replay benchmark measures with it; the replay and record tests use it as their receiver.
"""

from __future__ import annotations

import argparse
import pickle
import signal
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

import rclpy
from fingertip_model.ros import qos
from fingertip_model.ros.messages import message_class
from fingertip_model.topics import QosChoice
from rclpy.signals import SignalHandlerOptions

# Keep-all reliable: the probe must not be the one that drops messages.
_KEEP_ALL = qos.profile(QosChoice("reliable", 0))


def main(argv: list[str] | None = None) -> int:
    """Subscribe, wait for ``--expect`` messages or ``--timeout``, save them; exit 0 when all came."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--topic", action="append", required=True, help="TOPIC=pkg/msg/Type, repeatable")
    parser.add_argument(
        "--expect", type=int, default=0, help="stop after this many messages (0: until timeout)"
    )
    parser.add_argument("--timeout", type=float, default=30.0, help="give up after this long [s]")
    parser.add_argument("--out", type=Path, required=True, help="pickle file for the received records")
    parser.add_argument("--ready", type=Path, help="touch this file once subscribed")
    args = parser.parse_args(argv)

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bag_probe")
    received: list[tuple[str, int, bytes]] = []
    stop = False

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    for spec in args.topic:
        topic, _, msgtype = spec.partition("=")
        cls = message_class(msgtype)

        def _cb(data: Any, topic: str = topic) -> None:
            received.append((topic, time.monotonic_ns(), bytes(data)))

        node.create_subscription(cls, topic, _cb, _KEEP_ALL, raw=True)
    from rclpy.experimental import EventsExecutor  # noqa: PLC0415  # the fast executor keeps up at 40 kHz

    executor = EventsExecutor()
    executor.add_node(node)
    if args.ready:
        args.ready.write_text("ready")
    deadline = time.monotonic() + args.timeout
    while not stop and time.monotonic() < deadline and not (args.expect and len(received) >= args.expect):
        executor.spin_once(timeout_sec=0.05)
    args.out.write_bytes(pickle.dumps(received))
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if not args.expect or len(received) >= args.expect else 3


if __name__ == "__main__":
    sys.exit(main())
