"""Check and summarise what scripts/plumbing produced; exit 1 if any stage disagrees with its source."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from fingertip_sensors.bags.reader import open_bag
from fingertip_sensors.bags.typestore import make_typestore, register_bag_types

from fingertip_model import topics

ROOT = Path(__file__).resolve().parents[1]
SOURCE_BAG = ROOT / "bags/paper"
LOAD_CELL = topics.absolute(topics.LOAD_CELL)


def _model(out: Path) -> list[str]:
    result = json.loads((out / "model/result.json").read_text())
    order = result["slip_order"]
    print(f"model     t_A = {result['gross_slip_time']:.6f} s, first slip order {order}, "
          f"last to slip k = {order[-1]}, energy residual {result['energy']['relative_residual']:.1e} "
          f"of the work; plots in {out / 'model'}")
    return [] if math.isfinite(result["gross_slip_time"]) else ["model: no gross slip in the paper scene"]


def _replay(out: Path) -> list[str]:
    problems = []
    with open_bag(SOURCE_BAG) as source, open_bag(out / "replayed") as replayed:
        for topic in source.topics:
            sent = [m.data for m in source.messages([topic])]
            got = [m.data for m in replayed.messages([topic])] if topic in replayed.topics else []
            same = sent == got
            print(f"replay    {topic}: {len(sent)} in the bag, {len(got)} recorded, "
                  f"{'byte for byte identical, in order' if same else 'DIFFERENT'}")
            if not same:
                problems.append(f"replay: {topic}: {len(got)} of {len(sent)} recorded, or bytes altered")
    return problems


def _forces(bag_path: Path, topic: str) -> np.ndarray:
    with open_bag(bag_path) as bag:
        store = make_typestore()
        register_bag_types(store, bag)
        msgtype = bag.topics[topic].msgtype
        rows = [store.deserialize_cdr(m.data, msgtype).wrench.force for m in bag.messages([topic])]
    return np.array([[f.x, f.z] for f in rows])


def _driver(out: Path) -> list[str]:
    sent = _forces(SOURCE_BAG, LOAD_CELL)
    with open_bag(out / "driver") as bag:
        topic = next(iter(bag.topics), None)
        count = bag.message_count
    if topic is None or count == 0:
        return ["driver: the pd3_driver published nothing (see driver.log and emulator.log)"]
    got = _forces(out / "driver", topic)
    # Every value the driver published must be one the emulator sent, within the A/D quantum
    # of the shipped PD3 calibration (the emulator quantises through the inverse calibration).
    errors = np.array([np.min(np.abs(sent - row), axis=0) for row in got])
    worst = errors.max(axis=0)
    print(f"driver    pd3_driver published {len(got)} samples over the pty; largest distance to a value "
          f"the emulator sent: force.x {worst[0] * 1e3:.3f} mN, force.z {worst[1] * 1e3:.3f} mN")
    if len(got) > 1000 and worst.max() < 5e-3:
        return []
    return ["driver: output does not match the emulated bag"]


def main() -> int:
    out = Path(sys.argv[1])
    problems = _model(out) + _replay(out) + _driver(out)
    for p in problems:
        print(f"plumbing: FAILED: {p}", file=sys.stderr)
    print("plumbing: OK" if not problems else "plumbing: FAILED")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
