"""Shared pieces of the soak and idle measurements: node processes, /proc readings, the setup.

The measurement commands (`m4m_ros.soak_ingestion`, `m4m_ros.idle_cpu`) start nodes as real
processes on loopback with a ``ROS_DOMAIN_ID`` of their own, read memory and CPU time of those
processes from ``/proc`` and write a README naming the machine, date, commit and command.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import platform
import shlex
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from m4m_ros.bench_overhead import cpu_model, process_cpu_seconds

__all__ = ['NodeProcesses', 'cpu_model', 'process_cpu_seconds', 'rss_bytes', 'setup_lines']

REPOSITORY = Path(__file__).resolve().parent.parent


def rss_bytes(pid: int) -> int:
    """Resident set size of a live process (``VmRSS``, ``/proc/<pid>/status``), bytes; 0: gone."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return 0
    for line in status.splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) * 1024
    return 0


def _git(*args: str) -> str:
    try:
        done = subprocess.run(
            ['git', *args], cwd=REPOSITORY, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'
    return done.stdout.strip()


def setup_lines(started: datetime.datetime, argv: Sequence[str]) -> list[str]:
    """Markdown bullet lines: machine, date, commit, command."""
    dirty = ' (with uncommitted changes)' if _git('status', '--porcelain', '--', 'm4m_ros') else ''
    uname = ' '.join(platform.uname()[i] for i in (0, 2, 3, 4))
    load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    command = shlex.join(['python', '-m', *argv])
    return [
        f'- Machine: {uname}; {cpu_model()}, {os.cpu_count()} logical CPUs (shared)',
        f'- Date: {started.strftime("%Y-%m-%d %H:%M")} UTC; load average at the start {load}',
        f'- Commit: {_git("rev-parse", "--short", "HEAD")}{dirty}',
        f'- Command: `{command}`',
    ]


class NodeProcesses:
    """Nodes started as processes on loopback with their own domain; logs go to ``logs``.

    Args:
        domain_id: the ``ROS_DOMAIN_ID`` of every process.
        logs: folder of the per-node log files (created).
    """

    def __init__(self, domain_id: int, logs: Path) -> None:
        logs.mkdir(parents=True, exist_ok=True)
        self.logs = logs
        self.env = dict(os.environ)
        self.env.update(
            ROS_DOMAIN_ID=str(domain_id),
            ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
            ROS_LOG_DIR=str(logs),
            PYTHONUNBUFFERED='1',
        )
        self.processes: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, name: str, module: str, ros_args: Sequence[str] = ()) -> int:
        """Start ``python -m module --ros-args ...`` as ``name``; its pid."""
        command = [sys.executable, '-m', module, '--ros-args', '-r', f'__node:={name}', *ros_args]
        with (self.logs / f'{name}.log').open('ab') as log:
            process = subprocess.Popen(command, env=self.env, stdout=log, stderr=subprocess.STDOUT)
        self.processes[name] = process
        return process.pid

    def log(self, name: str) -> str:
        """What a node has written so far."""
        with contextlib.suppress(OSError):
            return (self.logs / f'{name}.log').read_text(errors='replace')
        return ''

    def dead(self) -> list[str]:
        """Names of the nodes that have exited."""
        return [name for name, p in self.processes.items() if p.poll() is not None]

    def stop(self, timeout: float = 20.0) -> None:
        """SIGINT every node, wait, SIGKILL those still running after ``timeout`` seconds."""
        for process in self.processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in self.processes.values():
            try:
                process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
