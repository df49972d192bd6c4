"""The process side of ``m4m_bringup``: start the node processes, watch them, restart or stop.

Every line a node prints is echoed to stderr prefixed with ``[instance]``. When a node exits,
the runner reports which one (name, exit code, uptime, its last output lines) — "failed to
start" within the startup grace, else "died". Then its `RestartPolicy` decides:

- a node without restarts, one that failed at its first start, or one out of restarts stops
  the suite: the others get SIGINT, the runner exits 1;
- otherwise it is started again after a back-off (``delay``, doubled at every restart of that
  instance up to `MAX_RESTART_DELAY`), while the others keep running.

On SIGINT (Ctrl-C) or SIGTERM every node gets SIGINT, then, after the shutdown timeout,
SIGTERM, then SIGKILL; the exit code is 0 if every node exited with code 0.
"""

from __future__ import annotations

import collections
import contextlib
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import FrameType
from typing import IO

TAIL_LINES = 20
"""Output lines kept per node for failure reports."""

KILL_TIMEOUT = 3.0
"""Seconds to wait after SIGTERM before SIGKILL."""

MAX_RESTART_DELAY = 30.0
"""Longest back-off before a restart, seconds."""


@dataclass(frozen=True, slots=True)
class RestartPolicy:
    """What the runner does when a node instance dies.

    Attributes:
        restart: start it again (True) or stop the suite (False).
        max_restarts: restarts allowed per instance over the run (>= 0); one more death stops
            the suite.
        delay: back-off before the first restart, seconds (>= 0); doubled at every further
            restart of the instance, up to `MAX_RESTART_DELAY`.
    """

    restart: bool = False
    max_restarts: int = 5
    delay: float = 1.0

    def backoff(self, restarts_done: int) -> float:
        """Seconds to wait before restart number ``restarts_done + 1``."""
        return float(min(self.delay * 2.0**restarts_done, MAX_RESTART_DELAY))


@dataclass(frozen=True, slots=True)
class Launch:
    """One process to start, and what to do when it dies."""

    instance: str
    command: tuple[str, ...]
    policy: RestartPolicy = field(default_factory=RestartPolicy)


class _Child:
    """A running node process and the tail of its output."""

    def __init__(self, launch: Launch, restarts: int = 0) -> None:
        self.launch = launch
        self.restarts = restarts
        self.started = time.monotonic()
        self.process = subprocess.Popen(
            launch.command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            start_new_session=True,
        )
        self.tail: collections.deque[str] = collections.deque(maxlen=TAIL_LINES)
        self._reader = threading.Thread(target=self._read, args=(self.process.stdout,))
        self._reader.daemon = True
        self._reader.start()

    def _read(self, stream: IO[str] | None) -> None:
        if stream is None:
            return
        for line in stream:
            text = line.rstrip('\n')
            self.tail.append(text)
            say(f'[{self.launch.instance}] {text}')

    def finish_reading(self) -> None:
        """Wait (briefly) until the output is read to the end."""
        self._reader.join(timeout=2.0)


def say(text: str) -> None:
    """One line of the runner's report, on stderr."""
    print(text, file=sys.stderr, flush=True)


def _report_exit(child: _Child, grace: float) -> None:
    child.finish_reading()
    code = child.process.returncode
    uptime = time.monotonic() - child.started
    what = 'failed to start' if uptime < grace else f'died after {uptime:.1f} s'
    lines = '\n'.join(f'    {line}' for line in child.tail) or '    (no output)'
    say(f'm4m_bringup: {child.launch.instance} {what} (exit code {code}); last output:\n{lines}')


def _stop_all(children: Sequence[_Child], timeout: float) -> bool:
    """SIGINT, then SIGTERM, then SIGKILL; True if every node exited with code 0."""
    steps = ((signal.SIGINT, timeout), (signal.SIGTERM, KILL_TIMEOUT), (signal.SIGKILL, 1.0))
    for signum, wait in steps:
        alive = [c for c in children if c.process.poll() is None]
        if not alive:
            break
        if signum is not signal.SIGINT:
            names = [c.launch.instance for c in alive]
            say(f'm4m_bringup: {names} still running, sending {signum.name}')
        for child in alive:
            child.process.send_signal(signum)
        deadline = time.monotonic() + wait
        for child in alive:
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.process.wait(timeout=max(deadline - time.monotonic(), 0.01))
    clean = True
    for child in children:
        child.finish_reading()
        code = child.process.wait()
        if code != 0:
            clean = False
            say(f'm4m_bringup: {child.launch.instance} exited with code {code}')
    return clean


class _Suite:
    """The running instances and the restarts due."""

    def __init__(self, grace: float) -> None:
        self.grace = grace
        self.children: dict[str, _Child] = {}
        self.due: dict[str, tuple[float, Launch, int]] = {}
        """Restarts waiting for their back-off: instance -> (monotonic time, launch, restarts)."""

    def start(self, launch: Launch, restarts: int = 0) -> None:
        child = _Child(launch, restarts)
        self.children[launch.instance] = child
        if restarts:
            limit = launch.policy.max_restarts
            say(
                f'm4m_bringup: restarted {launch.instance} (pid {child.process.pid}), '
                f'restart {restarts} of {limit}'
            )
        else:
            say(f'm4m_bringup: started {launch.instance} (pid {child.process.pid})')

    def handle_exits(self) -> bool:
        """Report the instances that exited and schedule their restarts; False: stop the suite."""
        keep_going = True
        for name, child in list(self.children.items()):
            if child.process.poll() is None:
                continue
            del self.children[name]
            _report_exit(child, self.grace)
            policy = child.launch.policy
            first_start = child.restarts == 0 and time.monotonic() - child.started < self.grace
            if not policy.restart or first_start:
                keep_going = False
            elif child.restarts >= policy.max_restarts:
                say(f'm4m_bringup: {name} used all {policy.max_restarts} restarts')
                keep_going = False
            else:
                wait = policy.backoff(child.restarts)
                say(
                    f'm4m_bringup: restarting {name} in {wait:.1f} s '
                    f'(restart {child.restarts + 1} of {policy.max_restarts})'
                )
                self.due[name] = (time.monotonic() + wait, child.launch, child.restarts + 1)
        return keep_going

    def start_due(self) -> None:
        now = time.monotonic()
        for name, (when, launch, restarts) in list(self.due.items()):
            if when <= now:
                del self.due[name]
                self.start(launch, restarts)


def run(launches: Sequence[Launch], *, startup_grace: float, shutdown_timeout: float) -> int:
    """Start, watch, restart and stop the processes; the exit code (see the module docstring)."""
    stop = threading.Event()

    def request_stop(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    suite = _Suite(startup_grace)
    try:
        for launch in launches:
            suite.start(launch)
        say(f'm4m_bringup: {len(suite.children)} nodes running; Ctrl-C stops them')
        while not stop.is_set():
            if not suite.handle_exits():
                _stop_all(list(suite.children.values()), shutdown_timeout)
                return 1
            suite.start_due()
            stop.wait(0.1)
        say('m4m_bringup: shutting down')
        return 0 if _stop_all(list(suite.children.values()), shutdown_timeout) else 1
    finally:
        for child in suite.children.values():
            if child.process.poll() is None:
                child.process.kill()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
