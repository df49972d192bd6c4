"""An rclpy ActionClient whose goal, result and cancel requests are safe to send from any thread.

rclpy 7.1 (Jazzy, as on PyPI) sends an action request and only then records its sequence
number. When another thread spins the client's executor, the server's answer can be processed
in between; rclpy then logs "Ignoring unexpected goal response" and the future never completes
(ros2/rclpy#1123, fixed upstream after the version we pin). This is what a task executive does
with `M4MCommander`, and what the planner node does when it executes a plan.

`LockedActionClient` sends each request and records it under one lock, and processes the
answers only after taking that lock, so an answer always finds its request.
"""

from __future__ import annotations

import threading
from typing import Any

from rclpy.action import ActionClient  # type: ignore[attr-defined]  # rclpy.action re-exports these implicitly (no __all__)


class LockedActionClient(ActionClient):
    """`rclpy.action.ActionClient` with its requests and their answers serialised by a lock.

    Same constructor and interface as `ActionClient`.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[no-untyped-call]  # rclpy's ActionClient has no annotations
        self._requests_lock = threading.Lock()

    def send_goal_async(self, *args: Any, **kwargs: Any) -> Any:
        """`ActionClient.send_goal_async`, recorded before any answer is processed."""
        with self._requests_lock:
            return super().send_goal_async(*args, **kwargs)  # type: ignore[no-untyped-call]  # rclpy's ActionClient has no annotations

    def _get_result_async(self, goal_handle: Any) -> Any:
        with self._requests_lock:
            return super()._get_result_async(goal_handle)  # type: ignore[no-untyped-call]  # rclpy's ActionClient has no annotations

    def _cancel_goal_async(self, goal_handle: Any) -> Any:
        with self._requests_lock:
            return super()._cancel_goal_async(goal_handle)  # type: ignore[no-untyped-call]  # rclpy's ActionClient has no annotations

    async def execute(self, taken_data: Any) -> None:
        """Process answers once every request sent before them has been recorded."""
        # An answer is taken only after its request was sent, and a request is sent and
        # recorded while the lock is held, so passing the lock means it is recorded.
        with self._requests_lock:
            pass
        await super().execute(taken_data)  # type: ignore[no-untyped-call]  # rclpy's ActionClient has no annotations
