"""Blocking service calls from a goal's worker thread, with the goal's feedback and cancel flag.

The planner node runs the M4M loop in a worker thread while its executor spins in others; the
loop's remote ports (`m4m_ros.nodes.planner`, `m4m_ros.validator_pool`) call the planning nodes
through `Remote`, which gives up on a server that is gone or silent (`NodeUnavailableError`),
asks a server restarted during a call again (`Remote.call`), and stops within `POLL` seconds
when the goal is cancelled (`GoalCancelledError`) or the node shuts down (`NodeStoppingError`).
No call outlasts the goal's budget plus the call margin: a server killed during a call may look
alive to DDS for a while (until its lease runs out), and its answer never comes.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from m4m_msgs.action import Retrieve
from rclpy.client import Client
from rclpy.node import Node

from m4m_core.deadline import Deadline
from m4m_core.errors import M4MError

POLL = 0.02
"""Wall seconds between checks of the cancel flag and the servers while waiting."""
GRAPH_POLL = 0.2
"""Wall seconds between looks at a call's server instances in the ROS graph."""
RESEND_AFTER = 0.5
"""How long after a server instance appears during a call it is sent the request, seconds (so
that the client's request writer has been matched to its reader)."""


class GoalCancelledError(M4MError):
    """The goal was cancelled while a stage ran."""


class NodeUnavailableError(M4MError):
    """A planning node did not answer (the text names it and the call)."""


class NodeStoppingError(M4MError):
    """The node serving the goal is shutting down."""


@dataclass
class Progress:
    """Feedback state and the cancel flag of the running goal."""

    started: float = field(default_factory=time.perf_counter)
    phase: str = Retrieve.Feedback.PHASE_RETRIEVAL
    iteration: int = 0
    pushes: int = 0
    cancel: threading.Event = field(default_factory=threading.Event)
    publish: Callable[[Progress], None] | None = None
    stopping: threading.Event = field(default_factory=threading.Event)
    """Set when the node shuts down (shared by the node's goals)."""

    def enter(self, phase: str) -> None:
        """Note the phase, send feedback; raise `GoalCancelledError` if the goal was cancelled."""
        self.check()
        self.phase = phase
        if self.publish is not None:
            self.publish(self)

    def check(self) -> None:
        """Raise `NodeStoppingError` on shutdown, `GoalCancelledError` once cancelled."""
        if self.stopping.is_set():
            msg = 'the planner node is shutting down'
            raise NodeStoppingError(msg)
        if self.cancel.is_set():
            raise GoalCancelledError

    @property
    def elapsed(self) -> float:
        """Seconds since the goal started."""
        return time.perf_counter() - self.started


class Remote:
    """Blocking service calls made from a worker thread while the executor spins elsewhere.

    Args:
        node: the node owning the clients.
        progress: the goal's feedback and cancel flag.
        margin: added to a stage's remaining budget as its call timeout, seconds.
        discovery: how long to wait for a server to appear, seconds.
        budget: the goal's budget, seconds: no wait ends later than ``budget + margin``
            seconds from now.
    """

    def __init__(
        self,
        node: Node,
        progress: Progress,
        margin: float,
        discovery: float,
        budget: float = math.inf,
    ) -> None:
        self.node = node
        self.progress = progress
        self.margin = margin
        self.discovery = discovery
        self.limit = Deadline(budget + margin)

    def _end(self, wait: float) -> float:
        """The monotonic time a wait of ``wait`` seconds from now ends, within the limit."""
        return time.monotonic() + min(wait, self.limit.remaining)

    def ready(self, client: Client, wait: float) -> bool:
        """Wait up to ``wait`` seconds for the server (cancellable)."""
        end = self._end(wait)
        while not client.service_is_ready():
            self.progress.check()
            if time.monotonic() >= end:
                return False
            time.sleep(POLL)
        return True

    def servers(self, client: Client) -> frozenset[bytes]:
        """The server instances of ``client``'s service in the ROS graph (their request readers).

        A SIGKILLed instance stays in the graph until its DDS lease runs out.
        """
        topic = f'rq{client.srv_name}Request'
        found = self.node.get_subscriptions_info_by_topic(topic, no_mangle=True)
        return frozenset(bytes(info.endpoint_gid) for info in found)

    def call(self, client: Client, request: Any, timeout: float, what: str) -> Any:
        """The response, or `NodeUnavailableError` if the server is gone or does not answer.

        A server instance that appears during the call (a restart of the one asked, which may
        have died with the request) is sent the request too, `RESEND_AFTER` seconds after it
        was first seen; the first response of any instance is the answer.
        """
        if not self.ready(client, self.discovery):
            msg = f'{what}: service {client.srv_name} is not available'
            raise NodeUnavailableError(msg)
        done = threading.Event()
        known = self.servers(client)
        futures = [client.call_async(request)]
        futures[0].add_done_callback(lambda _f: done.set())  # type: ignore[no-untyped-call]  # rclpy's Future is untyped
        started = time.monotonic()
        end = self._end(timeout)
        look = started + GRAPH_POLL
        appeared: float | None = None
        try:
            while not done.wait(POLL):
                self.progress.check()
                now = time.monotonic()
                if now >= end:
                    msg = f'{what}: {client.srv_name} did not answer within {now - started:.1f} s'
                    raise NodeUnavailableError(msg)
                if not client.service_is_ready():
                    msg = f'{what}: {client.srv_name} went away during the call'
                    raise NodeUnavailableError(msg)
                if now < look:
                    continue
                look = now + GRAPH_POLL
                current = self.servers(client)
                if not current - known:
                    known, appeared = current, None
                    continue
                appeared = now if appeared is None else appeared
                if now - appeared >= RESEND_AFTER:
                    log = self.node.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
                    log.info(f'{what}: a new {client.srv_name} server appeared; asking it too')
                    futures.append(client.call_async(request))
                    futures[-1].add_done_callback(lambda _f: done.set())  # type: ignore[no-untyped-call]  # rclpy's Future is untyped
                    known, appeared = current, None
        finally:
            for future in futures:
                if not future.done():  # type: ignore[no-untyped-call]  # rclpy's Future is untyped
                    client.remove_pending_request(future)
        answered = next(f for f in futures if f.done())  # type: ignore[no-untyped-call]  # rclpy's Future is untyped
        response = answered.result()  # type: ignore[no-untyped-call]  # rclpy's Future is untyped
        if response is None:
            msg = f'{what}: {client.srv_name} returned no response'
            raise NodeUnavailableError(msg)
        return response

    def timeout(self, deadline: Deadline) -> float:
        """Call timeout for a stage bounded by ``deadline``, seconds."""
        return max(deadline.remaining, 0.0) + self.margin
