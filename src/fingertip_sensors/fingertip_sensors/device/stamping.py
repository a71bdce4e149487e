"""Time stamps from a device's sample counter, anchored to the host clock; lost-sample counting.

A sample's stamp is ``n / rate + offset`` where ``n`` is the unwrapped counter. ``offset`` is a
lower envelope of ``receive_time - n / rate``: a sample cannot have been taken after it arrived,
so the smallest offset seen is the best anchor, and it may rise by at most ``drift_allowance``
seconds per second so that a device crystal slower than nominal is still followed.

A sample with the same counter as the one before is the same sample delivered twice (a link or
adapter that repeats a frame): ``stamp`` returns None for it, to be dropped, and counts it in
``duplicates``; it neither re-anchors time nor counts as a counter jump.
"""

from __future__ import annotations

from typing import NamedTuple

_NS = 1_000_000_000


class Stamp(NamedTuple):
    stamp_ns: int
    lost: int
    """Samples the counter says went missing just before this one."""
    reanchored: bool
    """True when this sample started a new time anchor (first sample, or counter discontinuity)."""


# A NamedTuple's generated __new__ is a Python function; building the tuple directly is one C call
# (``stamp`` runs once per sample).
_new_stamp = tuple.__new__


class CounterStamper:
    """Stamps a real device's samples: (counter, receive time) in, (stamp, lost count) out."""

    def __init__(
        self,
        rate_hz: float,
        counter_modulus: int = 1 << 16,
        use_counter: bool = True,
        drift_allowance: float = 1e-3,
        burst_slack_s: float = 0.05,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz={rate_hz} must be positive")
        self._period_ns = _NS / rate_hz
        self._rate = rate_hz
        self._modulus = counter_modulus
        self._use_counter = use_counter
        self._drift = drift_allowance
        self._slack = burst_slack_s
        self.counter_jumps = 0
        self.duplicates = 0
        self.reset()

    def reset(self) -> None:
        """Forget the anchor and the counter (a new device, or one known to have restarted)."""
        self._last_seq: int | None = None
        self._n = 0
        self._offset_ns = 0.0
        self._last_receive_ns = 0
        self._last_stamp_ns = -1
        self._reopened = False

    def reconnect(self) -> None:
        """The link was reopened: re-anchor time at the next sample, but keep the last counter.

        A device that kept sampling while its link was down (an unplugged USB adapter, a cable)
        shows the outage as a counter gap; the next sample counts it as lost when the gap fits the
        time that passed (no more than ``elapsed x rate`` + slack) and that time is under half a
        counter period (beyond it the 16-bit counter may have wrapped: the gap is ambiguous and is
        not counted). A gap that does not fit is a device restart: nothing is counted.
        """
        self._reopened = True

    def stamp(self, sequence: int, receive_ns: int) -> Stamp | None:
        """The stamp of a sample, or None when it repeats the last sample's counter (drop it)."""
        last = self._last_seq
        self._last_seq = sequence
        if last is None:
            return self._anchor(receive_ns, 0)
        delta = (sequence - last) % self._modulus
        since_ns = receive_ns - self._last_receive_ns
        if delta != 1 or self._reopened:
            # Not simply the next sample (a step of 1 is always plausible and never a restart, so
            # the usual case skips these checks).
            elapsed_s = max(0, since_ns) / _NS
            plausible = elapsed_s * self._rate + self._slack * self._rate + 16
            unambiguous = elapsed_s * self._rate < self._modulus // 2
            if delta == 0 and unambiguous:
                # The same sample again. After a reopen the next new sample still re-anchors.
                self.duplicates += 1
                return None
            if self._reopened:
                self._reopened = False
                lost = delta - 1 if unambiguous and 0 < delta <= plausible else 0
                return self._anchor(receive_ns, lost)
            if delta == 0 or delta > self._modulus // 2 or delta > plausible:
                # Duplicate, backwards or impossible jump: the device restarted its counter.
                self.counter_jumps += 1
                return self._anchor(receive_ns, 0)
        self._n += delta
        nominal = self._n * self._period_ns
        candidate = receive_ns - nominal
        allowed = self._offset_ns + self._drift * since_ns
        offset = self._offset_ns = allowed if allowed < candidate else candidate
        self._last_receive_ns = receive_ns
        stamp = int(nominal + offset) if self._use_counter else receive_ns
        if stamp <= self._last_stamp_ns:
            stamp = self._last_stamp_ns + 1
        self._last_stamp_ns = stamp
        return _new_stamp(Stamp, (stamp, delta - 1, False))

    def _anchor(self, receive_ns: int, lost: int) -> Stamp:
        self._n = 0
        self._offset_ns = float(receive_ns)
        self._last_receive_ns = receive_ns
        stamp = max(receive_ns, self._last_stamp_ns + 1)
        self._last_stamp_ns = stamp
        return Stamp(stamp, lost, True)
