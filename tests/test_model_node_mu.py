"""mu:=auto on the bundled bags: the node's estimator path (MuTracker) fed as the node feeds it.

Pure (no ROS graph): the bags' stage and load-cell samples in recorded order, stamps from the
headers, as model_node passes them. ``python -m pytest -s tests/test_model_node_mu.py`` prints the
table the model README quotes.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fingertip_model.online_mu import MuTracker
from fingertip_model.scene import load_scene
from fingertip_sensors.bags.generator import RECORDINGS
from fingertip_sensors.bags.reader import open_bag
from fingertip_sensors.bags.typestore import interface_dirs, make_typestore

ROOT = Path(__file__).resolve().parents[1]
STAGE = "/fingertip/stage/position"
LOAD = "/fingertip/load_cell/wrench"
TRUTH = "/fingertip/ground_truth/slip_events"
KIND_GROSS = 2


def _seconds(header: object) -> float:
    stamp = header.stamp  # type: ignore[attr-defined]
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def _true_mu(name: str) -> float:
    recording = next(r for r in RECORDINGS if r.name == name)
    return load_scene("paper").mu_k * float(recording.changes.get("mu_scale", 1.0))


def track(bag: Path) -> tuple[list[tuple[float, float | None]], float, float]:
    """(time since the first sample, mu) after each stage sample; the true t_A; the first stamp."""
    store = make_typestore(interface_dirs())
    tracker = MuTracker()
    history: list[tuple[float, float | None]] = []
    t_gross = math.nan
    start = math.nan
    with open_bag(bag) as b:
        for m in b.messages():
            if m.topic == LOAD:
                w = store.deserialize_cdr(m.data, "geometry_msgs/msg/WrenchStamped")
                tracker.add_load(_seconds(w.header), w.wrench.force.x, w.wrench.force.z)
            elif m.topic == STAGE:
                p = store.deserialize_cdr(m.data, "geometry_msgs/msg/PointStamped")
                t = _seconds(p.header)
                start = t if math.isnan(start) else start
                tracker.add_stage(t, p.point.x)
                history.append((t - start, tracker.mu))
            elif m.topic == TRUTH:
                e = store.deserialize_cdr(m.data, "fingertip_msgs/msg/SlipEvent")
                if e.kind == KIND_GROSS:
                    t_gross = _seconds(e.header)
    return history, t_gross - start, start


BAGS = sorted(p.name for p in (ROOT / "bags").iterdir() if (p / "metadata.yaml").exists())


@pytest.mark.parametrize("name", BAGS)
def test_mu_auto_converges_on_the_bundled_bags(name: str) -> None:
    history, t_gross, _ = track(ROOT / "bags" / name)
    truth = _true_mu(name)
    known = [(t, mu) for t, mu in history if mu is not None]
    if math.isnan(t_gross):  # press_no_drag: nothing ever slides, nothing is estimated
        assert known == []
        print(f"\n{name}: no gross slip, no estimate (as it should be)")
        return
    first = known[0][0]
    errors = [abs(mu - truth) / truth for _, mu in known]
    print(f"\n{name}: true mu {truth:.5f}, t_A {t_gross:.3f} s; first estimate at {first:.3f} s "
          f"(t_A + {first - t_gross:.3f} s), error there {errors[0]:.2%}, largest after {max(errors):.2%}, "
          f"at the end {errors[-1]:.2%} ({known[-1][1]:.5f})")
    assert first > t_gross  # only the kinetic plateau fixes mu
    assert first - t_gross < 0.2
    assert max(errors) < 0.01  # within 1 % from the first estimate on
