"""bag_reindex: make a complete bag of what a recorder left on disk (``ros2 bag reindex``'s part).

    bag_reindex BAG [--keep-original]

Rewrites each MCAP file that lacks its summary or footer (a recorder killed hard) or holds
unreadable chunks, keeping every readable message, and writes ``metadata.yaml`` from what the
files hold (``bags.reindex``). Starts no ROS node. Exit status: 0 done, 1 nothing readable or the
bag cannot be written, 2 bad usage.
"""

from __future__ import annotations

import argparse
import sys

from fingertip_sensors.bags.reader import BagError
from fingertip_sensors.bags.reindex import describe, reindex


def main(argv: list[str] | None = None) -> None:
    """Entry point: reindex one bag, print what was done, exit with its status."""
    parser = argparse.ArgumentParser(prog="bag_reindex", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="the rosbag2 bag directory")
    parser.add_argument("--keep-original", action="store_true",
                        help="keep each rewritten file as NAME.mcap.orig")
    args = parser.parse_args(argv)
    try:
        result = reindex(args.bag, keep_original=args.keep_original)
    except (BagError, OSError) as err:
        print(f"bag_reindex: {err}", file=sys.stderr)
        sys.exit(1)
    for note in result.rewritten:
        print(f"bag_reindex: {note}")
    print(f"bag_reindex: {describe(result)}")
    sys.exit(0)


if __name__ == "__main__":
    main()
