"""Helpers shared by the ROS test modules for nodes run as separate processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

WAIT_TIMEOUT = 30.0
"""Default for `wait_for`, seconds (discovery alone can take 2-3 s on a loaded machine)."""


def ros_env(tmp: Path, domain_id: int) -> dict[str, str]:
    """The environment of a node process: own domain, loopback only, logs under ``tmp``."""
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(tmp),
        PYTHONUNBUFFERED='1',
    )
    return env


def start_node(
    node: str, tmp: Path, domain_id: int, *ros_args: str, name: str | None = None
) -> subprocess.Popen[bytes]:
    """``python -m m4m_ros.nodes.<node> --ros-args ...`` as a process logging to ``tmp``."""
    command = [sys.executable, '-m', f'm4m_ros.nodes.{node}', '--ros-args', *ros_args]
    if name is not None:
        command += ['-r', f'__node:={name}']
    with (tmp / f'{name or node}.log').open('ab') as log:
        return subprocess.Popen(
            command, env=ros_env(tmp, domain_id), stdout=log, stderr=subprocess.STDOUT
        )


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


def wait_ready(stream: Any, lines: int = 50) -> bool:
    """Read a peer's output until its ``ready`` line (middleware log lines may come first).

    Fast DDS prints errors to stdout when it cannot lock a shared-memory port left by a killed
    process; they are not the peer's.
    """
    for _ in range(lines):
        line = stream.readline()
        if not line:
            return False
        if line.strip() == 'ready':
            return True
    return False


def wait_for(condition: Callable[[], bool], timeout: float = WAIT_TIMEOUT) -> bool:
    """Poll ``condition`` until true or ``timeout`` seconds passed."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return False


class SpinningNode:
    """A test-side node in a context of its own, spun by an executor in a background thread.

    Create the node's publishers, subscriptions and clients on `node`, then `start`; `close`
    stops the thread and shuts the context down.

    Args:
        name: the node's name.
        domain_id: the test module's ROS domain.
        executor: the executor class (default rclpy's SingleThreadedExecutor).
    """

    def __init__(self, name: str, domain_id: int, executor: Any = None) -> None:
        # Imported here: the modules that import this one without rclpy do not use the class.
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        kind = SingleThreadedExecutor if executor is None else executor
        self.executor = kind(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)

    def start(self) -> None:
        """Start spinning."""
        self.thread.start()

    def close(self) -> None:
        """Stop spinning, destroy the node and shut its context down."""
        import rclpy

        self.executor.shutdown()
        self.thread.join(timeout=5.0)
        self.node.destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations
        rclpy.try_shutdown(context=self.context)  # type: ignore[attr-defined]  # rclpy re-exports try_shutdown implicitly (no __all__)
