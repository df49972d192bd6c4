"""m4m_ros.conversions: core ↔ message round trips, constant mappings and field-naming errors."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Duration
from m4m_msgs.msg import SceneObject as SceneObjectMsg
from m4m_msgs.msg import Violation as ViolationMsg

from m4m_core.geometry import Pose
from m4m_core.mapf.problem import GRID_RESOLUTION, AgentPath
from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind
from m4m_core.planning.m4m.results import M4MStats
from m4m_core.planning.ngr import VoxelGrid
from m4m_core.robot.pr2 import ARM_JOINTS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, Shape
from m4m_core.sim.constraints import Violation, ViolationKind
from m4m_ros import conversions as conv
from m4m_ros.conversions import MessageError

FAST = settings(max_examples=40, deadline=None)

coordinates = st.floats(-5.0, 5.0, allow_nan=False)
quaternions = (
    st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 4)
    .filter(lambda q: math.sqrt(sum(c * c for c in q)) > 0.1)
    .map(lambda q: tuple(c / math.sqrt(sum(v * v for v in q)) for c in q))
)
poses = st.builds(
    lambda p, q: Pose(p, q), st.tuples(coordinates, coordinates, coordinates), quaternions
)


@FAST
@given(poses)
def test_pose_round_trip_is_exact(pose: Pose) -> None:
    assert conv.pose_from_msg(conv.pose_to_msg(pose)) == pose


def test_pose_errors_name_the_field() -> None:
    msg = conv.pose_to_msg(Pose((0.0, 0.0, 0.0)))
    msg.position.y = math.nan
    with pytest.raises(MessageError, match=r'^pregrasp\.position: must be finite') as err:
        conv.pose_from_msg(msg, 'pregrasp')
    assert err.value.field == 'pregrasp.position'
    msg = conv.pose_to_msg(Pose((0.0, 0.0, 0.0)))
    msg.orientation.w = 2.0
    with pytest.raises(MessageError, match=r'pose\.orientation: quaternion has norm 2, not 1'):
        conv.pose_from_msg(msg)


@pytest.mark.parametrize('scene_id', ['000000', '100000', '200000', '300007'])
def test_reference_scene_round_trip_is_exact(scene_id: str) -> None:
    scene = load_reference_scene(scene_id)
    msg = conv.scene_to_msg(scene)
    assert msg.header.frame_id == 'base_footprint'
    assert msg.has_pregrasp == (scene.pregrasp is not None)
    back = conv.scene_from_msg(msg)
    assert back == scene
    assert back.pregrasp == scene.pregrasp


def test_scene_constants_follow_the_core_enums() -> None:
    scene = load_reference_scene('200000')
    msg = conv.scene_to_msg(replace(scene, pregrasp=None, name='renamed'))
    shapes = {Shape.BOX: SceneObjectMsg.BOX, Shape.CYLINDER: SceneObjectMsg.CYLINDER}
    kinds = {
        ObjectKind.SHELF: SceneObjectMsg.SHELF,
        ObjectKind.IMMOVABLE: SceneObjectMsg.IMMOVABLE,
        ObjectKind.MOVABLE: SceneObjectMsg.MOVABLE,
    }
    for obj, sent in zip(scene.objects, msg.objects, strict=True):
        assert sent.shape == shapes[obj.shape]
        assert sent.kind == kinds[obj.kind]
        assert (sent.half_extents.x, sent.half_extents.y, sent.half_extents.z) == obj.half_extents
    assert not msg.has_pregrasp
    assert conv.scene_from_msg(msg).pregrasp is None
    assert conv.scene_from_msg(msg).name == 'renamed'


@pytest.mark.parametrize(
    ('change', 'field'),
    [
        (lambda m: setattr(m.objects[6], 'shape', 7), r'objects\[6\]\.shape'),
        (lambda m: setattr(m.objects[6], 'kind', 9), r'objects\[6\]\.kind'),
        (lambda m: setattr(m.objects[7].pose.orientation, 'x', 0.5), r'objects\[7\]\.pose'),
        (lambda m: setattr(m.objects[8], 'mass', -1.0), r'objects\[8\]\.mass'),
        (lambda m: setattr(m.objects[9].half_extents, 'z', 0.0), r'objects\[9\]\.half_extents'),
        (lambda m: setattr(m, 'ooi_id', 99), 'ooi_id'),
        (lambda m: setattr(m.objects[10], 'id', 12), 'objects: object 12: duplicate'),
    ],
)
def test_bad_scene_messages_name_the_field(change: object, field: str) -> None:
    msg = conv.scene_to_msg(load_reference_scene('200000'))
    change(msg)  # type: ignore[operator]  # the parametrised change is a callable typed as object
    with pytest.raises(MessageError, match=f'^{field}'):
        conv.scene_from_msg(msg)


times_ns = st.lists(st.integers(0, 10**12), min_size=1, max_size=8, unique=True).map(sorted)


@FAST
@given(times_ns)
def test_trajectory_message_round_trip_is_exact(times: list[int]) -> None:
    generator = np.random.default_rng(len(times))
    rows = generator.uniform(-3.0, 3.0, size=(len(times), len(ARM_JOINTS)))
    msg = conv.trajectory_to_msg(
        JointTrajectory.from_arrays([t / 1e9 for t in times], rows.tolist())
    )
    for point, ns in zip(msg.points, times, strict=True):
        assert point.time_from_start.sec * 10**9 + point.time_from_start.nanosec == ns
    again = conv.trajectory_to_msg(conv.trajectory_from_msg(msg))
    assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in again.points] == [
        (p.time_from_start.sec, p.time_from_start.nanosec) for p in msg.points
    ]
    assert [list(p.positions) for p in again.points] == [list(p.positions) for p in msg.points]
    assert list(again.joint_names) == list(ARM_JOINTS)


@FAST
@given(st.lists(st.floats(0.0, 1e5, allow_nan=False), min_size=1, max_size=6, unique=True))
def test_trajectory_core_round_trip_is_within_half_a_nanosecond(times: list[float]) -> None:
    times = sorted(times)
    if any(b - a < 2e-9 for a, b in itertools.pairwise(times)):
        return  # closer than the message's nanosecond resolution
    trajectory = JointTrajectory.from_arrays(times, [[0.1 * i] * 7 for i in range(len(times))])
    back = conv.trajectory_from_msg(conv.trajectory_to_msg(trajectory))
    for a, b in zip(trajectory.points, back.points, strict=True):
        assert abs(a.time_from_start - b.time_from_start) <= 0.5e-9 + 1e-15 * a.time_from_start
        assert a.positions == b.positions
    assert conv.trajectory_from_msg(conv.trajectory_to_msg(back)) == back


@FAST
@given(st.lists(st.floats(0.0, 1e3, allow_nan=False), min_size=2, max_size=6, unique=True))
def test_a_plan_step_comes_back_exactly_as_planned(times: list[float]) -> None:
    times = sorted(times)
    if any(b - a < 2e-9 for a, b in itertools.pairwise(times)):
        return  # closer than the message's nanosecond resolution
    trajectory = JointTrajectory.from_arrays(times, [[0.1 * i] * 7 for i in range(len(times))])
    step = PlanStep(StepKind.PUSH, trajectory, object_id=12)
    assert conv.plan_step_from_msg(conv.plan_step_to_msg(step)) == step


def test_exact_times_that_do_not_match_the_durations_name_the_field() -> None:
    trajectory = JointTrajectory.from_arrays([0.0, 1 / 3, 2 / 3], [[0.0] * 7] * 3)
    msg = conv.plan_step_to_msg(PlanStep(StepKind.PUSH, trajectory, object_id=12))
    msg.times_from_start = [0.0, 1 / 3]
    with pytest.raises(MessageError, match=r'^step\.times_from_start: has 2 times for 3 points'):
        conv.plan_step_from_msg(msg)
    msg.times_from_start = [0.0, 1 / 3 + 1e-6, 2 / 3]
    with pytest.raises(MessageError, match=r'^step\.times_from_start\[1\]: .* not the time'):
        conv.plan_step_from_msg(msg)
    msg.times_from_start = [0.0, math.nan, 2 / 3]
    with pytest.raises(MessageError, match=r'^step\.times_from_start\[1\]'):
        conv.plan_step_from_msg(msg)
    msg.times_from_start = []  # the Durations alone: within half a nanosecond
    back = conv.plan_step_from_msg(msg).trajectory
    assert abs(back.points[1].time_from_start - 1 / 3) <= 0.5e-9


def test_duration_uses_whole_nanoseconds() -> None:
    assert conv.duration_to_msg(1.5) == Duration(sec=1, nanosec=500_000_000)
    assert conv.duration_from_msg(Duration(sec=2, nanosec=1)) == 2.000000001
    assert conv.duration_to_msg(conv.duration_from_msg(Duration(sec=7, nanosec=3))) == Duration(
        sec=7, nanosec=3
    )


def _trajectory(points: int = 4) -> JointTrajectory:
    return JointTrajectory.from_arrays(
        [0.5 * i for i in range(points)], [[0.01 * i + j for j in range(7)] for i in range(points)]
    )


def test_bad_trajectories_name_point_and_field() -> None:
    msg = conv.trajectory_to_msg(_trajectory())
    msg.points[2].time_from_start = msg.points[1].time_from_start
    with pytest.raises(MessageError, match=r'^trajectory\.points\[2\]\.time_from_start: '):
        conv.trajectory_from_msg(msg)
    msg = conv.trajectory_to_msg(_trajectory())
    msg.joint_names[3] = 'l_elbow_flex_joint'
    with pytest.raises(MessageError, match=r'^trajectory\.joint_names: unknown joint'):
        conv.trajectory_from_msg(msg)
    msg = conv.trajectory_to_msg(_trajectory())
    msg.points[1].positions = [0.0] * 6
    with pytest.raises(MessageError, match=r'^trajectory\.points\[1\]\.positions: has 6'):
        conv.trajectory_from_msg(msg)
    msg = conv.trajectory_to_msg(_trajectory())
    msg.points[0].positions[0] = math.inf
    with pytest.raises(MessageError, match=r'^trajectory\.points\[0\]: must be finite'):
        conv.trajectory_from_msg(msg)


def test_plan_round_trip_and_grasp_point_convention() -> None:
    plan = Plan(
        '200000',
        (
            PlanStep(StepKind.PUSH, _trajectory(3), object_id=14),
            PlanStep(StepKind.PUSH, _trajectory(5), object_id=11),
            PlanStep(StepKind.RETRIEVE, _trajectory(6), grasp_index=2),
        ),
        seed=77,
        algorithm='m4m',
    )
    msg = conv.plan_to_msg(plan, ooi_id=8, grasp_candidate=4)
    assert [s.kind for s in msg.steps] == [0, 0, 1]
    assert [s.object_id for s in msg.steps] == [14, 11, 8]
    assert [s.grasp_index for s in msg.steps] == [-1, -1, 4]
    assert msg.steps[2].grasp_point_index == 3  # the gripper closes one point after opening
    assert (msg.scene_name, msg.algorithm, msg.seed) == ('200000', 'm4m', 77)
    assert conv.plan_from_msg(msg) == plan

    msg.steps[2].grasp_point_index = 0
    with pytest.raises(MessageError, match=r'^steps\[2\]\.grasp_point_index: must be >= 1'):
        conv.plan_from_msg(msg)
    msg.steps[2].grasp_point_index = 6
    with pytest.raises(MessageError, match=r'^steps\[2\]\.grasp_point_index'):
        conv.plan_from_msg(msg)
    msg = conv.plan_to_msg(plan)
    msg.steps[0].kind = 1
    msg.steps[0].grasp_point_index = 1
    with pytest.raises(MessageError, match=r'^steps: step 0 field kind'):
        conv.plan_from_msg(msg)


@pytest.mark.parametrize('kind', list(ViolationKind))
def test_violation_round_trip_for_every_kind(kind: ViolationKind) -> None:
    object_id = None if kind is ViolationKind.DISCONTINUOUS_TRAJECTORY else 3
    violation = Violation(kind, object_id, 1.25, 2, f'{kind.name} detail')
    msg = conv.violation_to_msg(violation)
    assert msg.kind == getattr(ViolationMsg, kind.name)
    assert msg.kind == kind.value - 1  # the message numbers from 0, the core from 1
    if kind is ViolationKind.SHELF_CONTACT:
        assert (msg.object_id, msg.other_id) == (ViolationMsg.ROBOT, 3)
    elif object_id is None:
        assert msg.object_id == ViolationMsg.ROBOT
    else:
        assert (msg.object_id, msg.other_id) == (3, ViolationMsg.NO_OBJECT)
    assert (msg.time, msg.step_index, msg.detail) == (1.25, 2, f'{kind.name} detail')
    assert conv.violation_from_msg(msg) == violation


def test_bad_violation_names_the_field() -> None:
    msg = conv.violation_to_msg(Violation(ViolationKind.TILT, 4, 0.5, 0, ''))
    msg.kind = 42
    with pytest.raises(MessageError, match=r'^violation\.kind: unknown constant 42'):
        conv.violation_from_msg(msg)


@FAST
@given(
    st.tuples(st.integers(1, 5), st.integers(1, 5), st.integers(1, 5)),
    st.data(),
    st.floats(0.001, 0.1),
)
def test_voxel_grid_round_trip_and_index_convention(
    shape: tuple[int, int, int], data: st.DataObject, resolution: float
) -> None:
    nx, ny, nz = shape
    occupied = tuple(
        sorted(data.draw(st.sets(st.integers(0, nx * ny * nz - 1), max_size=nx * ny * nz)))
    )
    grid = VoxelGrid((0.25, -1.0, 0.7), resolution, shape, occupied)
    msg = conv.voxel_grid_to_msg(grid)
    assert list(msg.occupied_indices) == sorted(set(msg.occupied_indices))
    # Independently: every message cell's centre is a core voxel centre, and vice versa.
    corner = np.array([msg.origin.x, msg.origin.y, msg.origin.z])
    sent = {
        (m % nx, (m // nx) % ny, m // (nx * ny)) for m in (int(v) for v in msg.occupied_indices)
    }
    core = {tuple(int(v) for v in np.unravel_index(f, shape)) for f in occupied}
    assert sent == core
    for i, j, k in sent:
        centre = corner + (np.array([i, j, k]) + 0.5) * resolution
        np.testing.assert_allclose(
            centre, np.array(grid.origin) + np.array([i, j, k]) * resolution
        )
    back = conv.voxel_grid_from_msg(msg)
    assert (back.shape, back.resolution, back.occupied) == (grid.shape, grid.resolution, occupied)
    np.testing.assert_allclose(back.origin, grid.origin, rtol=0, atol=1e-12)


def test_bad_voxel_grids_name_the_field() -> None:
    msg = conv.voxel_grid_to_msg(VoxelGrid((0.0, 0.0, 0.0), 0.01, (2, 2, 2), (1, 5)))
    msg.occupied_indices = [5, 1]
    with pytest.raises(MessageError, match=r'^ngr\.occupied_indices: must be ascending'):
        conv.voxel_grid_from_msg(msg)
    msg.occupied_indices = [1, 8]
    with pytest.raises(MessageError, match=r'^ngr\.occupied_indices: index 8 is outside'):
        conv.voxel_grid_from_msg(msg)
    msg.resolution = 0.0
    with pytest.raises(MessageError, match=r'^ngr\.resolution'):
        conv.voxel_grid_from_msg(msg)


@FAST
@given(st.lists(st.tuples(st.integers(-120, 120), st.integers(-120, 120)), min_size=1), poses)
def test_mapf_path_round_trip(cells: list[tuple[int, int]], start: Pose) -> None:
    path = AgentPath(12, start, tuple(cells), cost=3.5)
    msg = conv.mapf_path_to_msg(path)
    assert msg.cell_size == GRID_RESOLUTION
    assert msg.moved == (cells[0] != cells[-1])
    assert conv.mapf_path_from_msg(msg, start, cost=3.5) == path


def test_bad_mapf_paths_name_the_field() -> None:
    msg = conv.mapf_path_to_msg(AgentPath(3, Pose(), ((1, 2), (2, 2))))
    msg.moved = False
    with pytest.raises(MessageError, match=r'^path\.moved: is False, but the first and last'):
        conv.mapf_path_from_msg(msg, Pose())
    msg.moved = True
    msg.cells_y = [2]
    with pytest.raises(MessageError, match=r'^path\.cells_y: cells_x and cells_y need'):
        conv.mapf_path_from_msg(msg, Pose())
    msg.cells_y = [2, 2]
    msg.cell_size = 0.05
    with pytest.raises(MessageError, match=r'^path\.cell_size'):
        conv.mapf_path_from_msg(msg, Pose())


def test_statistics_round_trip_of_the_sent_fields() -> None:
    stats = M4MStats(
        planning_time=12.5,
        retrieval_time=1.25,
        mapf_time=0.5,
        push_planning_time=3.0,
        simulation_time=6.75,
        cbs_calls=4,
        retrieval_calls=9,
        pushes_planned=30,
        pushes_probed=16,
        pushes_simulated=17,
        pushes_committed=2,
        pushes_undone=1,
        iterations=3,
    )
    msg = conv.statistics_to_msg(stats)
    assert (msg.planning_time, msg.cbs_calls, msg.pushes_committed) == (12.5, 4, 2)
    assert conv.statistics_from_msg(msg) == replace(
        stats, retrieval_calls=0, pushes_planned=0, pushes_probed=0, pushes_undone=0
    )
