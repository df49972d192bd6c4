"""sim_pr2's FollowJointTrajectory action and the executor using it, as processes over real DDS.

The goals go from this process to ``/r_arm_controller/follow_joint_trajectory`` of a ``sim_pr2``
process; the executor process runs with ``trajectory_interface:=action``, so a plan reaches the
simulated arm through the action and never through the topic.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')
pytest.importorskip('control_msgs')

from builtin_interfaces.msg import Duration  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from control_msgs.msg import JointComponentTolerance, JointTolerance  # noqa: E402
from m4m_msgs.action import ExecutePlan  # noqa: E402
from node_processes import SpinningNode, start_node, stop_node, wait_for  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg  # noqa: E402

from m4m_core.plan.model import Plan, PlanStep, StepKind  # noqa: E402
from m4m_core.robot.pr2 import ARM_JOINTS, HOME_ARM_POSITIONS  # noqa: E402
from m4m_core.sim.scripted import timed_trajectory  # noqa: E402
from m4m_ros.action_client import LockedActionClient  # noqa: E402
from m4m_ros.conversions import plan_to_msg, trajectory_to_msg  # noqa: E402

DOMAIN_ID = 38  # distinct per ROS test module (see test/ros/README.md)
TIMEOUT = 30.0
RTF = 5.0
SCENE = '000010'
"""A level-0 reference scene (immovables only)."""
Result = FollowJointTrajectory.Result
HOME = np.array(HOME_ARM_POSITIONS)
AWAY = HOME + np.array([0.3, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])


@dataclass
class Run:
    """One goal as seen by the client."""

    accepted: bool = False
    feedback: list[Any] = field(default_factory=list)
    result: Any = None
    status: int = 0
    done: threading.Event = field(default_factory=threading.Event)


class Client(SpinningNode):
    """The test's action clients, joint-state and arm-topic monitor."""

    def __init__(self) -> None:
        super().__init__('follow_joint_trajectory_test', DOMAIN_ID)
        self.follow = LockedActionClient(
            self.node, FollowJointTrajectory, '/r_arm_controller/follow_joint_trajectory'
        )
        self.execute = LockedActionClient(self.node, ExecutePlan, '/executor/execute_plan')
        self.reset_client = self.node.create_client(Trigger, '/sim_pr2/reset')
        self.lock = threading.Lock()
        self.state: JointState | None = None
        self.topic_trajectories = 0
        self.node.create_subscription(JointState, '/joint_states', self._on_state, 10)
        self.node.create_subscription(
            JointTrajectoryMsg, '/r_arm_controller/joint_trajectory', self._on_topic, 10
        )
        self.start()

    def _on_state(self, msg: JointState) -> None:
        with self.lock:
            self.state = msg

    def _on_topic(self, _msg: JointTrajectoryMsg) -> None:
        with self.lock:
            self.topic_trajectories += 1

    def arm_positions(self) -> np.ndarray:
        with self.lock:
            assert self.state is not None
            by_name = dict(zip(self.state.name, self.state.position, strict=True))
        return np.array([by_name[n] for n in ARM_JOINTS])

    def reset(self) -> None:
        assert self.reset_client.wait_for_service(timeout_sec=TIMEOUT)
        future = self.reset_client.call_async(Trigger.Request())
        assert wait_for(future.done)
        response = future.result()  # type: ignore[no-untyped-call]  # rclpy's Future.result has no annotations
        assert response is not None and response.success

    def send(self, client: LockedActionClient, goal: object, timeout: float = TIMEOUT) -> Run:
        run = Run()
        future = client.send_goal_async(goal, feedback_callback=run.feedback.append)
        assert wait_for(future.done)
        handle = future.result()
        assert handle is not None
        run.accepted = bool(handle.accepted)
        assert run.accepted
        result_future = handle.get_result_async()
        assert wait_for(result_future.done, timeout)
        response = result_future.result()
        run.result, run.status = response.result, response.status
        return run


@pytest.fixture(scope='module')
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Client]:
    tmp = tmp_path_factory.mktemp('follow_joint_trajectory')
    sim = start_node(
        'sim_pr2', tmp, DOMAIN_ID, '-p', f"scene:='{SCENE}'", '-p', f'real_time_factor:={RTF}'
    )
    executor = start_node(
        'executor',
        tmp,
        DOMAIN_ID,
        '-p',
        'use_sim_time:=true',
        '-p',
        'settle_duration:=0.5',
        '-p',
        'trajectory_interface:=action',
    )
    client = Client()
    try:
        assert client.follow.wait_for_server(timeout_sec=TIMEOUT)  # type: ignore[no-untyped-call]  # rclpy's ActionClient.wait_for_server has no annotations
        assert client.execute.wait_for_server(timeout_sec=TIMEOUT)  # type: ignore[no-untyped-call]  # rclpy's ActionClient.wait_for_server has no annotations
        assert wait_for(lambda: client.state is not None), 'no /joint_states'
        yield client
    finally:
        client.close()
        codes = (stop_node(executor), stop_node(sim))
        assert codes == (0, 0), [p.read_text() for p in tmp.glob('*.log')]


def _goal(configurations: list[np.ndarray], durations: list[float]) -> FollowJointTrajectory.Goal:
    trajectory = timed_trajectory([tuple(c) for c in configurations], durations)
    return FollowJointTrajectory.Goal(trajectory=trajectory_to_msg(trajectory))


def _tolerances(value: float) -> list[JointTolerance]:
    return [JointTolerance(name=name, position=value) for name in ARM_JOINTS]


def test_a_trajectory_within_tolerance_succeeds(client: Client) -> None:
    client.reset()
    goal = _goal([HOME, AWAY], [2.0])
    goal.goal_tolerance = _tolerances(0.02)
    run = client.send(client.follow, goal)
    assert run.result.error_code == Result.SUCCESSFUL, run.result.error_string
    assert np.abs(client.arm_positions() - AWAY).max() < 0.02
    assert run.feedback, 'no feedback while the trajectory ran'
    last = run.feedback[-1].feedback
    assert list(last.joint_names) == list(ARM_JOINTS)
    assert len(last.actual.positions) == len(ARM_JOINTS)


def _renamed() -> FollowJointTrajectory.Goal:
    goal = _goal([HOME, AWAY], [1.0])
    goal.trajectory.joint_names[3] = 'l_elbow_flex_joint'
    return goal


def _unknown_tolerance_joint() -> FollowJointTrajectory.Goal:
    goal = _goal([HOME, AWAY], [1.0])
    goal.goal_tolerance = [JointTolerance(name='torso_lift_joint', position=0.1)]
    return goal


def _repeated_time() -> FollowJointTrajectory.Goal:
    goal = _goal([HOME, AWAY, HOME], [1.0, 1.0])
    goal.trajectory.points[2].time_from_start = Duration(sec=1)
    return goal


def _component_tolerance() -> FollowJointTrajectory.Goal:
    goal = _goal([HOME, AWAY], [1.0])
    goal.component_goal_tolerance = [JointComponentTolerance(joint_name='base', position=0.1)]
    return goal


def _negative_tolerance() -> FollowJointTrajectory.Goal:
    goal = _goal([HOME, AWAY], [1.0])
    goal.path_tolerance = _tolerances(-0.5)
    return goal


@pytest.mark.parametrize(
    ('make', 'code', 'expected'),
    [
        (_renamed, Result.INVALID_JOINTS, 'trajectory.joint_names'),
        (_unknown_tolerance_joint, Result.INVALID_JOINTS, 'goal_tolerance[0].name'),
        (_repeated_time, Result.INVALID_GOAL, 'points[2]'),
        (_component_tolerance, Result.INVALID_GOAL, 'component_goal_tolerance'),
        (_negative_tolerance, Result.INVALID_GOAL, 'path_tolerance[0].position'),
    ],
)
def test_invalid_goals_are_refused_with_their_error_code(
    client: Client, make: Callable[[], FollowJointTrajectory.Goal], code: int, expected: str
) -> None:
    client.reset()
    time.sleep(0.3)
    before = client.arm_positions()
    run = client.send(client.follow, make(), timeout=10.0)
    assert run.result.error_code == code
    assert expected in run.result.error_string
    time.sleep(0.3)
    assert np.abs(client.arm_positions() - before).max() < 1e-3  # nothing was executed


def test_a_tracking_error_beyond_the_path_tolerance_stops_the_arm(client: Client) -> None:
    client.reset()
    goal = _goal([HOME, AWAY, HOME], [3.0, 3.0])
    goal.path_tolerance = _tolerances(1e-4)
    run = client.send(client.follow, goal)
    assert run.result.error_code == Result.PATH_TOLERANCE_VIOLATED
    assert 'path tolerance' in run.result.error_string
    held = client.arm_positions()
    time.sleep(1.0)
    assert np.abs(client.arm_positions() - held).max() < 0.01  # the arm holds
    assert np.abs(held - AWAY).max() > 0.1  # it stopped early


def test_a_goal_not_reached_in_time_violates_the_goal_tolerance(client: Client) -> None:
    client.reset()
    goal = _goal([HOME, AWAY], [1.0])
    goal.goal_tolerance = _tolerances(1e-12)
    goal.goal_time_tolerance = Duration(nanosec=50_000_000)
    run = client.send(client.follow, goal)
    assert run.result.error_code == Result.GOAL_TOLERANCE_VIOLATED
    assert 'goal tolerance 1e-12 rad' in run.result.error_string


def test_the_executor_runs_a_plan_through_the_action(client: Client) -> None:
    client.reset()
    with client.lock:
        topic_before = client.topic_trajectories
    trajectory = timed_trajectory([tuple(HOME), tuple(AWAY)], [2.0])
    plan = plan_to_msg(Plan(SCENE, (PlanStep(StepKind.PUSH, trajectory, object_id=6),)))
    run = client.send(client.execute, ExecutePlan.Goal(plan=plan))
    result = run.result
    assert result.error_code == ExecutePlan.Result.SUCCESS, result.error_message
    assert np.abs(client.arm_positions() - AWAY).max() < 0.02
    with client.lock:
        assert client.topic_trajectories == topic_before  # nothing went over the topic
