"""A lossy, slow link between the sensors' host and the detector's: 5 % loss and 20 ms +- 10 ms
delay each way (as ``tc netem delay 20ms 10ms loss 5%`` would set; the emulated wire applies it,
see _netlab), either keeping the packets' order (netem with a rate or a pfifo child, a FIFO link)
or letting them overtake each other (netem's default with jitter). ``bag_replay`` on host a plays
four bundled trials one after the other (15 s, the issue's 30 s shortened for CI) as the drivers
would publish them (reliable, keep last 5000); ``slip_detector`` and ``bag_record`` run on host b;
the warnings are heard on both hosts.

Asserted, on either link: the recorder on the far side has every replayed message, byte for byte
and in order, and the warnings heard back on host a are exactly those heard on host b; on the
order-keeping link the detector raises gross-slip warnings. Measured: how long after its evidence
sample was published each warning arrived, on host b and back on host a, and how much of that
the link took (that sample's trip to host b) and the detector (the rest); how many load-cell
samples a sensor-data (best-effort) subscriber on host b got; how the live warnings compare with
``fingertip-detect`` on the same bag; the CPU each process used.

The times come from DDS's own message info (when each sample was sent, when each was received),
so the observers take their samples in batches every 20 ms and still time each one exactly: with
one executor wake per sample, the two 1 kHz observers used about as much CPU as the detector they
measured, on a machine of two cores that the detector shares with everything else."""

from __future__ import annotations

import bisect
import json
import math
import re
import statistics
import struct
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from _netlab import EXE, ROOT, Lab, comparison, cpu_seconds, peer_result, peer_status, stamp_ns, unavailable
from fingertip_sensors.bags.qos import rosbags_qos
from fingertip_sensors.bags.reader import BagError, open_bag
from fingertip_sensors.bags.writer import McapBagWriter

from fingertip_model import topics

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.multihost]

MS = 1_000_000
SENSORS = [topics.absolute(t) for t in (topics.MICRO_SENSOR, topics.LOAD_CELL, topics.STAGE)]
WARNINGS = topics.absolute(topics.SLIP_WARNING)
TRIALS = ["paper", "mu_high", "speed_4mms", "depth_1p5mm"]
TIP = {"name": "paper (believed)", "radius": "10 mm", "dr": "1 mm", "dr0": "1 mm", "l0": "1 mm",
       "youngs_modulus": "0.2032 MPa", "density": "1100 kg/m^3"}
LOSS, DELAY_S, JITTER_S = 0.05, 0.020, 0.010
POLL_S = "0.02"  # the observers' take period


def compose(out: Path, trials: list[str], gap_ns: int = 1_000_000_000) -> None:
    """The trials one after another, 1 s apart, every stamp moved with its trial; offered as the
    drivers now offer (reliable, keep last 5000)."""
    writer = McapBagWriter(out)
    start, offset = 0, 0
    for i, name in enumerate(trials):
        with open_bag(ROOT / "bags" / name) as bag:
            if i == 0:
                start = bag.start_ns
                for topic in SENSORS:
                    info = bag.topics[topic]
                    writer.add_topic(topic, info.msgtype, info.msgdef, info.type_hash,
                                     [rosbags_qos(topics.QosChoice("reliable", 5000))])
            shift = start + offset - bag.start_ns
            for message in bag.messages(SENSORS):
                data = bytearray(message.data)
                moved = stamp_ns(message.data) + shift
                struct.pack_into("<iI", data, 4, moved // 1_000_000_000, moved % 1_000_000_000)
                writer.write(message.topic, message.timestamp + shift, bytes(data))
            offset += bag.end_ns - bag.start_ns + gap_ns
    writer.close()


def by_topic(path: Path) -> dict[str, list[bytes]]:
    """Every message's bytes per topic, in order ({} while the bag cannot be read yet)."""
    try:
        with open_bag(path) as bag:
            out: dict[str, list[bytes]] = {t: [] for t in bag.topics}
            for message in bag.messages():
                out[message.topic].append(message.data)
            return out
    except BagError:
        return {}


def wait_for(condition: Callable[[], bool], what: str, timeout: float = 120.0,
             period: float = 1.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(period)


def sent_at(log: dict[str, Any], kind: str = "sources_ns") -> Callable[[int], int | None]:
    """For a stamp [ns], when the load-cell sample of the nearest stamp that ``log`` (a polled
    ``_peer.py --count``) holds was sent (``sources_ns``) or received there (``arrivals_ns``),
    moved by the difference of the stamps (the replay publishes on the bag's schedule); None where
    the log holds none within 5 ms."""
    rows = sorted(zip(log["stamps_ns"], log[kind], strict=True))
    stamps = [r[0] for r in rows]

    def at(stamp: int) -> int | None:
        i = bisect.bisect_left(stamps, stamp)
        near = [j for j in (i - 1, i) if 0 <= j < len(rows)]
        if not near:
            return None
        j = min(near, key=lambda k: abs(stamps[k] - stamp))
        return None if abs(stamps[j] - stamp) > 5 * MS else rows[j][1] + stamp - stamps[j]

    return at


def latencies(warnings: list[dict[str, Any]], sent: Callable[[int], int | None]) -> list[float]:
    """For each warning, its arrival minus when its evidence sample was published on host a [ms]."""
    out = []
    for w in warnings:
        t = sent(w["stamp_ns"])
        out.append(round((w["arrival_ns"] - t) / MS, 1) if t is not None else math.nan)
    return out


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[dict[str, Any]]]:
    """The composed bag, the fingertip file and fingertip-detect's warnings on the bag."""
    if (why := unavailable()) is not None:
        pytest.skip(f"multi-host tests skipped: {why}")
    folder = tmp_path_factory.mktemp("trial")
    bag, tip, offline = folder / "trial", folder / "tip.yaml", folder / "offline.jsonl"
    compose(bag, TRIALS)
    tip.write_text("".join(f"{k}: {v}\n" for k, v in TIP.items()))
    subprocess.run([str(EXE / "fingertip-detect"), str(bag), "--fingertip", str(tip), "--out", str(offline)],
                   check=True, timeout=300, capture_output=True)
    return bag, tip, [json.loads(line) for line in offline.read_text().splitlines()]


@pytest.mark.parametrize(
    ("impaired", "reorder"),
    [pytest.param(False, False, id="clean", marks=comparison),
     pytest.param(True, False, id="order_kept"),
     pytest.param(True, True, id="netem_reordering")],
)
def test_over_a_lossy_slow_link_nothing_reliable_is_lost_and_the_warnings_come_back(
    make_lab: Callable[..., Lab], figures: Callable[..., None],
    trial: tuple[Path, Path, list[dict[str, Any]]], impaired: bool, reorder: bool,
) -> None:
    bag, tip, expected = trial
    lab = make_lab(wire="emulated")
    w = lab.workdir
    if impaired:
        lab.impair(loss=LOSS, delay_s=DELAY_S, jitter_s=JITTER_S, reorder=reorder)

    record, report = w / "record", w / "replay.json"
    near_out, far_out, ref_out, data_out = (w / f"{n}.json" for n in ("near", "far", "reference", "data"))
    detector = lab.node("b", "slip_detector", [f"fingertip:={tip}"])
    recorder = lab.node("b", "bag_record", [f"output:={record}", f"topics:={[*SENSORS, WARNINGS]}"])
    near = lab.peer("b", "near", near_out, "--warnings")
    # What a sensor-data (best-effort) subscriber on host b gets; a peer of its own, so that the
    # warnings' peer is never busy with samples when a warning arrives.
    sensor_data = lab.peer("b", "sensor_data", data_out, "--count", SENSORS[1], "--poll", POLL_S)
    # Its graph is only waited on before the replay: looked at every 0.2 s, not every 5 ms.
    far = lab.peer("a", "far", far_out, "--warnings", "--expect-nodes", "slip_detector,bag_record,near",
                   "--expect-subscriber", SENSORS[1], "--graph-period", "0.2")
    # When samples go out on host a: the writer's send time of each, from DDS's message info.
    reference = lab.peer("a", "reference", ref_out, "--count", SENSORS[1], "--poll", POLL_S)
    wait_for(lambda: peer_status(far_out).get("whole") is True, "host a to see host b's nodes", 90.0, 0.1)
    # wait_for_subscribers is met by the detector alone; the recorder subscribes only once it has
    # seen the replay's publishers, across the slow link: the delay gives it time to.
    replay = lab.node("a", "bag_replay", [f"bag:={bag}", "wait_for_subscribers:=30.0", "delay:=3.0",
                                          f"topics:={SENSORS}", f"report_path:={report}"])
    assert replay.popen.wait(timeout=180) == 0, replay.text()
    published = json.loads(report.read_text())["topics"]
    source = by_topic(bag)
    assert {t: len(source[t]) for t in SENSORS} == {t: published[t] for t in SENSORS}, published
    wait_for(lambda: all(len(by_topic(record).get(t, [])) >= len(source[t]) for t in SENSORS),
             "the recorder to have every replayed message")
    # The last warnings: none may still be on their way back to host a.
    wait_for(lambda: peer_status(far_out).get("warnings") == peer_status(near_out).get("warnings"),
             "host a to hear every warning host b heard", 30.0, 0.2)
    time.sleep(1.0)
    wire = lab.wire_stats()
    cpu = {p.name: cpu_seconds(p.popen.pid) for p in lab.processes if p.running()}
    cpu["wire"] = lab.wire_cpu_s()
    for process in (recorder, near, far, reference, sensor_data, detector):
        assert process.stop() == 0, process.text()
    recorded = by_topic(record)
    heard_b, heard_a = peer_result(near_out)["warnings"], peer_result(far_out)["warnings"]
    ref = peer_result(ref_out)

    def key(w: dict[str, Any]) -> tuple[int, int, int]:
        return (w["stamp_ns"], w["kind"], w["source"])

    live = [key(x) for x in heard_b]
    offline_keys = [(round(e["stamp"] * 1e9), e["kind"], e["source"]) for e in expected]
    matched = sum(1 for s, k, src in live if any(k == ok and src == osrc and abs(s - os) < 50 * MS
                                                   for os, ok, osrc in offline_keys))
    sent = sent_at(ref)
    lat_b, lat_a = latencies(heard_b, sent), latencies(heard_a, sent)
    # The link's part of each: the trip of the evidence's load-cell sample (or of the nearest one
    # that got through) from host a to host b's best-effort subscriber.
    data = peer_result(data_out)
    arrived_b = sent_at(data, "arrivals_ns")
    sent_b = sent_at(data)
    link_b = []
    for w in heard_b:
        got, out = arrived_b(w["stamp_ns"]), sent_b(w["stamp_ns"])
        link_b.append(round((got - out) / MS, 1) if got is not None and out is not None else math.nan)
    # The detector's own part, as it logs it: from its evidence sample's arrival in its reader to
    # the publish (the rest of the detector's part is the trip through host b's network stack
    # and DDS's receive thread, and the warning's trip to the listener).
    own = [float(x) for x in re.findall(r"sent ([0-9.]+) ms after its evidence arrived", detector.text())]
    trips = sorted((a - s_) / MS for a, s_ in zip(data["arrivals_ns"], data["sources_ns"], strict=True))
    figures(
        loss=LOSS * impaired, delay_ms=DELAY_S * 1e3 * impaired, jitter_ms=JITTER_S * 1e3 * impaired,
        reorder=reorder,
        best_effort_load_cell_samples_on_b=len(data["stamps_ns"]),
        link_trip_a_to_b_ms_median_p99_max=[round(trips[len(trips) // 2], 1),
                                            round(trips[int(0.99 * len(trips))], 1), round(trips[-1], 1)],
        bag_s=round((stamp_ns(source[SENSORS[1]][-1]) - stamp_ns(source[SENSORS[1]][0])) / 1e9, 1),
        replayed={t: published[t] for t in SENSORS},
        recorded={t: len(recorded.get(t, [])) for t in [*SENSORS, WARNINGS]},
        wire=wire,
        warnings_on_b=len(heard_b), warnings_on_a=len(heard_a), offline_warnings=len(expected),
        live_matching_offline_within_50ms=matched,
        latency_on_b_ms=lat_b, latency_back_on_a_ms=lat_a,
        latency_on_b_link_part_ms=link_b,
        latency_on_b_detector_part_ms=[round(x - y, 1) for x, y in zip(lat_b, link_b, strict=True)],
        detector_own_ms=own,
        cpu_s=cpu,
        latency_on_b_ms_median=statistics.median(lat_b) if lat_b else None,
        latency_back_on_a_ms_median=statistics.median(lat_a) if lat_a else None,
    )
    for topic in SENSORS:
        assert recorded[topic] == source[topic], f"{topic}: the far recorder's copy differs"
    assert [key(x) for x in heard_a] == live
    assert len(recorded.get(WARNINGS, [])) == len(heard_b)
    if not reorder:  # on a reordering link the detector's best-effort input is mostly gone
        assert any(kind == 2 for _, kind, _ in live), "no gross-slip warning at all"  # KIND_GROSS_SLIP
