"""``micro_sensor_driver``: the 3-axis micro force sensor at the centre of the fingertip."""

from __future__ import annotations

import sys

from fingertip_sensors.driver_node import MICRO_SENSOR, run


def main(args: list[str] | None = None) -> None:
    sys.exit(run(MICRO_SENSOR, args))


if __name__ == "__main__":
    main()
