"""Stand-ins for the sensors: the device emulator (real frames on a pty or UDP), the signals it
sends (an analytic waveform, the model's simulation, a recorded bag) and the synthetic sensor
models (noise, drift, quantisation, sampling) the bundled bags are generated with."""

from fingertip_sensors.emulation.emulator import Emulator, Faults, PtyLink, UdpLink
from fingertip_sensors.emulation.sensor_model import ChannelModel, SamplingModel, sample_times
from fingertip_sensors.emulation.sources import ModelWrench, RecordedWrench, StickSlipWaveform

__all__ = [
    "ChannelModel",
    "Emulator",
    "Faults",
    "ModelWrench",
    "PtyLink",
    "RecordedWrench",
    "SamplingModel",
    "StickSlipWaveform",
    "UdpLink",
    "sample_times",
]
