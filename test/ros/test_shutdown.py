"""Stopping nodes (m4m_ros.shutdown): SIGINT and SIGTERM end a node cleanly and promptly.

The signals only set a flag that the spin loop polls; the node then tears down in its main
thread. Before, rclpy's own handling raced that teardown and a node exited with SIGSEGV or hung.
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from node_processes import start_node, wait_for

DOMAIN_ID = 20  # distinct per ROS test module (see test/ros/README.md)


def _serving(log: Path) -> bool:
    return log.exists() and 'serving' in log.read_text(errors='replace')


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize('node', ['mapf_planner', 'sim_validator'])
def test_a_signal_stops_a_serving_node_promptly_with_exit_code_0(
    tmp_path: Path, node: str, signum: signal.Signals
) -> None:
    process = start_node(node, tmp_path, DOMAIN_ID)
    log = tmp_path / f'{node}.log'
    try:
        assert wait_for(lambda: _serving(log)), log.read_text(errors='replace')
        sent = time.monotonic()
        process.send_signal(signum)
        code = process.wait(timeout=10.0)
        took = time.monotonic() - sent
    except subprocess.TimeoutExpired:
        process.kill()
        raise
    assert code == 0, log.read_text(errors='replace')
    assert took < 2.0, took
    assert 'Traceback' not in log.read_text(errors='replace')
