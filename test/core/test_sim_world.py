"""The PyBullet world: bodies match the scene, the PR2's posture, poses and saved states."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet
import pytest
from matplotlib import image as mpl_image
from sim_scenes import LANE_Y, box, cylinder, lane_scene

from m4m_core.geometry import Pose
from m4m_core.render.snapshot import render_snapshot
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import (
    HOME_ARM_POSITIONS,
    LEFT_ARM_JOINTS,
    TOOL_FRAME,
    TORSO_JOINT,
    TORSO_POSITION,
)
from m4m_core.scene.model import ObjectKind, Shape
from m4m_core.sim.world import (
    DEFAULT_SOLVER_ITERATIONS,
    DEFAULT_SOLVER_RESIDUAL_THRESHOLD,
    TIME_STEP,
    SimWorld,
)
from m4m_core.sim.world_build import GROUND_FRICTION


@pytest.fixture(scope='module')
def world() -> Iterator[SimWorld]:
    scene = lane_scene(
        box(7, ObjectKind.MOVABLE, 0.6, LANE_Y, (0.03, 0.05, 0.09), mass=0.25, yaw=0.4),
        cylinder(8, ObjectKind.IMMOVABLE, 0.8, -0.3, 0.04, 0.18, mass=0.45),
    )
    sim = SimWorld(scene)
    yield sim
    sim.close()


@pytest.fixture(scope='module')
def multibody_world(world: SimWorld) -> Iterator[SimWorld]:
    """The same scene with the objects as one-body multibodies (the reference's physics)."""
    sim = SimWorld(world.scene, maximal_coordinates=False)
    yield sim
    sim.close()


def test_every_object_becomes_a_body_with_its_shape_mass_and_friction(
    world: SimWorld, multibody_world: SimWorld
) -> None:
    client = world.client
    assert set(world.body_of) == {o.id for o in world.scene.objects}
    for obj in world.scene.objects:
        body = world.body_of[obj.id]
        # PyBullet reports the collision shapes of multibodies only; the rigid bodies' are
        # the same (`test_maximal_coordinates_make_the_ground_and_objects_rigid_bodies`).
        (shape,) = multibody_world.client.getCollisionShapeData(
            multibody_world.body_of[obj.id], -1
        )
        mass, friction = client.getDynamicsInfo(body, -1)[:2]
        assert mass == pytest.approx(0.0 if obj.kind is ObjectKind.SHELF else obj.mass)
        assert friction == pytest.approx(obj.friction)
        if obj.shape is Shape.BOX:
            assert shape[2] == pybullet.GEOM_BOX
            assert shape[3] == pytest.approx([2 * h for h in obj.half_extents])
        else:
            assert shape[2] == pybullet.GEOM_CYLINDER
            assert shape[3][:2] == pytest.approx([obj.height, obj.half_extents[0]])
        position, orientation = client.getBasePositionAndOrientation(body)
        assert position == pytest.approx(obj.pose.position, abs=1e-12)
        assert orientation == pytest.approx(obj.pose.orientation, abs=1e-12)


def test_physics_settings(world: SimWorld) -> None:
    parameters = world.client.getPhysicsEngineParameters()
    assert parameters['fixedTimeStep'] == pytest.approx(TIME_STEP)
    assert parameters['gravityAccelerationZ'] == pytest.approx(-9.81)
    assert TIME_STEP == 1 / 240


def test_solver_iterations_default_to_the_reference_and_are_validated() -> None:
    scene = lane_scene()
    assert DEFAULT_SOLVER_ITERATIONS == 50
    for iterations in (DEFAULT_SOLVER_ITERATIONS, 12):
        sim = SimWorld(scene, solver_iterations=iterations)
        parameters = sim.client.getPhysicsEngineParameters()
        sim.close()
        assert parameters['numSolverIterations'] == iterations
    for bad in (0, 1001):
        with pytest.raises(ValueError, match=f'solver_iterations must be in .* got {bad}'):
            SimWorld(scene, solver_iterations=bad)


def test_solver_residual_threshold_is_validated() -> None:
    assert DEFAULT_SOLVER_RESIDUAL_THRESHOLD == 1e-7  # PyBullet's default
    for bad in (0.0, -1.0, 1.5):
        with pytest.raises(ValueError, match=f'solver_residual_threshold must be in .* {bad}'):
            SimWorld(lane_scene(), solver_residual_threshold=bad)


def _steps_with_a_new_pose(world: SimWorld, object_id: int, steps: int) -> list[bool]:
    """Per step, whether the object's pose changed in it."""
    changed = []
    for _ in range(steps):
        before = world.object_pose(object_id)
        world.step()
        changed.append(world.object_pose(object_id) != before)
    return changed


BODY_TYPE = 10
"""Index of the body type in ``getDynamicsInfo``: 1 a rigid body, 2 a multibody."""


def test_maximal_coordinates_make_the_ground_and_objects_rigid_bodies(
    world: SimWorld, multibody_world: SimWorld
) -> None:
    assert world.maximal_coordinates and not multibody_world.maximal_coordinates
    for sim, expected in ((world, 1), (multibody_world, 2)):
        for body in (sim.ground, *sim.body_of.values()):
            assert sim.client.getDynamicsInfo(body, -1)[BODY_TYPE] == expected
        assert sim.client.getDynamicsInfo(sim.robot.body, -1)[BODY_TYPE] == 2
    for obj in world.scene.objects:  # the same mass, friction and extents
        rigid, reference = world.body_of[obj.id], multibody_world.body_of[obj.id]
        assert world.client.getDynamicsInfo(rigid, -1)[:2] == pytest.approx(
            multibody_world.client.getDynamicsInfo(reference, -1)[:2]
        )
        assert np.asarray(world.client.getAABB(rigid)) == pytest.approx(
            np.asarray(multibody_world.client.getAABB(reference)), abs=1e-9
        )
    state = world.save_state()
    world.reset_arm(HOME_ARM_POSITIONS, fingers=0.2)
    start = world.object_pose(7)
    for _ in range(240):
        world.step()
    moved = math.dist(world.object_pose(7).position, start.position)
    world.restore_state(state)
    assert moved < 1e-4  # it rests


def test_a_world_in_maximal_coordinates_restores_its_state_whatever_ran_before() -> None:
    scene = lane_scene(box(7, ObjectKind.MOVABLE, 0.6, LANE_Y, (0.03, 0.05, 0.09)))
    worlds = [SimWorld(scene, maximal_coordinates=True) for _ in range(2)]
    try:
        rollouts = []
        for sim in worlds:
            sim.reset_arm(HOME_ARM_POSITIONS, fingers=0.2)
            state, saved = sim.save_state(), sim.motion_state()
            if sim is worlds[1]:  # a history: the box knocked about, then a restore
                sim.set_object_poses({7: scene[7].pose.with_position(0.62, LANE_Y, 0.9)})
                for _ in range(120):
                    sim.step()
                sim.restore_state(state)
                assert sim.motion_state() == saved
            sim.restore_state(state)
            for _ in range(240):
                sim.step()
            rollouts.append(sim.motion_state())
    finally:
        for sim in worlds:
            sim.close()
    assert rollouts[0] == rollouts[1]  # bit for bit


def test_only_a_sleeping_world_freezes_objects_after_2_s_of_rest(world: SimWorld) -> None:
    state = world.save_state()
    world.reset_arm(HOME_ARM_POSITIONS, fingers=0.2)
    awake = _steps_with_a_new_pose(world, 7, 720)
    world.restore_state(state)
    assert not world.sleeping and all(awake)  # resting bodies keep a tiny residual motion
    sleepy = SimWorld(world.scene, sleeping=True)
    sleepy.reset_arm(HOME_ARM_POSITIONS, fingers=0.2)
    changed = _steps_with_a_new_pose(sleepy, 7, 720)
    sleepy.close()
    assert all(changed[:400])  # still awake before 2 s of rest
    assert not any(changed[600:])  # asleep: frozen bit for bit


def test_restore_state_wakes_sleeping_objects_and_restarts_their_rest() -> None:
    scene = lane_scene(box(7, ObjectKind.MOVABLE, 0.6, LANE_Y, (0.03, 0.05, 0.09)))
    sleepy = SimWorld(scene, sleeping=True)
    sleepy.reset_arm(HOME_ARM_POSITIONS, fingers=0.2)
    state = sleepy.save_state()
    first = _steps_with_a_new_pose(sleepy, 7, 400), sleepy.object_pose(7)
    sleepy.restore_state(state)
    asleep = not any(_steps_with_a_new_pose(sleepy, 7, 720)[600:])
    sleepy.restore_state(state)
    again = _steps_with_a_new_pose(sleepy, 7, 400), sleepy.object_pose(7)
    sleepy.close()
    assert asleep
    assert all(first[0])
    assert again == first  # awake again, same rest timer: the same rollout bit for bit


def test_pr2_posture_and_tool_frame_agree_with_the_kinematics(world: SimWorld) -> None:
    client, body = world.client, world.robot.body
    joints = {
        client.getJointInfo(body, i)[1].decode(): i for i in range(client.getNumJoints(body))
    }
    assert client.getBasePositionAndOrientation(body)[0] == pytest.approx((0, 0, 0))
    assert client.getJointInfo(body, joints[TORSO_JOINT])[2] == pybullet.JOINT_FIXED
    assert not set(LEFT_ARM_JOINTS) & set(joints)  # folded into the torso
    # The rigid torso sits where the kinematics puts it at its rest position.
    placed = default_arm().tree_transforms({TORSO_JOINT: TORSO_POSITION})
    links = {
        client.getJointInfo(body, i)[12].decode(): i for i in range(client.getNumJoints(body))
    }
    expected_link = Pose.from_matrix(placed['torso_lift_link'])
    actual = world.link_pose(links['torso_lift_link'])
    assert actual.position == pytest.approx(expected_link.position, abs=1e-5)
    alignment = abs(float(np.dot(actual.orientation, expected_link.orientation)))
    assert alignment == pytest.approx(1.0, abs=1e-6)
    q = np.array(HOME_ARM_POSITIONS) + np.linspace(-0.2, 0.2, 7)
    world.reset_arm(tuple(q), fingers=0.2)
    assert world.arm_positions() == pytest.approx(q, abs=1e-12)
    assert world.finger_positions() == pytest.approx([0.2] * 4)
    expected = Pose.from_matrix(default_arm().fk(q, TOOL_FRAME))
    tool = world.link_pose(world.robot.tool_link)
    assert tool.position == pytest.approx(expected.position, abs=1e-5)
    dot = abs(float(np.dot(tool.orientation, expected.orientation)))
    assert dot == pytest.approx(1.0, abs=1e-6)


def test_set_object_poses_and_restore_state(world: SimWorld) -> None:
    state = world.save_state()
    before = world.object_poses()
    moved = Pose.from_xyz_rpy(0.62, -0.45, 0.86, yaw=1.0)
    world.set_object_poses({7: moved})
    assert world.object_pose(7).position == pytest.approx(moved.position, abs=1e-12)
    for _ in range(24):
        world.step()
    assert world.object_pose(7) != moved  # it settles onto the floor (it was 1 cm above)
    world.restore_state(state)
    assert world.object_poses() == before
    with pytest.raises(ValueError, match='shelf part'):
        world.set_object_poses({1: moved})


def test_resting_objects_stay_put(world: SimWorld) -> None:
    state = world.save_state()
    world.reset_arm(HOME_ARM_POSITIONS, fingers=0.2)
    before = world.object_poses()
    for _ in range(240):
        world.step()
    after = world.object_poses()
    world.restore_state(state)
    assert max(math.dist(before[k].position, after[k].position) for k in before) < 1e-3


def test_building_a_world_prints_nothing_on_stdout(capfd: pytest.CaptureFixture[str]) -> None:
    SimWorld(lane_scene()).close()
    assert capfd.readouterr().out == ''


def test_snapshot_shows_each_kind_in_its_colour(tmp_path: Path) -> None:
    scene = lane_scene(
        box(7, ObjectKind.MOVABLE, 0.6, LANE_Y, (0.05, 0.05, 0.09)),
        cylinder(8, ObjectKind.IMMOVABLE, 0.8, -0.3, 0.05, 0.18),
    )
    path = render_snapshot(scene, tmp_path / 'snap.png', width=160, height=120)
    rgb = mpl_image.imread(path)[:, :, :3]
    assert rgb.shape == (120, 160, 3)
    red, green, blue = rgb[:, :, 0], rgb[:, :, 1], rgb[:, :, 2]
    yellow = (red > 0.6) & (green > 0.55) & (blue < 0.3)
    reds = (red > 0.5) & (green < 0.2) & (blue < 0.2)
    blues = (blue > 0.5) & (red < 0.3) & (green < 0.45)
    assert yellow.sum() > 3 and reds.sum() > 3 and blues.sum() > 3


def test_nothing_collides_with_the_left_arm_while_the_right_arm_does() -> None:
    scene = lane_scene(box(7, ObjectKind.MOVABLE, 0.6, LANE_Y, (0.03, 0.03, 0.09), mass=0.25))
    world = SimWorld(scene)
    try:
        robot = world.robot
        world.reset_arm(HOME_ARM_POSITIONS, fingers=0.2)
        left_palm = Pose.from_matrix(default_arm().tree_transforms()['l_gripper_palm_link'])
        touching = {}
        for name, pose in (
            ('left', left_palm),
            ('right', world.link_pose(robot.moving_links[9])),
        ):
            world.set_object_poses({7: pose})
            pybullet.performCollisionDetection(physicsClientId=world.client_id)
            points = world.client.getContactPoints(robot.body, world.body_of[7])
            touching[name] = {p[3] for p in points}
        assert touching['left'] == set()
        assert touching['right']
    finally:
        world.close()


def test_the_ground_is_the_reference_plane_box_with_its_top_at_zero() -> None:
    world = SimWorld(lane_scene(box(7, ObjectKind.MOVABLE, 0.6, LANE_Y, (0.03, 0.05, 0.09))))
    try:
        world.set_object_poses({7: Pose((0.0, 1.5, 0.5), (0.0, 0.0, 0.0, 1.0))})
        for _ in range(480):
            world.step()
        bottom = world.object_pose(7).position[2] - world.scene[7].half_extents[2]
        assert bottom == pytest.approx(0.0, abs=1e-3)
        assert world.client.getDynamicsInfo(world.ground, -1)[1] == GROUND_FRICTION == 1.0
        low, high = world.client.getAABB(world.ground)
        assert high[2] == pytest.approx(0.0, abs=1e-9)
        assert low[2] < -1.0
    finally:
        world.close()
