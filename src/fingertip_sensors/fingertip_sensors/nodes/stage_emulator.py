"""``stage_emulator``: the stage of the emulated rig, publishing a scene's drag on fingertip/stage/position.

The rig has no stage driver (the suite has none: the stage is the user's), so this node stands
in for it: ``point.x`` the base position, ``point.z`` the pressing depth, at ``rate`` Hz, stamped
with the node's clock from the moment ``running`` becomes true, looping with the scene's
duration as ``sensor_emulator``'s ``source:=model`` does. The scene runner starts it together
with the (silent until then) sensor emulators, so that stage and forces share one time origin.
"""

from __future__ import annotations

import sys
from typing import Any

from fingertip_model.ros.entry import StartupError, run_node
from fingertip_model.ros.parameters import ParameterSet, ParameterSpec
from fingertip_model.ros.qos import SENSOR_PUBLISHER
from fingertip_model.scene import SceneError, load_scene
from geometry_msgs.msg import PointStamped
from rclpy.node import Node

from fingertip_model import topics
from fingertip_sensors.emulation.stage import ScriptedStage

_SPECS = [
    ParameterSpec(
        "scene",
        "paper",
        "fingertip_model scene whose drag is played: a shipped name or a YAML path [-]",
        check=lambda v: None if v else "a scene name or path",
    ),
    ParameterSpec("rate", 100.0, "Stage samples per second [Hz]", low=1.0, high=10_000.0),
    ParameterSpec(
        "loop", True, "Start the drag again after the scene's duration, as the emulators do [-]"
    ),
    ParameterSpec(
        "running",
        True,
        "False: publish nothing until set true (the drag then starts at 0) [-]",
        read_only=False,
    ),
    ParameterSpec("frame_id", "stage", "header.frame_id [-]"),
]


class StageEmulatorNode(Node):
    def __init__(self) -> None:
        super().__init__("stage_emulator")
        self.params = p = ParameterSet(self, _SPECS)
        try:
            self.stage = ScriptedStage(load_scene(p["scene"]), p["rate"], loop=p["loop"])
        except (SceneError, ValueError) as error:
            raise StartupError(f"parameter scene={p['scene']!r} refused: {error}") from error
        self._pub = self.create_publisher(PointStamped, topics.STAGE, SENSOR_PUBLISHER)
        self._start_ns: int | None = None
        self._next = 0
        self.params.on_change = self._changed
        if p["running"]:
            self._start()
        self.create_timer(1.0 / p["rate"], self._tick)
        self.get_logger().info(
            f"stage of scene {p['scene']!r} at {p['rate']:g} Hz"
            + ("" if p["running"] else "; waiting for running:=true")
        )

    def _changed(self, name: str, value: Any) -> None:
        if name == "running":
            if value:
                self._start()
            else:
                self._start_ns = None

    def _start(self) -> None:
        self._start_ns = self.get_clock().now().nanoseconds
        self._next = 0
        self.get_logger().info("drag started")

    def _tick(self) -> None:
        if self._start_ns is None:
            return
        now = self.get_clock().now().nanoseconds
        period_ns = 1e9 / self.stage.rate_hz
        # Every sample due by now, each on its own grid stamp (a late timer does not skew them).
        while self._start_ns + self._next * period_ns <= now:
            _, s, depth = self.stage.sample(self._next)
            msg = PointStamped()
            stamp = self._start_ns + round(self._next * period_ns)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.header.frame_id = self.params["frame_id"]
            msg.point.x, msg.point.z = s, depth
            self._pub.publish(msg)
            self._next += 1


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(StageEmulatorNode, args, name="stage_emulator"))


if __name__ == "__main__":
    main()
