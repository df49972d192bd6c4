"""LockedActionClient against a real action server over DDS, with the request/record race forced.

The client's rcl handle is wrapped so that each request waits 0.3 s between being sent and
being recorded (the window of ros2/rclpy#1123); the client's executor spins in another thread,
as in `M4MCommander` and in the planner node. rclpy's own ActionClient then loses the answer;
`LockedActionClient` must not. Server and client are two contexts in this process.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from m4m_msgs.action import ExecutePlan  # noqa: E402
from m4m_msgs.msg import Plan as PlanMsg  # noqa: E402
from node_processes import SpinningNode, wait_for  # noqa: E402
from rclpy.action import ActionClient, ActionServer, CancelResponse  # type: ignore[attr-defined]  # noqa: E402
from rclpy.callback_groups import ReentrantCallbackGroup  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402

from m4m_ros.action_client import LockedActionClient  # noqa: E402

DOMAIN_ID = 21  # distinct per ROS test module (see test/ros/README.md)
ACTION = '/race_test'
RECORD_DELAY = 0.3
"""Seconds between sending a request and recording it."""
Result = ExecutePlan.Result


class SlowToRecord:
    """The client's rcl handle, sleeping after each request is sent (before rclpy records it)."""

    def __init__(self, handle: Any) -> None:
        self._handle = handle

    def __getattr__(self, name: str) -> Any:
        attribute = getattr(self._handle, name)
        if not name.startswith('send_'):
            return attribute

        def send_then_wait(*args: Any) -> Any:
            sequence_number = attribute(*args)
            time.sleep(RECORD_DELAY)
            return sequence_number

        return send_then_wait

    def __enter__(self) -> Any:
        return self._handle.__enter__()

    def __exit__(self, *exc: object) -> Any:
        return self._handle.__exit__(*exc)


def _execute(goal_handle: Any) -> Any:
    """Succeed at once, or, for scene 'hold', run until canceled."""
    if goal_handle.request.plan.scene_name == 'hold':
        end = time.monotonic() + 20.0
        while time.monotonic() < end:
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                return Result(error_code=Result.CANCELED)
            time.sleep(0.01)
    goal_handle.succeed()
    return Result(error_code=Result.SUCCESS, retrieved=True)


@pytest.fixture(scope='module')
def server() -> Iterator[None]:
    spinning = SpinningNode('race_test_server', DOMAIN_ID, MultiThreadedExecutor)
    ActionServer(  # type: ignore[no-untyped-call]  # rclpy's ActionServer.__init__ has no annotations
        spinning.node,
        ExecutePlan,
        ACTION,
        execute_callback=_execute,
        cancel_callback=lambda _goal: CancelResponse.ACCEPT,
        callback_group=ReentrantCallbackGroup(),
    )
    spinning.start()
    yield
    spinning.close()


def _client(kind: type[Any]) -> tuple[SpinningNode, Any]:
    spinning = SpinningNode(f'race_test_{kind.__name__.lower()}', DOMAIN_ID)
    client = kind(spinning.node, ExecutePlan, ACTION)
    assert client.wait_for_server(timeout_sec=30.0)
    client._client_handle = SlowToRecord(client._client_handle)
    spinning.start()
    return spinning, client


def test_rclpy_action_client_loses_the_answer_in_the_window(server: None) -> None:
    """The harness reproduces the race (if this fails, rclpy fixed it: drop LockedActionClient)."""
    spinning, client = _client(ActionClient)
    try:
        future = client.send_goal_async(ExecutePlan.Goal(plan=PlanMsg(scene_name='now')))
        assert not wait_for(future.done, 3.0)
    finally:
        spinning.close()


def test_locked_client_gets_goal_result_and_cancel_answers(server: None) -> None:
    spinning, client = _client(LockedActionClient)
    try:
        future = client.send_goal_async(ExecutePlan.Goal(plan=PlanMsg(scene_name='now')))
        assert wait_for(future.done, 10.0)
        handle = future.result()
        assert handle.accepted
        result = handle.get_result_async()
        assert wait_for(result.done, 10.0)
        assert result.result().result.error_code == Result.SUCCESS

        future = client.send_goal_async(ExecutePlan.Goal(plan=PlanMsg(scene_name='hold')))
        assert wait_for(future.done, 10.0)
        handle = future.result()
        result = handle.get_result_async()
        time.sleep(0.5)
        assert not result.done()  # the server holds it until canceled
        cancel = handle.cancel_goal_async()
        assert wait_for(cancel.done, 10.0)
        assert len(cancel.result().goals_canceling) == 1
        assert wait_for(result.done, 10.0)
        assert result.result().result.error_code == Result.CANCELED
    finally:
        spinning.close()
