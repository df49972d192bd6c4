"""scene_ingestion over real DDS: scene_publisher → scene_ingestion → latched scene, bad input,
get_scene; and the parameter helper (m4m_ros.params) on a small options dataclass.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import pytest

rclpy = pytest.importorskip('rclpy')

from m4m_msgs.msg import ObjectDetectionArray  # noqa: E402
from m4m_msgs.msg import Scene as SceneMsg  # noqa: E402
from m4m_msgs.srv import GetScene  # noqa: E402
from node_processes import stop_node  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter as _RclpyParameter  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from m4m_core.options import bound, check_options, field_docs  # noqa: E402
from m4m_core.scene.library import load_reference_scene  # noqa: E402
from m4m_core.scene.model import Scene  # noqa: E402
from m4m_ros.conversions import scene_from_msg  # noqa: E402
from m4m_ros.nodes.scene_publisher import detections_of  # noqa: E402
from m4m_ros.object_database import load_object_database  # noqa: E402
from m4m_ros.params import declare_options, options_from_params  # noqa: E402
from m4m_ros.qos import LATCHED, RELIABLE_STREAM  # noqa: E402

Parameter: Any = _RclpyParameter  # untyped constructor

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
DOMAIN = 18  # distinct per ROS test module (see test/ros/README.md)
TIMEOUT = 15.0
DEMO_PROBLEM = '100013'
"""The reference problem whose classes the shipped object database holds."""
REFERENCE = load_reference_scene(DEMO_PROBLEM)
DATABASE = load_object_database(REPO / 'config' / 'object_database.yaml')


def _same_problem(scene: Scene, reference: Scene) -> bool:
    """Equal objects (ignoring labels) and OoI; perception knows no pre-grasp or name."""
    unnamed = tuple(replace(o, name='') for o in scene.objects)
    return unnamed == tuple(replace(o, name='') for o in reference.objects) and (
        scene.ooi_id == reference.ooi_id
    )


@pytest.fixture
def ros_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    for name, value in {
        'ROS_DOMAIN_ID': str(DOMAIN),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'ROS_LOG_DIR': str(tmp_path / 'log'),
        'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
    }.items():
        monkeypatch.setenv(name, value)
    return dict(os.environ)


def _start(name: str, env: dict[str, str], log: Path, *ros_args: str) -> subprocess.Popen[bytes]:
    params = REPO / 'config' / f'{name}.yaml'
    with log.open('wb') as out:
        return subprocess.Popen(
            [str(BIN / name), '--ros-args', '--params-file', str(params), *ros_args],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )


def _stop(process: subprocess.Popen[bytes], log: Path) -> None:
    assert stop_node(process) == 0, log.read_text(errors='replace')


class _Probe:
    """An in-process node that watches the ingestion node's outputs and calls get_scene."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('m4m_test_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.scenes: list[Any] = []
        self.markers: list[Any] = []
        self.errors: list[str] = []
        self.node.create_subscription(
            SceneMsg, '/scene_ingestion/scene', self.scenes.append, LATCHED
        )
        self.node.create_subscription(
            MarkerArray, '/scene_ingestion/markers', self.markers.append, LATCHED
        )
        self.node.create_subscription(
            String,
            '/scene_ingestion/errors',
            lambda m: self.errors.append(m.data),
            RELIABLE_STREAM,
        )
        self.detections = self.node.create_publisher(
            ObjectDetectionArray, 'detections', RELIABLE_STREAM
        )
        self.client = self.node.create_client(GetScene, '/scene_ingestion/get_scene')

    def spin_until(self, done: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def get_scene(self) -> Any:
        assert self.client.wait_for_service(timeout_sec=TIMEOUT)
        future = self.client.call_async(GetScene.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        assert future.done()
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def probe(ros_env: dict[str, str]) -> Iterator[_Probe]:
    node = _Probe()
    try:
        yield node
    finally:
        node.close()


def test_published_scene_arrives_latched_and_equal_to_the_reference(
    ros_env: dict[str, str], probe: _Probe, tmp_path: Path
) -> None:
    ingestion = _start('scene_ingestion', ros_env, tmp_path / 'ingestion.log')
    publisher = _start('scene_publisher', ros_env, tmp_path / 'publisher.log')
    try:
        assert probe.spin_until(lambda: bool(probe.scenes) and bool(probe.markers)), (
            tmp_path / 'ingestion.log'
        ).read_text()
        # Ten more identical detection messages (5 Hz) must not re-publish the scene.
        probe.spin_until(lambda: False, timeout=2.0)
        response = probe.get_scene()
    finally:
        _stop(publisher, tmp_path / 'publisher.log')
        _stop(ingestion, tmp_path / 'ingestion.log')

    assert len(probe.scenes) == 1
    msg = probe.scenes[0]
    assert msg.header.frame_id == 'base_footprint'
    scene = scene_from_msg(msg)
    assert _same_problem(scene, REFERENCE)
    assert {o.name for o in scene.movables} == {
        f'ref{DEMO_PROBLEM}_obj{o.id}' for o in REFERENCE.movables
    }

    assert response.error_code == GetScene.Response.SUCCESS
    assert scene_from_msg(response.scene) == scene

    markers = probe.markers[-1].markers
    assert markers[0].action == Marker.DELETEALL
    assert all(m.ns == 'scene' for m in markers)
    solids = {m.id: m for m in markers[1:] if m.type in (Marker.CUBE, Marker.CYLINDER)}
    labels = [m for m in markers if m.type == Marker.TEXT_VIEW_FACING]
    assert sorted(solids) == [o.id for o in REFERENCE.objects]
    assert len(labels) == len(REFERENCE.objects) - len(REFERENCE.shelf_parts)
    for obj in REFERENCE.objects:
        marker = solids[obj.id]
        assert (marker.scale.x, marker.scale.y, marker.scale.z) == pytest.approx(
            [2 * h for h in obj.half_extents]
        )
    colour = {o.id: (solids[o.id].color.r, solids[o.id].color.b) for o in REFERENCE.objects}
    assert colour[REFERENCE.ooi_id][0] > 0.9 and colour[REFERENCE.ooi_id][1] < 0.1  # yellow
    assert all(colour[o.id][0] > colour[o.id][1] for o in REFERENCE.obstacles)  # red
    assert all(colour[o.id][1] > colour[o.id][0] for o in REFERENCE.movables)  # blue


def _good() -> Any:
    return detections_of(REFERENCE, DATABASE, 'base_footprint', 1.0)


def _bad_inputs() -> list[tuple[str, Callable[[Any], None], str]]:
    def nan_position(m: Any) -> None:
        m.detections[3].pose.position.x = math.nan

    def long_quaternion(m: Any) -> None:
        m.detections[4].pose.orientation.w = 2.0

    def unknown_class(m: Any) -> None:
        m.detections[5].class_id = 'no_such_class'

    def duplicate(m: Any) -> None:
        m.detections[6].id = m.detections[7].id

    def below_shelf(m: Any) -> None:
        m.detections[8].pose.position.z = 0.5

    def other_frame(m: Any) -> None:
        m.header.frame_id = 'map'

    def overlap(m: Any) -> None:
        m.detections[8].pose.position.x = m.detections[9].pose.position.x
        m.detections[8].pose.position.y = m.detections[9].pose.position.y

    return [
        (
            'nan',
            nan_position,
            f"detection 3 (id '9', class 'ref{DEMO_PROBLEM}_obj9'): field pose.position",
        ),
        ('quaternion', long_quaternion, 'detection 4 (id '),
        ('class', unknown_class, "unknown class 'no_such_class'"),
        ('duplicate', duplicate, 'duplicate object id 13'),
        ('below', below_shelf, 'below the shelf'),
        ('frame', other_frame, "frame 'map'"),
        ('overlap', overlap, 'interpenetrates'),
    ]


def test_bad_inputs_are_rejected_with_a_reason_and_the_last_scene_is_kept(
    ros_env: dict[str, str], probe: _Probe, tmp_path: Path
) -> None:
    log = tmp_path / 'ingestion.log'
    ingestion = _start('scene_ingestion', ros_env, log)
    try:
        before = probe.get_scene()
        assert before.error_code == GetScene.Response.NO_SCENE
        assert 'no valid scene' in before.error_message

        assert probe.spin_until(lambda: probe.detections.get_subscription_count() > 0)
        probe.detections.publish(_good())
        assert probe.spin_until(lambda: bool(probe.scenes)), log.read_text()

        reasons = {}
        for name, spoil, _ in _bad_inputs():
            msg = _good()
            spoil(msg)
            errors_before = len(probe.errors)
            probe.detections.publish(msg)

            def reported(errors_before: int = errors_before) -> bool:
                return len(probe.errors) > errors_before

            assert probe.spin_until(reported), name
            reasons[name] = probe.errors[-1]
        after = probe.get_scene()
    finally:
        _stop(ingestion, log)

    for name, _, expected in _bad_inputs():
        assert expected in reasons[name], (name, reasons[name])
    assert 'norm 2' in reasons['quaternion']
    assert len(probe.scenes) == 1  # no rejected message replaced the scene
    assert after.error_code == GetScene.Response.SUCCESS
    assert _same_problem(scene_from_msg(after.scene), REFERENCE)
    assert 'rejected detections: detection 3' in log.read_text()


# --- the parameter helper -------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _ToyOptions:
    """Toy options.

    Attributes:
        time_budget: planning time in seconds, 0 to 600; must exceed `min_budget`.
        min_budget: the smallest budget in seconds,
            never negative.
        attempts: how many tries, 1 to 10.
        step: a step in metres, > 0.
        below: a count below 5.
        name: a label.
        gains: per-joint gains, dimensionless.
        verbose: log more.
    """

    time_budget: float = field(default=60.0, metadata=bound(unit='s', min=0.0, max=600.0))
    min_budget: float = field(default=1.0, metadata=bound(unit='s', min=0.0))
    attempts: int = field(default=3, metadata=bound(min=1, max=10))
    step: float = field(default=0.5, metadata=bound(unit='m', min=0.0, min_exclusive=True))
    below: int = field(default=0, metadata=bound(max=5, max_exclusive=True))
    name: str = 'toy'
    gains: tuple[float, ...] = (1.0, 2.0)
    verbose: bool = False

    def __post_init__(self) -> None:
        check_options(self)
        # relates two fields, which per-field bounds cannot state
        if self.time_budget <= self.min_budget:
            msg = (
                f'time_budget ({self.time_budget} s) must exceed min_budget ({self.min_budget} s)'
            )
            raise ValueError(msg)


@pytest.fixture
def toy_node(ros_env: dict[str, str]) -> Iterator[Any]:
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(
        'm4m_toy',
        context=context,
        parameter_overrides=[Parameter('toy.attempts', value=5)],
        automatically_declare_parameters_from_overrides=False,
    )
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_field_docs_read_the_attributes_section() -> None:
    docs = field_docs(_ToyOptions)
    assert docs['min_budget'] == 'the smallest budget in seconds, never negative.'
    assert docs['time_budget'].startswith('planning time in seconds, 0 to 600')


def test_declare_options_declares_described_ranged_parameters(toy_node: Any) -> None:
    options = declare_options(toy_node, _ToyOptions, prefix='toy.')
    assert options == _ToyOptions(attempts=5)  # the override was applied
    budget = toy_node.describe_parameter('toy.time_budget')
    assert 'seconds, 0 to 600' in budget.description
    assert (
        budget.floating_point_range[0].from_value,
        budget.floating_point_range[0].to_value,
    ) == (
        0.0,
        600.0,
    )
    attempts = toy_node.describe_parameter('toy.attempts')
    assert (attempts.integer_range[0].from_value, attempts.integer_range[0].to_value) == (1, 10)
    # an exclusive float bound ends the range and the dataclass rejects the end itself, by name;
    # an exclusive integer bound becomes the next integer inside it
    step = toy_node.describe_parameter('toy.step').floating_point_range[0]
    assert (step.from_value, step.to_value) == (0.0, sys.float_info.max)
    below = toy_node.describe_parameter('toy.below').integer_range[0]
    assert (below.from_value, below.to_value) == (-(2**63), 4)
    (zero_step,) = toy_node.set_parameters([Parameter('toy.step', value=0.0)])
    assert not zero_step.successful
    assert zero_step.reason == '_ToyOptions.step must be > 0 m, got 0.0'
    (five,) = toy_node.set_parameters([Parameter('toy.below', value=5)])
    assert not five.successful
    assert list(toy_node.get_parameter('toy.gains').value) == [1.0, 2.0]

    out_of_range = toy_node.set_parameters([Parameter('toy.attempts', value=11)])[0]
    assert not out_of_range.successful
    rejected = toy_node.set_parameters([Parameter('toy.min_budget', value=100.0)])[0]
    assert not rejected.successful
    assert 'must exceed min_budget' in rejected.reason
    accepted = toy_node.set_parameters(
        [Parameter('toy.time_budget', value=200.0), Parameter('toy.gains', value=[0.5])]
    )
    assert all(r.successful for r in accepted)
    assert options_from_params(toy_node, _ToyOptions, prefix='toy.') == _ToyOptions(
        time_budget=200.0, attempts=5, gains=(0.5,)
    )


@dataclass(frozen=True, slots=True)
class _ToyInner:
    depth: int = 1


@dataclass(frozen=True, slots=True)
class _ToyChoiceOptions:
    """Toy options with a choice, a per-request field and nested options.

    Attributes:
        mode: how to plan.
        budget: per request, seconds.
        inner: options another node owns.
    """

    mode: Literal['fast', 'exact'] = 'fast'
    budget: float = 1.0
    inner: _ToyInner = field(default_factory=_ToyInner)


def test_literal_fields_are_string_choices_and_excluded_fields_get_no_parameter(
    toy_node: Any,
) -> None:
    options = declare_options(toy_node, _ToyChoiceOptions, 'toy.', exclude={'budget', 'inner'})
    assert options == _ToyChoiceOptions()
    assert not toy_node.has_parameter('toy.budget')
    assert not toy_node.has_parameter('toy.inner')
    mode = toy_node.describe_parameter('toy.mode')
    assert mode.description == "how to plan. One of ['fast', 'exact']."
    (bogus,) = toy_node.set_parameters([Parameter('toy.mode', value='slow')])
    assert not bogus.successful
    assert bogus.reason == "toy.mode: 'slow' is not one of ['fast', 'exact']"
    (accepted,) = toy_node.set_parameters([Parameter('toy.mode', value='exact')])
    assert accepted.successful
    built = options_from_params(toy_node, _ToyChoiceOptions, 'toy.', exclude=('budget', 'inner'))
    assert built == _ToyChoiceOptions(mode='exact')


def test_nested_options_must_be_excluded_and_exclusions_must_be_fields(toy_node: Any) -> None:
    with pytest.raises(TypeError, match=r'_ToyChoiceOptions\.inner: type .* exclude'):
        declare_options(toy_node, _ToyChoiceOptions, 'toy.')
    with pytest.raises(TypeError, match=r"no fields \['nope'\] to exclude"):
        declare_options(toy_node, _ToyChoiceOptions, 'toy.', exclude={'inner', 'nope'})
    assert not toy_node.has_parameter('toy.mode')  # nothing was declared


def test_a_generated_object_database_ingests_another_scene_back(
    ros_env: dict[str, str], probe: _Probe, tmp_path: Path
) -> None:
    """`m4m scene database` for a scene the shipped database does not know, then a round trip."""
    problem = '300002'
    reference = load_reference_scene(problem)
    database = tmp_path / 'database.yaml'
    done = subprocess.run(
        [str(BIN / 'm4m'), 'scene', 'database', problem, '--out', str(database)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert sorted(load_object_database(database)) == sorted(
        f'ref{problem}_obj{o.id}' for o in reference.objects if o.kind.name != 'SHELF'
    )
    common = ('-p', f'object_database:={database}')
    ingestion = _start(
        'scene_ingestion', ros_env, tmp_path / 'ingestion.log', *common,
        '-p', f'ooi_id:={reference.ooi_id}',
    )  # fmt: skip
    publisher = _start(
        'scene_publisher', ros_env, tmp_path / 'publisher.log', *common,
        '-p', f"scene:='{problem}'",
    )  # fmt: skip
    try:
        assert probe.spin_until(lambda: bool(probe.scenes)), (
            tmp_path / 'ingestion.log'
        ).read_text()
        response = probe.get_scene()
    finally:
        _stop(publisher, tmp_path / 'publisher.log')
        _stop(ingestion, tmp_path / 'ingestion.log')
    assert response.error_code == GetScene.Response.SUCCESS
    assert _same_problem(scene_from_msg(response.scene), reference)
    assert not probe.errors


def test_sim_pr2_beside_perception_leaves_the_scene_alone(
    ros_env: dict[str, str], probe: _Probe, tmp_path: Path
) -> None:
    """sim_pr2 simulating the ingested scene publishes its poses on a topic of its own, so the
    ingested scene (named here) is published once, with no unknown-class errors."""
    name = ('-p', 'scene_name:=shelf')
    ingestion = _start('scene_ingestion', ros_env, tmp_path / 'ingestion.log', *name)
    publisher = _start('scene_publisher', ros_env, tmp_path / 'publisher.log')
    sim = _start('sim_pr2', ros_env, tmp_path / 'sim.log', '-p', 'real_time_factor:=1.0')
    try:
        assert probe.spin_until(lambda: bool(probe.scenes)), (
            tmp_path / 'ingestion.log'
        ).read_text()
        assert probe.spin_until(
            lambda: 'simulating scene' in (tmp_path / 'sim.log').read_text(), timeout=60.0
        ), (tmp_path / 'sim.log').read_text()
        probe.spin_until(lambda: False, timeout=3.0)  # 15 detections, 30 simulated poses
    finally:
        _stop(sim, tmp_path / 'sim.log')
        _stop(publisher, tmp_path / 'publisher.log')
        _stop(ingestion, tmp_path / 'ingestion.log')
    assert len(probe.scenes) == 1
    assert probe.scenes[0].name == 'shelf'
    assert probe.errors == []
    assert 'unknown class' not in (tmp_path / 'ingestion.log').read_text()
