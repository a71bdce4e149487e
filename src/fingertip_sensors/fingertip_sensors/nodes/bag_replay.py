"""bag_replay: publish recorded bags' serialized messages on their topics, with the recorded timing.

The node only wires parameters, publishers, services and a playback thread to the pure cores
``bags.reader`` (reading, what a bag claims against what it holds), ``bags.typestore``
(validation), ``bags.playback`` (selection, window, timing, the read-ahead queue) and ``bags.qos``
(the offered QoS, override files). Bytes go out exactly as recorded (``Publisher.publish``
accepts CDR bytes), so nothing is deserialised. See ``doc/bags.md``.

``/clock`` (``clock`` not ``off``) stays at the time playback starts from while the node waits
(``delay``, ``wait_for_subscribers``, ``start_paused``) and runs only once the first message's
pass has begun, so a node on simulated time never sees it go back when playback begins.

Exit status: 0 at the end of the bags (or on SIGINT/SIGTERM or ``~/stop``), 1 when nothing can be
played, 2 for a bad parameter.
"""

from __future__ import annotations

import dataclasses
import heapq
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Iterator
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
    PASS_END,
    BadParameterError,
    NothingToPlayError,
    PlaybackClock,
    PlaybackWindow,
    ReadAhead,
    merge_offers,
    output_topic,
    parse_remaps,
    playback_window,
    select_topics,
)
from fingertip_sensors.bags.qos import load_qos_overrides, publisher_choice
from fingertip_sensors.bags.reader import Bag, BagError, BagMessage, Damage, TopicInfo, open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore, register_bag_types, unknown_types
from fingertip_sensors.nodes._bag_qos import to_rclpy

_CLOCK_MODES = ("off", "per_message", "rate")
# Discovery is two one-way handshakes: a publisher counts a subscription once it has the reader's
# announcement, but the reader takes samples only once it has the writer's and its first
# heartbeat; what the writer sent before that a volatile reader may never get (the race of
# ros2/rmw_cyclonedds#367 and eProsima/Fast-DDS#532). So playback waits this long after the last
# subscriber was seen, for the other half: a probe waiting for every message of a 0.3 s bag at 4x
# once got fewer without it, on a loaded machine.
_MATCH_SETTLE_S = 0.5

_SPECS = [
    ParameterSpec("bag", "", "path of the rosbag2 directory or .mcap/.db3 file to play [-]"),
    ParameterSpec("bags", [], "more bags played at the same time, merged in time order [-]",
                  value_type=Parameter.Type.STRING_ARRAY),
    ParameterSpec("rate", 1.0, "playback speed factor relative to the recording [-], > 0; may change "
                  "while playing", read_only=False, low=0.001, high=1000.0),
    ParameterSpec("start_offset", 0.0, "start this long after the bags' first message [s], >= 0",
                  low=0.0, high=math.inf),
    ParameterSpec("duration", 0.0, "play this much bag time per pass [s], >= 0; 0 plays to the end",
                  low=0.0, high=math.inf),
    ParameterSpec("playback_until_sec", -1.0, "stop after the message stamped at this time [s since "
                  "the epoch]; negative: no such end", low=-1.0, high=math.inf),
    ParameterSpec("playback_until_nsec", -1, "as playback_until_sec, in ns since the epoch; "
                  "negative: no such end [-]", low=-1, high=math.inf),
    ParameterSpec("loop", False, "start again at start_offset after each pass, until stopped [-]"),
    ParameterSpec("max_passes", 0, "with loop, stop after this many passes [-], >= 0; 0: until stopped",
                  low=0, high=math.inf),
    ParameterSpec("start_paused", False, "wait paused until ~/resume or ~/toggle_paused is called [-]"),
    ParameterSpec("topics", [], "recorded topics to play (absolute names) [-]; empty with regex empty: all",
                  value_type=Parameter.Type.STRING_ARRAY),
    ParameterSpec("regex", "", "play recorded topics matching this Python regular expression [-]"),
    ParameterSpec("exclude_topics", [], "recorded topics not to play [-]",
                  value_type=Parameter.Type.STRING_ARRAY),
    ParameterSpec("exclude_regex", "", "do not play topics matching this Python regular expression [-]"),
    ParameterSpec("remap", [], "output names, as 'recorded_topic:=new_topic' rules [-]",
                  value_type=Parameter.Type.STRING_ARRAY),
    ParameterSpec("qos_profile_overrides_path", "", "YAML file of per-topic publisher QoS (rosbag2's "
                  "format, recorded topic names) [-]; empty: as recorded"),
    ParameterSpec("clock", "off", "publish /clock: off, per_message (each message's stamp) or rate [-]",
                  choices=_CLOCK_MODES),
    ParameterSpec("clock_rate", 100.0, "/clock publishing frequency when clock is 'rate' [Hz], (0, 10000]",
                  low=0.001, high=10000.0),
    ParameterSpec("delay", 0.0, "wait this long before playing [s], >= 0", low=0.0, high=math.inf),
    ParameterSpec("wait_for_subscribers", 0.0, "wait up to this long for every output topic to have a "
                  "subscriber before playing [s], >= 0", low=0.0, high=math.inf),
    ParameterSpec("ack_timeout", 5.0, "at the end wait up to this long for reliable subscribers to ack [s], "
                  ">= 0", low=0.0, high=math.inf),
    ParameterSpec("read_ahead_queue_size", 1000, "messages read and decoded ahead of the playback [-], >= 1",
                  low=1, high=math.inf),
    ParameterSpec("progress_rate", 3.0, "progress line on a terminal this often [Hz], >= 0; 0: none",
                  low=0.0, high=100.0),
    ParameterSpec("seek", -1.0, "set while playing: jump to this long after the bags' first message [s]; "
                  "at start-up use start_offset", read_only=False, low=-1.0, high=math.inf),
    ParameterSpec("report_path", "", "also write the end-of-play report to this JSON file [-]; "
                  "empty: log only"),
]


class BagReplayNode(Node):
    """Plays one or more bags; ``spin()`` plays them and returns the exit status."""

    def __init__(self) -> None:
        super().__init__("bag_replay")
        # Refused parameters raise one StartupError naming each of them (exit status 2).
        self.params = ParameterSet(self, _SPECS).values
        self.exit_code = 0
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._counts: dict[str, int] = {}
        self._passes = 0
        self._bags: list[Bag] = []
        self._pclock: PlaybackClock | None = None
        self._pubs: dict[str, Publisher] = {}
        self._clock_out: Publisher | None = None
        self._started = False  # the first pass has begun: /clock runs from here on
        self._pass_starts: list[int] = []  # time.monotonic_ns() at each pass's anchor
        self._problems: list[str] = []
        self._damages: list[str] = []
        self._seek_to: int | None = None
        self._next_requests = 0
        self._next_result: list[int] = []  # stamps of the messages play_next published
        self._remaps: dict[str, str] = {}
        if self.params["seek"] >= 0:
            raise StartupError(f"parameter seek={self.params['seek']!r} refused at start-up: it jumps while "
                               "playing; allowed at start-up is -1 (use start_offset to start later)")
        try:
            self._prepare()
        except BadParameterError as err:
            raise StartupError(str(err), status=2) from err
        except (BagError, NothingToPlayError, ValueError) as err:
            raise StartupError(str(err), status=1) from err
        # Post-set: runs only once the validators accepted the new value.
        self.add_post_set_parameters_callback(self._on_set)
        for name, handler in (("pause", self._srv_pause), ("resume", self._srv_resume),
                              ("toggle_paused", self._srv_toggle), ("is_paused", self._srv_is_paused),
                              ("play_next", self._srv_play_next), ("stop", self._srv_stop)):
            self.create_service(Trigger, f"~/{name}", handler)
        if self.params["clock"] == "rate":
            self.create_timer(1.0 / self.params["clock_rate"], self._publish_clock_now)
        self._tty = sys.stdout.isatty()
        if self.params["progress_rate"] > 0 and self._tty:
            self.create_timer(1.0 / self.params["progress_rate"], self._progress)

    # --- set-up ---------------------------------------------------------------------------
    def _prepare(self) -> None:
        p = self.params
        paths = ([p["bag"]] if p["bag"] else []) + list(p["bags"])
        if not paths:
            raise BadParameterError(
                "parameters bag and bags are empty; expected the path of a rosbag2 directory "
                "or .mcap/.db3 file"
            )
        for path in paths:
            bag = open_bag(path)
            self._bags.append(bag)
            for problem in bag.problems:
                self._problems.append(problem)
                self.get_logger().warning(problem)
        available = self._merged_topics()
        if sum(t.message_count for t in available.values()) == 0:
            raise BagError(f"{', '.join(paths)}: no message; nothing to play")
        self._remaps = parse_remaps(p["remap"])
        self._topics = select_topics(list(available), p["topics"], p["regex"], p["exclude_topics"],
                                     p["exclude_regex"])
        start = min(b.start_ns for b in self._bags if b.message_count)
        end = max(b.end_ns for b in self._bags if b.message_count)
        until = p["playback_until_nsec"]
        if p["playback_until_sec"] >= 0:
            if until >= 0:
                raise BadParameterError("parameters playback_until_sec and playback_until_nsec are both set; "
                                        "allowed is one of them")
            until = round(p["playback_until_sec"] * 1e9)
        self._bag_start = start
        self._window: PlaybackWindow = playback_window(start, end, p["start_offset"], p["duration"], until)
        overrides = {}
        if p["qos_profile_overrides_path"]:
            try:
                overrides = load_qos_overrides(p["qos_profile_overrides_path"])
            except ValueError as err:
                raise BadParameterError(f"parameter qos_profile_overrides_path: {err}") from err
            if unused := sorted(set(overrides) - set(self._topics)):
                self.get_logger().warning(f"QoS overrides for topics that are not played: {unused}")
        store = make_typestore(interface_dirs())
        for bag in self._bags:
            register_bag_types(store, bag)
        missing = {t: m for bag in self._bags for t, m in unknown_types(store, bag).items()
                   if t in self._topics}
        if missing:
            raise BagError(
                f"{', '.join(paths)}: no definition for {missing} (none stored in the bag, none in the "
                "installed interface packages); exclude those topics or install their message package"
            )
        for topic in self._topics:
            info = available[topic]
            profile = (to_rclpy(overrides[topic]) if topic in overrides
                       else qos.profile(publisher_choice(merge_offers(info.qos))))
            self._pubs[topic] = self.create_publisher(
                _message_class(info.msgtype, topic), output_topic(topic, self._remaps), profile)
            self._counts[topic] = 0
        if p["clock"] != "off":
            self._clock_out = self.create_publisher(Clock, topics.CLOCK, QoSProfile(depth=10))
        self._pclock = PlaybackClock(self._window.start_ns, time.monotonic(), p["rate"],
                                     paused=p["start_paused"])
        self._reader = ReadAhead(self._read, self._window, self._planned_passes(),
                                 capacity=p["read_ahead_queue_size"])
        names = ", ".join(f"{b.path} ({b.storage}, metadata version {b.version})" for b in self._bags)
        self.get_logger().info(
            f"playing {names}: {len(self._topics)} topics, "
            f"{(self._window.stop_ns - self._window.start_ns) * 1e-9:.3f} s per pass, "
            f"rate {p['rate']}" + (", paused" if p["start_paused"] else "")
        )

    def _merged_topics(self) -> dict[str, TopicInfo]:
        merged: dict[str, TopicInfo] = {}
        for bag in self._bags:
            for info in bag.topics.values():
                old = merged.get(info.name)
                if old is not None and old.msgtype != info.msgtype:
                    raise BagError(f"topic {info.name} is {old.msgtype} in one bag and {info.msgtype} in "
                                   f"{bag.path}; expected one type per topic")
                merged[info.name] = info if old is None else dataclasses.replace(
                    old, message_count=old.message_count + info.message_count)
        return merged

    def _planned_passes(self) -> int:
        return 1 if not self.params["loop"] else self.params["max_passes"]

    def _read(self, lo: int, hi: int) -> Iterator[BagMessage]:
        streams = [b.messages([t for t in self._topics if t in b.topics], lo, hi, self._on_damage)
                   for b in self._bags if any(t in b.topics for t in self._topics)]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda m: m.timestamp)

    def _on_damage(self, damage: Damage) -> None:
        text = damage.describe()
        self._damages.append(text)
        self.get_logger().warning(text)

    # --- playback thread ------------------------------------------------------------------
    def play(self) -> None:
        """Play every pass (all of them with loop); runs in its own thread."""
        assert self._pclock is not None
        reader = self._reader
        try:
            reader.start()
            first = reader.get()  # read ahead while waiting: the first message is ready when due
            self._wait_before_start()
            new_pass = True
            item = first
            while not self._stop.is_set() and item is not None:
                if item is PASS_END:
                    self._passes += 1
                    new_pass = True
                    item = reader.get()
                    continue
                assert isinstance(item, BagMessage)
                if new_pass:
                    with self._cond:
                        self._pclock.restart(self._window.start_ns, time.monotonic())
                        self._pass_starts.append(time.monotonic_ns())
                        self._started = True
                    new_pass = False
                due = self._wait_until_due(item.timestamp)
                if due == "stop":
                    break
                if due == "seek":
                    item = reader.get()
                    continue
                self._pubs[item.topic].publish(item.data)
                self._counts[item.topic] += 1
                if self._clock_out is not None and self.params["clock"] == "per_message":
                    self._clock_out.publish(_clock_msg(item.timestamp))
                if due == "next":
                    with self._cond:
                        self._next_result.append(item.timestamp)
                        self._cond.notify_all()
                item = reader.get()
            if self._clock_out is not None and self.params["clock"] == "rate" and self._started:
                # The timer may not fire between the last message and the end: /clock reaches it.
                self._clock_out.publish(_clock_msg(self._clock_now()))
            self._wait_for_acks()
        except Exception as err:  # a failure in the thread must still end the process with a reason
            self.get_logger().error(f"playback failed: {type(err).__name__}: {err}")
            self.exit_code = 1
        finally:
            reader.close()
            self._stop.set()
            with self._cond:
                self._cond.notify_all()

    def _wait_before_start(self) -> None:
        deadline = time.monotonic() + self.params["wait_for_subscribers"]
        while self.params["wait_for_subscribers"] > 0 and not self._stop.is_set():
            if all(pub.get_subscription_count() > 0 for pub in self._pubs.values()):
                self._stop.wait(_MATCH_SETTLE_S)
                break
            if time.monotonic() > deadline:
                self.get_logger().warning("not every output topic has a subscriber; playing anyway")
                break
            time.sleep(0.01)
        self._stop.wait(self.params["delay"])

    def _wait_until_due(self, stamp: int) -> str:
        """"due" when the message stamped ``stamp`` is due, "next" for a play_next while paused,
        "seek" after a seek (the message is dropped), "stop"."""
        assert self._pclock is not None
        while not self._stop.is_set():
            with self._cond:
                if self._seek_to is not None:
                    target, self._seek_to = self._seek_to, None
                    self._pclock.seek(target, time.monotonic())
                    planned = self._planned_passes()
                    self._reader.seek(target, 0 if planned == 0 else max(planned - self._passes, 1))
                    return "seek"
                if self._pclock.paused and self._next_requests:
                    self._next_requests -= 1
                    self._pclock.seek(stamp, time.monotonic())
                    return "next"
                remaining = self._pclock.wall_time(stamp) - time.monotonic()
                if remaining <= 0:
                    return "due"
                if remaining > 0.002 or self._pclock.paused:
                    # Coarse wait that a pause, resume, seek or rate change can cut short.
                    self._cond.wait(min(remaining - 0.001, 0.1))
                    continue
            time.sleep(remaining)  # the last two milliseconds: sleep is finer than a condition wait
        return "stop"

    def _wait_for_acks(self) -> None:
        timeout = Duration(nanoseconds=round(self.params["ack_timeout"] * 1e9))
        for topic, pub in self._pubs.items():
            if not pub.wait_for_all_acked(timeout):
                self.get_logger().warning(f"not every subscriber of {topic} acknowledged within ack_timeout")

    # --- clock, progress, services, parameters ----------------------------------------------
    def _clock_now(self) -> int:
        assert self._pclock is not None
        with self._cond:
            if not self._started:
                return self._window.start_ns  # held until the first pass begins
            now = self._pclock.bag_time(time.monotonic())
        return min(now, self._window.stop_ns - 1)

    def _publish_clock_now(self) -> None:
        if self._clock_out is not None and not self._stop.is_set():
            self._clock_out.publish(_clock_msg(self._clock_now()))

    def _progress(self) -> None:
        if self._stop.is_set() or self._pclock is None:
            return
        state = "PAUSED" if self._pclock.paused else ("RUNNING" if self._started else "WAITING")
        now = self._clock_now()
        elapsed = (now - self._window.start_ns) * 1e-9
        total = (self._window.stop_ns - self._window.start_ns) * 1e-9
        sys.stdout.write(f"\r[{state}] bag time {now * 1e-9:.3f} s  {elapsed:.3f} / {total:.3f} s  "
                         f"rate {self._pclock.rate:g}  published {sum(self._counts.values())}\x1b[K")
        sys.stdout.flush()

    def _set_paused(self, paused: bool) -> None:
        assert self._pclock is not None
        with self._cond:
            if paused:
                self._pclock.pause(time.monotonic())
            else:
                self._pclock.resume(time.monotonic())
            self._cond.notify_all()

    def _state(self) -> str:
        assert self._pclock is not None
        return "paused" if self._pclock.paused else "playing"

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
        response.success, response.message = True, self._state()
        return response

    def _srv_is_paused(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        # The answer is the message; success only says the question was answered.
        response.success, response.message = True, self._state()
        return response

    def _srv_play_next(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        assert self._pclock is not None
        with self._cond:
            if not self._pclock.paused:
                response.success, response.message = False, "not paused; play_next works while paused"
                return response
            done = len(self._next_result)
            self._next_requests += 1
            self._cond.notify_all()
            self._cond.wait_for(lambda: len(self._next_result) > done or self._stop.is_set(), 5.0)
            if len(self._next_result) <= done:
                self._next_requests = 0
                response.success, response.message = False, "no next message (end of the bags)"
                return response
            stamp = self._next_result[done]
        response.success, response.message = True, f"published the message stamped {stamp} ns"
        return response

    def _srv_stop(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.stop()
        response.success, response.message = True, "stopping"
        return response

    def _on_set(self, params: list[Any]) -> None:
        for param in params:
            if param.name == "rate" and self._pclock is not None:
                with self._cond:
                    self._pclock.set_rate(param.value, time.monotonic())
                    self.params["rate"] = param.value
                    self._cond.notify_all()
            elif param.name == "seek" and param.value >= 0:
                with self._cond:
                    target = self._bag_start + round(param.value * 1e9)
                    self._seek_to = min(max(target, self._window.start_ns), self._window.stop_ns - 1)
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
        if self._tty and self.params["progress_rate"] > 0:
            sys.stdout.write("\n")
        self.report()
        return self.exit_code

    def stop(self) -> None:
        """Ask the playback thread to end (signal handler, ~/stop)."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    @property
    def stopped(self) -> bool:
        """Whether playback has ended."""
        return self._stop.is_set()

    def report(self) -> dict[str, Any]:
        """What was published: per topic and in total, the passes, what the bags lacked."""
        out = {output_topic(t, self._remaps): n for t, n in self._counts.items()}
        truncations = [t.describe() for b in self._bags for t in b.truncations]
        report = {
            "bag": str(self._bags[0].path) if self._bags else self.params["bag"],
            "bags": [str(b.path) for b in self._bags],
            "published": sum(self._counts.values()),
            "topics": out,
            "passes": self._passes,
            "truncated": truncations[0] if truncations else None,
            "problems": self._problems,
            "damaged_chunks": self._damages,
            "pass_starts_monotonic_ns": self._pass_starts,
            "window_start_ns": self._window.start_ns if self._bags else 0,
            "rate": self.params["rate"],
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
        """Close the bags with the node (also of a node whose start failed: the context's shutdown
        destroys it)."""
        for bag in getattr(self, "_bags", []):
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
    """Entry point: play, report, exit with 0 at the end of the bags."""
    # rclpy's own handlers would end the spin with an exception; the node's stop the playback.
    sys.exit(run_node(BagReplayNode, args, name="bag_replay",
                      signal_handler_options=SignalHandlerOptions.NO))


if __name__ == "__main__":
    main()
