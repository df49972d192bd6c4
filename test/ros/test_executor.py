"""executor + sim_pr2 as separate processes over real DDS: a real retrieval, bad plans, cancel.

The retrieval plan is planned here with the core retrieval planner for a level-0 reference
scene; the simulated PR2 then executes it and reports whether the object of interest came out.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from m4m_msgs.action import ExecutePlan  # noqa: E402
from m4m_msgs.msg import Plan as PlanMsg  # noqa: E402
from m4m_msgs.msg import PlanStep as PlanStepMsg  # noqa: E402
from node_processes import SpinningNode, stop_node, wait_for  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from m4m_core.deadline import Deadline  # noqa: E402
from m4m_core.plan.model import Plan, PlanStep, StepKind  # noqa: E402
from m4m_core.planning.retrieval import RetrievalPlannerImpl  # noqa: E402
from m4m_core.robot.kinematics import default_arm  # noqa: E402
from m4m_core.robot.pr2 import ARM_JOINTS, HOME_ARM_POSITIONS  # noqa: E402
from m4m_core.scene.library import load_reference_scene  # noqa: E402
from m4m_core.sim.scripted import timed_trajectory  # noqa: E402
from m4m_core.wiring import ArmCollisionWorld, NumericIK  # noqa: E402
from m4m_ros.action_client import LockedActionClient  # noqa: E402
from m4m_ros.conversions import plan_to_msg  # noqa: E402

DOMAIN_ID = 15  # distinct per ROS test module (see test/ros/README.md)
TIMEOUT = 30.0
RTF = 5.0
SCENE = '000010'
"""A level-0 reference scene (immovables only)."""
Result = ExecutePlan.Result


def _env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(DOMAIN_ID),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(tmp),
        PYTHONUNBUFFERED='1',
    )
    return env


def _start(node: str, params: dict[str, str], tmp: Path) -> subprocess.Popen[bytes]:
    command = [sys.executable, '-m', f'm4m_ros.nodes.{node}', '--ros-args']
    for name, value in params.items():
        command += ['-p', f'{name}:={value}']
    with (tmp / f'{node}.log').open('wb') as log:
        return subprocess.Popen(command, env=_env(tmp), stdout=log, stderr=subprocess.STDOUT)


@dataclass
class Run:
    """One ExecutePlan goal as seen by the client."""

    accepted: bool = False
    feedback: list[ExecutePlan.Feedback] = field(default_factory=list)
    result: ExecutePlan.Result | None = None
    done: threading.Event = field(default_factory=threading.Event)
    handle: object = None


class Client(SpinningNode):
    """The test's action client and joint-state monitor, spinning in a background thread."""

    def __init__(self) -> None:
        super().__init__('executor_test_client', DOMAIN_ID)
        self.action = LockedActionClient(self.node, ExecutePlan, '/executor/execute_plan')
        self.alias = LockedActionClient(self.node, ExecutePlan, '/execute_plan')
        self.reset_client = self.node.create_client(Trigger, '/sim_pr2/reset')
        self.states: list[tuple[float, JointState]] = []
        self.lock = threading.Lock()
        self.node.create_subscription(JointState, '/joint_states', self._on_state, 10)
        self.start()

    def _on_state(self, msg: JointState) -> None:
        with self.lock:
            self.states.append((time.monotonic(), msg))

    def arm_positions(self) -> np.ndarray:
        with self.lock:
            state = self.states[-1][1]
        by_name = dict(zip(state.name, state.position, strict=True))
        return np.array([by_name[n] for n in ARM_JOINTS])

    def reset(self) -> None:
        assert self.reset_client.wait_for_service(timeout_sec=TIMEOUT)
        future = self.reset_client.call_async(Trigger.Request())
        assert wait_for(future.done)
        response = future.result()  # type: ignore[no-untyped-call]  # rclpy's Future.result has no annotations
        assert response is not None and response.success

    def send(self, plan: PlanMsg, *, alias: bool = False) -> Run:
        run = Run()
        future = (self.alias if alias else self.action).send_goal_async(
            ExecutePlan.Goal(plan=plan),
            feedback_callback=lambda f: run.feedback.append(f.feedback),
        )
        assert wait_for(future.done)
        handle = future.result()
        assert handle is not None
        run.accepted = bool(handle.accepted)
        run.handle = handle
        if not run.accepted:
            run.done.set()
            return run
        result_future = handle.get_result_async()

        def finished(f: object) -> None:
            run.result = result_future.result().result
            run.done.set()

        result_future.add_done_callback(finished)
        return run

    def execute(self, plan: PlanMsg, timeout: float = TIMEOUT) -> ExecutePlan.Result:
        run = self.send(plan)
        assert run.accepted
        assert run.done.wait(timeout)
        assert run.result is not None
        return run.result


@pytest.fixture(scope='module')
def retrieval_plan() -> PlanMsg:
    scene = load_reference_scene(SCENE)
    planner = RetrievalPlannerImpl(default_arm(), NumericIK(), ArmCollisionWorld())
    obstacles = frozenset(o.id for o in scene.immovables)
    home = np.array(HOME_ARM_POSITIONS)
    result = planner.plan_retrieval(
        scene, obstacles, home, Deadline(30.0), np.random.default_rng(0)
    )
    assert result.succeeded and result.trajectory is not None, result.message
    step = PlanStep(StepKind.RETRIEVE, result.trajectory, grasp_index=result.grasp_index)
    return plan_to_msg(Plan(scene.name, (step,), seed=0, algorithm='m4m'), ooi_id=scene.ooi_id)


@pytest.fixture(scope='module')
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Client]:
    tmp = tmp_path_factory.mktemp('executor')
    sim = _start('sim_pr2', {'scene': f"'{SCENE}'", 'real_time_factor': str(RTF)}, tmp)
    executor = _start('executor', {'use_sim_time': 'true', 'settle_duration': '1.0'}, tmp)
    client = Client()
    try:
        assert client.action.wait_for_server(timeout_sec=TIMEOUT)  # type: ignore[no-untyped-call]  # rclpy's ActionClient.wait_for_server has no annotations
        assert wait_for(lambda: bool(client.states)), 'no /joint_states'
        yield client
    finally:
        client.close()
        codes = (stop_node(executor), stop_node(sim))
        assert codes == (0, 0), [p.read_text() for p in tmp.glob('*.log')]


def test_a_retrieval_plan_succeeds_and_the_object_comes_out(
    client: Client, retrieval_plan: PlanMsg
) -> None:
    client.reset()
    graph = client.node

    def executor_follows() -> tuple[int, int]:
        """The executor's subscriptions to /clock and /joint_states (others: sim_pr2's own)."""
        return tuple(  # type: ignore[return-value]  # a pair, by construction
            sum(1 for i in graph.get_subscriptions_info_by_topic(t) if i.node_name == 'executor')
            for t in ('/clock', '/joint_states')
        )

    # idle: the executor follows neither /clock nor /joint_states
    assert executor_follows() == (0, 0)
    started = time.monotonic()
    run = client.send(retrieval_plan)
    following: set[tuple[int, int]] = set()
    while not run.done.wait(0.2) and time.monotonic() < started + TIMEOUT:
        following.add(executor_follows())
    assert run.accepted and run.done.wait(1.0)
    wall = time.monotonic() - started
    with client.lock:
        stamps = [t for t, _ in client.states if started + 1.0 <= t <= started + wall]
    assert (1, 1) in following  # while executing it follows both
    assert wait_for(lambda: executor_follows() == (0, 0))
    # /joint_states keeps its 50 Hz while the plan runs (lenient: a shared 2-core machine)
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert rate > 0.6 * 50.0, rate
    result = run.result
    assert result is not None
    assert result.error_code == Result.SUCCESS, result.error_message
    assert list(result.violations) == []
    progress = [f.progress for f in run.feedback]
    assert len(progress) > 5  # sent while the trajectory runs
    assert all(0.0 <= p <= 1.0 for p in progress)
    assert progress == sorted(progress)
    assert {(f.step_index, f.steps_total) for f in run.feedback} == {(0, 1)}
    assert result.retrieved
    trajectory = retrieval_plan.steps[0].trajectory
    end = trajectory.points[-1].positions
    assert np.abs(client.arm_positions() - np.array(end)).max() < 0.02
    duration = trajectory.points[-1].time_from_start.sec
    assert wall < (duration + 10.0) / RTF + 10.0  # it ran faster than real time


def _with_step(plan: PlanMsg, edit: Callable[[PlanStepMsg], None]) -> PlanMsg:
    step = PlanStepMsg()
    original = plan.steps[0]
    step.kind, step.object_id = original.kind, original.object_id
    step.grasp_index, step.grasp_point_index = original.grasp_index, original.grasp_point_index
    step.trajectory.joint_names = list(original.trajectory.joint_names)
    step.trajectory.points = [type(p)() for p in original.trajectory.points]
    for copy, point in zip(step.trajectory.points, original.trajectory.points, strict=True):
        copy.positions = list(point.positions)
        copy.time_from_start = type(point.time_from_start)(
            sec=point.time_from_start.sec, nanosec=point.time_from_start.nanosec
        )
    edit(step)
    return PlanMsg(scene_name=plan.scene_name, steps=[step])


def _rename(step: PlanStepMsg) -> None:
    step.trajectory.joint_names[3] = 'l_elbow_flex_joint'


def _shorten(step: PlanStepMsg) -> None:
    step.trajectory.points[2].positions = step.trajectory.points[2].positions[:6]


def _repeat_time(step: PlanStepMsg) -> None:
    step.trajectory.points[4].time_from_start = step.trajectory.points[3].time_from_start


def _bad_grasp(step: PlanStepMsg) -> None:
    step.grasp_point_index = len(step.trajectory.points) + 3


@pytest.mark.parametrize(
    ('edit', 'code', 'expected'),
    [
        (_rename, Result.INVALID_JOINTS, 'steps[0].trajectory.joint_names'),
        (_shorten, Result.INVALID_PLAN, 'steps[0].trajectory.points[2].positions'),
        (_repeat_time, Result.INVALID_PLAN, 'steps[0].trajectory.points[4].time_from_start'),
        (_bad_grasp, Result.INVALID_PLAN, 'steps[0].grasp_point_index'),
    ],
)
def test_bad_plans_are_refused_with_a_specific_error(
    client: Client,
    retrieval_plan: PlanMsg,
    edit: Callable[[PlanStepMsg], None],
    code: int,
    expected: str,
) -> None:
    before = client.arm_positions()
    result = client.execute(_with_step(retrieval_plan, edit), timeout=10.0)
    assert result.error_code == code
    assert expected in result.error_message
    assert np.abs(client.arm_positions() - before).max() < 1e-3  # nothing was executed


def test_the_deprecated_action_name_still_executes(client: Client) -> None:
    assert client.alias.wait_for_server(timeout_sec=TIMEOUT)  # type: ignore[no-untyped-call]  # rclpy's ActionClient.wait_for_server has no annotations
    run = client.send(PlanMsg(scene_name='x'), alias=True)
    assert run.accepted and run.done.wait(TIMEOUT)
    assert run.result is not None and run.result.error_code == Result.INVALID_PLAN


def test_an_empty_plan_is_invalid(client: Client) -> None:
    result = client.execute(PlanMsg(scene_name=SCENE), timeout=10.0)
    assert result.error_code == Result.INVALID_PLAN
    assert 'no steps' in result.error_message


def _slow_push() -> PlanMsg:
    """A 20 s joint move away from home and back (a push step of a hypothetical object)."""
    home = np.array(HOME_ARM_POSITIONS)
    away = home + np.array([0.3, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    trajectory = timed_trajectory([tuple(home), tuple(away), tuple(home)], [10.0, 10.0])
    step = PlanStep(StepKind.PUSH, trajectory, object_id=6)
    return plan_to_msg(Plan(SCENE, (step,)))


def test_cancel_stops_the_arm_and_a_second_goal_is_rejected(client: Client) -> None:
    client.reset()
    run = client.send(_slow_push())
    assert run.accepted
    home = np.array(HOME_ARM_POSITIONS)
    assert wait_for(lambda: np.abs(client.arm_positions() - home).max() > 0.05)
    second = client.send(_slow_push())
    assert not second.accepted  # one plan at a time
    asked = time.monotonic()
    cancel = run.handle.cancel_goal_async()  # type: ignore[attr-defined]  # the goal handle is kept as object; rclpy does not type it
    assert run.done.wait(10.0)
    stopped_after = time.monotonic() - asked
    assert cancel.done() or wait_for(cancel.done, 5.0)
    assert run.result is not None and run.result.error_code == Result.CANCELED
    assert stopped_after < 1.0
    time.sleep(0.3)
    held = client.arm_positions()
    time.sleep(0.5)  # 2.5 simulated seconds: a moving arm would travel about 0.075 rad
    assert np.abs(client.arm_positions() - held).max() < 0.005
    assert np.abs(held - home).max() < 0.3  # stopped on the way, not at the far end
    # Serving again after the cancel.
    result = client.execute(PlanMsg(scene_name=SCENE), timeout=10.0)
    assert result.error_code == Result.INVALID_PLAN


@pytest.mark.parametrize(
    ('name', 'value'),
    [('gripper_open_position', '0.9'), ('gripper_speed', '0.0'), ('goal_tolerance', '-0.1')],
)
def test_a_bad_parameter_stops_the_executor_naming_it(
    tmp_path: Path, name: str, value: str
) -> None:
    process = _start('executor', {name: value}, tmp_path)
    try:
        code = process.wait(timeout=30.0)
    finally:
        if process.poll() is None:
            process.kill()
    assert code != 0
    log = (tmp_path / 'executor.log').read_text()
    assert name in log
