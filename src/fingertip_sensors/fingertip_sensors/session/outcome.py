"""A session's warnings against its truth, and the one-line texts the runner and the report print.

Pure: warnings and truth events are plain records (as the session's ``session.json`` holds them).
"Warned ahead" means a centre-zone or incipient warning stamped before the true gross slip
(t_A); its lead is t_A minus the first such warning's stamp. A session without true slip (a
press with no drag) should have no warning at all.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from fingertip_sensors.detection.core import KIND_CENTRE_ZONE_SLIP, KIND_GROSS_SLIP, KIND_INCIPIENT

__all__ = ["KIND_NAMES", "Outcome", "describe_warning", "outcome"]

KIND_NAMES = {
    KIND_INCIPIENT: "INCIPIENT",
    KIND_CENTRE_ZONE_SLIP: "CENTRE_ZONE_SLIP",
    KIND_GROSS_SLIP: "GROSS_SLIP",
}
SOURCE_NAMES = {0: "sensor", 1: "model"}
# fingertip_msgs/SlipEvent kinds of the bags' ground truth.
TRUE_END_FIRST_SLIP, TRUE_CENTRE_SLIP, TRUE_GROSS_SLIP = 0, 1, 2


def _f(value: Any) -> float:
    return math.nan if value is None else float(value)


def _evidence(name: str, value: float, t0: float) -> str:
    # A stamp among the evidence (onset_s) reads as a time on the session's axis, as t does.
    if name.endswith("_s") and t0 > 1e6 and abs(value - t0) < 1e6:
        return f"{name}=t {value - t0:.3f}"
    return f"{name}={value:.4g}"


def describe_warning(w: Mapping[str, Any], t0: float) -> str:
    """``t=2.019 s GROSS_SLIP (sensor) stamp 1700000002.019, lead time -, evidence a=1, b=2``."""
    kind = KIND_NAMES.get(int(w["kind"]), f"kind {w['kind']}")
    source = SOURCE_NAMES.get(int(w["source"]), f"source {w['source']}")
    lead = _f(w.get("lead_time"))
    lead_text = f"{lead:.3f} s" if math.isfinite(lead) else "unknown (mu not calibrated yet)"
    evidence = ", ".join(_evidence(k, _f(v), t0) for k, v in w.get("evidence", {}).items())
    stamp = float(w["stamp"])
    return (
        f"t={stamp - t0:7.3f} s  {kind} ({source})  stamp {stamp:.4f}  lead time {lead_text}  "
        f"evidence: {evidence or 'none'}"
    )


@dataclass(frozen=True)
class Outcome:
    gross_slip: float  # true t_A [s, data clock]; NaN: no slip in this recording
    centre_slip: float  # true first slip of the centre cantilever; NaN when unknown
    warnings: int
    first_warning: float  # stamp of the first warning; NaN: none
    first_kind: int | None
    ahead: bool  # a warning before t_A
    lead: float  # t_A - first warning before it [s]; NaN when not ahead
    gross_delay: float  # first GROSS_SLIP warning - t_A [s]; NaN when none
    false_alarms: int  # warnings in a recording without slip

    def line(self, t0: float) -> str:
        if not math.isfinite(self.gross_slip):
            verdict = "no true slip in this recording"
            return f"{verdict}; warnings {self.warnings}" + (
                " (false alarms)" if self.warnings else " (right)"
            )
        parts = [f"true gross slip at t={self.gross_slip - t0:.3f} s"]
        if self.ahead:
            parts.append(
                f"WARNED AHEAD by {self.lead * 1e3:.0f} ms "
                f"({KIND_NAMES.get(self.first_kind or 0, '?')} at t={self.first_warning - t0:.3f} s)"
            )
        elif math.isfinite(self.first_warning):
            parts.append(
                f"not warned ahead: first warning "
                f"{KIND_NAMES.get(self.first_kind or 0, '?')} "
                f"{(self.first_warning - self.gross_slip) * 1e3:.0f} ms after it"
            )
        else:
            parts.append("no warning at all (missed)")
        if math.isfinite(self.gross_delay):
            parts.append(f"gross slip reported {self.gross_delay * 1e3:+.0f} ms from the truth")
        return "; ".join(parts)


def outcome(warnings: Sequence[Mapping[str, Any]], truth: Sequence[Mapping[str, Any]]) -> Outcome:
    """Judge a single-stroke recording's warnings against its true slip events."""
    stamps = sorted((float(w["stamp"]), int(w["kind"])) for w in warnings)
    gross = min((float(e["stamp"]) for e in truth if int(e["kind"]) == TRUE_GROSS_SLIP), default=math.nan)
    centre = min((float(e["stamp"]) for e in truth if int(e["kind"]) == TRUE_CENTRE_SLIP), default=math.nan)
    first, first_kind = stamps[0] if stamps else (math.nan, None)
    if not math.isfinite(gross):
        return Outcome(gross, centre, len(stamps), first, first_kind, False, math.nan, math.nan, len(stamps))
    # Ahead: a centre-zone or incipient warning before t_A (a gross-slip warning reports, not warns).
    before = [(s, k) for s, k in stamps if s < gross and k != KIND_GROSS_SLIP]
    lead = gross - before[0][0] if before else math.nan
    gross_warn = min((s for s, k in stamps if k == KIND_GROSS_SLIP), default=math.nan)
    return Outcome(gross, centre, len(stamps), first, first_kind, bool(before), lead, gross_warn - gross, 0)
