"""The suite's topic names and the QoS each kind of stream uses, in one place.

Names are relative (docs/CONVENTIONS.md), so a node pushed into a namespace
(``--ros-args -r __ns:=/left``) moves with its topics; bags record them absolute, as the node
resolved them in the root namespace (``absolute()``). The QoS choices are plain data here so
that pure code (bag writers, generators) can use them; ``fingertip_model.ros.qos`` turns them
into rclpy profiles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

__all__ = [
    "CHAIN_STATE",
    "CLOCK",
    "CONTACT",
    "DIAGNOSTICS",
    "EVENTS",
    "GROUND_TRUTH",
    "LATCHED",
    "LOAD_CELL",
    "MICRO_SENSOR",
    "MODEL_LOAD_CELL",
    "MODEL_MICRO_SENSOR",
    "MODEL_SLIP_EVENTS",
    "SENSOR_PUBLISHER",
    "SENSOR_SUBSCRIBER",
    "SLIP_STATE",
    "SLIP_WARNING",
    "STAGE",
    "QosChoice",
    "absolute",
]

MICRO_SENSOR: Final = "fingertip/micro_sensor/wrench"
LOAD_CELL: Final = "fingertip/load_cell/wrench"
STAGE: Final = "fingertip/stage/position"
GROUND_TRUTH: Final = "fingertip/ground_truth/slip_events"
CONTACT: Final = "fingertip/model/contact"
CHAIN_STATE: Final = "fingertip/model/chain_state"
MODEL_MICRO_SENSOR: Final = "fingertip/model/micro_sensor/wrench"
MODEL_LOAD_CELL: Final = "fingertip/model/load_cell/wrench"
MODEL_SLIP_EVENTS: Final = "fingertip/model/slip_events"
SLIP_WARNING: Final = "fingertip/slip_warning"
SLIP_STATE: Final = "fingertip/slip_state"
DIAGNOSTICS: Final = "/diagnostics"
CLOCK: Final = "/clock"


def absolute(topic: str) -> str:
    """The name a node in the root namespace gives ``topic``."""
    return topic if topic.startswith("/") else "/" + topic


@dataclass(frozen=True)
class QosChoice:
    """A QoS profile as data: reliability, history depth (0: keep all) and durability."""

    reliability: Literal["reliable", "best_effort"]
    depth: int
    durability: Literal["volatile", "transient_local"] = "volatile"


# REP 2003: sensor drivers publish reliable; live consumers subscribe best effort (sensor data).
SENSOR_PUBLISHER: Final = QosChoice("reliable", 100)
SENSOR_SUBSCRIBER: Final = QosChoice("best_effort", 5)
# Warnings and events are rare and must not be lost; the detector's state topic is latched.
EVENTS: Final = QosChoice("reliable", 100)
LATCHED: Final = QosChoice("reliable", 1, "transient_local")
