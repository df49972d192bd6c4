"""Sending one arm trajectory through a controller's ``FollowJointTrajectory`` action.

The executor's ``trajectory_interface: action`` (docs/ros.md, "Nodes"): the trajectory goes to
``/<controller>/follow_joint_trajectory`` with the goal tolerance on every arm joint and the goal
time tolerance, and the controller's result decides the step (m4m_ros/follow_joint_trajectory.py
serves it on ``sim_pr2``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node

from m4m_core.plan.model import JointTrajectory
from m4m_core.robot.pr2 import ARM_JOINTS
from m4m_ros.action_client import LockedActionClient
from m4m_ros.conversions import duration_to_msg, trajectory_to_msg

POLL = 0.005
"""Wall-clock polling period while waiting for the controller, seconds."""


class ControllerUnavailableError(Exception):
    """The controller's action server did not answer or refused the goal."""


class TrajectoryActionClient:
    """A ``FollowJointTrajectory`` client for ``/<controller_name>/follow_joint_trajectory``.

    Args:
        node: the node the client lives on.
        controller_name: the arm controller.
        callback_group: a reentrant group, so answers arrive while `run` waits.
    """

    def __init__(self, node: Node, controller_name: str, callback_group: CallbackGroup) -> None:
        self._name = f'/{controller_name}/follow_joint_trajectory'
        self._client = LockedActionClient(
            node, FollowJointTrajectory, self._name, callback_group=callback_group
        )

    def run(
        self,
        trajectory: JointTrajectory,
        goal_tolerance: float,
        goal_time_tolerance: float,
        server_timeout: float,
        check: Callable[[], None],
    ) -> FollowJointTrajectory.Result:
        """Send `trajectory` and wait for the controller's result.

        Args:
            trajectory: the arm trajectory.
            goal_tolerance: final position tolerance of every arm joint, rad.
            goal_time_tolerance: time past the end to reach it, seconds.
            server_timeout: wall-clock seconds to wait for the server and for its acceptance.
            check: called while waiting; whatever it raises (a cancel) cancels the goal and
                propagates.

        Raises:
            ControllerUnavailableError: no server within `server_timeout`, or the goal was
                rejected.
        """
        if not self._client.wait_for_server(timeout_sec=server_timeout):  # type: ignore[no-untyped-call]  # rclpy's ActionClient has no annotations
            msg = f'no action server {self._name} within {server_timeout} s'
            raise ControllerUnavailableError(msg)
        goal = FollowJointTrajectory.Goal(
            trajectory=trajectory_to_msg(trajectory),
            goal_tolerance=[JointTolerance(name=n, position=goal_tolerance) for n in ARM_JOINTS],
            goal_time_tolerance=duration_to_msg(goal_time_tolerance),
        )
        accepted = self._wait(self._client.send_goal_async(goal), check, None, server_timeout)
        if not accepted.accepted:
            msg = 'the controller rejected the trajectory'
            raise ControllerUnavailableError(msg)
        response = self._wait(accepted.get_result_async(), check, accepted, None)
        result: FollowJointTrajectory.Result = response.result
        return result

    @staticmethod
    def _wait(future: Any, check: Callable[[], None], handle: Any, timeout: float | None) -> Any:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not future.done():
            try:
                check()
            except Exception:
                if handle is not None:
                    handle.cancel_goal_async()
                raise
            if deadline is not None and time.monotonic() > deadline:
                msg = f'the controller did not answer within {timeout} s'
                raise ControllerUnavailableError(msg)
            time.sleep(POLL)
        return future.result()
