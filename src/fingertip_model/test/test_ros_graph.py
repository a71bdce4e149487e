"""``fingertip_model.ros.graph.GraphRepair`` on loopback: two participants (two contexts) in this
process. What it is for, node names after an outage longer than the lease, needs a link to cut:
``tests/multihost/test_rediscovery.py``. Here: it answers a node that appears, once, and leaves
the graph as it was."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from fingertip_model.ros.graph import GraphRepair, node_publishers  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402


@pytest.fixture
def contexts() -> Iterator[Callable[[], Any]]:
    made: list[Any] = []

    def make() -> Any:
        context = rclpy.Context()
        rclpy.init(context=context)
        made.append(context)
        return context

    yield make
    for context in made:
        rclpy.try_shutdown(context=context)


def spin_until(executor: Any, condition: Callable[[], bool], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        executor.spin_once(timeout_sec=0.05)


def test_a_node_that_appears_is_answered_once_and_the_graph_stays_as_it_was(
    contexts: Callable[[], Any],
) -> None:
    context = contexts()
    node = rclpy.create_node("repairing", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    repair = GraphRepair(node, period_s=0.05, min_interval_s=0.2)
    spin_until(executor, lambda: len(node_publishers(node)) == 2)  # its own /rosout, /parameter_events
    settle = time.monotonic() + 0.5
    spin_until(executor, lambda: time.monotonic() > settle)
    assert repair.republished == 0, "nothing appeared after its first look"

    other = rclpy.create_node("newcomer", context=contexts())
    spin_until(executor, lambda: len(node_publishers(node)) == 4)
    spin_until(executor, lambda: repair.republished == 1)
    settle = time.monotonic() + 1.0
    spin_until(executor, lambda: time.monotonic() > settle)
    assert repair.republished == 1, "one answer per appearance"
    assert not node.get_publishers_info_by_topic("/_fingertip/graph_refresh"), "the republication stays"
    names = {name for name, _ in other.get_node_names_and_namespaces()}
    assert {"repairing", "newcomer"} <= names
    other.destroy_node()
    node.destroy_node()
