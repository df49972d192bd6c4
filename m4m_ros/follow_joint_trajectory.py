"""The ``control_msgs/FollowJointTrajectory`` action of a simulated arm controller.

ros2_control's ``joint_trajectory_controller`` offers two interfaces: the topic
``/<controller>/joint_trajectory`` and the action ``/<controller>/follow_joint_trajectory``
(docs/ros.md, "Conventions"). `FollowJointTrajectoryServer` adds the action to a node that
already follows trajectories (``sim_pr2``): it hands each accepted trajectory to the node's
``follow`` callable and judges the tracking from ``/joint_states``, on the time of the joint
states' stamps (the simulated time when ``sim_pr2`` publishes ``/clock``).

A goal is checked first: joint names other than the arm joints (each once) or tolerances for
unknown joints give ``INVALID_JOINTS``; no points, mismatched lengths, non-finite positions, times
that do not increase, a multi-DOF trajectory, component tolerances or negative tolerances other
than -1 give ``INVALID_GOAL``. While the trajectory runs, a joint whose position leaves its path
tolerance around the linearly interpolated setpoint stops the arm (``PATH_TOLERANCE_VIOLATED``);
from the trajectory's end on, the goal succeeds (``SUCCESSFUL``) once every joint is within its
goal tolerance of the final point, and fails (``GOAL_TOLERANCE_VIOLATED``) if that has not
happened ``goal_time_tolerance`` later. Tolerance 0 means the server's default (path: none;
goal: `DEFAULT_GOAL_TOLERANCE`; goal time: `DEFAULT_GOAL_TIME_TOLERANCE`), -1 means no limit;
only position tolerances are checked. One goal at a time: a goal arriving while another runs
is rejected. Cancelling stops the arm where it is.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from rclpy.action import ActionServer, CancelResponse, GoalResponse  # type: ignore[attr-defined]  # rclpy.action re-exports these implicitly (no __all__)
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectoryPoint

from m4m_core.plan.model import JointTrajectory
from m4m_core.robot.pr2 import ARM_JOINTS
from m4m_core.sim.live import wrapped_joint_gap
from m4m_ros.conversions import MessageError, duration_from_msg, trajectory_from_msg

DEFAULT_GOAL_TOLERANCE = 0.02
"""Goal position tolerance of a joint whose goal gives none, rad (the PR2 controller's)."""
DEFAULT_GOAL_TIME_TOLERANCE = 0.6
"""Time past the end allowed to reach the goal tolerance when the goal gives none, s."""
POLL = 0.005
"""Wall-clock period of the tracking loop, seconds."""
FEEDBACK_PERIOD = 0.1
"""Wall-clock period of the feedback, seconds."""
STATE_TIMEOUT = 2.0
"""Wall-clock seconds without joint states before a goal fails."""

Result = FollowJointTrajectory.Result


class GoalError(Exception):
    """A goal that cannot be run: a FollowJointTrajectory result code and the reason."""

    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason


@dataclass(frozen=True, slots=True)
class TrajectoryGoal:
    """A checked goal: the trajectory and per-joint position tolerances in `ARM_JOINTS` order.

    Attributes:
        trajectory: the trajectory.
        path_tolerance: largest deviation from the setpoint while running, rad (inf: none).
        goal_tolerance: largest final error, rad (inf: none).
        goal_time_tolerance: time past the end to reach the goal tolerance, s.
    """

    trajectory: JointTrajectory
    path_tolerance: tuple[float, ...]
    goal_tolerance: tuple[float, ...]
    goal_time_tolerance: float

    def setpoint(self, elapsed: float) -> np.ndarray:
        """The linearly interpolated positions at `elapsed` s, in `ARM_JOINTS` order, rad."""
        points = self.trajectory.points
        times = [p.time_from_start for p in points]
        rows = np.array([self.trajectory.arm_positions(i) for i in range(len(points))])
        return np.array([np.interp(elapsed, times, rows[:, j]) for j in range(rows.shape[1])])


def _tolerances(
    entries: Sequence[JointTolerance], default: float, field: str
) -> tuple[float, ...]:
    values = dict.fromkeys(ARM_JOINTS, default)
    for index, entry in enumerate(entries):
        where = f'{field}[{index}]'
        if entry.name not in values:
            reason = f'{where}.name: {entry.name!r} is not an arm joint {list(ARM_JOINTS)}'
            raise GoalError(Result.INVALID_JOINTS, reason)
        value = float(entry.position)
        if not math.isfinite(value) or (value < 0.0 and value != -1.0):
            reason = f'{where}.position: must be >= 0 rad, or -1 for no limit, got {value}'
            raise GoalError(Result.INVALID_GOAL, reason)
        if value != 0.0:
            values[entry.name] = math.inf if value == -1.0 else value
    return tuple(values[name] for name in ARM_JOINTS)


def check_goal(goal: FollowJointTrajectory.Goal) -> TrajectoryGoal:
    """The checked goal (see the module docstring); `GoalError` names the field and reason."""
    names = list(goal.trajectory.joint_names)
    if sorted(names) != sorted(ARM_JOINTS):
        reason = (
            f'trajectory.joint_names: must be the arm joints {list(ARM_JOINTS)} '
            f'(any order, each once), got {names}'
        )
        raise GoalError(Result.INVALID_JOINTS, reason)
    if goal.multi_dof_trajectory.joint_names or goal.multi_dof_trajectory.points:
        raise GoalError(Result.INVALID_GOAL, 'multi_dof_trajectory: not supported by this arm')
    if goal.component_path_tolerance or goal.component_goal_tolerance:
        reason = (
            'component_path_tolerance, component_goal_tolerance: not supported '
            '(the arm has no multi-DOF joints)'
        )
        raise GoalError(Result.INVALID_GOAL, reason)
    try:
        trajectory = trajectory_from_msg(goal.trajectory)
    except MessageError as err:
        raise GoalError(Result.INVALID_GOAL, str(err)) from err
    goal_time = duration_from_msg(goal.goal_time_tolerance)
    if not (math.isfinite(goal_time) and goal_time >= 0.0):
        reason = f'goal_time_tolerance: must be >= 0 s, got {goal_time}'
        raise GoalError(Result.INVALID_GOAL, reason)
    return TrajectoryGoal(
        trajectory,
        _tolerances(goal.path_tolerance, math.inf, 'path_tolerance'),
        _tolerances(goal.goal_tolerance, DEFAULT_GOAL_TOLERANCE, 'goal_tolerance'),
        goal_time or DEFAULT_GOAL_TIME_TOLERANCE,
    )


class FollowJointTrajectoryServer:
    """The action ``/<controller_name>/follow_joint_trajectory`` on `node`.

    Args:
        node: the node serving the action.
        controller_name: the controller impersonated.
        follow: starts a trajectory now (None: hold the arm where it is).
        callback_group: a reentrant group (the goal runs while joint states arrive).
        joint_states_topic: the joint states judged.
    """

    def __init__(
        self,
        node: Node,
        controller_name: str,
        follow: Callable[[JointTrajectory | None], None],
        callback_group: CallbackGroup,
        joint_states_topic: str = '/joint_states',
    ) -> None:
        self._log = node.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        self._follow = follow
        self._lock = threading.Lock()
        self._busy = False
        self._positions: dict[str, float] = {}
        self._stamp = -math.inf
        self._stamp_msg = Time()
        self._state_wall = -math.inf
        node.create_subscription(
            JointState, joint_states_topic, self._on_state, 10, callback_group=callback_group
        )
        self._server = ActionServer(  # type: ignore[no-untyped-call]  # rclpy's ActionServer.__init__ has no annotations
            node,
            FollowJointTrajectory,
            f'/{controller_name}/follow_joint_trajectory',
            execute_callback=self._execute,
            goal_callback=self._on_goal,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            callback_group=callback_group,
        )

    def _on_state(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self._lock:
            self._positions.update(zip(msg.name, (float(v) for v in msg.position), strict=False))
            self._stamp = stamp
            self._stamp_msg = msg.header.stamp
            self._state_wall = time.monotonic()

    def _state(self) -> tuple[float, np.ndarray | None, float]:
        with self._lock:
            if not all(n in self._positions for n in ARM_JOINTS):
                return self._stamp, None, self._state_wall
            positions = np.array([self._positions[n] for n in ARM_JOINTS])
            return self._stamp, positions, self._state_wall

    def _on_goal(self, _goal: FollowJointTrajectory.Goal) -> GoalResponse:
        with self._lock:
            if self._busy:
                self._log.warning('FollowJointTrajectory goal rejected: another goal runs')
                return GoalResponse.REJECT
            self._busy = True
        return GoalResponse.ACCEPT

    def _execute(self, goal_handle: ServerGoalHandle) -> FollowJointTrajectory.Result:
        result = Result()
        try:
            goal = check_goal(goal_handle.request)
            self._run(goal_handle, goal)
            result.error_code = Result.SUCCESSFUL
        except GoalError as err:
            result.error_code = err.code
            result.error_string = err.reason
        finally:
            with self._lock:
                self._busy = False
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
        elif result.error_code == Result.SUCCESSFUL:
            goal_handle.succeed()  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
        else:
            self._log.warning(f'FollowJointTrajectory: {result.error_string}')
            goal_handle.abort()  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
        return result

    def _run(self, goal_handle: ServerGoalHandle, goal: TrajectoryGoal) -> None:
        start, positions, _ = self._state()
        if positions is None:
            raise GoalError(Result.INVALID_GOAL, 'no joint states of the arm yet')
        self._follow(goal.trajectory)
        duration = goal.trajectory.duration
        final = goal.setpoint(duration)
        next_feedback = time.monotonic()
        while True:
            if goal_handle.is_cancel_requested:
                self._follow(None)
                raise GoalError(Result.SUCCESSFUL, 'canceled; the arm holds')
            stamp, actual, wall = self._state()
            assert actual is not None  # once complete, the positions stay complete
            if time.monotonic() - wall > STATE_TIMEOUT:
                self._follow(None)
                reason = f'no joint states for {STATE_TIMEOUT} s; the arm holds'
                raise GoalError(Result.GOAL_TOLERANCE_VIOLATED, reason)
            elapsed = stamp - start
            desired = goal.setpoint(elapsed)
            if time.monotonic() >= next_feedback:
                self._feedback(goal_handle, desired, actual)
                next_feedback = time.monotonic() + FEEDBACK_PERIOD
            if elapsed < duration:
                self._check_path(goal, desired, actual, elapsed)
            else:
                error = np.abs(wrapped_joint_gap(final.tolist(), actual.tolist()))
                worst = int(np.argmax(error - np.array(goal.goal_tolerance)))
                if error[worst] <= goal.goal_tolerance[worst]:
                    return
                if elapsed > duration + goal.goal_time_tolerance:
                    reason = (
                        f'joint {ARM_JOINTS[worst]} is {error[worst]:.4f} rad from the final '
                        f'point {goal.goal_time_tolerance} s after the end (goal tolerance '
                        f'{goal.goal_tolerance[worst]} rad)'
                    )
                    raise GoalError(Result.GOAL_TOLERANCE_VIOLATED, reason)
            time.sleep(POLL)

    def _check_path(
        self, goal: TrajectoryGoal, desired: np.ndarray, actual: np.ndarray, elapsed: float
    ) -> None:
        error = np.abs(wrapped_joint_gap(desired.tolist(), actual.tolist()))
        excess = error - np.array(goal.path_tolerance)
        worst = int(np.argmax(excess))
        if excess[worst] > 0.0:
            self._follow(None)
            reason = (
                f'joint {ARM_JOINTS[worst]} is {error[worst]:.4f} rad from its setpoint at '
                f't = {elapsed:.3f} s (path tolerance {goal.path_tolerance[worst]} rad); '
                'the arm holds'
            )
            raise GoalError(Result.PATH_TOLERANCE_VIOLATED, reason)

    def _feedback(
        self, goal_handle: ServerGoalHandle, desired: np.ndarray, actual: np.ndarray
    ) -> None:
        with self._lock:
            stamp = self._stamp_msg
        feedback = FollowJointTrajectory.Feedback(
            header=Header(stamp=stamp),
            joint_names=list(ARM_JOINTS),
            desired=JointTrajectoryPoint(positions=desired.tolist()),
            actual=JointTrajectoryPoint(positions=actual.tolist()),
            error=JointTrajectoryPoint(positions=(desired - actual).tolist()),
        )
        goal_handle.publish_feedback(feedback)  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
