"""The slip detector's pure core and its offline tools (no rclpy)."""

from fingertip_sensors.detection.core import DetectorConfig, DetectorWarning, SlipDetector
from fingertip_sensors.detection.fingertip import Fingertip, FingertipError, load_fingertip

__all__ = [
    "DetectorConfig",
    "DetectorWarning",
    "Fingertip",
    "FingertipError",
    "SlipDetector",
    "load_fingertip",
]
