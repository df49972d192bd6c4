"""One module per executable; each has one Node subclass and a ``main()`` entry point.

`run_node` is the shared ``main()`` body: ``-h``/``--help`` prints the node's usage and
docstring and starts nothing; otherwise init, build the node, spin until SIGINT or SIGTERM (or
an external shutdown), let a `Draining` node end its work in flight (its goals answered with an
error code while the executor still spins), then shut down in one thread, in the order that
never aborts (executor, node, context; docs/ros.md, "Conventions").

Signals only set a flag the spin loop polls (`m4m_ros.shutdown`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

from rclpy.exceptions import ParameterException
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.utilities import ok, try_shutdown

from m4m_ros.shutdown import STOP_POLL, init_ros, running

DRAIN_TIMEOUT = 5.0
"""Longest wait for a `Draining` node's work in flight to end on shutdown, seconds."""
DRAIN_FLUSH = 0.5
"""Spinning after that work ended, so that its answers (goal results) go out, seconds."""


@runtime_checkable
class Draining(Protocol):
    """A node with work in flight (goals) to end, and answer, before it is destroyed."""

    def stop_serving(self) -> None:
        """End the work in flight soon (with an error code) and refuse new work."""

    def serving(self) -> bool:
        """True while work is still in flight."""


def _drain(executor: Executor, node: Draining, log_name: str) -> None:
    """Spin until ``node``'s work in flight ended and was answered, or `DRAIN_TIMEOUT`."""
    node.stop_serving()
    end = time.monotonic() + DRAIN_TIMEOUT
    while node.serving() and time.monotonic() < end and ok():
        executor.spin_once(timeout_sec=STOP_POLL)
    if node.serving():
        get_logger(log_name).error(  # type: ignore[no-untyped-call]  # rclpy.logging has no annotations
            f'work still in flight after {DRAIN_TIMEOUT:.0f} s; destroying the node anyway'
        )
        return
    flushed = time.monotonic() + DRAIN_FLUSH
    while time.monotonic() < flushed and ok():
        executor.spin_once(timeout_sec=STOP_POLL)


def help_requested(argv: Sequence[str]) -> bool:
    """True if ``-h`` or ``--help`` comes before any ``--ros-args`` (``argv[0]``: the program)."""
    own = list(argv[1:])
    if '--ros-args' in own:
        own = own[: own.index('--ros-args')]
    return '-h' in own or '--help' in own


def print_help(factory: Callable[[], Node], name: str) -> None:
    """Print a node's usage and its module docstring, without starting ROS."""
    module = sys.modules.get(getattr(factory, '__module__', ''), None)
    doc = (module.__doc__ if module is not None else None) or ''
    print(f'usage: {name} [--ros-args [-p NAME:=VALUE] [--params-file FILE] [-r FROM:=TO]]\n')
    print(doc.strip())
    print(f'\nParameters and their ranges: config/{name}.yaml and docs/ros.md.')


def run_node(
    factory: Callable[[], Node],
    name: str,
    args: Sequence[str] | None = None,
    *,
    threads: int = 1,
) -> int:
    """Run one node until SIGINT or SIGTERM (or a context shutdown).

    Args:
        factory: builds the node (after ``rclpy.init``); a `ValueError`, `OSError` or rclpy
            ``ParameterException`` it raises (bad parameters, unreadable files) is logged as
            fatal and gives exit code 1. Its ``destroy_node`` releases whatever else it holds
            (threads, simulators).
        name: the node's name, for the fatal log line.
        args: the command line (default ``sys.argv``), ROS arguments included.
        threads: 1: a single-threaded executor; more: a multi-threaded one with that many
            threads (for async callbacks in a ReentrantCallbackGroup).

    Returns:
        The process exit code: 0 after a clean shutdown or ``--help``, 1 if the node could not
        start.
    """
    argv = list(args) if args is not None else sys.argv
    if help_requested(argv):
        print_help(factory, name)
        return 0
    init_ros(argv)
    try:
        node = factory()
    except (ValueError, OSError, ParameterException) as err:
        get_logger(name).fatal(f'cannot start: {err}')  # type: ignore[no-untyped-call]  # rclpy.logging has no annotations
        try_shutdown()
        return 1
    executor: Executor = (
        SingleThreadedExecutor() if threads <= 1 else MultiThreadedExecutor(num_threads=threads)
    )
    executor.add_node(node)
    try:
        while running():
            executor.spin_once(timeout_sec=STOP_POLL)
        if isinstance(node, Draining) and ok():
            _drain(executor, node, name)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations
        try_shutdown()
    return 0
