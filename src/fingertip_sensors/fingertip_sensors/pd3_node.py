"""``pd3_driver``: the Nitta PD3-32-10-105 3-axis load cell above the fingertip."""

from __future__ import annotations

import sys

from fingertip_sensors.driver_node import PD3, run


def main(args: list[str] | None = None) -> None:
    sys.exit(run(PD3, args))


if __name__ == "__main__":
    main()
