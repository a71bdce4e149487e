"""The one entry helper of every node: a node file is a class plus a six-line ``main``.

``run_node(MyNode, args)`` initialises rclpy, builds the node, spins it and tears everything
down, whatever ends the run. Ctrl-C and an external shutdown end it quietly with status 0; a
``StartupError`` raised while the node is built (a refused parameter, a missing file) is printed
as one line per reason, ``<node>: cannot start: <reason>``, and ends it with the error's status:
2 unless the node documents another for that cause (the bag nodes exit 1 for a bag they cannot
play or write), as the package READMEs document. A node that needs its own loop (a recorder
that must close its bag on SIGINT) defines ``spin(executor) -> int`` and returns its exit status
from it. Every node also runs a ``GraphRepair`` (``ros.graph``), so that after an outage longer
than the participants' lease the other hosts see its name again, not only its endpoints.

    def main(args: list[str] | None = None) -> None:
        sys.exit(run_node(ModelNode, args))
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node

from fingertip_model.ros.graph import GraphRepair

__all__ = ["StartupError", "run_node"]


class StartupError(ValueError):
    """The node cannot start; each element of ``reasons`` is one line for the user, ``status`` the
    process exit status."""

    def __init__(self, *reasons: str, status: int = 2) -> None:
        super().__init__("; ".join(reasons))
        self.reasons = reasons
        self.status = status


def run_node(factory: Callable[[], Node], args: list[str] | None = None, *, name: str | None = None,
             threads: int = 1, **init_options: Any) -> int:
    """Run one node until it ends; return the process exit status (0, or a start-up error's status).

    ``threads`` > 1 spins a multi-threaded executor (for nodes whose callbacks may block, such as
    a driver's services beside its reader); ``init_options`` go to ``rclpy.init`` (for example
    ``signal_handler_options``).
    """
    label = name or getattr(factory, "__name__", "node")
    try:
        with rclpy.init(args=args, **init_options):
            try:
                node = factory()
            except StartupError as error:
                for reason in error.reasons:
                    print(f"{label}: cannot start: {reason}", file=sys.stderr)
                return error.status
            GraphRepair(node)  # its timer belongs to the node, which keeps it
            executor: Executor = (MultiThreadedExecutor(num_threads=threads) if threads > 1
                                  else SingleThreadedExecutor())
            executor.add_node(node)
            try:
                spin = getattr(node, "spin", None)
                if callable(spin):
                    return int(spin(executor))
                executor.spin()
            finally:
                executor.shutdown()
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0
