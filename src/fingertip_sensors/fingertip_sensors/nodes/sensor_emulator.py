"""``sensor_emulator``: a stand-in for either sensor, writing its real frames to a pty or UDP.

Parameters pick the sensor (its calibration and default codec), the link, the source (the
analytic stick-slip waveform, fingertip_model's simulation of a scene, or a recorded bag) and the
fault knobs; ``plugged`` and ``silent`` can be changed at run time to unplug the device or make it
fall silent.
"""

from __future__ import annotations

import sys
from typing import Any

from fingertip_model.ros.entry import StartupError, run_node
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec
from rclpy.node import Node

from fingertip_sensors.device.calibration import load_calibration, shipped_calibration
from fingertip_sensors.device.codec import CODEC_NAMES, check_fits, make_encoder
from fingertip_sensors.emulation.emulator import Emulator, Faults, Link, PtyLink, UdpLink
from fingertip_sensors.emulation.sources import ModelWrench, RecordedWrench, Source, StickSlipWaveform

_SENSORS = {"pd3": ("pd3.yaml", "dle"), "micro_sensor": ("micro_sensor.yaml", "hexline")}
_FAULTS = ("noise_counts", "drop_byte_probability", "corrupt_probability")


def _non_empty(value: Any) -> str | None:
    return None if isinstance(value, str) and value.strip() else "a non-empty string"


def _specs() -> list[ParameterSpec]:
    return [
        ParameterSpec("sensor", "pd3", "Which sensor to emulate [-]", choices=tuple(_SENSORS)),
        ParameterSpec(
            "codec", "", "Frame protocol; empty: the sensor's shipped one [-]", choices=("", *CODEC_NAMES)
        ),
        ParameterSpec("calibration_file", "", "Calibration YAML; empty: the sensor's shipped one [-]"),
        ParameterSpec("link", "pty", "Where frames go [-]", choices=("pty", "udp")),
        ParameterSpec("link_path", "/tmp/fingertip_sensor", "Symlink to the pty's device (link pty) [-]"),
        ParameterSpec("udp_host", "127.0.0.1", "Destination address (link udp) [-]"),
        ParameterSpec("udp_port", 47000, "Destination port (link udp) [-]", low=1, high=65535),
        ParameterSpec("sample_rate", 1000.0, "Frames per second [Hz]", low=1.0, high=20_000.0),
        ParameterSpec(
            "source",
            "waveform",
            "What is measured: the analytic waveform, fingertip_model's simulation, or a bag [-]",
            choices=("waveform", "model", "bag"),
        ),
        ParameterSpec(
            "model_scene", "paper", "fingertip_model scene: a shipped name or a YAML path (source model) [-]"
        ),
        ParameterSpec("model_solver", "event", "fingertip_model solver (source model) [-]", check=_non_empty),
        ParameterSpec("bag_path", "", "rosbag2 bag to replay values from (source bag) [-]"),
        ParameterSpec("bag_topic", "", "WrenchStamped topic in the bag (source bag) [-]"),
        ParameterSpec("celsius", 25.0, "Sensor temperature reported [degC]", low=-40.0, high=125.0),
        ParameterSpec("noise_counts", 0.0, "Gaussian noise std dev [A/D counts]", False, low=0.0, high=1e6),
        ParameterSpec("drop_byte_probability", 0.0, "Chance per frame of losing a byte [1]", False, 0.0, 1.0),
        ParameterSpec("corrupt_probability", 0.0, "Chance per frame of a changed byte [1]", False, 0.0, 1.0),
        ParameterSpec("seed", 0, "Random seed of the fault knobs [-]", low=0, high=2**31 - 1),
        ParameterSpec("plugged", True, "False unplugs the device (the pty disappears) [-]", False),
        ParameterSpec("silent", False, "True: plugged but sending nothing [-]", False),
    ]


class EmulatorNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sensor_emulator", **kwargs)
        self.params = ParameterSet(self, _specs())
        try:
            self.emulator = self._emulator()
        except (ValueError, OSError) as error:  # a calibration, scene, bag or link that is unusable
            raise StartupError(str(error)) from error
        self.params.on_change = self._changed
        self.emulator.start()

    def _emulator(self) -> Emulator:
        p = self.params
        calibration_name, default_codec = _SENSORS[p["sensor"]]
        calibration = load_calibration(p["calibration_file"] or shipped_calibration(calibration_name))
        codec = p["codec"] or default_codec
        check_fits(codec, calibration.adc_range)
        source: Source
        if p["source"] == "bag":
            if not p["bag_path"] or not p["bag_topic"]:
                raise ValueError("parameters bag_path and bag_topic must both be set for source bag")
            source = RecordedWrench(p["bag_path"], p["bag_topic"], calibration.outputs)
        elif p["source"] == "model":
            source = ModelWrench(
                p["model_scene"],
                calibration.outputs,
                centre=p["sensor"] == "micro_sensor",
                rate_hz=p["sample_rate"],
                solver=p["model_solver"],
            )
        else:
            source = StickSlipWaveform(centre=p["sensor"] == "micro_sensor")
        link: Link = PtyLink(p["link_path"]) if p["link"] == "pty" else UdpLink(p["udp_host"], p["udp_port"])
        emulator = Emulator(
            link,
            make_encoder(codec, calibration.layout),
            calibration,
            source,
            rate_hz=p["sample_rate"],
            faults=self._faults(),
            celsius=p["celsius"] if calibration.temperature is not None else None,
        )
        if p["plugged"]:
            try:
                link.plug()
            except OSError as error:
                raise StartupError(
                    f"parameter link_path={p['link_path']!r} refused: {error.strerror}; allowed is a path "
                    "in an existing, writable folder"
                ) from error
        emulator.paused = p["silent"]
        self.get_logger().info(f"emulating {calibration.sensor} with codec {codec} on {link.description}")
        return emulator

    def _faults(self) -> Faults:
        p = self.params
        return Faults(*(float(p[name]) for name in _FAULTS), seed=int(p["seed"]))

    def _changed(self, name: str, value: Any) -> None:
        if name in _FAULTS:
            self.emulator.faults = self._faults()
        elif name == "plugged":
            if value:
                self.emulator.link.plug()
            else:
                self.emulator.link.unplug()
            self.get_logger().info("plugged in" if value else "unplugged")
        elif name == "silent":
            self.emulator.paused = bool(value)

    def destroy_node(self) -> None:
        emulator = getattr(self, "emulator", None)
        if emulator is not None:
            emulator.stop()
            emulator.link.unplug()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(EmulatorNode, args, name="sensor_emulator"))


if __name__ == "__main__":
    main()
