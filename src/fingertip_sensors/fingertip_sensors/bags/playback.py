"""Playback planning for bag replay: topic selection, remapping, the time window and the clock
that maps bag time to wall time under a rate factor and pauses.

Pure Python (no rclpy) so that the scheduling maths is tested without a ROS graph. Times are
integers in nanoseconds (bag stamps) and floats in seconds (wall clock, ``time.monotonic``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from rosbags.interfaces import Qos, QosDurability, QosReliability

__all__ = [
    "PlaybackClock",
    "PlaybackWindow",
    "merge_offers",
    "output_topic",
    "parse_remaps",
    "playback_window",
    "select_topics",
]

_NAME = re.compile(r"^/?[A-Za-z_~{][A-Za-z0-9_/{}~]*$")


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
        raise ValueError(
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
        raise ValueError(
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
            raise ValueError(f"parameter remap has rule {rule!r}; expected 'recorded_topic:=new_topic'")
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
    bag_start_ns: int, bag_end_ns: int, start_offset_s: float, duration_s: float
) -> PlaybackWindow:
    """The window from ``start_offset_s`` after the first message, ``duration_s`` long (0: to the end)."""
    if start_offset_s < 0:
        raise ValueError(f"parameter start_offset is {start_offset_s} s; expected >= 0")
    if duration_s < 0:
        raise ValueError(f"parameter duration is {duration_s} s; expected >= 0 (0 plays to the end)")
    start = bag_start_ns + round(start_offset_s * 1e9)
    if start > bag_end_ns:
        span = (bag_end_ns - bag_start_ns) * 1e-9
        raise ValueError(
            f"parameter start_offset is {start_offset_s} s, beyond the bag's {span:.6f} s; expected less"
        )
    stop = bag_end_ns + 1 if duration_s == 0 else min(bag_end_ns + 1, start + round(duration_s * 1e9))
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
        raise ValueError(f"parameter {parameter} is {pattern!r}, not a regular expression ({err})") from err
