"""The device side of a driver, without ROS: frames and their codecs, calibration to SI, tare,
stamping from the device's sample counter, the byte transports, the reader thread
(``SensorDriver``), its diagnostics policy, and the serialised WrenchStamped it publishes."""

from fingertip_sensors.device.calibration import Calibration, CalibrationError, load_calibration
from fingertip_sensors.device.codec import CODEC_NAMES, make_decoder, make_encoder
from fingertip_sensors.device.driver import LinkState, Sample, SensorDriver
from fingertip_sensors.device.frame import FrameLayout, RawFrame
from fingertip_sensors.device.stamping import CounterStamper

__all__ = [
    "CODEC_NAMES",
    "Calibration",
    "CalibrationError",
    "CounterStamper",
    "FrameLayout",
    "LinkState",
    "RawFrame",
    "Sample",
    "SensorDriver",
    "load_calibration",
    "make_decoder",
    "make_encoder",
]
