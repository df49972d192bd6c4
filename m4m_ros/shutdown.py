"""Process start and stop for the node and bag executables: signals become a flag.

rclpy's own signal handling is turned off. With it, SIGINT shut the context down from rclpy's
signal thread and raised KeyboardInterrupt at an arbitrary point of the main thread, racing the
teardown of the executor and the node: a process stopped with SIGINT then exited with SIGSEGV or
hung in 3 of 6 full test runs. Here SIGINT and SIGTERM only set a flag; the main loops poll
`running` (at most every `STOP_POLL` seconds) and tear down in the main thread, in the order
that never aborts (executor, node, context; docs/ros.md, "Conventions"). A
second SIGINT raises KeyboardInterrupt, for a user whose Ctrl-C waits on a long callback.
"""

from __future__ import annotations

import faulthandler
import signal
import threading
from collections.abc import Sequence
from types import FrameType

import rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok

from m4m_ros.dds_profiles import use_shipped_profiles

STOP_POLL = 0.1
"""Longest time between two checks of the stop flag in a spin loop, seconds."""

_stop = threading.Event()


def _on_signal(signum: int, _frame: FrameType | None) -> None:
    if _stop.is_set() and signum == signal.SIGINT:
        raise KeyboardInterrupt
    _stop.set()


def init_ros(args: Sequence[str]) -> None:
    """``rclpy.init`` without rclpy's signal handlers; SIGINT and SIGTERM set the stop flag.

    Also enables `faulthandler`, so a native crash prints the Python stack of every thread, and
    gives Fast DDS the shipped profiles (`m4m_ros.dds_profiles`) unless the user chose a file.
    Call from the main thread.
    """
    faulthandler.enable()
    use_shipped_profiles()
    _stop.clear()
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    rclpy.init(args=list(args), signal_handler_options=SignalHandlerOptions.NO)


def running() -> bool:
    """False once a stop signal arrived or the default context was shut down."""
    return not _stop.is_set() and ok()
