"""The PyBullet validator with the real PR2 URDF: violations, pushes, retrieval, determinism.

Trajectories move the tool along a straight lane into the shelf (see `sim_scenes`); each
scenario is checked against a control (the same motion without the object involved) or against
a quantity computed independently of the constraint checker (final poses).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import replace

import numpy as np
import pytest
from sim_scenes import (
    LANE_Y,
    OOI_ID,
    PUSH_Z,
    box,
    cylinder,
    displacement,
    lane_configurations,
    lane_push,
    lane_retrieval,
    lane_scene,
    shelf_objects,
    still,
)

from m4m_core.geometry import Pose, tilt_angle
from m4m_core.plan.errors import PlanError
from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.robot.pr2 import ARM_LIMITS, HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, Scene, SceneObject
from m4m_core.scene.shelf import FLOOR_TOP_Z
from m4m_core.sim.constraints import (
    ConstraintChecker,
    ConstraintOptions,
    Violation,
    ViolationKind,
)
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.report import PushStatus, SimulationStatus
from m4m_core.sim.scripted import timed_trajectory, tool_line
from m4m_core.sim.validator import Validator
from m4m_core.sim.world import TIME_STEP, SimWorld

FAR = 8
"""Id of a movable box far from the lane in every lane scene."""
LANE_END = 0.60


def _far_box() -> SceneObject:
    return box(FAR, ObjectKind.MOVABLE, 0.9, -0.2, (0.03, 0.03, 0.09))


def _push(trajectory: JointTrajectory, object_id: int = FAR) -> PlanStep:
    return PlanStep(StepKind.PUSH, trajectory, object_id=object_id)


def _kinds(violations: Iterable[Violation]) -> set[tuple[ViolationKind, int | None]]:
    return {(v.kind, v.object_id) for v in violations}


@pytest.fixture(scope='module')
def free_lane() -> Iterator[Validator]:
    """The lane holds nothing; only the OoI (back right) and a far movable box."""
    validator = Validator(lane_scene(_far_box()))
    yield validator
    validator.close()


@pytest.fixture(scope='module')
def push_lane() -> Iterator[Validator]:
    """A low-friction movable cylinder (id 7) in the lane, 3 cm ahead of the tool."""
    pushed = cylinder(7, ObjectKind.MOVABLE, 0.55, LANE_Y, 0.05, 0.15)
    pushed = replace(pushed, friction=0.4)
    validator = Validator(lane_scene(pushed, _far_box()))
    yield validator
    validator.close()


def test_free_lane_sweep_reports_nothing(free_lane: Validator) -> None:
    report = free_lane.run([_push(lane_push(LANE_END, speed=0.1))])
    assert report.violations == ()
    assert report.status is SimulationStatus.OK and report.ok
    moved = {k: displacement(p, free_lane.scene[k].pose) for k, p in report.final_poses.items()}
    assert max(moved.values()) < 1e-3
    # 1.3 s of motion (13 segments of 0.1 s) plus the 2 s settle.
    assert report.steps_executed == 13 * 24 + 480
    assert report.simulated_time == pytest.approx(report.steps_executed / 240)


def test_driving_into_an_immovable_reports_its_contact() -> None:
    obstacle = box(7, ObjectKind.IMMOVABLE, 0.58, LANE_Y, (0.03, 0.03, 0.09))
    step = _push(lane_push(LANE_END, speed=0.1))
    with Validator(lane_scene(obstacle, _far_box())) as validator:
        report = validator.run([step])
        first = validator.run([step], stop_at_first=True)
    contacts = [v for v in report.violations if v.kind is ViolationKind.IMMOVABLE_CONTACT]
    assert [v.object_id for v in contacts] == [7]
    assert contacts[0].step_index == 0
    # The tool starts 8 cm before the obstacle's face and moves at 0.1 m/s: no contact before
    # ~0.8 s minus the gripper's reach beyond the tool frame.
    assert 0.3 < contacts[0].time < 1.3
    assert not report.ok and report.status is SimulationStatus.VIOLATION
    assert first.stopped_early and len(first.violations) == 1
    assert first.violations[0] == report.violations[0]
    assert first.steps_executed < report.steps_executed


def test_knocking_a_tall_object_over_reports_tilt() -> None:
    tall = box(7, ObjectKind.MOVABLE, 0.56, LANE_Y, (0.015, 0.03, 0.15), mass=0.1)
    scene = lane_scene(tall, _far_box())
    step = _push(lane_push(0.62, speed=0.6, z=0.95), object_id=7)
    with Validator(scene) as validator:
        report = validator.run([step])
    tilts = [v for v in report.violations if v.kind is ViolationKind.TILT]
    assert [v.object_id for v in tilts] == [7]
    final_tilt = tilt_angle(tall.pose.orientation, report.final_poses[7].orientation)
    assert final_tilt > math.radians(25)
    assert {v.object_id for v in report.violations} == {7}


def _pose_oracle(
    world: SimWorld, spawn: dict[int, Pose], options: ConstraintOptions
) -> dict[tuple[ViolationKind, int], int]:
    """Per (tilt or fall, object): the first step of `world` whose pose breaks the limit."""
    first: dict[tuple[ViolationKind, int], int] = {}
    for oid, pose in world.object_poses().items():
        if oid not in spawn:
            continue
        tilted = tilt_angle(spawn[oid].orientation, pose.orientation) > options.max_tilt
        fallen = pose.position[2] < options.fall_height
        for kind, broken in ((ViolationKind.TILT, tilted), (ViolationKind.FELL_OFF_SHELF, fallen)):
            if broken:
                first.setdefault((kind, oid), world.steps_taken)
    return first


def test_poses_read_only_near_a_limit_find_the_violations_that_every_pose_shows() -> None:
    """The checker reads an object's pose only once its speeds could have brought it to the tilt
    or fall limit; an oracle reading every pose after every step finds the same first steps."""
    tall = box(7, ObjectKind.MOVABLE, 0.56, LANE_Y, (0.015, 0.03, 0.15), mass=0.1)
    edge = box(FAR, ObjectKind.MOVABLE, 0.485, -0.2, (0.03, 0.03, 0.09))
    scene = lane_scene(tall, edge)
    options = ConstraintOptions()
    spawn = {o.id: o.pose for o in scene.movables}
    with Validator(scene, constraints=options) as validator:
        world = validator.world
        step = world.step
        oracle: dict[tuple[ViolationKind, int], int] = {}

        def step_and_read_every_pose() -> None:
            step()
            for key, first in _pose_oracle(world, spawn, options).items():
                oracle.setdefault(key, first)

        world.step = step_and_read_every_pose  # type: ignore[method-assign]  # the test wraps the world step to record poses
        start = world.steps_taken
        report = validator.run([_push(lane_push(0.62, speed=0.6, z=0.95), object_id=7)])
        found = {
            (v.kind, v.object_id): round(v.time / TIME_STEP) + start
            for v in report.violations
            if v.kind in (ViolationKind.TILT, ViolationKind.FELL_OFF_SHELF)
        }
        assert found == oracle
        assert (ViolationKind.TILT, 7) in found
        # Teleports: the box laid on its side at rest must be seen tilted at once, and the tall
        # one put over the front edge of the floor topples off.
        spawn_orientations = {o.id: o.pose.orientation for o in scene.objects}
        checker = ConstraintChecker(world, options, spawn_orientations)
        world.reset_arm(HOME_ARM_POSITIONS, fingers=0.2)
        world.set_object_poses({7: tall.pose, FAR: edge.pose})
        start, seen = world.steps_taken, []
        oracle.clear()
        for count in range(300):
            if count == 60:
                oracle.clear()
                lying = Pose(
                    (0.9, -0.2, FLOOR_TOP_Z + 0.03), (math.sqrt(0.5), 0, 0, math.sqrt(0.5))
                )
                overhang = Pose((0.46, LANE_Y, FLOOR_TOP_Z + 0.15), tall.pose.orientation)
                world.set_object_poses({FAR: lying, 7: overhang})
            world.step()
            seen += checker.check((world.steps_taken - start) * TIME_STEP)
            if count == 59:
                assert not seen and not oracle
        found = {
            (v.kind, v.object_id): round(v.time / TIME_STEP) + start
            for v in seen
            if v.kind in (ViolationKind.TILT, ViolationKind.FELL_OFF_SHELF)
        }
        assert found == oracle
        assert found[ViolationKind.TILT, FAR] == start + 61
        assert (ViolationKind.FELL_OFF_SHELF, 7) in found


def test_speed_checks_can_be_disabled() -> None:
    tall = box(7, ObjectKind.MOVABLE, 0.56, LANE_Y, (0.015, 0.03, 0.15), mass=0.1)
    step = _push(lane_push(0.62, speed=0.6, z=0.95), object_id=7)
    options = ConstraintOptions(check_linear_speed=False, check_angular_speed=False)
    with Validator(lane_scene(tall, _far_box()), constraints=options) as validator:
        kinds = {v.kind for v in validator.run([step]).violations}
    assert kinds == {ViolationKind.TILT}


def test_pressing_into_the_shelf_floor_reports_shelf_contact(free_lane: Validator) -> None:
    start = lane_configurations(LANE_END)[-1]
    down = tool_line(
        (LANE_END, LANE_Y, PUSH_Z),
        (LANE_END, LANE_Y, 0.74),
        seed_q=start,
        rng=np.random.default_rng(1),
    )
    report = free_lane.run([_push(timed_trajectory(down, [0.1] * (len(down) - 1)))])
    assert (ViolationKind.SHELF_CONTACT, 1) in _kinds(report.violations)
    assert all(v.kind is ViolationKind.SHELF_CONTACT for v in report.violations)


@pytest.mark.parametrize('maximal', [False, True], ids=['reduced', 'maximal'])
def test_holding_still_in_a_level_3_scene_moves_nothing(maximal: bool) -> None:
    scene = load_reference_scene('300000')
    assert scene.level == 15
    execution = ExecutionOptions(maximal_coordinates=maximal)
    with Validator(scene, execution=execution) as validator:
        report = validator.run([_push(still(HOME_ARM_POSITIONS, 0.5), scene.movables[0].id)])
    assert report.violations == ()
    assert set(report.final_poses) == {
        o.id for o in scene.objects if o.kind is not ObjectKind.SHELF
    }
    assert max(displacement(p, scene[k].pose) for k, p in report.final_poses.items()) < 1e-3


def test_a_push_moves_the_pushed_object_and_nothing_else(push_lane: Validator) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    report = push_lane.run([_push(trajectory, 7)])
    assert report.violations == ()
    scene = push_lane.scene
    before, after = scene[7].pose, report.final_poses[7]
    assert displacement(before, after) > 0.01
    assert after.position[0] > before.position[0] + 0.01  # pushed along +x, into the shelf
    assert abs(after.position[1] - before.position[1]) < 0.02
    assert after != before
    for oid in (OOI_ID, FAR):
        assert displacement(report.final_poses[oid], scene[oid].pose) < 1e-3
    outcome = push_lane.simulate_push({}, trajectory.arm_positions(0), trajectory, 7)
    assert outcome.status is PushStatus.VALID and outcome.valid
    assert outcome.displacement == pytest.approx(displacement(before, after), abs=1e-9)
    assert outcome.poses == report.final_poses


def test_a_push_that_moves_nothing_is_not_valid(free_lane: Validator) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    outcome = free_lane.simulate_push({}, trajectory.arm_positions(0), trajectory, FAR)
    assert outcome.status is PushStatus.NOT_MOVED and not outcome.valid
    assert outcome.displacement < 1e-3


def test_simulate_push_is_bit_identical(push_lane: Validator) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    start = trajectory.arm_positions(0)
    scene = push_lane.scene
    shifted = {7: scene[7].pose.with_position(0.54, LANE_Y + 0.01, scene[7].pose.position[2])}
    first = push_lane.simulate_push(shifted, start, trajectory, 7)
    other = push_lane.simulate_push({}, start, trajectory, 7)
    again = push_lane.simulate_push(shifted, start, trajectory, 7)
    assert again.poses == first.poses  # exact float equality, after an unrelated rollout
    assert other.poses[7] != first.poses[7]  # the given start poses were used
    with Validator(scene) as fresh:
        assert fresh.simulate_push(shifted, start, trajectory, 7).poses == first.poses


def test_a_jump_between_trajectories_is_a_discontinuity(free_lane: Validator) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    report = free_lane.run([_push(trajectory), _push(still(HOME_ARM_POSITIONS, 0.1))])
    assert [(v.kind, v.step_index) for v in report.violations] == [
        (ViolationKind.DISCONTINUOUS_TRAJECTORY, 1)
    ]
    outcome = free_lane.simulate_push({}, HOME_ARM_POSITIONS, trajectory, FAR)
    assert outcome.status is PushStatus.VIOLATION
    assert outcome.violations[0].kind is ViolationKind.DISCONTINUOUS_TRAJECTORY


def test_a_last_push_that_leaves_the_arm_off_its_end_is_a_discontinuity() -> None:
    # The shoulder pan's last waypoint lies 0.2 rad past its hard limit (turning away from the
    # shelf): the joint limit holds the settled arm back, so a plan continuing from that
    # waypoint would start off the arm.
    beyond = (ARM_LIMITS[0].lower - 0.2, *HOME_ARM_POSITIONS[1:])
    blocked = timed_trajectory([HOME_ARM_POSITIONS, beyond], [1.0])
    steps = [_push(still(HOME_ARM_POSITIONS, 0.5)), _push(blocked)]
    reports = []
    with Validator(lane_scene(_far_box())) as validator:
        for _ in range(2):  # the second run resumes from the snapshot after both pushes
            reports.append(validator.run(steps))
        assert validator.resumed_runs == 1
        assert validator.run(steps[:1]).ok  # a push that ends where it should
    with Validator(lane_scene(_far_box()), max_snapshots=0) as fresh:
        reports.append(fresh.run(steps))
    for report in reports:
        assert [(v.kind, v.step_index) for v in report.violations] == [
            (ViolationKind.DISCONTINUOUS_TRAJECTORY, 1)
        ]
        assert 'after the settle' in report.violations[0].detail
        assert 'r_shoulder_pan_joint' in report.violations[0].detail
    assert reports[0].violations == reports[1].violations == reports[2].violations


@pytest.mark.parametrize('maximal', [False, True], ids=['reduced', 'maximal'])
def test_retrieval_grasps_and_carries_the_ooi_out(maximal: bool) -> None:
    ooi = cylinder(OOI_ID, ObjectKind.IMMOVABLE, 0.57, LANE_Y, 0.03, 0.15)
    scene = Scene((*shelf_objects(), ooi, _far_box()), ooi_id=OOI_ID)
    step = PlanStep(StepKind.RETRIEVE, lane_retrieval(0.57), grasp_index=0)
    execution = ExecutionOptions(maximal_coordinates=maximal)
    with Validator(scene, execution=execution) as validator:
        report = validator.run([step])
    assert report.violations == ()
    assert report.retrieval_attempted and report.retrieved and report.ok
    assert report.final_poses[OOI_ID].position[0] < 0.43
    assert report.final_poses[OOI_ID].position[2] > 0.85  # held, not dropped


def test_closing_the_gripper_on_nothing_is_a_failed_grasp(free_lane: Validator) -> None:
    step = PlanStep(StepKind.RETRIEVE, lane_retrieval(0.57), grasp_index=0)
    report = free_lane.run([step])
    assert _kinds(report.violations) == {(ViolationKind.GRASP_FAILED, OOI_ID)}
    assert not report.retrieved and report.status is SimulationStatus.VIOLATION
    assert displacement(report.final_poses[OOI_ID], free_lane.scene.ooi.pose) < 1e-3


def test_pushing_an_unknown_or_immovable_object_is_bad_input(free_lane: Validator) -> None:
    trajectory = still(HOME_ARM_POSITIONS, 0.1)
    with pytest.raises(PlanError, match='pushed object 99 is not in the scene') as info:
        free_lane.run([_push(trajectory), _push(trajectory, 99)])
    assert info.value.location == 'step 1 field object_id'
    with pytest.raises(PlanError, match='is not movable'):
        free_lane.run([_push(trajectory, OOI_ID)])


def test_options_are_validated() -> None:
    with pytest.raises(ValueError, match='max_tilt'):
        ConstraintOptions(max_tilt=0.0)
    with pytest.raises(ValueError, match='max_linear_speed'):
        ConstraintOptions(max_linear_speed=-1.0)
    with pytest.raises(ValueError, match='settle_duration'):
        ExecutionOptions(settle_duration=-0.5)
    with pytest.raises(ValueError, match='finger_speed'):
        ExecutionOptions(finger_speed=0.0)
    assert ExecutionOptions().settle_steps == 480


def _box_between_the_fingers(kind: ObjectKind) -> tuple[Validator, ConstraintChecker]:
    """A validator with the tool at the lane's end and a box (id 7) through the open gripper.

    The box is wider (y) than the fingers' opening and taller than the gripper, so the fingers
    cut into it; with the arm held, the contact persists.
    """
    q = lane_configurations(LANE_END)[-1]
    with Validator(lane_scene(_far_box())) as probe:
        probe.world.reset_arm(q, fingers=0.2)
        grasp = probe.world.link_pose(probe.world.robot.grasp_link).position
    held = box(7, kind, grasp[0], grasp[1], (0.02, 0.06, 0.10), mass=5.0)
    validator = Validator(lane_scene(held, _far_box()))
    validator.world.reset_arm(q, fingers=0.2)
    spawn = {o.id: o.pose.orientation for o in validator.scene.objects if o.is_movable}
    spawn |= {o.id: o.pose.orientation for o in validator.scene.immovables}
    return validator, ConstraintChecker(validator.world, validator.constraints, spawn)


def _touching(validator: Validator, object_id: int) -> bool:
    """Robot-object contact seen directly in PyBullet (independent of the checker)."""
    world = validator.world
    points = world.client.getContactPoints(world.robot.body, world.body_of[object_id])
    return any(point[8] < 0.0 for point in points)


def test_robot_contact_after_the_grasp_is_a_wrong_object_grasped() -> None:
    validator, checker = _box_between_the_fingers(ObjectKind.MOVABLE)
    with validator:
        validator.world.step()
        assert _touching(validator, 7)
        # Before the grasp, touching a movable object is allowed.
        checker.configure(step_index=0, exempt=None, flag_other_robot_contacts=False)
        assert [v.kind for v in checker.check(0.1)] == []
        # After it, the OoI may touch the robot, any other object may not.
        checker.configure(step_index=1, exempt=OOI_ID, flag_other_robot_contacts=True)
        (violation,) = checker.check(0.2)
        assert (violation.kind, violation.object_id) == (ViolationKind.WRONG_OBJECT_GRASPED, 7)
        assert violation.step_index == 1 and violation.time == 0.2
        validator.world.step()
        assert _touching(validator, 7)
        assert checker.check(0.25) == []  # reported once per step
        # The grasped object itself is exempt.
        checker.configure(step_index=2, exempt=7, flag_other_robot_contacts=True)
        assert checker.check(0.3) == []


def test_robot_contact_with_an_immovable_is_reported_even_after_the_grasp() -> None:
    validator, checker = _box_between_the_fingers(ObjectKind.IMMOVABLE)
    with validator:
        validator.world.step()
        assert _touching(validator, 7)
        checker.configure(step_index=0, exempt=OOI_ID, flag_other_robot_contacts=True)
        assert _kinds(checker.check(0.1)) == {(ViolationKind.IMMOVABLE_CONTACT, 7)}


def test_fewer_solver_iterations_change_the_physics_but_not_the_checks(
    push_lane: Validator,
) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    fast = ExecutionOptions(solver_iterations=10)
    with Validator(push_lane.scene, execution=fast) as validator:
        assert validator.world.client.getPhysicsEngineParameters()['numSolverIterations'] == 10
        outcome = validator.simulate_push({}, trajectory.arm_positions(0), trajectory, 7)
        again = validator.simulate_push({}, trajectory.arm_positions(0), trajectory, 7)
    reference = push_lane.simulate_push({}, trajectory.arm_positions(0), trajectory, 7)
    assert outcome.status is reference.status is PushStatus.VALID
    assert outcome.poses != reference.poses  # a different solve ...
    assert outcome.displacement == pytest.approx(reference.displacement, abs=0.01)  # ... alike
    assert again.poses == outcome.poses  # still deterministic
    with pytest.raises(ValueError, match='solver_iterations'):
        ExecutionOptions(solver_iterations=0)


def _rest_then_push(
    scene: Scene, execution: ExecutionOptions, pushed: int
) -> tuple[Validator, list[PlanStep]]:
    """A validator and a plan: the arm waits 0.5 s (+ the 2 s settle), then sweeps the lane."""
    trajectory = lane_push(LANE_END, speed=0.1)
    wait = still(trajectory.arm_positions(0), 0.5)
    steps = [_push(wait, pushed), _push(trajectory, pushed)]
    return Validator(scene, execution=execution), steps


def test_sleeping_objects_wake_when_the_arm_reaches_them(push_lane: Validator) -> None:
    sleeping = ExecutionOptions(sleeping=True)
    validator, steps = _rest_then_push(push_lane.scene, sleeping, 7)
    with validator:
        pushed = validator.run(steps)
        assert validator.world.sleeping
    reference = push_lane.run(steps)
    assert pushed.violations == reference.violations == ()
    start = push_lane.scene[7].pose
    moved = displacement(pushed.final_poses[7], start)
    assert moved > 0.03  # the cylinder had rested 2.5 s (asleep) and was pushed all the same
    assert moved == pytest.approx(displacement(reference.final_poses[7], start), abs=0.01)
    obstacle = box(7, ObjectKind.IMMOVABLE, 0.58, LANE_Y, (0.03, 0.03, 0.09))
    validator, steps = _rest_then_push(lane_scene(obstacle, _far_box()), sleeping, FAR)
    with validator:
        contacts = {
            (v.kind, v.object_id, v.step_index)
            for v in validator.run(steps).violations
            if v.kind is ViolationKind.IMMOVABLE_CONTACT
        }
    assert contacts == {(ViolationKind.IMMOVABLE_CONTACT, 7, 1)}


@pytest.mark.parametrize(
    'execution',
    [
        ExecutionOptions(sleeping=True),
        ExecutionOptions(solver_residual_threshold=1e-3),
        ExecutionOptions(maximal_coordinates=False),
    ],
    ids=['sleeping', 'residual-threshold', 'multibodies'],
)
def test_speed_settings_change_the_physics_but_stay_deterministic(
    push_lane: Validator, execution: ExecutionOptions
) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    start = trajectory.arm_positions(0)
    pose = push_lane.scene[7].pose
    shifted = {7: pose.with_position(0.54, LANE_Y + 0.01, pose.position[2])}
    with Validator(push_lane.scene, execution=execution) as validator:
        first = validator.simulate_push(shifted, start, trajectory, 7)
        validator.simulate_push({}, start, trajectory, 7)
        again = validator.simulate_push(shifted, start, trajectory, 7)
    with Validator(push_lane.scene, execution=execution) as fresh:
        assert fresh.simulate_push(shifted, start, trajectory, 7).poses == first.poses
    reference = push_lane.simulate_push(shifted, start, trajectory, 7)
    assert again.poses == first.poses  # bit for bit, after an unrelated rollout
    assert first.status is reference.status is PushStatus.VALID
    assert first.displacement == pytest.approx(reference.displacement, abs=0.01)


def test_speed_settings_default_to_the_reference_and_are_validated() -> None:
    options = ExecutionOptions()
    assert options.sleeping is False
    assert options.maximal_coordinates is True  # ours; False: the reference's multibodies
    assert options.solver_residual_threshold == 1e-7  # PyBullet's default
    for bad in (0.0, -1e-7, 2.0, math.nan):
        with pytest.raises(ValueError, match='solver_residual_threshold must be'):
            ExecutionOptions(solver_residual_threshold=bad)
