"""A cut longer than the participants' lease: both hosts drop each other from the graph, and find
each other's endpoints again once the link is back, within one announcement period. The lease is
shortened here (2 s, or 4 s with a 3 s announcement period, instead of the shipped 20 s) so that
the test cuts for seconds rather than 25 s; how long the return takes depends on the announcement
period: the shipped 0.5 s, or Fast DDS's 3 s for comparison. The node names (the rmw graph cache,
``ros2 node list``) come back only because every process republishes its own when it sees a node
appear (``fingertip_model.ros.graph.GraphRepair``: the suite's nodes through ``run_node``, the
test's peers with ``--repair-graph``); without it they did not come back at all. With the shipped
period the graph is to be whole again within 1 s of the link's return, on both hosts; a suite
node (``stage_emulator``) on host a shows that the nodes run the repair."""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from _netlab import PROFILE, Lab, comparison, peer_result, peer_status, wait_peer

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.multihost]

MS = 1_000_000
TOPIC = "/lab/rediscovery"


def short_lease_profile(folder: Path, lease_s: int, announce_s: float) -> Path:
    """The shipped profile with a shorter lease and the given announcement period."""
    text = PROFILE.read_text()
    text, leases = re.subn(r"<leaseDuration>\s*<sec>\d+</sec>\s*<nanosec>\d+</nanosec>",
                           f"<leaseDuration><sec>{lease_s}</sec><nanosec>0</nanosec>", text)
    sec, nsec = int(announce_s), round((announce_s % 1) * 1e9)
    text, announcements = re.subn(r"<leaseAnnouncement>\s*<sec>\d+</sec>\s*<nanosec>\d+</nanosec>",
                                  f"<leaseAnnouncement><sec>{sec}</sec><nanosec>{nsec}</nanosec>", text)
    assert leases == announcements == 1, "the shipped profile no longer sets the lease and its announcement"
    path = folder / f"lease{lease_s}s_announce{announce_s:g}s.xml"
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def first_after(graph: list[list[Any]], since: int, predicate: Callable[[str], bool]) -> int | None:
    """Monotonic time of the first graph state after ``since`` whose missing-list passes ``predicate``."""
    return next((int(t) for t, _, lack in graph if t > since and predicate(lack)), None)


def wait_whole(out: Path, whole: bool, what: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while peer_status(out).get("whole") is not whole:
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


@pytest.mark.parametrize("announce_s", [pytest.param(0.5, id="shipped_0.5s"),
                                        pytest.param(3.0, id="fastdds_default_3s", marks=comparison)])
def test_after_a_cut_longer_than_the_lease_the_hosts_find_each_other_again(
    make_lab: Callable[..., Lab], figures: Callable[..., None], tmp_path: Path, announce_s: float
) -> None:
    # Fast DDS refuses a lease shorter than the announcement period.
    lease_s = 2 if announce_s < 1.0 else 4
    lab = make_lab(profile=short_lease_profile(tmp_path / "profiles", lease_s, announce_s))
    w = lab.workdir
    listen_out, watch_out = w / "listen.json", w / "watch.json"
    talker = lab.peer("a", "talker", w / "talker.json", "--talk", TOPIC, "--rate", "100", "--repair-graph")
    stage = lab.node("a", "stage_emulator", ["rate:=10.0"])
    watcher = lab.peer("a", "watcher", watch_out, "--expect-nodes", "listener", "--expect-subscriber", TOPIC,
                       "--repair-graph")
    listener = lab.peer("b", "listener", listen_out, "--count", TOPIC,
                        "--expect-nodes", "talker,watcher,stage_emulator", "--expect-publisher", TOPIC,
                        "--repair-graph")
    wait_peer(listen_out, "count", 100, listener)
    wait_whole(listen_out, True, "host b to see all of host a")
    wall_cut, cut = time.time_ns(), lab.cut()
    # Until host b has dropped host a (its lease ran out), and then a while longer.
    wait_whole(listen_out, False, "host b to drop host a during the cut")
    time.sleep(2.0)
    up = lab.restore()
    wait_peer(listen_out, "count", peer_status(listen_out)["count"] + 300, listener)
    time.sleep(2.0)  # a little longer, for the node names
    for process in (listener, watcher, talker, stage):
        assert process.stop() == 0, process.text()
    heard, seen_from_a = peer_result(listen_out), peer_result(watch_out)
    b_graph, a_graph = heard["graph"], seen_from_a["graph"]

    dropped = first_after(b_graph, cut, lambda lack: f"publisher of {TOPIC}" in lack)
    endpoint_back = first_after(b_graph, up, lambda lack: f"publisher of {TOPIC}" not in lack)
    subscriber_back = first_after(a_graph, up, lambda lack: f"subscriber of {TOPIC}" not in lack)
    names_back = first_after(b_graph, up, lambda lack: lack == "")
    a_names_back = first_after(a_graph, up, lambda lack: lack == "")
    data_back = min(t for s, t in zip(heard["stamps_ns"], heard["arrivals_ns"], strict=True)
                    if s > wall_cut + 100 * MS and t > up)

    def ms(t: int | None) -> float | None:
        return None if t is None else round((t - up) / MS, 1)

    figures(
        announcement_s=announce_s,
        lease_s=lease_s,
        cut_s=round((up - cut) / 1e9, 3),
        dropped_after_cut_s=None if dropped is None else round((dropped - cut) / 1e9, 3),
        b_sees_publisher_again_ms=ms(endpoint_back),
        a_sees_subscriber_again_ms=ms(subscriber_back),
        first_new_sample_ms=ms(data_back),
        b_sees_node_names_again_ms=ms(names_back),
        a_sees_node_names_again_ms=ms(a_names_back),
        b_missing_at_end=b_graph[-1][2],
        republished={"talker": peer_result(w / "talker.json")["republished"],
                     "watcher": seen_from_a["republished"], "listener": heard["republished"]},
    )
    assert dropped is not None and dropped < up, "the cut did not outlast the lease"
    assert endpoint_back is not None and subscriber_back is not None, (b_graph, a_graph)
    assert names_back is not None and a_names_back is not None, (b_graph, a_graph)
    if announce_s < 1.0:
        assert max(names_back, a_names_back) - up < 1_000 * MS, (ms(names_back), ms(a_names_back))
