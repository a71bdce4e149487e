"""A pulled cable between two hosts: the traffic stops (UDP only, so nothing goes around the link),
the PD3 driver keeps reading its device, and the recorder on the far host gets every sample of a
2 s cut, in order, once; what a 10 s cut loses is counted. Behaviour is asserted; the figures
(catch-up, first sample after the link returns, memory) are printed for the README."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path
from typing import Any

import pytest
from _netlab import Lab, peer_result, peer_status, rss_kib, stamp_ns, wait_peer
from fingertip_sensors.bags.reader import BagError, open_bag

from fingertip_model import topics

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.multihost]

LOAD = topics.absolute(topics.LOAD_CELL)
MS = 1_000_000


def test_a_cut_stops_the_traffic_between_the_hosts(
    make_lab: Callable[..., Lab], figures: Callable[..., None]
) -> None:
    lab = make_lab()
    w = lab.workdir
    out = {k: w / f"{k}.json" for k in ("udp", "shm")}
    lab.peer("a", "talk_udp", w / "talk_udp.json", "--talk", "/lab/udp", "--rate", "200")
    lab.peer("a", "talk_shm", w / "talk_shm.json", "--talk", "/lab/shm", "--rate", "200", shared_memory=True)
    listeners = {
        "udp": lab.peer("b", "listen_udp", out["udp"], "--count", "/lab/udp"),
        "shm": lab.peer("b", "listen_shm", out["shm"], "--count", "/lab/shm", shared_memory=True),
    }
    for kind, process in listeners.items():
        wait_peer(out[kind], "count", 200, process)
    started = time.time_ns()
    cut = lab.cut()
    wall_cut = time.time_ns()  # the link is down by now (starting `ip` can take long here)
    time.sleep(2.0)
    restoring = time.monotonic_ns()  # the link is still down until the command below runs
    up = lab.restore()
    for kind, process in listeners.items():
        wait_peer(out[kind], "count", peer_status(out[kind])["count"] + 200, process)
    for process in listeners.values():
        assert process.stop() == 0, process.text()
    # Sent (stamped by the talker) 20 ms or more after the link was down, received before it was
    # back: that crossed a cut link. (By arrival time alone, a listener the loaded machine held
    # for a while would still be taking what arrived before the cut.)
    during = {}
    for kind, path in out.items():
        log = peer_result(path)
        during[kind] = sum(1 for s, t in zip(log["stamps_ns"], log["arrivals_ns"], strict=True)
                           if s > wall_cut + 20 * MS and t < restoring)
    udp = peer_result(out["udp"])
    first_after = (min(t for s, t in zip(udp["stamps_ns"], udp["arrivals_ns"], strict=True)
                       if s > wall_cut + 20 * MS) - up) / MS
    figures(cut_s=round((up - cut) / 1e9, 3), cut_command_ms=round((wall_cut - started) / MS, 1),
            udp_only_received_during_cut=during["udp"],
            shared_memory_received_during_cut=during["shm"],
            udp_first_sample_after_link_back_ms=round(first_after, 1))
    assert during["udp"] == 0
    # No assertion on the control pair: whether Fast DDS's default transports carry traffic
    # around the link through /dev/shm depends on the machine (here they did not: see README).


def bag_stamps(path: Path) -> tuple[list[int], list[int]]:
    """Header stamps and receive times of the load-cell messages the (growing) bag holds."""
    try:
        with open_bag(path) as bag:
            if LOAD not in bag.topics:
                return [], []
            messages = list(bag.messages([LOAD]))
    except BagError:
        return [], []
    return [stamp_ns(m.data) for m in messages], [m.timestamp for m in messages]


def wait_for(condition: Callable[[], bool], what: str, timeout: float = 120.0) -> None:
    # Each look reads the growing bag, which costs the recorder CPU: once a second.
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(1.0)


def test_the_far_recorder_gets_all_of_a_2_s_cut_and_counts_what_a_10_s_cut_loses(
    make_lab: Callable[..., Lab], figures: Callable[..., None]
) -> None:
    lab = make_lab()
    w = lab.workdir
    ref_out, graph_out, bag = w / "reference.json", w / "graph.json", w / "bag"
    link = w / "pd3"
    emulator = lab.node("a", "sensor_emulator", ["sensor:=pd3", f"link_path:={link}"])
    driver = lab.node("a", "pd3_driver", [f"port:={link}"])
    # Host a's own reliable keep-all subscriber, over loopback: every sample the driver published.
    reference = lab.peer("a", "reference", ref_out, "--count", LOAD, "--qos", "keep_all")
    recorder = lab.node("b", "bag_record", [f"output:={bag}", f"topics:=[{LOAD}]"])
    # The graph as host b sees it (no data: the machine is loaded enough with five 1 kHz processes).
    watcher = lab.peer("b", "watcher", graph_out,
                       "--expect-nodes", "pd3_driver,sensor_emulator,reference", "--expect-publisher", LOAD)
    wait_peer(ref_out, "count", 500, reference)
    wait_for(lambda: len(bag_stamps(bag)[0]) > 0, "the recorder's first samples")
    rss_before = rss_kib(driver)
    cuts: list[dict[str, Any]] = []
    for seconds in (2.0, 10.0):
        time.sleep(2.0)
        wall_cut, cut = time.time_ns(), lab.cut()
        time.sleep(seconds)
        rss_cut = rss_kib(driver)
        up, wall_up = lab.restore(), time.time_ns()
        cuts.append({"s": seconds, "cut": cut, "up": up, "wall_cut": wall_cut, "wall_up": wall_up,
                     "rss": rss_cut})
        # Long enough for the recorder to catch up with the backlog (it wrote 9-14 kHz while behind here).
        wait_peer(ref_out, "count", peer_status(ref_out)["count"] + int(500 * seconds) + 1500, reference)
    stopped = time.monotonic_ns()
    emulator.stop()
    # The driver has published its last sample once host a's own subscriber stops counting.
    previous = -1
    while (now := peer_status(ref_out).get("count", 0)) != previous:
        previous = now
        time.sleep(1.0)
    assert reference.stop() == 0, reference.text()
    sent = peer_result(ref_out)["stamps_ns"]
    wait_for(lambda: bag_stamps(bag)[0][-1:] == sent[-1:], "the recorder to catch up with the last sample")
    assert recorder.stop() == 0, recorder.text()
    assert watcher.stop() == 0, watcher.text()
    got, received = bag_stamps(bag)
    graph_log = peer_result(graph_out)

    # Host a's subscriber can match the driver a little later than the recorder across the link
    # (seen: 127 ms later): what the bag holds from before the reference's first sample cannot be
    # checked against it. Only a leading run is set aside; an older sample further on still fails.
    early = next((i for i, stamp in enumerate(got) if stamp >= sent[0]), len(got))
    got, received = got[early:], received[early:]
    # Order kept, nothing twice, nothing the driver did not send; and the tail arrived.
    index = {stamp: i for i, stamp in enumerate(sent)}
    assert len(index) == len(sent), "the driver's own stamps repeat"
    positions = [index[s] for s in got]
    assert all(b > a for a, b in pairwise(positions)), "out of order or duplicated"
    assert positions[-1] == len(sent) - 1, f"the bag ends at sample {positions[-1]} of {len(sent)}"
    missing = [sent[i] for i in sorted(set(range(positions[0], len(sent))) - set(positions))]
    for c in cuts:
        c.update(judge_cut(c, sent, missing, got, received))
    latency = [(r - s) / MS for s, r in zip(got, received, strict=True) if r < cuts[0]["wall_cut"]]
    keys = ("s", "measured_s", "lost", "sent_during", "driver_gap_ms", "driver_gap_at_s",
            "first_sample_after_link_back_ms", "recorder_caught_up_s", "recorder_rate_behind_hz")
    figures(
        recorded=len(got),
        recorded_before_the_reference=early,
        sent_from_first_recorded=len(sent) - positions[0],
        duplicates=len(got) - len(set(got)),
        cuts=[{k: c[k] for k in keys} for c in cuts],
        recorder_latency_before_cuts_ms_median=round(statistics.median(latency), 2),
        driver_rss_kib={"before": rss_before, **{f"end_of_{c['s']:g}s_cut": c["rss"] for c in cuts}},
    )
    assert sum(c["lost"] for c in cuts) == len(missing), "samples lost outside the cuts"
    assert cuts[0]["lost"] == 0
    # The driver kept reading its device: with a blocking send (Fast DDS's default) it stalled for
    # seconds once the far host was unreachable; what is allowed here is a loaded machine's stalls.
    assert all(c["driver_gap_ms"] < 1000 and c["sent_during"] > 800 * c["s"] for c in cuts), cuts
    # The graph stayed whole through both cuts (they are shorter than the 20 s lease).
    graph = [(t, whole, lack) for t, whole, lack in graph_log["graph"] if t < stopped]
    first_whole = next(i for i, (_, whole, _) in enumerate(graph) if whole)
    assert all(whole for _, whole, _ in graph[first_whole:]), [
        (round((t - cuts[0]["cut"]) / 1e9, 3), lack) for t, _, lack in graph]


def judge_cut(c: dict[str, Any], sent: list[int], missing: list[int], got: list[int],
              received: list[int]) -> dict[str, Any]:
    """What one cut did: samples lost (the oldest go first, so from just before the cut on), the
    driver's largest hole meanwhile, and how the recorder came back."""
    out: dict[str, Any] = {"measured_s": round((c["up"] - c["cut"]) / 1e9, 3)}
    out["lost"] = sum(1 for s in missing if c["wall_cut"] - 1_000 * MS <= s <= c["wall_up"])
    inside = [s for s in sent if c["wall_cut"] <= s <= c["wall_up"]]
    out["sent_during"] = len(inside)
    # The largest hole in what the driver published while the link was down (its device is local).
    gap, at = max(((b - a) / MS, a) for a, b in pairwise(inside))
    out["driver_gap_ms"], out["driver_gap_at_s"] = round(gap, 2), round((at - c["wall_cut"]) / 1e9, 3)
    # Back to live: the first sample after the link returned that the recorder got within 50 ms
    # (None: still behind when the stream ended), and how fast it wrote while behind.
    after = [(s, r) for s, r in zip(got, received, strict=True) if r > c["wall_up"]]
    out["first_sample_after_link_back_ms"] = round((after[0][1] - c["wall_up"]) / MS, 1)
    live_again = next((r for s, r in after if r - s < 50 * MS), None)
    caught_up = None if live_again is None else (live_again - c["wall_up"]) / 1e9
    out["recorder_caught_up_s"] = None if caught_up is None else round(caught_up, 3)
    behind = [r for s, r in after if r - s >= 50 * MS and (live_again is None or r < live_again)]
    rate = (len(behind) - 1) / ((behind[-1] - behind[0]) / 1e9) if len(behind) > 100 else None
    out["recorder_rate_behind_hz"] = None if rate is None else round(rate)
    return out
