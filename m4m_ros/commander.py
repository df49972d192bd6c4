"""M4MCommander: a typed, blocking-free facade over the Retrieve action for task executives.

Modelled on nav2_simple_commander's ``BasicNavigator``: the commander owns a node and a
single-threaded executor spinning in a background thread, so none of its methods spins (they are
safe to call from any thread that is not that executor's)::

    from m4m_ros.commander import M4MCommander

    commander = M4MCommander()              # rclpy.init() first, or pass a context
    commander.wait_until_ready()
    commander.retrieve(8, budget=120.0, seed=0, execute=True)
    while not commander.is_task_complete():
        print(commander.feedback())
    code, message = commander.last_error()
    commander.close()

`result` is the full ``Retrieve.Result``; `last_error` its ``(error_code, error_message)``
(``(0, '')`` after a success), or a commander-side error: the goal was rejected or the server
was not found (NODE_UNAVAILABLE).

The result is asked for once the goal is accepted. Should that answer never come although the
goal's status says it has ended (seen on a 2-core machine under a load of 9: the planner
finished, the commander waited for minutes), `wait` and `is_task_complete` ask again every
`RESULT_RETRY` seconds; the server keeps finished goals' results for 15 minutes. Should the
action server disappear while the goal runs (its process died) and stay away `SERVER_LOST`
seconds, the goal ends with NODE_UNAVAILABLE instead of waiting for ever; DDS notices a killed
process only when its lease runs out, which can take tens of seconds.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from action_msgs.msg import GoalStatus
from m4m_msgs.action import Retrieve
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from m4m_ros.action_client import LockedActionClient

DEFAULT_ACTION = '/planner/retrieve'
"""The planner's Retrieve action."""
RESULT_RETRY = 5.0
"""Seconds a goal may have ended without its result arriving before it is asked for again."""
SERVER_LOST = 2.0
"""Seconds the action server may be missing during a goal before the goal fails."""
_ENDED = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED, GoalStatus.STATUS_ABORTED)


class M4MCommander:
    """Send Retrieve goals, follow their feedback, cancel them, read their results.

    Args:
        action_name: the Retrieve action server.
        node_name: name of the commander's node.
        context: the rclpy context (default: the global one; call ``rclpy.init()`` first).
    """

    def __init__(
        self,
        action_name: str = DEFAULT_ACTION,
        node_name: str = 'm4m_commander',
        context: Context | None = None,
    ) -> None:
        self._node = Node(node_name, context=context)
        self._client = LockedActionClient(self._node, Retrieve, action_name)
        self._executor = SingleThreadedExecutor(context=context)
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._executor.spin, daemon=True)
        self._thread.start()
        self._lock = threading.Lock()
        self._handle: Any = None
        self._feedback: Retrieve.Feedback | None = None
        self._result: Retrieve.Result | None = None
        self._error: tuple[int, str] = (Retrieve.Result.SUCCESS, '')
        self._done = threading.Event()
        self._done.set()
        self._ended_at: float | None = None
        """When the running goal's status was first seen ended without a result (monotonic s)."""
        self._lost_at: float | None = None
        """When the action server was first seen missing during the running goal (monotonic s)."""

    @property
    def node(self) -> Node:
        """The commander's node (for logging, parameters)."""
        return self._node

    def wait_until_ready(self, timeout: float = 30.0) -> bool:
        """Wait up to ``timeout`` seconds for the planner's action server."""
        return bool(self._client.wait_for_server(timeout_sec=timeout))  # type: ignore[no-untyped-call]  # rclpy's ActionClient.wait_for_server has no annotations

    def retrieve(
        self,
        object_id: int,
        algorithm: str = Retrieve.Goal.ALGORITHM_M4M,
        budget: float = 120.0,
        seed: int = 0,
        execute: bool = True,
        timeout: float = 10.0,
    ) -> bool:
        """Send a Retrieve goal; True if the planner accepted it.

        Args:
            object_id: the object of interest (an immovable object of the current scene).
            algorithm: ``'m4m'`` or ``'m4m_hat'``.
            budget: planning time budget, seconds, finite and > 0; the planner has no default
                budget and answers 0, a negative budget or NaN with INVALID_INPUT.
            seed: the planning seed (same scene + seed = same plan).
            execute: also execute the plan on the robot.
            timeout: seconds to wait for the server and for the goal's acceptance.
        """
        with self._lock:
            self._feedback, self._result, self._handle = None, None, None
            self._ended_at = None
            self._lost_at = None
            self._done.clear()
        if not self.wait_until_ready(timeout):
            return self._fail(
                Retrieve.Result.NODE_UNAVAILABLE, 'the Retrieve action server is not available'
            )
        goal = Retrieve.Goal(
            object_id=int(object_id),
            algorithm=algorithm,
            time_budget=float(budget),
            seed=int(seed),
            execute=bool(execute),
        )
        future = self._client.send_goal_async(goal, feedback_callback=self._on_feedback)
        if not _wait(future, timeout):
            return self._fail(Retrieve.Result.NODE_UNAVAILABLE, 'the goal was not answered')
        handle = future.result()
        if handle is None or not handle.accepted:
            return self._fail(Retrieve.Result.INTERNAL_ERROR, 'the planner rejected the goal')
        with self._lock:
            self._handle = handle
        handle.get_result_async().add_done_callback(self._on_result)
        return True

    def _fail(self, code: int, message: str) -> bool:
        with self._lock:
            self._error = (code, message)
            self._result = Retrieve.Result(error_code=code, error_message=message)
        self._done.set()
        return False

    def _on_feedback(self, message: Any) -> None:
        with self._lock:
            self._feedback = message.feedback

    def _on_result(self, future: Any) -> None:
        wrapped = future.result()
        result = wrapped.result if wrapped is not None else None
        with self._lock:
            if result is None:
                self._error = (Retrieve.Result.INTERNAL_ERROR, 'no result received')
            else:
                self._result = result
                self._error = (int(result.error_code), str(result.error_message))
        self._done.set()

    def is_task_complete(self) -> bool:
        """True when no goal runs (the last one finished, failed or was never sent)."""
        if self._done.is_set():
            return True
        self._check_running_goal()
        return self._done.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the running goal to finish; True if it did within ``timeout`` seconds."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = SERVER_LOST if deadline is None else deadline - time.monotonic()
            if self._done.wait(max(min(left, SERVER_LOST / 2), 0.0)):
                return True
            self._check_running_goal()
            if deadline is not None and time.monotonic() >= deadline:
                return self._done.is_set()

    def _check_running_goal(self) -> None:
        """Fail the goal if its server is gone; ask for its result again if it ended without."""
        if self._server_lost():
            self._fail(
                Retrieve.Result.NODE_UNAVAILABLE,
                f'the Retrieve action server went away while the goal ran (gone for more '
                f'than {SERVER_LOST:.0f} s)',
            )
            return
        with self._lock:
            handle = self._handle
            if handle is None or self._done.is_set() or handle.status not in _ENDED:
                return
            now = time.monotonic()
            if self._ended_at is None:
                self._ended_at = now
                return
            if now - self._ended_at < RESULT_RETRY:
                return
            self._ended_at = now
        self._node.get_logger().warning(  # type: ignore[no-untyped-call]
            'the Retrieve goal ended but its result did not arrive; asking again'
        )
        handle.get_result_async().add_done_callback(self._on_result)

    def _server_lost(self) -> bool:
        """True once the action server has been missing `SERVER_LOST` s during a goal."""
        with self._lock:
            if self._handle is None or self._done.is_set():
                return False
        now = time.monotonic()
        if self._client.server_is_ready():  # type: ignore[no-untyped-call]  # rclpy's ActionClient has no annotations
            self._lost_at = None
            return False
        if self._lost_at is None:
            self._lost_at = now
        return now - self._lost_at >= SERVER_LOST

    def feedback(self) -> Retrieve.Feedback | None:
        """The latest feedback of the running (or last) goal."""
        with self._lock:
            return self._feedback

    def result(self) -> Retrieve.Result | None:
        """The last goal's result (None while it runs)."""
        with self._lock:
            return self._result if self._done.is_set() else None

    def last_error(self) -> tuple[int, str]:
        """``(error_code, error_message)`` of the last finished goal; ``(0, '')`` on success."""
        with self._lock:
            return self._error

    def cancel(self, timeout: float = 5.0) -> bool:
        """Request cancellation of the running goal; True if the planner accepted it."""
        with self._lock:
            handle = self._handle
        if handle is None or self._done.is_set():
            return False
        future = handle.cancel_goal_async()
        if not _wait(future, timeout):
            return False
        response = future.result()
        return response is not None and len(response.goals_canceling) > 0

    def close(self) -> None:
        """Stop the executor thread and destroy the node (the context stays up)."""
        self._executor.shutdown()
        self._thread.join(timeout=5.0)
        self._node.destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations


def _wait(future: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > end:
            return False
        time.sleep(0.01)
    return True
