"""Helpers shared by the ROS test modules for nodes run as separate processes."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Callable

WAIT_TIMEOUT = 30.0
"""Default for `wait_for`, seconds (discovery alone can take 2-3 s on a loaded machine)."""


def stop_node(process: subprocess.Popen[bytes]) -> int:
    """SIGINT, then wait; the exit code, or -9 if it did not stop within 10 s.

    A process that hangs gets SIGABRT first, so that its `faulthandler` (the nodes enable it)
    writes every thread's stack to its log, and is killed if that does not end it.
    """
    if process.poll() is not None:
        return process.returncode
    process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGABRT)
        try:
            process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        return -9


def wait_for(condition: Callable[[], bool], timeout: float = WAIT_TIMEOUT) -> bool:
    """Poll ``condition`` until true or ``timeout`` seconds passed."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return False
