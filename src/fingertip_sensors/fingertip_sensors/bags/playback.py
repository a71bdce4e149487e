"""Playback planning for bag replay: topic selection, remapping, the time window, the clock that
maps bag time to wall time under a rate factor and pauses, and the read-ahead queue.

Pure Python (no rclpy) so that the scheduling maths is tested without a ROS graph. Times are
integers in nanoseconds (bag stamps) and floats in seconds (wall clock, ``time.monotonic``).
"""

from __future__ import annotations

import re
import threading
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TypeVar

from rosbags.interfaces import Qos, QosDurability, QosReliability

T = TypeVar("T")

__all__ = [
    "PASS_END",
    "BadParameterError",
    "NothingToPlayError",
    "PlaybackClock",
    "PlaybackWindow",
    "ReadAhead",
    "merge_offers",
    "output_topic",
    "parse_remaps",
    "playback_window",
    "select_topics",
]

_NAME = re.compile(r"^/?[A-Za-z_~{][A-Za-z0-9_/{}~]*$")


class BadParameterError(ValueError):
    """A parameter value that is wrong whatever the bag holds (a regular expression that does not
    compile, a malformed remap rule, a window outside the bag): exit status 2."""


class NothingToPlayError(ValueError):
    """A selection that the bag cannot satisfy (a named topic it lacks, a filter matching none of
    its topics): exit status 1, as for any bag that cannot be played."""


def select_topics(
    available: Sequence[str],
    include: Sequence[str] = (),
    include_regex: str = "",
    exclude: Sequence[str] = (),
    exclude_regex: str = "",
) -> list[str]:
    """The recorded topics to play, as ``ros2 bag play`` filters them.

    A topic is played when it is named in ``include`` or matches ``include_regex`` (all topics when
    both are empty) and is neither named in ``exclude`` nor matches ``exclude_regex``. Names given
    in ``include`` that the bag lacks, or a selection that comes out empty, raise ``ValueError``.
    """
    names = [_absolute(t) for t in available]
    wanted = {_absolute(t) for t in include}
    if missing := sorted(wanted - set(names)):
        raise NothingToPlayError(
            f"parameter topics names {missing}, which the bag does not have; it has {sorted(names)}"
        )
    inc = _compile("regex", include_regex)
    exc = _compile("exclude_regex", exclude_regex)
    unwanted = {_absolute(t) for t in exclude}
    chosen = [
        t
        for t in names
        if ((not wanted and inc is None) or t in wanted or (inc is not None and inc.search(t)))
        and t not in unwanted
        and not (exc is not None and exc.search(t))
    ]
    if not chosen:
        raise NothingToPlayError(
            f"the topic filter (topics={list(include)}, regex={include_regex!r}, "
            f"exclude_topics={list(exclude)}, "
            f"exclude_regex={exclude_regex!r}) matches none of the bag's topics {sorted(names)}"
        )
    return chosen


def parse_remaps(rules: Sequence[str]) -> dict[str, str]:
    """``["from:=to", ...]`` as a mapping of absolute recorded names to output names."""
    remaps: dict[str, str] = {}
    for rule in rules:
        source, sep, target = rule.partition(":=")
        if not sep or not _NAME.match(source) or not _NAME.match(target):
            raise BadParameterError(
                f"parameter remap has rule {rule!r}; expected 'recorded_topic:=new_topic'")
        remaps[_absolute(source)] = target
    return remaps


def output_topic(recorded: str, remaps: Mapping[str, str]) -> str:
    """The name a recorded topic is published on: its remap, else the recorded (absolute) name."""
    return remaps.get(_absolute(recorded), _absolute(recorded))


def merge_offers(offers: Sequence[Qos]) -> Qos | None:
    """One publisher profile standing for all recorded offers (None when the bag recorded none).

    Equal offers are replayed as they were. Mixed offers fall back to the least strict reliability
    and durability, so that every subscriber that matched one of the recorded publishers still
    matches the replay; the depth is the largest offered.
    """
    if not offers:
        return None
    first = offers[0]
    if all(o == first for o in offers):
        return first
    reliable = all(o.reliability == QosReliability.RELIABLE for o in offers)
    transient = all(o.durability == QosDurability.TRANSIENT_LOCAL for o in offers)
    return first._replace(
        depth=max(o.depth for o in offers),
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient else QosDurability.VOLATILE,
    )


@dataclass(frozen=True)
class PlaybackWindow:
    """The part of the bag one pass plays: ``start_ns <= stamp < stop_ns``."""

    start_ns: int
    stop_ns: int


def playback_window(
    bag_start_ns: int, bag_end_ns: int, start_offset_s: float, duration_s: float, until_ns: int = -1
) -> PlaybackWindow:
    """The window from ``start_offset_s`` after the first message, ``duration_s`` long (0: to the
    end), ending at the latest with the message stamped ``until_ns`` (negative: no such end)."""
    if start_offset_s < 0:
        raise BadParameterError(f"parameter start_offset is {start_offset_s} s; expected >= 0")
    if duration_s < 0:
        raise BadParameterError(f"parameter duration is {duration_s} s; expected >= 0 (0 plays to the end)")
    start = bag_start_ns + round(start_offset_s * 1e9)
    span = (bag_end_ns - bag_start_ns) * 1e-9
    if start > bag_end_ns:
        raise BadParameterError(
            f"parameter start_offset={start_offset_s} refused: the bag spans {span:.6f} s; "
            f"allowed is 0..{span:.6f}"
        )
    stop = bag_end_ns + 1 if duration_s == 0 else min(bag_end_ns + 1, start + round(duration_s * 1e9))
    if until_ns >= 0:
        if until_ns < start:
            raise BadParameterError(
                f"playback_until ({until_ns} ns since the epoch) is before the playback starts "
                f"({start} ns); allowed is {start}..{bag_end_ns} ns"
            )
        stop = min(stop, until_ns + 1)
    return PlaybackWindow(start, max(stop, start + 1))


class PlaybackClock:
    """Maps bag time to wall time: ``wall = anchor_wall + (bag - anchor_bag) / rate``, frozen while paused.

    Changing the rate or pausing re-anchors at the current instant, so the bag time already played
    never jumps. All methods take the current wall time explicitly: the class holds no clock.
    """

    def __init__(self, bag_start_ns: int, wall_now: float, rate: float, paused: bool = False) -> None:
        _check_rate(rate)
        self._rate = rate
        self._anchor_bag = bag_start_ns
        self._anchor_wall = wall_now
        self._paused = paused

    @property
    def rate(self) -> float:
        """Playback speed relative to the recording [-]."""
        return self._rate

    @property
    def paused(self) -> bool:
        """Whether bag time stands still."""
        return self._paused

    def bag_time(self, wall_now: float) -> int:
        """The bag time [ns] that corresponds to ``wall_now`` [s]."""
        if self._paused:
            return self._anchor_bag
        return self._anchor_bag + round((wall_now - self._anchor_wall) * self._rate * 1e9)

    def wall_time(self, bag_ns: int) -> float:
        """When [s] the message stamped ``bag_ns`` is due; +inf while paused."""
        if self._paused:
            return float("inf")
        return self._anchor_wall + (bag_ns - self._anchor_bag) * 1e-9 / self._rate

    def pause(self, wall_now: float) -> None:
        """Freeze bag time at ``wall_now``."""
        if not self._paused:
            self._anchor_bag = self.bag_time(wall_now)
            self._anchor_wall = wall_now
            self._paused = True

    def resume(self, wall_now: float) -> None:
        """Let bag time run again from where it was frozen."""
        if self._paused:
            self._anchor_wall = wall_now
            self._paused = False

    def set_rate(self, rate: float, wall_now: float) -> None:
        """Change speed without moving the bag time reached at ``wall_now``."""
        _check_rate(rate)
        self._anchor_bag = self.bag_time(wall_now)
        self._anchor_wall = wall_now
        self._rate = rate

    def restart(self, bag_start_ns: int, wall_now: float) -> None:
        """Begin a new pass (loop) at ``bag_start_ns``, keeping rate and pause state."""
        self._anchor_bag = bag_start_ns
        self._anchor_wall = wall_now

    def seek(self, bag_ns: int, wall_now: float) -> None:
        """Jump to ``bag_ns`` (seek, play_next), keeping rate and pause state."""
        self.restart(bag_ns, wall_now)


def _check_rate(rate: float) -> None:
    if not rate > 0 or rate == float("inf"):
        raise ValueError(f"parameter rate is {rate}; expected a finite factor > 0")


def _absolute(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def _compile(parameter: str, pattern: str) -> re.Pattern[str] | None:
    if not pattern:
        return None
    try:
        return re.compile(pattern)
    except re.error as err:
        raise BadParameterError(
            f"parameter {parameter}={pattern!r} refused: not a regular expression ({err})") from err


class _PassEnd:
    def __repr__(self) -> str:
        return "PASS_END"


PASS_END = _PassEnd()
"""What ``ReadAhead.get`` returns after the last message of a pass."""


class ReadAhead:
    """Reads the bag in a thread of its own, ahead of the playback, up to ``capacity`` messages.

    Reading a chunk (decompression, parsing) takes milliseconds; done on the playback thread, it
    made the first message of each pass late and the next ones a burst. Here the next messages,
    including the first of the next pass, are already decoded when they are due. ``read(lo, hi)``
    iterates the messages with ``lo <= stamp < hi``. ``passes`` (0: without end) passes over
    ``window`` are read; ``seek`` restarts the current pass at another time and drops what was
    read ahead. ``get`` returns a message, ``PASS_END``, or None at the end of the last pass.
    """

    def __init__(self, read: Callable[[int, int], Iterator[T]], window: PlaybackWindow, passes: int,
                 capacity: int = 1000, batch: int = 64) -> None:
        if capacity < 1:
            raise BadParameterError(f"parameter read_ahead_queue_size is {capacity}; expected >= 1")
        self._read = read
        self._window = window
        self._passes = passes
        self._capacity = capacity
        self._batch = max(1, min(batch, capacity))
        self._cond = threading.Condition()
        self._queue: deque[tuple[int, list[object]]] = deque()
        self._queued = 0
        self._generation = 0
        self._seek_to: int | None = None
        self._closed = False
        self._current: list[object] = []
        self._position = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="bag_read_ahead", daemon=True)

    def start(self) -> None:
        """Start reading."""
        self._thread.start()

    def get(self, timeout: float | None = None) -> object | None:
        """The next message or ``PASS_END``; None after the last pass. Raises what the reading
        raised; ``TimeoutError`` when nothing came within ``timeout``."""
        if self._position < len(self._current):
            item = self._current[self._position]
            self._position += 1
            return item
        with self._cond:
            while True:
                while self._queue and self._queue[0][0] != self._generation:
                    self._queued -= len(self._queue.popleft()[1])
                if self._queue:
                    _, batch = self._queue.popleft()
                    self._queued -= len(batch)
                    self._cond.notify_all()
                    break
                if self.error is not None:
                    raise self.error
                if not self._thread.is_alive() and self._seek_to is None:
                    return None
                if not self._cond.wait(timeout):
                    raise TimeoutError("nothing was read ahead in time")
        self._current, self._position = batch, 1
        return batch[0]

    def seek(self, bag_ns: int, passes_left: int) -> None:
        """Continue at ``bag_ns`` with ``passes_left`` passes to read, this one included (0: without
        end); what was read ahead is dropped."""
        with self._cond:
            self._generation += 1
            self._seek_to = bag_ns
            self._passes = passes_left
            self._current, self._position = [], 0
            self._cond.notify_all()
            if not self._thread.is_alive() and self._thread.ident is not None:
                self._thread = threading.Thread(target=self._run, name="bag_read_ahead", daemon=True)
                self._thread.start()

    def close(self) -> None:
        """Stop reading."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join()

    def _run(self) -> None:
        try:
            done = 0
            start = self._window.start_ns
            while True:
                with self._cond:
                    if self._seek_to is not None:
                        start, self._seek_to, done = self._seek_to, None, 0
                    if self._closed or (self._passes and done >= self._passes):
                        break
                    generation = self._generation
                # Cut short by a seek or a close: the top of the loop sees which.
                if self._fill(generation, start):
                    done += 1
                    start = self._window.start_ns
        except BaseException as err:  # handed to the playback thread by get()
            self.error = err
        finally:
            with self._cond:
                self._cond.notify_all()

    def _fill(self, generation: int, start: int) -> bool:
        """Read one pass from ``start``; False when a seek or close cut it short."""
        batch: list[object] = []
        for message in self._read(start, self._window.stop_ns):
            batch.append(message)
            if len(batch) >= self._batch or not self._queue:
                if not self._put(generation, batch):
                    return False
                batch = []
        batch.append(PASS_END)
        return self._put(generation, batch)

    def _put(self, generation: int, batch: list[object]) -> bool:
        with self._cond:
            while (self._queued >= self._capacity and generation == self._generation
                   and not self._closed):
                self._cond.wait(0.1)
            if generation != self._generation or self._closed:
                return False
            self._queue.append((generation, batch))
            self._queued += len(batch)
            self._cond.notify_all()
            return True
