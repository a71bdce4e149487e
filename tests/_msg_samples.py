"""One distinctive sample of each fingertip_msgs message, shared by the round-trip test and its peers.

Every field is set to a value unlike its default (the test checks that), with NaN, negative,
extreme and non-ASCII values where the type allows, so that a field dropped or mangled on the
wire cannot go unseen.
"""

from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from fingertip_msgs.msg import ChainState, ContactSummary, SlipEvent, SlipWarning


def _header(sec: int) -> Header:
    return Header(stamp=Time(sec=sec, nanosec=987_654_321), frame_id="fingertip_équateur")


def samples() -> dict[str, Any]:
    """Message type name -> sample instance."""
    n = 13
    chain = ChainState(
        header=_header(12),
        base_position=2.5e-3,
        base_velocity=2e-3,
        index=list(range(-6, 7)),
        rest_position=[k * 1e-3 for k in range(-6, 7)],
        position=[k * 1e-3 + 1e-6 * (k + 0.5) for k in range(-6, 7)],
        velocity=[(-1.0) ** k * 1e-4 for k in range(n)],
        friction=[-0.01 * k for k in range(n)],
        normal_force=[0.02 + 1e-3 * k for k in range(n)],
        state=[ChainState.STATE_SLIP if k % 3 else ChainState.STATE_STICK for k in range(n)],
        first_slip_time=[math.nan if k == 6 else 0.1 * k for k in range(n)],
    )
    contact = ContactSummary(
        header=_header(13),
        total_friction=-0.123456789,
        total_normal_force=1.5,
        friction_moment=-1.2e-3,
        stick_ratio=7.0 / 13.0,
        count_stuck=7,
        count_slipping=6,
        centre_state=ChainState.STATE_SLIP,
        centre_shear=-3.25e-3,
        centre_normal=0.0508,
        gross_slip=True,
        time_to_gross_slip=math.nan,
    )
    event = SlipEvent(header=_header(14), kind=SlipEvent.KIND_GROSS_SLIP, cantilever=-3)
    warning = SlipWarning(
        header=_header(15),
        kind=SlipWarning.KIND_CENTRE_ZONE_SLIP,
        source=SlipWarning.SOURCE_MODEL,
        lead_time=0.125,
        confidence=0.875,
        evidence_names=["centre_normal_drop", "shear/normal ratio", "µ_estimate"],
        evidence_values=[-1.5e-3, 0.42, math.inf],
    )
    return {type(m).__name__: m for m in (chain, contact, event, warning)}
