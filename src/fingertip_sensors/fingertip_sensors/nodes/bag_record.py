"""bag_record: subscribe to topics raw and write them to a rosbag2 MCAP bag with their definitions.

Topics are chosen as ``ros2 bag record`` chooses them (``all``, ``topics``, ``regex``, the
exclusions) and subscribed whenever the graph shows a publisher, also long after the start, with
a QoS adapted to the publishers' offers (or the override file's), which the bag stores for the
replay. The core is ``bags.recorder.Recorder`` (buffer, writer thread, pause, snapshot, split,
loss accounting) over ``bags.writer.McapBagWriter``.

Messages are taken off the subscriptions by a thread of their own that waits on them in one wait
set and drains each one completely per wake-up. The executor's per-message machinery (a task
and a coroutine per callback) costs rclpy about 100 µs a message, and the events executor, which
is fast enough, hands a raw callback no message info; this thread gets the bytes, the receive and
source times and the publisher's sequence number (the loss accounting) from one take call. The
subscriptions sit in a callback group the executor never runs, so it does not wait on them.
SIGINT and SIGTERM only set a flag; the node's own loop then closes the bag. See ``doc/bags.md``.

Exit status: 0 after a clean stop, 1 when the bag cannot be written, 2 for a bad parameter.
"""

from __future__ import annotations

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
from rclpy.callback_groups import CallbackGroup
from rclpy.executors import Executor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import Qos
from std_srvs.srv import Trigger

from fingertip_sensors.bags.qos import load_qos_overrides, subscription_choice
from fingertip_sensors.bags.reader import BagError
from fingertip_sensors.bags.recorder import (
    Recorder,
    RecordOptions,
    SequenceGaps,
    TakeOrderTimes,
    TopicFilter,
)
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore, message_definition
from fingertip_sensors.bags.writer import McapBagWriter
from fingertip_sensors.nodes._bag_qos import to_rclpy, to_rosbags

_SPECS = [
    ParameterSpec("output", "", "directory of the new bag, must not exist yet [-]; empty: "
                  "rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory"),
    ParameterSpec("all", False, "record every topic that has a publisher, now or later [-]"),
    ParameterSpec("topics", [], "absolute names of topics to record [-]",
                  value_type=Parameter.Type.STRING_ARRAY),
    ParameterSpec("regex", "", "record topics matching this Python regular expression [-]"),
    ParameterSpec("exclude_topics", [], "topics never to record [-]", value_type=Parameter.Type.STRING_ARRAY),
    ParameterSpec("exclude_regex", "", "never record topics matching this Python regular expression [-]"),
    ParameterSpec("include_hidden_topics", False, "with all or regex, also record hidden topics "
                  "(a name part starting with _) [-]"),
    ParameterSpec("flush_period", 0.5, "close the MCAP chunk and flush to the OS this often [s], (0, 60]",
                  low=0.001, high=60.0),
    ParameterSpec("discovery_period", 0.1, "look for new publishers this often [s], (0, 10]",
                  low=0.001, high=10.0),
    ParameterSpec("compression", "zstd", "MCAP chunk compression: none, zstd or lz4 [-]",
                  choices=("none", "zstd", "lz4")),
    ParameterSpec("max_duration", 0.0, "stop by itself after this long [s], >= 0; 0: until a signal",
                  low=0.0, high=math.inf),
    # Keep all by default: after an outage a reliable publisher resends its whole backlog at once;
    # a keep-last queue would drop (and acknowledge) what the recorder has not taken yet. Fast DDS
    # bounds a keep-all queue (max_samples, 5000 by default, 100 000 in the two-hosts profile).
    ParameterSpec("depth", 0, "subscription history depth [messages], >= 0; 0: keep all", low=0,
                  high=math.inf),
    ParameterSpec("max_bag_size", 0, "start a new storage file at this size [B], >= 0; 0: never",
                  low=0, high=math.inf),
    ParameterSpec("max_bag_duration", 0.0, "start a new storage file after this much time [s], >= 0; "
                  "0: never", low=0.0, high=math.inf),
    ParameterSpec("max_cache_size", 100 * 2**20, "bytes received and not yet written before new "
                  "messages are dropped and counted; in snapshot mode the ring's size [B], >= 1",
                  low=1, high=math.inf),
    ParameterSpec("qos_profile_overrides_path", "", "YAML file of per-topic subscription QoS "
                  "(rosbag2's format) [-]; empty: adapt to the publishers"),
    ParameterSpec("start_paused", False, "start paused: write nothing until ~/resume [-]"),
    ParameterSpec("snapshot_mode", False, "keep the newest messages in a ring of max_cache_size bytes "
                  "and write them only on ~/snapshot [-]"),
    ParameterSpec("snapshot_duration", 0.0, "in snapshot mode keep at most this much time [s], >= 0; "
                  "0: by size only", low=0.0, high=math.inf),
]


class _NeverExecuted(CallbackGroup):
    """The recorder's subscriptions: taken by its intake thread, never by the executor, which
    leaves entities out of its wait set when their group cannot execute them."""

    def can_execute(self, entity: Any) -> bool:
        return False


class BagRecordNode(Node):
    """Records the selected topics until a signal, ``~/stop`` or ``max_duration``; then finishes the bag."""

    def __init__(self) -> None:
        super().__init__("bag_record")
        # Collect every bad start-up value, so that the exit (status 2) reports all of them.
        parameters = ParameterSet(self, _SPECS, collect_errors=True)
        p, errors = parameters.values, parameters.errors
        self.params = p
        try:
            self._filter = TopicFilter(p["all"], topics=p["topics"], regex=p["regex"],
                                       exclude_topics=p["exclude_topics"], exclude_regex=p["exclude_regex"],
                                       include_hidden=p["include_hidden_topics"])
        except ValueError as err:
            errors.append(str(err))
        self._overrides: dict[str, Qos] = {}
        if p["qos_profile_overrides_path"]:
            try:
                self._overrides = load_qos_overrides(p["qos_profile_overrides_path"])
            except ValueError as err:
                errors.append(f"parameter qos_profile_overrides_path: {err}")
        if errors:
            raise StartupError(*errors)
        output = p["output"] or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        self.stop_requested = threading.Event()
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        try:
            self._store = make_typestore(interface_dirs())
            writer = McapBagWriter(output, compression=p["compression"], max_bag_size=p["max_bag_size"],
                                   max_bag_duration_ns=round(p["max_bag_duration"] * 1e9))
        except BagError as err:
            raise StartupError(str(err), status=1) from err
        self.recorder = Recorder(writer, RecordOptions(
            max_cache_size=p["max_cache_size"], flush_period_s=p["flush_period"],
            snapshot_mode=p["snapshot_mode"], snapshot_duration_ns=round(p["snapshot_duration"] * 1e9),
            start_paused=p["start_paused"]), self.get_logger().warning)
        self._output = Path(output)
        self._group = _NeverExecuted()
        self._subs: list[tuple[Any, Any, int]] = []  # (subscription, message class, recorder index)
        self._subscribed: set[str] = set()
        self._refused: set[str] = set()
        self._subs_version = 0
        self._started = time.monotonic()
        for name, handler in (("pause", self._srv_pause), ("resume", self._srv_resume),
                              ("toggle_paused", self._srv_toggle), ("is_paused", self._srv_is_paused),
                              ("split_bagfile", self._srv_split), ("snapshot", self._srv_snapshot),
                              ("stop", self._srv_stop)):
            self.create_service(Trigger, f"~/{name}", handler)
        self.create_timer(p["discovery_period"], self._discover)
        self.recorder.start()
        self._intake = threading.Thread(target=self._take, name="bag_intake", daemon=True)
        self._intake.start()
        mode = ", snapshot mode" if p["snapshot_mode"] else ""
        paused = ", paused until ~/resume" if p["start_paused"] else ""
        self.get_logger().info(f"recording {self._filter.describe()} into {output}{mode}{paused}; "
                               "each topic is subscribed once a publisher of it appears")
        self._discover()

    # --- discovery: subscribe to every wanted topic once it has a publisher ------------------
    def _discover(self) -> None:
        limit = self.params["max_duration"]
        if limit > 0 and time.monotonic() - self._started > limit:
            self.stop_requested.set()
        for topic, _ in self.get_topic_names_and_types():
            if topic in self._subscribed or topic in self._refused or not self._filter.wants(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            types = sorted({i.topic_type for i in infos})
            if len(types) > 1:
                self._refuse(topic, f"its publishers offer several types {types}; a bag holds one per topic")
                continue
            msgtype = types[0]
            try:
                msgdef, type_hash = message_definition(self._store, msgtype)
                cls = message_class(msgtype)
            except (BagError, LookupError) as err:
                self._refuse(topic, f"type {msgtype}: {err}")
                continue
            offers = [to_rosbags(i.qos_profile) for i in infos]
            try:
                profile = self._request_qos(topic, offers)
                subscription = self.create_subscription(
                    cls, topic, _never_called, profile, raw=True, callback_group=self._group)
            except Exception as err:  # an override rclpy refuses must not end the recording
                self._refuse(topic, f"cannot subscribe: {type(err).__name__}: {err}")
                continue
            index = self.recorder.add_topic(topic, msgtype, msgdef, type_hash, offers)
            self._subs.append((subscription, cls, index))
            self._subs_version += 1
            self._subscribed.add(topic)
            self.get_logger().info(f"subscribed to {topic} ({msgtype})")

    def _refuse(self, topic: str, reason: str) -> None:
        self._refused.add(topic)
        self.get_logger().error(f"cannot record {topic}: {reason}")

    def _request_qos(self, topic: str, offers: list[Qos]) -> QoSProfile:
        if topic in self._overrides:
            return to_rclpy(self._overrides[topic])
        return qos.profile(subscription_choice(offers, self.params["depth"]))

    # --- intake thread: take every message of every subscription ------------------------------
    def _take(self) -> None:
        push, count_loss = self.recorder.push, self.recorder.count_dds_loss
        gaps, in_order = SequenceGaps(), TakeOrderTimes()
        clock = self.get_clock()
        sim_time = self._sim_time
        version, subs, wait_set = -1, list(self._subs), None
        try:
            while not self.stop_requested.is_set():
                if version != self._subs_version:
                    version, subs = self._subs_version, list(self._subs)
                    wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, self.context.handle) if subs else None
                if wait_set is None:
                    time.sleep(0.05)
                    continue
                wait_set.clear_entities()
                for subscription, _, _ in subs:
                    wait_set.add_subscription(subscription.handle)
                wait_set.wait(50_000_000)  # a new topic or a stop is seen within 50 ms
                for subscription, cls, index in subs:
                    with subscription.handle:
                        take = subscription.handle.take_message
                        while (taken := take(cls, True)) is not None:
                            data, info = taken
                            sequence = info["publication_sequence_number"]
                            if sequence is not None:
                                gid = info["publisher_gid"]
                                missed = gaps.missed((index, gid["data"] if gid else None), sequence)
                                if missed:
                                    count_loss(index, missed)
                            # With sim time the clock is read here, in take order already; a clock
                            # that jumps back (a looped replay's /clock) is recorded as it jumped.
                            received = (clock.now().nanoseconds if sim_time
                                        else in_order.time(index, info["received_timestamp"]))
                            push(index, received, info["source_timestamp"], data)
        except Exception as err:  # the context went away under the thread (shutdown): stop recording
            if not self.stop_requested.is_set():
                self.get_logger().error(f"taking messages failed: {type(err).__name__}: {err}")
                self.stop_requested.set()

    # --- services --------------------------------------------------------------------------------
    def _srv_pause(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.recorder.pause()
        response.success, response.message = True, "paused"
        return response

    def _srv_resume(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.recorder.resume()
        response.success, response.message = True, "recording"
        return response

    def _srv_toggle(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        (self.recorder.resume if self.recorder.paused else self.recorder.pause)()
        response.success, response.message = True, "paused" if self.recorder.paused else "recording"
        return response

    def _srv_is_paused(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        # The answer is the message; success only says the question was answered.
        response.success, response.message = True, "paused" if self.recorder.paused else "recording"
        return response

    def _srv_split(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            index = self.recorder.split()
            response.success, response.message = True, f"writing {self._output.name}_{index}.mcap"
        except (RuntimeError, TimeoutError) as err:
            response.success, response.message = False, str(err)
        return response

    def _srv_snapshot(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            count = self.recorder.snapshot()
            response.success, response.message = True, f"wrote {count} messages"
        except (ValueError, RuntimeError, TimeoutError) as err:
            response.success, response.message = False, str(err)
        return response

    def _srv_stop(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.stop_requested.set()
        response.success, response.message = True, "stopping"
        return response

    # --- run and end -------------------------------------------------------------------------------
    def spin(self, executor: Executor) -> int:
        """Record until SIGINT/SIGTERM, ``~/stop`` or max_duration, then close the bag; the exit status."""

        def _on_signal(signum: int, frame: FrameType | None) -> None:
            self.stop_requested.set()  # only a flag: the bag is closed by the loop below

        signal.signal(signal.SIGINT, _on_signal)
        signal.signal(signal.SIGTERM, _on_signal)
        try:
            while not self.stop_requested.is_set():
                executor.spin_once(timeout_sec=0.05)
                if self.recorder.error is not None:
                    break
        finally:
            status = self.close()
        return status

    def close(self) -> int:
        """Stop taking, write what is buffered, finish the bag (footer, summary, metadata.yaml with
        the loss counts) and log what it holds; the exit status."""
        self.stop_requested.set()
        if self._intake.is_alive():
            self._intake.join()
        try:
            counts = self.recorder.close()
        except (OSError, BagError) as err:
            self.get_logger().error(f"cannot finish the bag {self._output}: {err}")
            return 1
        lost = {t: n["dds"] + n["buffer"] for t, n in self.recorder.lost().items()}
        never = sorted(t for t in self._filter.named if t not in self._subscribed)
        self.get_logger().info(
            f"wrote {sum(counts.values())} messages to {self._output}: "
            + (", ".join(f"{t}: {n}" + (f" ({lost[t]} lost)" if lost.get(t) else "")
                         for t, n in counts.items()) or "no topic had a publisher")
            + (f"; never saw a publisher of {never}" if never else "")
        )
        return 1 if self.recorder.error is not None else 0


def _never_called(_: Any) -> None:
    """The subscription callback the executor would call; the intake thread takes instead."""


def main(args: list[str] | None = None) -> None:
    """Entry point: record until SIGINT/SIGTERM (or max_duration), then close the bag."""
    # rclpy's own handlers would end the spin with an exception; the node's only set a flag.
    sys.exit(run_node(BagRecordNode, args, name="bag_record",
                      signal_handler_options=SignalHandlerOptions.NO))


if __name__ == "__main__":
    main()
