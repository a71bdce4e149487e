"""The recorder's core, without ROS: which topics to take, a buffer between the subscriptions and
the disk, the writer thread, pause, snapshot, split, and the accounting of every lost message.

The subscription side only calls ``Recorder.push`` (an append to a deque, no I/O, no lock), so a
slow disk never holds up taking messages from DDS; the writer thread drains the deque in batches
into ``McapBagWriter``. Messages are lost in two places, both counted per topic:

* ``buffer``: the buffer holds ``max_cache_size`` bytes not yet written (the disk or the writer is
  slower than the stream); what arrives beyond that is dropped;
* ``dds``: the middleware dropped messages before the recorder took them (its history of
  ``depth`` messages overflowed, or a best-effort sample never came), seen as gaps in each
  publisher's sequence numbers (``SequenceGaps``).

Each loss is warned about (at most once per flush period, with the counts since the last warning),
kept in ``lost_messages.yaml`` beside the storage files while recording (it survives a hard kill:
``bag_reindex`` folds it into the metadata), and written into ``metadata.yaml`` as
``custom_data["fingertip_sensors.lost_messages"]`` when the bag is closed.

Readers play a bag in log-time order, so within a topic the recorder's log times increase in the
order the messages were taken (``TakeOrderTimes``): the DDS receive time, except where a sample
was held back behind a resent one.

In snapshot mode nothing is written until ``snapshot()``: the writer thread keeps the newest
``max_cache_size`` bytes (and, with ``snapshot_duration``, at most that much time) in a ring, and
a snapshot writes the ring into the bag, as ``ros2 bag record --snapshot-mode`` does.
"""

from __future__ import annotations

import os
import re
import threading
import time
from collections import deque
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rosbags.interfaces import Qos

from fingertip_sensors.bags.writer import McapBagWriter, dump_yaml

__all__ = [
    "LOST_KEY",
    "LOST_SIDECAR",
    "RecordOptions",
    "Recorder",
    "SequenceGaps",
    "TakeOrderTimes",
    "TopicFilter",
    "read_lost_sidecar",
]

LOST_KEY = "fingertip_sensors.lost_messages"
LOST_SIDECAR = "lost_messages.yaml"


class TopicFilter:
    """Which topics of the graph a recorder takes, as ``ros2 bag record`` selects them.

    A topic is taken when ``all_topics`` is set, it is named in ``topics`` or it matches ``regex``,
    and it is neither named in ``exclude_topics`` nor matches ``exclude_regex``. Hidden topics (a
    name part starting with ``_``) are left out unless named or ``include_hidden`` is set. Bad
    regular expressions and an empty selection raise ``ValueError`` naming the parameter.
    """

    def __init__(
        self,
        all_topics: bool = False,
        *,
        topics: Sequence[str] = (),
        regex: str = "",
        exclude_topics: Sequence[str] = (),
        exclude_regex: str = "",
        include_hidden: bool = False,
    ) -> None:
        self.all_topics = all_topics
        self.named = [_absolute(t) for t in topics]
        self._regex = _compile("regex", regex)
        self._excluded = {_absolute(t) for t in exclude_topics}
        self._exclude_regex = _compile("exclude_regex", exclude_regex)
        self._hidden = include_hidden
        if not (all_topics or self.named or self._regex):
            raise ValueError(
                "nothing to record: parameters all, topics and regex are all empty; expected all:=true, "
                "a list of topics or a regular expression"
            )

    def wants(self, topic: str) -> bool:
        """Whether ``topic`` (absolute) is recorded once a publisher of it appears."""
        if topic in self._excluded or (self._exclude_regex is not None and self._exclude_regex.search(topic)):
            return False
        if topic in self.named:
            return True
        if not self._hidden and any(part.startswith("_") for part in topic.split("/")):
            return False
        return self.all_topics or (self._regex is not None and self._regex.search(topic) is not None)

    def describe(self) -> str:
        """The selection in words, for the start-up log."""
        parts = []
        if self.all_topics:
            parts.append("all topics")
        if self.named:
            parts.append(", ".join(self.named))
        if self._regex is not None:
            parts.append(f"topics matching {self._regex.pattern!r}")
        text = " and ".join(parts)
        if self._excluded:
            text += f", except {', '.join(sorted(self._excluded))}"
        if self._exclude_regex is not None:
            text += f", except those matching {self._exclude_regex.pattern!r}"
        return text


class SequenceGaps:
    """Messages a subscription missed, from each publisher's sequence numbers (1, 2, 3, ...).

    The first number seen from a publisher sets its start (what it sent before the subscription
    matched is not a loss); a number that does not increase means the publisher restarted.
    """

    def __init__(self) -> None:
        self._last: dict[Hashable, int] = {}

    def missed(self, publisher: Hashable, sequence: int) -> int:
        """Messages missing just before ``sequence`` from ``publisher``."""
        last = self._last.get(publisher)
        self._last[publisher] = sequence
        if last is None or sequence <= last:
            return 0
        return sequence - last - 1


class TakeOrderTimes:
    """Log times that keep each topic's messages in the order they were taken.

    A reliable subscription hands over a publisher's samples in order, but each carries the time
    its own datagram arrived. When a sample was lost on the wire and resent (a lossy link, the
    backlog after a cut), the samples behind it arrived before it and were held until it came:
    their receive times are earlier than its. Bag readers order by log time, so those times would
    put the held samples before the one they waited for. A time not later than the topic's last
    one is therefore replaced by that one + 1 ns, which is about when the held sample could first
    be taken. (A system clock stepped back holds a topic's times just above the last one until
    it has caught up again.)
    """

    def __init__(self) -> None:
        self._last: dict[int, int] = {}

    def time(self, topic: int, received_ns: int) -> int:
        """The log time [ns] of the next message taken on topic index ``topic``, received at
        ``received_ns``."""
        last = self._last.get(topic)
        if last is not None and received_ns <= last:
            received_ns = last + 1
        self._last[topic] = received_ns
        return received_ns


@dataclass(frozen=True)
class RecordOptions:
    """How the recorder buffers and writes."""

    max_cache_size: int = 100 * 2**20
    """Bytes received and not yet written before new messages are dropped (snapshot mode: the
    ring's size) [B]."""
    flush_period_s: float = 0.5
    """Close the open chunk and hand it to the OS this often [s]: what a hard kill can lose."""
    snapshot_mode: bool = False
    snapshot_duration_ns: int = 0
    """With snapshot mode, keep at most this much time in the ring [ns]; 0: by size only."""
    start_paused: bool = False
    poll_s: float = 0.002
    """How long the writer thread sleeps when the buffer is empty [s]."""


@dataclass
class _Loss:
    dds: int = 0
    buffer: int = 0


class Recorder:
    """Buffer, writer thread and accounting between subscriptions and a ``McapBagWriter``.

    ``add_topic`` returns the index that ``push`` and ``count_dds_loss`` take. ``warn`` receives
    the sentences a user must see (losses); it is called from the writer thread.
    """

    def __init__(self, writer: McapBagWriter, options: RecordOptions, warn: Callable[[str], None]) -> None:
        if options.max_cache_size < 1:
            raise ValueError(f"max_cache_size is {options.max_cache_size} B; expected >= 1")
        self._writer = writer
        self._options = options
        self._warn = warn
        self._names: list[str] = []
        self._loss: list[_Loss] = []
        self._queue: deque[tuple[int, int, int, bytes]] = deque()
        # Written by one thread each, so the difference is the buffered size without a lock.
        self._pushed_bytes = 0
        self._popped_bytes = 0
        self._paused = options.start_paused
        self._lock = threading.Lock()  # the writer: add_topic vs the writer thread
        self._ring: deque[tuple[int, int, int, bytes]] = deque()
        self._ring_bytes = 0
        self._commands: deque[tuple[str, threading.Event, list[int]]] = deque()
        self._stop = threading.Event()
        self._reported = (0, 0)
        self._sidecar = writer.path / LOST_SIDECAR
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="bag_writer", daemon=True)

    # --- the subscription side ---------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, msgdef: str, type_hash: str, qos: Sequence[Qos]) -> int:
        """Declare a topic to the bag; return its index for ``push``."""
        with self._lock:
            self._writer.add_topic(topic, msgtype, msgdef, type_hash, qos)
            self._names.append(topic)
            self._loss.append(_Loss())
            return len(self._names) - 1

    def push(self, index: int, received_ns: int, sent_ns: int, data: bytes) -> None:
        """Hand one received message to the writer thread (called for every message: no I/O)."""
        if self._paused:
            return
        size = len(data)
        if self._pushed_bytes - self._popped_bytes + size > self._options.max_cache_size:
            self._loss[index].buffer += 1
            return
        self._pushed_bytes += size
        self._queue.append((index, received_ns, sent_ns, data))

    def count_dds_loss(self, index: int, missed: int) -> None:
        """Messages of topic ``index`` that the middleware dropped before they were taken."""
        self._loss[index].dds += missed

    # --- control (services) --------------------------------------------------------------------
    @property
    def paused(self) -> bool:
        """Whether arriving messages are left out of the bag."""
        return self._paused

    def pause(self) -> None:
        """Leave arriving messages out until ``resume`` (they are not losses)."""
        self._paused = True

    def resume(self) -> None:
        """Record arriving messages again."""
        self._paused = False

    def snapshot(self, timeout_s: float = 10.0) -> int:
        """Write the ring (snapshot mode) into the bag now; the number of messages written."""
        if not self._options.snapshot_mode:
            raise ValueError("snapshot needs parameter snapshot_mode:=true; this recorder writes as it goes")
        return self._command("snapshot", timeout_s)

    def split(self, timeout_s: float = 10.0) -> int:
        """Continue in a new storage file; the index of the file now written to."""
        return self._command("split", timeout_s)

    def _command(self, name: str, timeout_s: float) -> int:
        if self.error is not None:
            raise RuntimeError(f"the bag writer stopped: {self.error}")
        done, result = threading.Event(), [0]
        self._commands.append((name, done, result))
        if not done.wait(timeout_s):
            raise TimeoutError(f"the bag writer did not {name} within {timeout_s} s")
        return result[0]

    # --- accounting ----------------------------------------------------------------------------
    def lost(self) -> dict[str, dict[str, int]]:
        """Lost messages per topic: ``{"dds": n, "buffer": n}``."""
        return {name: {"dds": loss.dds, "buffer": loss.buffer}
                for name, loss in zip(self._names, self._loss, strict=True)}

    @property
    def buffered_bytes(self) -> int:
        """Bytes received and not yet written [B]."""
        return self._pushed_bytes - self._popped_bytes

    # --- the writer thread -----------------------------------------------------------------------
    def start(self) -> None:
        """Start the writer thread."""
        self._thread.start()

    def close(self) -> dict[str, int]:
        """Write what is buffered (not the snapshot ring), finish the bag with the loss counts in its
        metadata; return the messages written per topic."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        elif self.error is None:
            self._drain(len(self._queue))  # never started: write what came
        with self._lock:
            lost = self.lost()
            self._writer.close({LOST_KEY: dump_yaml(lost)})
        self._report(final=True)
        self._sidecar.unlink(missing_ok=True)  # the counts are in metadata.yaml now
        return self._writer.topic_counts

    def _run(self) -> None:
        options = self._options
        next_flush = time.monotonic() + options.flush_period_s
        try:
            while True:
                while self._commands:
                    self._do(*self._commands.popleft())
                pending = len(self._queue)
                if pending:
                    self._drain(min(pending, 10_000))
                elif self._stop.is_set():
                    break
                else:
                    time.sleep(options.poll_s)
                now = time.monotonic()
                if now >= next_flush:
                    next_flush = now + options.flush_period_s
                    with self._lock:
                        self._writer.flush()
                    self._report()
        except BaseException as err:  # a full disk: say so, stop writing, leave what is on disk
            self.error = err
            self._warn(f"the bag writer stopped: {type(err).__name__}: {err}; what was flushed is on disk")
            while self._commands:
                _, done, _ = self._commands.popleft()
                done.set()

    def _drain(self, count: int) -> None:
        queue = self._queue
        batch = [queue.popleft() for _ in range(count)]
        self._popped_bytes += sum(len(item[3]) for item in batch)
        if self._options.snapshot_mode:
            self._keep(batch)
            return
        self._write(batch)

    def _write(self, batch: Sequence[tuple[int, int, int, bytes]]) -> None:
        names, write = self._names, self._writer.write
        with self._lock:
            for index, received, sent, data in batch:
                write(names[index], received, data, sent)

    def _keep(self, batch: Sequence[tuple[int, int, int, bytes]]) -> None:
        ring = self._ring
        ring.extend(batch)
        self._ring_bytes += sum(len(item[3]) for item in batch)
        limit, span = self._options.max_cache_size, self._options.snapshot_duration_ns
        newest = ring[-1][1] if ring else 0
        while ring and (self._ring_bytes > limit or (span and newest - ring[0][1] > span)):
            self._ring_bytes -= len(ring.popleft()[3])

    def _do(self, name: str, done: threading.Event, result: list[int]) -> None:
        try:
            if name == "snapshot":
                self._drain(len(self._queue))
                batch = list(self._ring)
                self._ring.clear()
                self._ring_bytes = 0
                self._write(batch)
                with self._lock:
                    self._writer.flush()
                result[0] = len(batch)
            elif name == "split":
                with self._lock:
                    self._writer.split()
                    result[0] = len(self._writer.files) - 1
        finally:
            done.set()

    def _report(self, final: bool = False) -> None:
        dds = sum(loss.dds for loss in self._loss)
        buffer = sum(loss.buffer for loss in self._loss)
        if (dds, buffer) == self._reported:
            return
        previous_dds, previous_buffer = self._reported
        self._reported = (dds, buffer)
        per_topic = ", ".join(
            f"{name}: {loss.dds + loss.buffer}" for name, loss in zip(self._names, self._loss, strict=True)
            if loss.dds + loss.buffer)
        causes = []
        if dds > previous_dds:
            causes.append(f"{dds - previous_dds} dropped before the recorder took them (raise depth)")
        if buffer > previous_buffer:
            causes.append(f"{buffer - previous_buffer} dropped because {self._options.max_cache_size} B "
                          "were waiting to be written (the disk is too slow; raise max_cache_size)")
        self._warn(f"lost {dds + buffer - previous_dds - previous_buffer} messages since the last report "
                   f"({'; '.join(causes)}); lost so far per topic: {per_topic}")
        if not final:
            tmp = self._sidecar.with_suffix(".tmp")
            tmp.write_text(dump_yaml(self.lost()))
            os.replace(tmp, self._sidecar)


def read_lost_sidecar(bag: Path) -> dict[str, Any] | None:
    """The loss counts a recorder left beside its files (None when it left none)."""
    sidecar = bag / LOST_SIDECAR
    if not sidecar.exists():
        return None
    data = yaml.safe_load(sidecar.read_text())
    return data if isinstance(data, dict) else None


def _absolute(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def _compile(parameter: str, pattern: str) -> re.Pattern[str] | None:
    if not pattern:
        return None
    try:
        return re.compile(pattern)
    except re.error as err:
        raise ValueError(
            f"parameter {parameter}={pattern!r} refused: not a regular expression ({err})") from err
