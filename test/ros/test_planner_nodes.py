"""arm_planner, mapf_planner, sim_validator ×2 and planner as separate processes over real DDS.

Bad input to every service is answered with an error code and a message naming the field, and
the node keeps serving; Retrieve goals for unknown objects, with bad budgets or while another
runs are refused with their codes; cancelling stops planning within 1 s; killing sim_validators
makes the planner fail over (or answer NODE_UNAVAILABLE), and a restarted one is used again.
The scene comes from this test on the planner's latched scene topic.
"""

from __future__ import annotations

import dataclasses
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from builtin_interfaces.msg import Duration  # noqa: E402
from m4m_msgs.action import Retrieve  # noqa: E402
from m4m_msgs.msg import MapfPath  # noqa: E402
from m4m_msgs.msg import Scene as SceneMsg  # noqa: E402
from m4m_msgs.srv import (  # noqa: E402
    PlanMapf,
    PlanPush,
    PlanRetrieval,
    RetrieveObject,
    ValidateTrajectories,
)
from node_processes import SpinningNode, start_node, stop_node, wait_for  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import DescribeParameters, ListParameters, SetParameters  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from m4m_core.planning.m4m.options import M4MOptions  # noqa: E402
from m4m_core.robot.pr2 import ARM_JOINTS, HOME_ARM_POSITIONS  # noqa: E402
from m4m_core.scene.library import load_reference_scene  # noqa: E402
from m4m_ros.action_client import LockedActionClient  # noqa: E402
from m4m_ros.conversions import scene_to_msg  # noqa: E402
from m4m_ros.nodes.planner import NODE_EXCLUDED_OPTIONS, PlannerNodeOptions  # noqa: E402
from m4m_ros.qos import LATCHED  # noqa: E402
from m4m_ros.remote_ports import path_to_msg  # noqa: E402

DOMAIN_ID = 17  # distinct per ROS test module (see test/ros/README.md)
TIMEOUT = 30.0
EASY = '000010'
"""A level-0 reference scene: planned (retrieval + final simulation) in about 3 s."""
HARD = '200000'
"""A level-2 scene (10 movables) that keeps the M4M loop busy for its whole budget here."""


@dataclass
class Goal:
    """One Retrieve goal as seen by the client."""

    handle: Any = None
    feedback: list[Retrieve.Feedback] = field(default_factory=list)
    result: Retrieve.Result | None = None
    done: threading.Event = field(default_factory=threading.Event)
    finished_at: float = 0.0


class Client(SpinningNode):
    """The test's node: scene publisher, service and action clients, spinning in a thread."""

    def __init__(self, domain_id: int) -> None:
        super().__init__('planner_test_client', domain_id)
        self.scene_pub = self.node.create_publisher(SceneMsg, '/scene_ingestion/scene', LATCHED)
        self.action = LockedActionClient(self.node, Retrieve, '/planner/retrieve')
        self.clients: dict[str, Any] = {}
        self.start()

    def publish_scene(self, name: str) -> SceneMsg:
        msg = scene_to_msg(load_reference_scene(name))
        self.scene_pub.publish(msg)
        return msg

    def call(self, kind: Any, service: str, request: Any, timeout: float = TIMEOUT) -> Any:
        if service not in self.clients:
            self.clients[service] = self.node.create_client(kind, service)
        client = self.clients[service]
        assert client.wait_for_service(timeout_sec=TIMEOUT), service
        future = client.call_async(request)
        assert wait_for(future.done, timeout), f'{service} did not answer'
        return future.result()

    def send(
        self, object_id: int, budget: float = 30.0, seed: int = 0, algorithm: str = 'm4m'
    ) -> Goal:
        assert self.action.wait_for_server(timeout_sec=TIMEOUT)  # type: ignore[no-untyped-call]  # rclpy's ActionClient.wait_for_server has no annotations
        goal = Goal()
        request = Retrieve.Goal(
            object_id=object_id, algorithm=algorithm, time_budget=budget, seed=seed
        )
        future = self.action.send_goal_async(
            request, feedback_callback=lambda f: goal.feedback.append(f.feedback)
        )
        assert wait_for(future.done)
        goal.handle = future.result()
        assert goal.handle is not None and goal.handle.accepted
        result_future = goal.handle.get_result_async()

        def finished(f: Any) -> None:
            goal.result = f.result().result
            goal.finished_at = time.monotonic()
            goal.done.set()

        result_future.add_done_callback(finished)
        return goal

    def retrieve(self, object_id: int, budget: float = 30.0, seed: int = 0) -> Retrieve.Result:
        goal = self.send(object_id, budget, seed)
        assert goal.done.wait((budget if budget > 0 else 0.0) + TIMEOUT)
        assert goal.result is not None
        return goal.result


@dataclass
class Suite:
    """The planning nodes of this module, by instance name."""

    tmp: Path
    processes: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)

    def start(self, node: str, name: str | None = None) -> None:
        self.processes[name or node] = start_node(node, self.tmp, DOMAIN_ID, name=name)

    def kill(self, name: str) -> None:
        process = self.processes.pop(name)
        process.kill()
        process.wait()


@pytest.fixture(scope='module')
def suite(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Suite]:
    suite = Suite(tmp_path_factory.mktemp('planner_nodes'))
    for node, name in (
        ('arm_planner', None),
        ('mapf_planner', None),
        ('sim_validator', 'sim_validator_0'),
        ('sim_validator', 'sim_validator_1'),
        ('planner', None),
    ):
        suite.start(node, name)
    try:
        yield suite
    finally:
        codes = {name: stop_node(p) for name, p in suite.processes.items()}
        logs = {p.name: p.read_text()[-2000:] for p in suite.tmp.glob('*.log')}
        assert set(codes.values()) == {0}, (codes, logs)


@pytest.fixture(scope='module')
def client(suite: Suite) -> Iterator[Client]:
    client = Client(DOMAIN_ID)
    try:
        client.publish_scene(EASY)
        # The scene is latched, but the planner may not have it yet when the first goal goes
        # out: an unknown object is refused with UNKNOWN_OBJECT only once it has.
        assert wait_for(
            lambda: client.retrieve(4242).error_code != Retrieve.Result.NO_SCENE, TIMEOUT
        )
        yield client
    finally:
        client.close()


def _trajectory(names: list[str], times: list[float], width: int = 7) -> JointTrajectory:
    points = []
    for t in times:
        sec = int(t)
        point = JointTrajectoryPoint(
            positions=list(HOME_ARM_POSITIONS)[:width] + [0.0] * max(0, width - 7),
            time_from_start=Duration(sec=sec, nanosec=round((t - sec) * 1e9)),
        )
        points.append(point)
    return JointTrajectory(joint_names=names, points=points)


def _validate(client: Client, trajectory: JointTrajectory) -> ValidateTrajectories.Response:
    scene = load_reference_scene(EASY)
    request = ValidateTrajectories.Request(
        scene=scene_to_msg(scene),
        candidates=[trajectory],
        pushed_object_id=-1,
        grasp_object_id=scene.ooi_id,
        grasp_point_index=1,
        time_budget=10.0,
    )
    return client.call(ValidateTrajectories, '/sim_validator_0/validate', request)


def test_malformed_trajectories_get_invalid_input_naming_the_field(client: Client) -> None:
    wrong_names = list(ARM_JOINTS)
    wrong_names[2] = 'l_upper_arm_roll_joint'
    cases = {
        'joint_names': _trajectory(wrong_names, [0.0, 1.0]),
        'positions': _trajectory(list(ARM_JOINTS), [0.0, 1.0], width=5),
        'time_from_start': _trajectory(list(ARM_JOINTS), [0.0, 1.0, 1.0]),
    }
    for word, trajectory in cases.items():
        response = _validate(client, trajectory)
        assert response.error_code == ValidateTrajectories.Response.INVALID_INPUT, word
        assert 'candidates[0]' in response.error_message, response.error_message
        assert list(response.outcomes) == []


def test_plan_push_says_which_candidates_stop_short(client: Client) -> None:
    # 100000's object 11 pushed 5 cm deeper is within reach; 300019's object 11, 11 cm deeper,
    # is not: the arm_planner answers with the part it can follow (a partial push).
    for scene_id, distance, complete in (('100000', 0.05, True), ('300019', 0.11, False)):
        scene = load_reference_scene(scene_id)
        x, y, _ = scene[11].pose.position
        steps = round(distance / 0.01)
        path = [(x + distance * k / steps, y) for k in range(steps + 1)]
        request = PlanPush.Request(
            scene=scene_to_msg(scene),
            object_id=11,
            path=path_to_msg(11, path),
            max_candidates=1,
            time_budget=60.0,
            seed=0,
        )
        response = client.call(PlanPush, '/arm_planner/plan_push', request, timeout=90.0)
        assert response.error_code == PlanPush.Response.SUCCESS, response.error_message
        assert len(response.candidates) == 1
        assert list(response.complete) == [complete], scene_id


def test_malformed_planning_requests_get_codes_and_the_nodes_keep_serving(
    client: Client,
) -> None:
    scene = scene_to_msg(load_reference_scene(EASY))
    short = PlanRetrieval.Request(scene=scene, start_positions=[0.0] * 3, time_budget=10.0)
    response = client.call(PlanRetrieval, '/arm_planner/plan_retrieval', short)
    assert response.error_code == PlanRetrieval.Response.INVALID_INPUT
    assert 'start_positions' in response.error_message and '3' in response.error_message
    no_budget = PlanRetrieval.Request(scene=scene, time_budget=-1.0)
    response = client.call(PlanRetrieval, '/arm_planner/plan_retrieval', no_budget)
    assert response.error_code == PlanRetrieval.Response.INVALID_INPUT
    assert 'time_budget' in response.error_message
    push = PlanPush.Request(scene=scene, object_id=999, time_budget=10.0, seed=4)
    response = client.call(PlanPush, '/arm_planner/plan_push', push)
    assert response.error_code == PlanPush.Response.UNKNOWN_OBJECT
    assert '999' in response.error_message and response.seed == 4
    mapf = PlanMapf.Request(scene=scene, time_budget=10.0)
    mapf.ngr.resolution = 0.01
    response = client.call(PlanMapf, '/mapf_planner/plan_mapf', mapf)
    assert response.error_code == PlanMapf.Response.INVALID_INPUT
    assert 'ngr' in response.error_message
    bad_path = PlanMapf.Request(scene=scene, time_budget=10.0)
    bad_path.ngr.resolution = -1.0
    response = client.call(PlanMapf, '/mapf_planner/plan_mapf', bad_path)
    assert response.error_code == PlanMapf.Response.INVALID_INPUT
    assert 'ngr.resolution' in response.error_message
    # Still serving: a real π̂ with its NGR, then CBS on it (no movables: nothing moves).
    good = PlanRetrieval.Request(scene=scene, compute_ngr=True, time_budget=20.0, seed=1)
    response = client.call(PlanRetrieval, '/arm_planner/plan_retrieval', good)
    assert response.error_code == PlanRetrieval.Response.SUCCESS, response.error_message
    assert response.seed == 1
    assert list(response.trajectory.joint_names) == list(ARM_JOINTS)
    assert 0 < response.grasp_point_index < len(response.trajectory.points)
    assert len(response.ngr.occupied_indices) > 100
    cells = response.ngr.size_x * response.ngr.size_y * response.ngr.size_z
    assert max(response.ngr.occupied_indices) < cells
    ngr = response.ngr
    ooi = load_reference_scene(EASY).ooi_id
    for ids, directions, half, named in (
        ([ooi], [0.0], 0.5, 'forbidden_object_ids[0]'),  # the OoI is not movable
        ([], [0.3], 0.5, 'forbidden_directions'),  # lengths differ
    ):
        forbidding = PlanMapf.Request(
            scene=scene,
            ngr=ngr,
            forbidden_object_ids=ids,
            forbidden_directions=directions,
            forbidden_half_angle=half,
            time_budget=10.0,
        )
        answer = client.call(PlanMapf, '/mapf_planner/plan_mapf', forbidding)
        assert answer.error_code == PlanMapf.Response.INVALID_INPUT, named
        assert named in answer.error_message
    mapf = PlanMapf.Request(scene=scene, ngr=ngr, time_budget=10.0)
    response = client.call(PlanMapf, '/mapf_planner/plan_mapf', mapf)
    assert response.error_code == PlanMapf.Response.SUCCESS, response.error_message
    assert list(response.paths) == []  # level 0: no movable object
    assert MapfPath  # the message type the paths would have


def _set_planner_parameter(client: Client, name: str, value: ParameterValue) -> Any:
    request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
    (result,) = client.call(SetParameters, '/planner/set_parameters', request).results
    return result


def zero_int() -> ParameterValue:
    """An integer parameter value of 0."""
    return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=0)


def test_planner_parameters_are_the_option_fields_and_bad_values_are_refused(
    client: Client,
) -> None:
    listed = client.call(ListParameters, '/planner/list_parameters', ListParameters.Request())
    names = set(listed.result.names)
    fields = {f.name for f in dataclasses.fields(M4MOptions)}
    assert fields - NODE_EXCLUDED_OPTIONS <= names, fields - NODE_EXCLUDED_OPTIONS - names
    assert not names & NODE_EXCLUDED_OPTIONS
    assert {f.name for f in dataclasses.fields(PlannerNodeOptions)} <= names
    described = client.call(
        DescribeParameters,
        '/planner/describe_parameters',
        DescribeParameters.Request(names=['object_order', 'probe_directions']),
    ).descriptors
    assert "One of ['paper', 'random']" in described[0].description
    assert 'evenly spaced directions' in described[1].description  # the field's docstring

    def string(text: str) -> ParameterValue:
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=text)

    bogus = _set_planner_parameter(client, 'object_order', string('bogus'))
    assert not bogus.successful
    assert "object_order: 'bogus' is not one of ['paper', 'random']" in bogus.reason
    negative = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0)
    rejected = _set_planner_parameter(client, 'probe_distance', negative)
    # Refused by the parameter's range, which M4MOptions.probe_distance's bound declares (> 0 m).
    assert not rejected.successful and 'probe_distance out of range' in rejected.reason
    short = ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[0.0, 0.0]
    )
    rejected = _set_planner_parameter(client, 'start_q', short)
    assert not rejected.successful and 'M4MOptions.start_q' in rejected.reason
    zero = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.0)
    rejected = _set_planner_parameter(client, 'discovery_timeout', zero)
    assert not rejected.successful
    assert rejected.reason == 'PlannerNodeOptions.discovery_timeout must be > 0 s, got 0.0'
    # Robust validation: K and the uncertainty model are parameters, bounded like the options.
    many = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=17)
    assert not _set_planner_parameter(client, 'robust_worlds', many).successful
    negative_sigma = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-0.001)
    rejected = _set_planner_parameter(client, 'uncertainty.position_sigma', negative_sigma)
    assert not rejected.successful and 'position_sigma' in rejected.reason
    two = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=2)
    assert _set_planner_parameter(client, 'robust_worlds', two).successful
    assert _set_planner_parameter(client, 'robust_worlds', zero_int()).successful
    read_only = _set_planner_parameter(client, 'scene_topic', string('/elsewhere'))
    assert not read_only.successful  # read at start: changing it later would do nothing
    assert _set_planner_parameter(client, 'object_order', string('paper')).successful


def test_bad_goals_are_refused_with_their_codes_and_the_planner_keeps_serving(
    client: Client,
) -> None:
    ooi = load_reference_scene(EASY).ooi_id
    unknown = client.retrieve(4242)
    assert unknown.error_code == Retrieve.Result.UNKNOWN_OBJECT
    assert '4242' in unknown.error_message
    movable_or_shelf = client.retrieve(1)  # a shelf part
    assert movable_or_shelf.error_code == Retrieve.Result.UNKNOWN_OBJECT
    for budget in (0.0, -1.0, float('nan')):
        bad = client.retrieve(ooi, budget=budget)
        assert bad.error_code == Retrieve.Result.INVALID_INPUT
        assert 'time_budget' in bad.error_message
    request = RetrieveObject.Request(object_id=ooi, algorithm='astar', time_budget=10.0, seed=3)
    response = client.call(RetrieveObject, '/planner/retrieve_object', request)
    assert response.error_code == RetrieveObject.Response.INVALID_INPUT
    assert 'astar' in response.error_message and response.seed == 3
    first = client.send(ooi, budget=30.0, seed=5)
    second = client.send(ooi, budget=30.0)
    assert second.done.wait(TIMEOUT) and second.result is not None
    assert second.result.error_code == Retrieve.Result.BUSY
    assert first.done.wait(60.0) and first.result is not None
    assert first.result.error_code == Retrieve.Result.SUCCESS, first.result.error_message
    assert first.result.seed == 5
    kinds = [s.kind for s in first.result.plan.steps]
    assert kinds == [1]  # level 0: the retrieval only
    assert {f.phase for f in first.feedback} >= {'retrieval', 'simulation'}
    elapsed = [f.elapsed for f in first.feedback]
    assert elapsed == sorted(elapsed)


def test_cancelling_a_retrieve_stops_planning_within_one_second(client: Client) -> None:
    scene = client.publish_scene(HARD)
    try:
        time.sleep(1.0)
        goal = client.send(scene.ooi_id, budget=60.0)
        assert wait_for(lambda: any(f.phase == 'mapf' for f in goal.feedback), 40.0)
        time.sleep(1.0)
        asked = time.monotonic()
        cancel = goal.handle.cancel_goal_async()
        assert wait_for(cancel.done)
        assert goal.done.wait(TIMEOUT) and goal.result is not None
        assert goal.result.error_code == Retrieve.Result.CANCELED, goal.result.error_message
        assert goal.finished_at - asked < 1.0
    finally:
        client.publish_scene(EASY)
        time.sleep(1.0)


@pytest.mark.slow
def test_killed_validators_fail_over_then_node_unavailable_then_picked_up_again(
    suite: Suite, client: Client
) -> None:
    ooi = load_reference_scene(EASY).ooi_id
    goal = client.send(ooi, budget=30.0, seed=2)
    suite.kill('sim_validator_0')  # during π̂: the final simulation fails over
    assert goal.done.wait(60.0) and goal.result is not None
    assert goal.result.error_code == Retrieve.Result.SUCCESS, goal.result.error_message
    suite.kill('sim_validator_1')
    started = time.monotonic()
    lost = client.retrieve(ooi, budget=30.0)
    assert lost.error_code == Retrieve.Result.NODE_UNAVAILABLE, lost.error_message
    assert 'sim_validator' in lost.error_message or 'SimulatePush' in lost.error_message
    assert time.monotonic() - started < 30.0
    # Sent as the validator starts: the planner waits for one to appear (discovery_timeout).
    patient = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=30.0)
    assert _set_planner_parameter(client, 'discovery_timeout', patient).successful
    suite.start('sim_validator', 'sim_validator_1')
    again = client.retrieve(ooi, budget=30.0)
    assert again.error_code == Retrieve.Result.SUCCESS, again.error_message
    usual = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=5.0)
    assert _set_planner_parameter(client, 'discovery_timeout', usual).successful
