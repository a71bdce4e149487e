"""bag_replay: publish a recorded bag's serialized messages on their topics, with the recorded timing.

The node only wires parameters, publishers, services and a playback thread to the pure cores
``bags.reader`` (reading), ``bags.typestore`` (validation), ``bags.playback`` (selection and
timing) and ``bags.qos`` (the offered QoS).
Bytes go out exactly as recorded (``Publisher.publish`` accepts CDR bytes), so nothing is
deserialised. See ``doc/bags.md`` for parameters, services and examples.

Exit status: 0 at the end of the bag (or on SIGINT/SIGTERM), 1 when the bag cannot be played,
2 for a bad parameter.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time
from pathlib import Path
from types import FrameType
from typing import Any

from fingertip_model.ros import qos
from fingertip_model.ros.entry import StartupError, run_node
from fingertip_model.ros.messages import message_class
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec
from rclpy.duration import Duration
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from fingertip_model import topics
from fingertip_sensors.bags.playback import (
    PlaybackClock,
    PlaybackWindow,
    merge_offers,
    output_topic,
    parse_remaps,
    playback_window,
    select_topics,
)
from fingertip_sensors.bags.qos import publisher_choice
from fingertip_sensors.bags.reader import Bag, BagError, open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore, register_bag_types, unknown_types

_CLOCK_MODES = ("off", "per_message", "rate")

_SPECS = [
    ParameterSpec("bag", "", "path of the rosbag2 directory or .mcap/.db3 file to play [-]"),
    ParameterSpec(
        "rate",
        1.0,
        "playback speed factor relative to the recording [-], > 0; may change while playing",
        read_only=False,
        low=0.001,
        high=1000.0,
    ),
    ParameterSpec(
        "start_offset", 0.0, "start this long after the bag's first message [s], >= 0", low=0.0, high=math.inf
    ),
    ParameterSpec(
        "duration",
        0.0,
        "play this much bag time per pass [s], >= 0; 0 plays to the end",
        low=0.0,
        high=math.inf,
    ),
    ParameterSpec("loop", False, "start again at start_offset after each pass, until stopped [-]"),
    ParameterSpec(
        "max_passes",
        0,
        "with loop, stop after this many passes [-], >= 0; 0: until stopped",
        low=0,
        high=math.inf,
    ),
    ParameterSpec("start_paused", False, "wait paused until ~/resume or ~/toggle_paused is called [-]"),
    ParameterSpec(
        "topics",
        [],
        "recorded topics to play (absolute names) [-]; empty with regex empty: all",
        value_type=Parameter.Type.STRING_ARRAY,
    ),
    ParameterSpec("regex", "", "play recorded topics matching this Python regular expression [-]"),
    ParameterSpec(
        "exclude_topics", [], "recorded topics not to play [-]", value_type=Parameter.Type.STRING_ARRAY
    ),
    ParameterSpec("exclude_regex", "", "do not play topics matching this Python regular expression [-]"),
    ParameterSpec(
        "remap",
        [],
        "output names, as 'recorded_topic:=new_topic' rules [-]",
        value_type=Parameter.Type.STRING_ARRAY,
    ),
    ParameterSpec(
        "clock",
        "off",
        "publish /clock: off, per_message (each message's stamp) or rate [-]",
        choices=_CLOCK_MODES,
    ),
    ParameterSpec(
        "clock_rate",
        100.0,
        "/clock publishing frequency when clock is 'rate' [Hz], (0, 10000]",
        low=0.001,
        high=10000.0,
    ),
    ParameterSpec("delay", 0.0, "wait this long before playing [s], >= 0", low=0.0, high=math.inf),
    ParameterSpec(
        "wait_for_subscribers",
        0.0,
        "wait up to this long for every output topic to have a subscriber before playing [s], >= 0",
        low=0.0,
        high=math.inf,
    ),
    ParameterSpec(
        "ack_timeout",
        5.0,
        "at the end wait up to this long for reliable subscribers to ack [s], >= 0",
        low=0.0,
        high=math.inf,
    ),
    ParameterSpec(
        "report_path", "", "also write the end-of-play report to this JSON file [-]; empty: log only"
    ),
]


class BagReplayNode(Node):
    """Plays one bag; ``spin()`` plays it and returns the exit status."""

    def __init__(self) -> None:
        super().__init__("bag_replay")
        # Refused parameters raise one StartupError naming each of them (exit status 2).
        self.params = ParameterSet(self, _SPECS).values
        self.exit_code = 0
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._counts: dict[str, int] = {}
        self._passes = 0
        self._bag: Bag | None = None
        self._pclock: PlaybackClock | None = None
        self._pubs: dict[str, Publisher] = {}
        self._clock_out: Publisher | None = None
        try:
            self._prepare()
        except (BagError, ValueError) as err:
            raise StartupError(str(err), status=1) from err
        # Post-set: runs only once the validators accepted the new value.
        self.add_post_set_parameters_callback(self._on_rate)
        self.create_service(Trigger, "~/pause", self._srv_pause)
        self.create_service(Trigger, "~/resume", self._srv_resume)
        self.create_service(Trigger, "~/toggle_paused", self._srv_toggle)
        self.create_service(Trigger, "~/is_paused", self._srv_is_paused)
        if self.params["clock"] == "rate":
            self.create_timer(1.0 / self.params["clock_rate"], self._publish_clock_now)

    # --- set-up ---------------------------------------------------------------------------
    def _prepare(self) -> None:
        p = self.params
        if not p["bag"]:
            raise ValueError(
                "parameter bag is empty; expected the path of a rosbag2 directory or .mcap/.db3 file"
            )
        bag = open_bag(p["bag"])
        self._bag = bag
        if bag.truncation is not None:
            self.get_logger().warning(bag.truncation.describe())
        if bag.message_count == 0:
            raise BagError(f"bag {bag.path} holds no message; nothing to play")
        self._topics = select_topics(
            list(bag.topics), p["topics"], p["regex"], p["exclude_topics"], p["exclude_regex"]
        )
        self._remaps = parse_remaps(p["remap"])
        self._window: PlaybackWindow = playback_window(
            bag.start_ns, bag.end_ns, p["start_offset"], p["duration"]
        )
        store = make_typestore(interface_dirs())
        register_bag_types(store, bag)
        missing = {t: m for t, m in unknown_types(store, bag).items() if t in self._topics}
        if missing:
            raise BagError(
                f"bag {bag.path}: no definition for {missing} (none stored in the bag, none in the installed "
                "interface packages); exclude those topics or install their message package"
            )
        for topic in self._topics:
            info = bag.topics[topic]
            self._pubs[topic] = self.create_publisher(
                _message_class(info.msgtype, topic),
                output_topic(topic, self._remaps),
                qos.profile(publisher_choice(merge_offers(info.qos))),
            )
            self._counts[topic] = 0
        if p["clock"] != "off":
            self._clock_out = self.create_publisher(Clock, topics.CLOCK, QoSProfile(depth=10))
        self._pclock = PlaybackClock(
            self._window.start_ns, time.monotonic(), p["rate"], paused=p["start_paused"]
        )
        self.get_logger().info(
            f"playing {bag.path} ({bag.storage}, metadata version {bag.version}): "
            f"{len(self._topics)} topics, "
            f"{(self._window.stop_ns - self._window.start_ns) * 1e-9:.3f} s per pass, "
            f"rate {p['rate']}" + (", paused" if p["start_paused"] else "")
        )

    # --- playback thread ------------------------------------------------------------------
    def play(self) -> None:
        """Play every pass (all of them with loop); runs in its own thread."""
        assert self._bag is not None and self._pclock is not None
        try:
            self._wait_before_start()
            while not self._stop.is_set():
                with self._cond:
                    self._pclock.restart(self._window.start_ns, time.monotonic())
                for message in self._bag.messages(self._topics, self._window.start_ns, self._window.stop_ns):
                    if not self._wait_until_due(message.timestamp):
                        return
                    self._pubs[message.topic].publish(message.data)
                    self._counts[message.topic] += 1
                    if self._clock_out is not None and self.params["clock"] == "per_message":
                        self._clock_out.publish(_clock_msg(message.timestamp))
                self._passes += 1
                if not self.params["loop"] or self._passes == self.params["max_passes"]:
                    break
            self._wait_for_acks()
        except Exception as err:  # a failure in the thread must still end the process with a reason
            self.get_logger().error(f"playback failed: {err}")
            self.exit_code = 1
        finally:
            self._stop.set()

    def _wait_before_start(self) -> None:
        deadline = time.monotonic() + self.params["wait_for_subscribers"]
        while self.params["wait_for_subscribers"] > 0 and not self._stop.is_set():
            if all(pub.get_subscription_count() > 0 for pub in self._pubs.values()):
                break
            if time.monotonic() > deadline:
                self.get_logger().warning("not every output topic has a subscriber; playing anyway")
                break
            time.sleep(0.01)
        self._stop.wait(self.params["delay"])

    def _wait_until_due(self, stamp: int) -> bool:
        assert self._pclock is not None
        while not self._stop.is_set():
            with self._cond:
                remaining = self._pclock.wall_time(stamp) - time.monotonic()
                if remaining <= 0:
                    return True
                if remaining > 0.002 or self._pclock.paused:
                    # Coarse wait that a pause, resume or rate change can cut short.
                    self._cond.wait(min(remaining - 0.001, 0.1))
                    continue
            time.sleep(remaining)  # the last two milliseconds: sleep is finer than a condition wait
        return False

    def _wait_for_acks(self) -> None:
        timeout = Duration(nanoseconds=round(self.params["ack_timeout"] * 1e9))
        for topic, pub in self._pubs.items():
            if not pub.wait_for_all_acked(timeout):
                self.get_logger().warning(f"not every subscriber of {topic} acknowledged within ack_timeout")

    # --- clock, services, parameters ------------------------------------------------------
    def _publish_clock_now(self) -> None:
        if self._clock_out is not None and self._pclock is not None and not self._stop.is_set():
            with self._cond:
                now = self._pclock.bag_time(time.monotonic())
            self._clock_out.publish(_clock_msg(min(now, self._window.stop_ns)))

    def _set_paused(self, paused: bool) -> None:
        assert self._pclock is not None
        with self._cond:
            if paused:
                self._pclock.pause(time.monotonic())
            else:
                self._pclock.resume(time.monotonic())
            self._cond.notify_all()

    def _srv_pause(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._set_paused(True)
        response.success, response.message = True, "paused"
        return response

    def _srv_resume(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._set_paused(False)
        response.success, response.message = True, "playing"
        return response

    def _srv_toggle(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        assert self._pclock is not None
        self._set_paused(not self._pclock.paused)
        response.success, response.message = True, "paused" if self._pclock.paused else "playing"
        return response

    def _srv_is_paused(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        assert self._pclock is not None
        response.success, response.message = (
            self._pclock.paused,
            "paused" if self._pclock.paused else "playing",
        )
        return response

    def _on_rate(self, params: list[Any]) -> None:
        for param in params:
            if param.name == "rate" and self._pclock is not None:
                with self._cond:
                    self._pclock.set_rate(param.value, time.monotonic())
                    self.params["rate"] = param.value
                    self._cond.notify_all()

    # --- run and end ------------------------------------------------------------------------
    def spin(self, executor: Executor) -> int:
        """Play in a thread of its own while the executor serves services and parameters; report
        at the end; the exit status."""

        def _on_signal(signum: int, frame: FrameType | None) -> None:
            self.stop()

        signal.signal(signal.SIGINT, _on_signal)
        signal.signal(signal.SIGTERM, _on_signal)
        player = threading.Thread(target=self.play, name="bag_replay", daemon=True)
        player.start()
        while not self.stopped:
            executor.spin_once(timeout_sec=0.05)
        player.join()
        self.report()
        return self.exit_code

    def stop(self) -> None:
        """Ask the playback thread to end (signal handler)."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    @property
    def stopped(self) -> bool:
        """Whether playback has ended."""
        return self._stop.is_set()

    def report(self) -> dict[str, Any]:
        """What was published: per topic and in total, and the passes completed."""
        out = {output_topic(t, self._remaps): n for t, n in self._counts.items()}
        report = {
            "bag": str(self._bag.path) if self._bag else self.params["bag"],
            "published": sum(self._counts.values()),
            "topics": out,
            "passes": self._passes,
            "truncated": self._bag.truncation.describe() if self._bag and self._bag.truncation else None,
            "exit_code": self.exit_code,
        }
        self.get_logger().info(
            f"published {report['published']} messages in {self._passes} passes: "
            + ", ".join(f"{t}: {n}" for t, n in out.items())
        )
        if self.params.get("report_path"):
            Path(self.params["report_path"]).write_text(json.dumps(report, indent=2))
        return report

    def destroy_node(self) -> None:
        """Close the bag with the node (also of a node whose start failed: the context's shutdown
        destroys it)."""
        bag = getattr(self, "_bag", None)
        if bag is not None:
            bag.close()
        super().destroy_node()


def _message_class(msgtype: str, topic: str) -> Any:
    try:
        return message_class(msgtype)
    except LookupError as err:
        raise BagError(
            f"topic {topic} has type {msgtype}, whose Python interface is not installed ({err}); "
            "install its message package or exclude the topic"
        ) from err


def _clock_msg(stamp_ns: int) -> Clock:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


def main(args: list[str] | None = None) -> None:
    """Entry point: play, report, exit with 0 at the end of the bag."""
    # rclpy's own handlers would end the spin with an exception; the node's stop the playback.
    sys.exit(run_node(BagReplayNode, args, name="bag_replay",
                      signal_handler_options=SignalHandlerOptions.NO))


if __name__ == "__main__":
    main()
