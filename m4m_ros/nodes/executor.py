"""executor: the ``~/execute_plan`` action (``ExecutePlan``), running a plan Ψ on the right arm.

``/execute_plan`` is a deprecated alias of ``~/execute_plan``, served for one release.

Each plan step's trajectory is published on ``/<controller_name>/joint_trajectory`` (the
fire-and-forget topic interface of a ros2_control ``joint_trajectory_controller``, e.g.
``sim_pr2``; docs/ros.md, "Conventions"), and ``/joint_states`` tells when it has been
tracked: as the PR2's controller, a trajectory succeeds once every arm joint is within
``goal_tolerance`` of its final point at or after the trajectory's duration, and fails
(CONTROLLER_TIMEOUT) if that has not happened ``goal_time_tolerance`` later. Gripper commands go
to ``/<gripper_controller_name>/joint_trajectory``. A retrieve step runs as the validator runs it
(docs/reference.md §2.3): fingers closed, the trajectory up to the waypoint ``grasp_point_index -
1``, gripper open, on to waypoint ``grasp_point_index``, gripper closed (the grasp), then the
rest. With ``trajectory_interface: action`` the arm trajectories go as FollowJointTrajectory goals
instead, and the controller's result decides (`_track_action`). After each step the executor
waits ``settle_duration``. All waits use the node clock, so with ``use_sim_time:=true`` they
follow ``sim_pr2``'s ``/clock``.

An idle executor follows nothing: ``/joint_states`` is subscribed and, with ``use_sim_time``,
``/clock`` followed only while a goal runs (each goal first waits for a fresh clock and the arm's
joint states; ``use_sim_time`` is read at start). Following ``/clock`` at its 100 Hz all the time
cost an idle executor a third of a core.

One goal at a time: a goal arriving while another runs is rejected (ExecutePlan has no BUSY
code). Cancelling publishes an empty trajectory (the controller holds the arm where it is) and
ends the goal CANCELED. Violations published by the simulator during the goal are collected
(``step_index`` set to the plan step) and make the result CONSTRAINT_VIOLATED; ``retrieved``
comes from the simulator's status.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from m4m_msgs.action import ExecutePlan
from m4m_msgs.msg import Violation as ViolationMsg
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse  # type: ignore[attr-defined]  # rclpy.action re-exports these implicitly (no __all__)
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint

from m4m_core.options import bound, check_options
from m4m_core.plan.model import JointTrajectory, Plan, StepKind
from m4m_core.robot.pr2 import ARM_JOINTS, GRIPPER_JOINTS
from m4m_core.sim.live import MAX_FINGER_POSITION, wrapped_joint_gap
from m4m_ros.conversions import duration_to_msg, trajectory_to_msg
from m4m_ros.nodes import run_node
from m4m_ros.params import declare_options
from m4m_ros.plan_actions import (
    Action,
    ArmMove,
    ExecutionError,
    GripperMove,
    Wait,
    duration_of,
    validate_plan,
)
from m4m_ros.qos import LATCHED, RELIABLE_STREAM
from m4m_ros.trajectory_action_client import ControllerUnavailableError, TrajectoryActionClient

DEPRECATED_ACTION = '/execute_plan'
"""The ExecutePlan action's former global name, still served for one release (docs/ros.md)."""
POLL = 0.005
"""Wall-clock polling period of the execution loop, seconds."""
FEEDBACK_PERIOD = 0.1
"""Wall-clock period of feedback while a trajectory runs, seconds."""
READ_ONLY = {'read_only': True}
FINGER_RANGE = {**bound(unit='rad', min=0.0, max=MAX_FINGER_POSITION), **READ_ONLY}


@dataclass(frozen=True, slots=True)
class ExecutorOptions:
    """The executor's parameters, all read at start.

    Attributes:
        controller_name: the arm controller receiving the trajectories
            (``/<name>/joint_trajectory``).
        gripper_controller_name: the gripper controller receiving the finger commands.
        joint_states_topic: the ``sensor_msgs/JointState`` topic tracked.
        goal_tolerance: largest final error of any arm joint for a tracked trajectory, rad
            (>= 0; the PR2 controller's 0.02).
        goal_time_tolerance: time allowed past a trajectory's end to come within
            `goal_tolerance`, seconds (>= 0; the PR2 controller's 0.6).
        joint_states_timeout: wall-clock seconds without joint states before the goal fails
            with CONTROLLER_TIMEOUT (> 0).
        settle_duration: wait after each plan step, seconds (>= 0; the validator's 2).
        push_gripper_position: finger angle during pushes, rad, in [0, 0.548].
        gripper_open_position: finger angle of the opened gripper, rad, in [0, 0.548].
        gripper_motion_duration: duration of the grasp's opening and closing, seconds (>= 0).
        gripper_speed: finger speed of the other gripper moves, rad/s (> 0).
        collect_violations: collect the simulator's violations and status during a goal.
        violations_topic: the ``m4m_msgs/Violation`` topic collected.
        status_topic: the simulator's status topic (``std_msgs/String``, JSON).
        trajectory_interface: how arm trajectories reach the controller: 'topic'
            (``/<controller_name>/joint_trajectory``, tracked on the joint states) or 'action'
            (``/<controller_name>/follow_joint_trajectory``, judged by the controller with
            `goal_tolerance` and `goal_time_tolerance`).
    """

    controller_name: str = field(default='r_arm_controller', metadata=READ_ONLY)
    gripper_controller_name: str = field(default='r_gripper_controller', metadata=READ_ONLY)
    joint_states_topic: str = field(default='/joint_states', metadata=READ_ONLY)
    goal_tolerance: float = field(
        default=0.02, metadata={**bound(unit='rad', min=0.0), **READ_ONLY}
    )
    goal_time_tolerance: float = field(
        default=0.6, metadata={**bound(unit='s', min=0.0), **READ_ONLY}
    )
    joint_states_timeout: float = field(
        default=2.0, metadata={**bound(unit='s', min=0.0, min_exclusive=True), **READ_ONLY}
    )
    settle_duration: float = field(default=2.0, metadata={**bound(unit='s', min=0.0), **READ_ONLY})
    push_gripper_position: float = field(default=0.2, metadata=FINGER_RANGE)
    gripper_open_position: float = field(default=0.5, metadata=FINGER_RANGE)
    gripper_motion_duration: float = field(
        default=1.0, metadata={**bound(unit='s', min=0.0), **READ_ONLY}
    )
    gripper_speed: float = field(
        default=0.5, metadata={**bound(unit='rad/s', min=0.0, min_exclusive=True), **READ_ONLY}
    )
    collect_violations: bool = field(default=True, metadata=READ_ONLY)
    violations_topic: str = field(default='/sim_pr2/violations', metadata=READ_ONLY)
    status_topic: str = field(default='/sim_pr2/status', metadata=READ_ONLY)
    trajectory_interface: Literal['topic', 'action'] = field(default='topic', metadata=READ_ONLY)

    def __post_init__(self) -> None:
        check_options(self)


class ExecutorNode(Node):
    """The ExecutePlan action server (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('executor')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        options = declare_options(self, ExecutorOptions)
        self._options = options

        group = ReentrantCallbackGroup()
        self._group = group
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._following(False)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._joint_states: Subscription | None = None
        self._lock = threading.Lock()
        self._busy = False
        self._positions: dict[str, float] = {}
        self._state_wall = -math.inf
        self._state_time = -math.inf
        self._violations: list[ViolationMsg] | None = None
        self._step_index = 0
        self._status: dict[str, object] = {}
        self._status_wall = -math.inf

        self._arm_pub = self.create_publisher(
            JointTrajectoryMsg, f'/{options.controller_name}/joint_trajectory', 10
        )
        self._gripper_pub = self.create_publisher(
            JointTrajectoryMsg, f'/{options.gripper_controller_name}/joint_trajectory', 10
        )
        # FollowJointTrajectory (trajectory_interface 'action'), see _track_action.
        self._follow = (
            TrajectoryActionClient(self, options.controller_name, group)
            if options.trajectory_interface == 'action'
            else None
        )
        if options.collect_violations:
            self.create_subscription(
                ViolationMsg,
                options.violations_topic,
                self._on_violation,
                RELIABLE_STREAM,
                callback_group=group,
            )
            self.create_subscription(
                String,
                options.status_topic,
                self._on_status,
                LATCHED,
                callback_group=group,
            )
        self._servers = [
            ActionServer(  # type: ignore[no-untyped-call]  # rclpy's ActionServer.__init__ has no annotations
                self,
                ExecutePlan,
                name,
                execute_callback=self._execute,
                goal_callback=self._on_goal,
                cancel_callback=lambda _goal: CancelResponse.ACCEPT,
                callback_group=group,
            )
            for name in ('~/execute_plan', DEPRECATED_ACTION)
        ]

    # -- subscriptions --------------------------------------------------------------------------

    def _following(self, active: bool) -> None:
        """Follow ``/clock`` (with ``use_sim_time``) and ``/joint_states`` or stop following."""
        # rclpy's Node keeps its TimeSource private; switching it is the way to drop /clock
        source = self._time_source
        source.ros_time_is_active = active and self._sim_time
        if not active:
            subscription: Subscription | None = getattr(self, '_joint_states', None)
            if subscription is not None:
                self.destroy_subscription(subscription)
                self._joint_states = None
            return
        with self._lock:
            self._positions = {}
            self._state_wall = -math.inf
            self._state_time = -math.inf
        self._joint_states = self.create_subscription(
            JointState,
            self._options.joint_states_topic,
            self._on_joint_state,
            10,
            callback_group=self._group,
        )

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'use_sim_time':
                reason = 'use_sim_time is read at start by the executor'
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _on_joint_state(self, msg: JointState) -> None:
        positions = dict(zip(msg.name, msg.position, strict=False))
        now = self._clock_seconds()
        with self._lock:
            self._positions.update(positions)
            self._state_wall = time.monotonic()
            self._state_time = now

    def _on_violation(self, msg: ViolationMsg) -> None:
        with self._lock:
            if self._violations is not None:
                msg.step_index = self._step_index
                self._violations.append(msg)

    def _on_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
        except json.JSONDecodeError:
            self._log.warning(f'status is not JSON: {msg.data[:80]!r}')
            return
        if isinstance(status, dict):
            with self._lock:
                self._status = status
                self._status_wall = time.monotonic()

    def _on_goal(self, _goal: ExecutePlan.Goal) -> GoalResponse:
        with self._lock:
            if self._busy:
                self._log.warning('goal rejected: another plan is being executed')
                return GoalResponse.REJECT
            self._busy = True
        return GoalResponse.ACCEPT

    # -- execution ------------------------------------------------------------------------------

    def _clock_seconds(self) -> float:
        return float(self.get_clock().now().nanoseconds) / 1e9

    async def _execute(self, goal_handle: ServerGoalHandle) -> ExecutePlan.Result:
        result = ExecutePlan.Result()
        try:
            plan = validate_plan(goal_handle.request.plan)
            with self._lock:
                self._violations = [] if self._options.collect_violations else None
            self._following(True)
            self._run(goal_handle, plan)
            result.error_code = result.SUCCESS
        except ExecutionError as err:
            result.error_code = err.code
            result.error_message = err.message
        except Exception as err:  # the goal ends with INTERNAL_ERROR, not a crash
            self._log.error(f'execution failed: {err!r}')
            result.error_code = result.INTERNAL_ERROR
            result.error_message = f'internal error: {err!r}'
        finally:
            self._following(False)
        with self._lock:
            violations, self._violations = self._violations or [], None
        result.violations = violations
        if violations and result.error_code == result.SUCCESS:
            first = violations[0]
            result.error_code = result.CONSTRAINT_VIOLATED
            result.error_message = (
                f'{len(violations)} constraint violation(s); first in step {first.step_index}: '
                f'kind {first.kind} object {first.object_id}: {first.detail}'
            )
        if result.error_code != result.CANCELED:
            result.retrieved = self._retrieved()
        if result.error_code == result.CANCELED:
            goal_handle.canceled()  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
        elif result.error_code in (result.SUCCESS, result.CONSTRAINT_VIOLATED):
            goal_handle.succeed()  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
        else:
            goal_handle.abort()  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
        if result.error_code != result.SUCCESS:
            self._log.warning(f'ExecutePlan: {result.error_message}')
        with self._lock:
            self._busy = False
        return result

    def _actions(self, plan: Plan) -> list[tuple[int, Action]]:
        options = self._options
        actions: list[tuple[int, Action]] = []
        for index, step in enumerate(plan.steps):
            trajectory = step.trajectory
            last = len(trajectory.points) - 1
            name = f'step {index} ({step.kind.value})'
            if step.kind is StepKind.PUSH:
                fingers = GripperMove(options.push_gripper_position, -1.0, f'{name} fingers')
                actions.append((index, fingers))
                actions.append((index, ArmMove(trajectory, f'{name} trajectory')))
            else:
                assert step.grasp_index is not None  # PlanStep guarantees it for retrievals
                grasp = step.grasp_index
                duration = options.gripper_motion_duration
                pieces: list[Action | None] = [
                    GripperMove(0.0, -1.0, f'{name} fingers closed'),
                    self._arm(trajectory.span(0, grasp), f'{name} approach'),
                    GripperMove(
                        options.gripper_open_position, duration, f'{name} gripper opening'
                    ),
                    self._arm(trajectory.span(grasp, grasp + 1), f'{name} to the grasp'),
                    GripperMove(0.0, duration, f'{name} grasp'),
                    self._arm(trajectory.span(grasp + 1, last), f'{name} extraction'),
                ]
                actions.extend((index, piece) for piece in pieces if piece is not None)
            actions.append((index, Wait(options.settle_duration, f'{name} settle')))
        return actions

    @staticmethod
    def _arm(trajectory: JointTrajectory | None, what: str) -> ArmMove | None:
        return None if trajectory is None else ArmMove(trajectory, what)

    def _run(self, goal_handle: ServerGoalHandle, plan: Plan) -> None:
        self._wait_for_joint_states()
        actions = self._actions(plan)
        total = sum(max(duration_of(a), 0.0) for _, a in actions) or 1.0
        done = 0.0
        steps_total = len(plan.steps)
        for index, action in actions:
            with self._lock:
                self._step_index = index
            self._feedback(goal_handle, index, steps_total, done / total)
            now = self._clock_seconds()
            self._log.debug(f'{action.what}: {duration_of(action):.3f} s from t = {now:.3f} s')
            if isinstance(action, ArmMove):
                self._track(goal_handle, action, index, steps_total, done, total)
            elif isinstance(action, GripperMove):
                self._grip(goal_handle, action)
            else:
                self._wait(goal_handle, action.duration)
            done += max(duration_of(action), 0.0)
        self._feedback(goal_handle, steps_total - 1, steps_total, 1.0)

    def _feedback(
        self, goal_handle: ServerGoalHandle, index: int, total: int, progress: float
    ) -> None:
        feedback = ExecutePlan.Feedback(
            step_index=index, steps_total=total, progress=min(max(progress, 0.0), 1.0)
        )
        goal_handle.publish_feedback(feedback)  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations

    def _wait_for_joint_states(self) -> None:
        """Wait for the arm's joint states and, with ``use_sim_time``, a fresh ``/clock``."""
        stale = self._clock_seconds()  # the last clock followed, until /clock speaks again
        timeout = self._options.joint_states_timeout
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                have = all(n in self._positions for n in ARM_JOINTS)
            now = self._clock_seconds()
            if have and now > 0.0 and (now != stale or not self._sim_time):
                return
            time.sleep(POLL)
        with self._lock:
            have = all(n in self._positions for n in ARM_JOINTS)
        missing = '/clock' if have else '/joint_states with the arm joints'
        raise ExecutionError(
            ExecutePlan.Result.CONTROLLER_TIMEOUT, f'no {missing} within {timeout} s'
        )

    def _check(self, goal_handle: ServerGoalHandle) -> None:
        """Raise on cancel or when the joint states stopped coming."""
        if goal_handle.is_cancel_requested:
            self._arm_pub.publish(JointTrajectoryMsg(joint_names=list(ARM_JOINTS)))
            raise ExecutionError(ExecutePlan.Result.CANCELED, 'canceled; the arm holds')
        with self._lock:
            silent = time.monotonic() - self._state_wall
        if silent > self._options.joint_states_timeout:
            self._arm_pub.publish(JointTrajectoryMsg(joint_names=list(ARM_JOINTS)))
            raise ExecutionError(
                ExecutePlan.Result.CONTROLLER_TIMEOUT,
                f'no /joint_states for {silent:.1f} s',
            )

    def _wait(self, goal_handle: ServerGoalHandle, duration: float) -> None:
        end = self._clock_seconds() + duration
        while self._clock_seconds() < end:
            self._check(goal_handle)
            time.sleep(POLL)

    def _grip(self, goal_handle: ServerGoalHandle, action: GripperMove) -> None:
        duration = action.duration
        if duration < 0.0:  # a preparatory move: at gripper_speed, skipped if already there
            with self._lock:
                current = self._positions.get(GRIPPER_JOINTS[0])
            if current is not None and abs(current - action.position) < 0.01:
                return
            gap = 0.6 if current is None else abs(current - action.position)
            duration = gap / self._options.gripper_speed
        point = JointTrajectoryPoint(
            positions=[action.position] * len(GRIPPER_JOINTS),
            time_from_start=duration_to_msg(duration),
        )
        self._gripper_pub.publish(
            JointTrajectoryMsg(joint_names=list(GRIPPER_JOINTS), points=[point])
        )
        self._wait(goal_handle, duration + 0.05)

    def _track(
        self,
        goal_handle: ServerGoalHandle,
        action: ArmMove,
        index: int,
        steps_total: int,
        done: float,
        total: float,
    ) -> None:
        if self._follow is not None:
            self._track_action(goal_handle, action, self._follow)
            return
        options = self._options
        trajectory = action.trajectory
        final = trajectory.arm_positions(len(trajectory.points) - 1)
        start = self._clock_seconds()
        self._arm_pub.publish(trajectory_to_msg(trajectory))
        end = start + trajectory.duration
        next_feedback = time.monotonic() + FEEDBACK_PERIOD
        while True:
            self._check(goal_handle)
            with self._lock:
                state_time = self._state_time
                current = [self._positions[n] for n in ARM_JOINTS]
            if state_time >= end:
                error = self._error(final, current)
                worst = int(np.argmax(error))
                tolerance, late = options.goal_tolerance, options.goal_time_tolerance
                if error[worst] <= tolerance:
                    return
                if state_time > end + late:
                    raise ExecutionError(
                        ExecutePlan.Result.CONTROLLER_TIMEOUT,
                        f'{action.what}: joint {ARM_JOINTS[worst]} is {error[worst]:.4f} rad '
                        f'from the final point {late} s after the end '
                        f'(goal tolerance {tolerance} rad)',
                    )
            if time.monotonic() >= next_feedback:
                elapsed = min(max(self._clock_seconds() - start, 0.0), trajectory.duration)
                self._feedback(goal_handle, index, steps_total, (done + elapsed) / total)
                next_feedback = time.monotonic() + FEEDBACK_PERIOD
            time.sleep(POLL)

    # -- FollowJointTrajectory (trajectory_interface 'action') ---------------------------------

    def _track_action(
        self, goal_handle: ServerGoalHandle, action: ArmMove, client: TrajectoryActionClient
    ) -> None:
        """Run one trajectory through the controller's action; raise on its failure codes."""
        options = self._options
        codes = ExecutePlan.Result
        try:
            outcome = client.run(
                action.trajectory,
                options.goal_tolerance,
                options.goal_time_tolerance,
                options.joint_states_timeout,
                lambda: self._check(goal_handle),
            )
        except ControllerUnavailableError as err:
            raise ExecutionError(codes.CONTROLLER_TIMEOUT, f'{action.what}: {err}') from err
        follow = type(outcome)
        mapped = {
            follow.INVALID_GOAL: codes.INVALID_PLAN,
            follow.INVALID_JOINTS: codes.INVALID_JOINTS,
            follow.PATH_TOLERANCE_VIOLATED: codes.PATH_TOLERANCE_VIOLATED,
            follow.GOAL_TOLERANCE_VIOLATED: codes.CONTROLLER_TIMEOUT,
        }
        if outcome.error_code != follow.SUCCESSFUL:
            code = mapped.get(outcome.error_code, codes.INTERNAL_ERROR)
            text = f'{action.what}: controller error {outcome.error_code}: {outcome.error_string}'
            raise ExecutionError(code, text)

    @staticmethod
    def _error(target: Sequence[float], current: Sequence[float]) -> np.ndarray:
        error: np.ndarray = np.abs(wrapped_joint_gap(target, current))
        return error

    def _retrieved(self) -> bool:
        """The simulator's ``retrieved`` flag, from a status received after now (1 s wait)."""
        if not self._options.collect_violations:
            return False
        asked = time.monotonic()
        while time.monotonic() < asked + 1.0:
            with self._lock:
                fresh = self._status_wall > asked
                status = self._status
            if fresh:
                return bool(status.get('retrieved', False))
            time.sleep(POLL)
        return bool(status.get('retrieved', False))


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT; returns the process exit code."""
    return run_node(ExecutorNode, 'executor', args, threads=4)


if __name__ == '__main__':
    sys.exit(main())
