"""PlanRetrieval on reference level-0 scenes, validated with the exact (FCL) arm checker."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from m4m_core.collision.arm_exact import ExactArmChecker
from m4m_core.collision.arm_world import ArmCollisionOptions, Attachment
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import Plan, PlanStep, StepKind
from m4m_core.planning.cartesian import PoseJacobianKinematics, rotation_vector, straight_line
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.retrieval import RetrievalPlannerImpl, RetrievalResult
from m4m_core.planning.retrieval_exit import SHELF_FRONT_X
from m4m_core.planning.retrieval_options import RetrievalOptions
from m4m_core.planning.status import PlanningStatus
from m4m_core.planning.trajectory import TimingOptions
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import ARM_JOINTS, ARM_LIMITS, GRASP_FRAME, HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import Scene
from m4m_core.sim.execution import distance_to_object
from m4m_core.sim.validator import Validator
from m4m_core.wiring import ArmCollisionWorld, NumericIK

HOME = np.array(HOME_ARM_POSITIONS)
VELOCITY_LIMITS = np.array([lim.velocity for lim in ARM_LIMITS])
SCENES = ('000002', '000010', '000021')


def planner() -> RetrievalPlannerImpl:
    return RetrievalPlannerImpl(default_arm(), NumericIK(), ArmCollisionWorld())


def retrieve(scene: Scene, seed: int = 0) -> RetrievalResult:
    obstacles = frozenset(o.id for o in scene.immovables)
    return planner().plan_retrieval(
        scene, obstacles, HOME, Deadline(30.0), np.random.default_rng(seed)
    )


@pytest.fixture(scope='module')
def results() -> dict[str, tuple[Scene, RetrievalResult]]:
    return {
        sid: (scene, retrieve(scene)) for sid in SCENES for scene in [load_reference_scene(sid)]
    }


def positions(result: RetrievalResult) -> np.ndarray:
    assert result.trajectory is not None
    return np.array(
        [result.trajectory.arm_positions(i) for i in range(len(result.trajectory.points))]
    )


@pytest.mark.parametrize('scene_id', SCENES)
def test_retrieval_succeeds_from_home_and_respects_limits(results, scene_id: str) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    scene, result = results[scene_id]
    assert result.status is PlanningStatus.SUCCESS, result.message
    assert result.trajectory is not None
    assert result.trajectory.joint_names == ARM_JOINTS
    q = positions(result)
    np.testing.assert_allclose(q[0], HOME)
    assert JointSpace.pr2_right_arm().within_limits(q)
    # Returned home at the end (continuous joints modulo 2π).
    end = JointSpace.pr2_right_arm().difference(q[-1], HOME)
    assert np.abs(end).max() < 1e-6
    # Timing: no joint exceeds 30 % of its velocity limit (plus rounding) on the transits, the
    # approach to the pre-grasp and the return home from in front of the shelf, and 10 % on
    # the rest; both transits go faster than 10 % somewhere (the 2° waypoints' 0.05 s floor
    # caps them at about 20 %).
    assert result.grasp is not None
    at_pregrasp = np.abs(JointSpace.pr2_right_arm().difference(q, result.grasp.q_pregrasp))
    pregrasp = int(np.flatnonzero(at_pregrasp.max(axis=1) < 1e-9)[0])
    times = np.array([p.time_from_start for p in result.trajectory.points])
    ratios = (np.abs(np.diff(q, axis=0)) / np.diff(times)[:, None] / VELOCITY_LIMITS).max(axis=1)
    slow, transit = TimingOptions().speed_fraction, RetrievalOptions().transit_speed_fraction
    assert transit == pytest.approx(0.3)
    assert ratios.max() <= transit * (1 + 1e-6)
    fast = np.flatnonzero(ratios > slow * (1 + 1e-6))
    assert fast[0] < pregrasp and fast[-1] > result.attach_index
    arm = default_arm()
    held = np.linalg.inv(arm.fk(q[result.attach_index], GRASP_FRAME)) @ scene.ooi.pose.matrix()
    ooi_x = np.array([(arm.fk(q[k], GRASP_FRAME) @ held)[0, 3] for k in fast])
    assert np.all((fast < pregrasp) | ((fast > result.attach_index) & (ooi_x < SHELF_FRONT_X)))


OPEN = 0.5
"""Finger angle the validator opens the gripper to (0.5 rad/s for 1 s), rad."""


@pytest.mark.parametrize('scene_id', SCENES)
def test_gripper_opens_clear_of_the_ooi_and_closes_at_the_grasp(results, scene_id: str) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    scene, result = results[scene_id]
    q = positions(result)
    g = result.grasp_index
    assert 0 < g < len(q) - 2
    assert result.attach_index == g + 1
    kin = default_arm()
    at_grasp = kin.fk(q[g + 1], GRASP_FRAME)
    centre = np.asarray(scene.ooi.pose.position)
    # Grasp frame on the approach line through the OoI centre, at most `beyond_centre` past
    # it, and within the validator's grasp tolerance (3 cm) of the object.
    yaw_axis = at_grasp[:3, 0]
    offset = at_grasp[:3, 3] - centre
    assert np.dot(offset, yaw_axis) <= RetrievalOptions().grasp.beyond_centre + 1e-3
    assert abs(np.cross(yaw_axis, offset)[2]) < 3e-3
    assert distance_to_object(at_grasp[:3, 3].tolist(), scene.ooi, scene.ooi.pose) <= 0.03
    assert scene.ooi.world_aabb()[0][2] < at_grasp[2, 3] < scene.ooi.world_aabb()[1][2]
    # The opening state lies on the move in, before the grasp, same height and orientation.
    at_open = kin.fk(q[g], GRASP_FRAME)
    back = at_grasp[:3, 3] - at_open[:3, 3]
    assert np.dot(back, yaw_axis) > 0.01
    assert np.linalg.norm(np.cross(back, yaw_axis)) < 3e-3
    np.testing.assert_allclose(at_open[:3, :3], at_grasp[:3, :3], atol=0.02)
    # Closed there, and opened there, the gripper touches nothing, the OoI included.
    everything = frozenset(o.id for o in scene.objects)
    closed = ExactArmChecker(scene, ArmCollisionOptions(object_ids=everything))
    opened = ExactArmChecker(scene, ArmCollisionOptions(object_ids=everything, finger_angle=OPEN))
    assert not closed.in_collision(q[g][None])[0]
    assert not opened.in_collision(q[g][None])[0]
    # Open at the grasp state, the gripper does not touch the OoI either (it would shove it).
    assert not opened.in_collision(q[g + 1][None])[0]


@pytest.mark.parametrize('scene_id', SCENES)
def test_trajectory_is_free_under_the_exact_checker(results, scene_id: str) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    scene, result = results[scene_id]
    q = positions(result)
    space = JointSpace.pr2_right_arm()
    dense = [q[:1]] + [space.interpolate(a, b, np.radians(0.5)) for a, b in itertools.pairwise(q)]
    # Index of each dense state's source segment, to split the phases.
    segment = np.concatenate([[0]] + [np.full(len(d), i) for i, d in enumerate(dense[1:])])
    states = np.vstack(dense)
    shelf = frozenset(o.id for o in scene.shelf_parts)
    others = shelf | frozenset(o.id for o in scene.obstacles)
    g = result.grasp_index
    # Up to the opening state the closed gripper touches nothing, not even the OoI.
    before = ExactArmChecker(scene, ArmCollisionOptions(object_ids=others | {scene.ooi_id}))
    assert not before.in_collision(states[segment < g]).any()
    # The open gripper moves in to the grasp without touching anything, the OoI included.
    moving_in = ExactArmChecker(
        scene, ArmCollisionOptions(object_ids=others | {scene.ooi_id}, finger_angle=OPEN)
    )
    assert not moving_in.in_collision(states[segment == g]).any()
    held_at = Pose.from_matrix(
        np.linalg.inv(default_arm().fk(q[g + 1], GRASP_FRAME)) @ scene.ooi.pose.matrix()
    )
    carrying = ExactArmChecker(
        scene,
        ArmCollisionOptions(
            object_ids=others, attached=Attachment(scene.ooi, GRASP_FRAME, held_at)
        ),
    )
    # From the end of the lift on, the held OoI (and arm) are free too.
    lift_end = (
        g
        + 2
        + np.argmax(default_arm().fk(q[g + 2 :], GRASP_FRAME)[:, 2, 3] >= at_z(q, g + 1) + 1e-3)
    )
    assert not carrying.in_collision(states[segment >= lift_end]).any()


def at_z(q: np.ndarray, index: int) -> float:
    return float(default_arm().fk(q[index], GRASP_FRAME)[2, 3])


def test_same_seed_same_plan() -> None:
    scene = load_reference_scene('000005')
    first, again = retrieve(scene, 4), retrieve(scene, 4)
    assert first.succeeded and again.succeeded
    assert first.grasp == again.grasp


def test_bad_requests_are_rejected() -> None:
    scene = load_reference_scene('000002')
    p = planner()
    rng = np.random.default_rng(0)
    unknown = p.plan_retrieval(scene, frozenset({77}), HOME, Deadline(5.0), rng)
    assert unknown.status is PlanningStatus.INVALID_INPUT
    assert '77' in unknown.message
    outside = HOME.copy()
    outside[1] = 3.0
    limits = p.plan_retrieval(scene, frozenset(), outside, Deadline(5.0), rng)
    assert limits.status is PlanningStatus.INVALID_INPUT
    assert 'soft limits' in limits.message


def test_expired_budget_gives_timeout() -> None:
    scene = load_reference_scene('000002')
    result = planner().plan_retrieval(
        scene, frozenset(), HOME, Deadline(0.0), np.random.default_rng(0)
    )
    assert result.status is PlanningStatus.TIMEOUT
    assert result.trajectory is None


# Straight-line moves (m4m_core.planning.cartesian) --------------------------------------------


def test_rotation_vector_is_scipys_bit_for_bit() -> None:
    rng = np.random.default_rng(21)
    matrices = []
    for angle in (0.0, 1e-12, 1e-7, 1e-4, 9.99e-4, 1e-3, 1.001e-3, 0.02, 0.5, 2.0, 3.1, math.pi):
        for _ in range(40):
            axis = rng.normal(size=3)
            r = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
            other = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
            matrices += [r, other @ r @ other.T]  # the second as a product, like FK errors
    matrices.append(matrices[7] + rng.normal(size=(3, 3)) * 1e-11)  # not quite orthonormal
    for matrix in matrices:
        expected = Rotation.from_matrix(matrix).as_rotvec()
        np.testing.assert_array_equal(rotation_vector(matrix), expected)
    with pytest.raises(ValueError, match='determinant'):
        rotation_vector(np.diag([1.0, 1.0, -1.0]))


class _FkAndJacobianOnly:
    """The arm's kinematics without `pose_and_jacobian`."""

    def __init__(self) -> None:
        self.arm = default_arm()

    def fk(self, q: np.ndarray, frame: str) -> np.ndarray:
        return self.arm.fk(q, frame)

    def jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        return self.arm.jacobian(q, frame)


def test_straight_line_is_the_same_from_pose_and_jacobian_as_from_fk_and_jacobian() -> None:
    arm, space = default_arm(), JointSpace.pr2_right_arm()
    assert isinstance(arm, PoseJacobianKinematics)
    assert not isinstance(_FkAndJacobianOnly(), PoseJacobianKinematics)
    start = np.array([-0.6, 0.3, -1.2, -1.3, 0.4, -0.6, 0.2])
    target = arm.fk(start, GRASP_FRAME)
    target[:3, 3] += (-0.08, 0.03, 0.05)
    one_pass = straight_line(arm, start, target, GRASP_FRAME, space)
    two_calls = straight_line(_FkAndJacobianOnly(), start, target, GRASP_FRAME, space)
    assert one_pass.reached and len(one_pass.states) > 5
    np.testing.assert_array_equal(one_pass.states, two_calls.states)
    np.testing.assert_allclose(arm.fk(one_pass.states[-1], GRASP_FRAME), target, atol=2e-3)


@pytest.mark.parametrize(
    'scene_id',
    [
        '000052',  # a box deeper than the palm leaves room for: the grasp stops short of it
        '000082',  # a box wider than the open fingertips: they close in front of it
        '000032',  # held in front of the fingertips, the box is still in the shelf at home
    ],
)
def test_retrieval_replays_in_simulation_and_brings_the_ooi_out(scene_id: str) -> None:
    # Each of these moved the OoI while the gripper moved in or closed, when the grasp frame
    # always went 2.5 cm past the centre; the held object then ended in the shelf.
    scene = load_reference_scene(scene_id)
    result = retrieve(scene)
    assert result.status is PlanningStatus.SUCCESS, result.message
    assert result.trajectory is not None
    assert result.grasp_index is not None
    step = PlanStep(StepKind.RETRIEVE, result.trajectory, grasp_index=result.grasp_index)
    with Validator(scene) as validator:
        report = validator.simulate_plan(Plan(scene=scene_id, steps=(step,)))
    assert report.violations == ()
    assert report.retrieved
    moved = np.subtract(report.final_poses[scene.ooi_id].position, scene.ooi.pose.position)
    assert moved[0] < -0.1


@pytest.mark.parametrize('scene_id', ['000002', '000005'])
def test_the_closing_fingers_leave_the_ooi_where_the_plan_carries_it(scene_id: str) -> None:
    # Cylinders the closing fingertips squeezed forward by 3.6 and 4.0 cm before the
    # validator's grasp held them, when the grasp frame went 2.5 cm past the centre: they
    # ended 4.0 and 4.6 cm from where the plan carried them (1.4 and 1.5 cm now, most of it
    # the arm's tracking error under the load).
    scene = load_reference_scene(scene_id)
    result = retrieve(scene)
    assert result.trajectory is not None and result.grasp_index is not None
    step = PlanStep(StepKind.RETRIEVE, result.trajectory, grasp_index=result.grasp_index)
    with Validator(scene) as validator:
        report = validator.simulate_plan(Plan(scene=scene_id, steps=(step,)))
    assert report.retrieved, report.violations
    q = positions(result)
    arm = default_arm()
    held_at = np.linalg.inv(arm.fk(q[result.attach_index], GRASP_FRAME)) @ scene.ooi.pose.matrix()
    planned = (arm.fk(q[-1], GRASP_FRAME) @ held_at)[:3, 3]
    simulated = np.asarray(report.final_poses[scene.ooi_id].position)
    assert np.linalg.norm(simulated - planned) < 0.02


def test_a_retrieval_ends_where_the_object_is_out_when_home_would_leave_it_in() -> None:
    scene = load_reference_scene('000032')
    result = retrieve(scene)
    assert result.status is PlanningStatus.SUCCESS, result.message
    q = positions(result)
    end = JointSpace.pr2_right_arm().difference(q[-1], HOME)
    assert np.abs(end).max() > 0.05
    held_at = np.linalg.inv(default_arm().fk(q[result.attach_index], GRASP_FRAME))
    at_end = default_arm().fk(q[-1], GRASP_FRAME) @ held_at @ scene.ooi.pose.matrix()
    assert at_end[0, 3] <= 0.48 - RetrievalOptions().extraction_clearance + 1e-9


def test_the_grasp_stops_before_the_open_gripper_meets_the_ooi_s_neighbours() -> None:
    # 000087: the open fingers pass immovables beside and behind the OoI. Taken to its full
    # depth the grasp had no collision-free solution at any yaw (NO_GRASP).
    scene = load_reference_scene('000087')
    result = retrieve(scene)
    assert result.status is PlanningStatus.SUCCESS, result.message
    q = positions(result)
    neighbours = frozenset(o.id for o in scene.immovables) - {scene.ooi_id}
    opened = ExactArmChecker(
        scene, ArmCollisionOptions(object_ids=neighbours, padding=0.004, finger_angle=OPEN)
    )
    assert not opened.in_collision(q[result.grasp_index + 1][None])[0]


def test_a_blocked_straight_retreat_gives_way_to_a_level_path_home() -> None:
    # 300011: every straight extraction of the OoI (toward -x and back along the approach)
    # takes it into immovable 7 or 8; the reference searched the extraction in joint space
    # with the held object's roll and pitch within 5°. Its movables are left out here, as
    # π̂ treats them (they would be in the replay's way).
    full = load_reference_scene('300011')
    scene = full.with_objects(o for o in full.objects if not o.is_movable)
    obstacles = frozenset(o.id for o in scene.immovables)
    straight = RetrievalPlannerImpl(
        default_arm(), NumericIK(), ArmCollisionWorld(), RetrievalOptions(level_extraction=False)
    ).plan_retrieval(scene, obstacles, HOME, Deadline(30.0), np.random.default_rng(0))
    assert straight.status is PlanningStatus.NO_RETRIEVAL_PATH
    assert 'extraction out of the shelf' in straight.message
    result = retrieve(scene)
    assert result.status is PlanningStatus.SUCCESS, result.message
    assert result.trajectory is not None
    q = positions(result)
    space = JointSpace.pr2_right_arm()
    np.testing.assert_allclose(space.difference(q[-1], HOME), 0.0, atol=1e-6)
    # From the end of the lift on, the held OoI stays level and clear (exact checker).
    g = result.grasp_index
    arm = default_arm()
    lift_end = (
        g + 2 + int(np.argmax(arm.fk(q[g + 2 :], GRASP_FRAME)[:, 2, 3] >= at_z(q, g + 1) + 1e-3))
    )
    carried = np.vstack(
        [space.interpolate(a, b, np.radians(0.5)) for a, b in itertools.pairwise(q[lift_end:])]
    )
    tilt = np.degrees(np.arccos(np.clip(arm.fk(carried, GRASP_FRAME)[:, 2, 2], -1.0, 1.0)))
    assert tilt.max() <= 5.0
    held_at = Pose.from_matrix(
        np.linalg.inv(arm.fk(q[g + 1], GRASP_FRAME)) @ scene.ooi.pose.matrix()
    )
    others = frozenset(o.id for o in scene.obstacles) | frozenset(o.id for o in scene.shelf_parts)
    carrying = ExactArmChecker(
        scene,
        ArmCollisionOptions(
            object_ids=others, attached=Attachment(scene.ooi, GRASP_FRAME, held_at)
        ),
    )
    assert not carrying.in_collision(carried).any()
    step = PlanStep(StepKind.RETRIEVE, result.trajectory, grasp_index=g)
    with Validator(scene) as validator:
        report = validator.simulate_plan(Plan(scene='300011', steps=(step,)))
    assert report.violations == ()
    assert report.retrieved


class _SlabInTheWay:
    """The project's collision world, plus a slab in front of the OoI that the carried states
    (and only they) collide with, attributed to object `blame`."""

    def __init__(self, x_range: tuple[float, float], blame: int) -> None:
        self.inner = ArmCollisionWorld()
        self.x_range = x_range
        self.blame = blame

    def checker(self, scene: Scene, obstacle_ids: frozenset[int], attached):  # type: ignore[no-untyped-def]  # a test double; the port's Protocol gives the types
        inner = self.inner.checker(scene, obstacle_ids, attached)
        if attached is None:
            return inner
        low, high = self.x_range
        blame = self.blame

        class Checker:
            def in_collision(self, q_batch: np.ndarray) -> np.ndarray:
                x = default_arm().fk(np.atleast_2d(q_batch), GRASP_FRAME)[:, 0, 3]
                return ((x >= low) & (x <= high)) | inner.in_collision(q_batch)

            def colliding_objects(self, q: np.ndarray) -> frozenset[int]:
                x = default_arm().fk(q, GRASP_FRAME)[0, 3]
                return frozenset({blame}) if low <= x <= high else inner.colliding_objects(q)

        return Checker()


@pytest.mark.parametrize('blame', ['movable', 'immovable'])
def test_a_level_extraction_is_searched_only_where_no_push_can_free_the_way(blame: str) -> None:
    # 100000: a slab across the straight retreats, 3-6 cm in front of the OoI. Blamed on a
    # movable object, pushing it is the M4M loop's job; blamed on an immovable, the planner
    # searches the level extraction (which the slab, up to the shelf's top, also blocks).
    scene = load_reference_scene('100000')
    movable = scene.movables[0].id
    culprit = movable if blame == 'movable' else scene.obstacles[0].id
    x = scene.ooi.pose.position[0]
    planner = RetrievalPlannerImpl(
        default_arm(),
        NumericIK(),
        _SlabInTheWay((x - 0.06, x - 0.03), culprit),
        RetrievalOptions(max_grasps=3, level_iterations=20),
        open_collision=ArmCollisionWorld().with_finger_angle(0.5, 0.0),
    )
    obstacles = frozenset(o.id for o in scene.immovables)
    result = planner.plan_retrieval(
        scene, obstacles, HOME, Deadline(60.0), np.random.default_rng(0)
    )
    assert result.status is PlanningStatus.NO_RETRIEVAL_PATH
    assert f'hits [{culprit}]' in result.message
    assert ('level extraction home' in result.message) is (blame == 'immovable')
