"""Inputs a node takes off its queues itself, every ``input_period``, instead of one executor wake
per message.

rclpy's wait-set executor costs several hundred microseconds of CPU per wake on the project's
machine (a node that only echoes a 1 kHz stream used 40 % of a core), far more than the work a
sample needs. A node therefore puts its input subscriptions in a ``Polled`` group, which the
executor leaves alone (it does not even wait on them), and takes every waiting message raw with
``take_waiting`` on a plain loop of its own (``spin_polled``), while the executor spins in a second
thread for what is rare: parameters, services, timers. The node's lock keeps the two apart. The
price is up to one ``input_period`` between a sample's arrival and its processing.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.subscription import MessageInfo, Subscription
from rclpy.timer import Timer

__all__ = ["Polled", "spin_inputs", "spin_polled", "take_waiting", "take_waiting_received"]

# The loop sleeps in slices of at most this long [ns], so that a stop comes within one of them.
_SLICE_NS = 100_000_000


class Polled(CallbackGroup):
    """A callback group the executor leaves alone: it does not even wait on its subscriptions."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        return None


def take_waiting(subscription: Subscription[Any], limit: int) -> list[bytes]:
    """The serialized messages waiting on ``subscription``, oldest first, at most ``limit``."""
    return [data for data, _ in _take(subscription, limit)]


def take_waiting_received(subscription: Subscription[Any], limit: int) -> list[tuple[bytes, int]]:
    """As ``take_waiting``, each message with the time DDS received it (the rmw's message info,
    CLOCK_REALTIME [ns]): how long a sample waited before it was acted on."""
    return [(data, info["received_timestamp"]) for data, info in _take(subscription, limit)]


def _take(subscription: Subscription[Any], limit: int) -> list[tuple[bytes, MessageInfo]]:
    out: list[tuple[bytes, MessageInfo]] = []
    handle = subscription.handle
    with handle:
        for _ in range(limit):
            # rclpy types the take as always giving a message; it gives None on an empty queue.
            taken: tuple[bytes, MessageInfo] | None = handle.take_message(subscription.msg_type, True)
            if taken is None:
                break
            out.append(taken)
    return out


def spin_polled(
    node: Node, executor: Executor, period: float, take: Callable[[], None], *, name: str
) -> None:
    """Call ``take`` every ``period`` seconds (steady clock) on this thread until the context ends
    or SIGINT / SIGTERM comes, with ``executor`` spinning in a thread of its own; an error in
    either ends both and is raised here. A loop held up past a whole period does not make up the
    missed wakes: its next ``take`` finds the backlog waiting and takes it at once.

    SIGINT and SIGTERM only stop the loop here (the caller's shutdown follows once it has):
    rclpy's own handler shuts the context down at once, from outside this thread, and a ``take``
    or a publish in flight on this thread then met a context being torn down (the slip detector,
    taking every millisecond, ended with SIGSEGV once in a run of the shipped sessions)."""
    failure: list[BaseException] = []
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}

    def serve() -> None:
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        except BaseException as error:
            if node.context.ok():  # not the shutdown itself: re-raised on the node's thread
                failure.append(error)

    server = threading.Thread(target=serve, name=f"{name} executor", daemon=True)
    server.start()
    period_ns = round(period * 1e9)
    tick = time.monotonic_ns()
    try:
        while not stop.is_set() and node.context.ok() and server.is_alive():
            tick += period_ns
            delay = tick - time.monotonic_ns()
            if delay < -period_ns:
                tick = time.monotonic_ns()
            # A plain sleep, not the stop event's timed wait: that cost about twice the CPU per
            # wake here (60-80 us against 35-60 us on the project's 2-core machine), several
            # percent of a core at the slip detector's 1 kHz. The signal handler sets ``stop``
            # and the sleep then runs to its end (PEP 475), so a stop waits at most one slice.
            while delay > 0 and not stop.is_set():
                time.sleep(min(delay, _SLICE_NS) * 1e-9)
                delay = tick - time.monotonic_ns()
            if stop.is_set():
                break
            try:
                take()
            except Exception:
                if node.context.ok():
                    raise
                break  # shut down (a signal) while taking: the take's error is the shutdown
    finally:
        executor.shutdown()
        server.join()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if failure:
        raise failure[0]


def spin_inputs(
    node: Node, executor: Executor, input_timer: Timer | None, period: float, take: Callable[[], None],
    *, name: str
) -> int:
    """A polled node's ``spin``: its inputs on ``spin_polled``'s loop, the ``input_timer`` that
    takes them when another executor spins the node destroyed; the executor alone where the node
    takes each message as it arrives (no timer, or a period of 0). Returns the exit status."""
    if input_timer is None or period <= 0.0:
        executor.spin()
        return 0
    node.destroy_timer(input_timer)
    spin_polled(node, executor, period, take, name=name)
    return 0
