"""The NGR contains the whole swept volume (arm and carried OoI) and nothing far from it."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from m4m_core.collision.arm_spheres import ArmSphereModel
from m4m_core.collision.arm_world import ArmCollisionOptions, Attachment
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ngr import NGR, NGROptions, build_ngr
from m4m_core.planning.retrieval import RetrievalPlannerImpl, RetrievalResult
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import GRASP_FRAME, HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.wiring import ArmCollisionWorld, NumericIK

OPTIONS = NGROptions()


def probe(point: np.ndarray, half: float = 0.004, shape: Shape = Shape.BOX) -> SceneObject:
    return SceneObject(
        id=500,
        shape=shape,
        kind=ObjectKind.MOVABLE,
        pose=Pose((float(point[0]), float(point[1]), float(point[2]))),
        half_extents=(half, half, half),
        mass=0.1,
        friction=1.0,
    )


@pytest.fixture(scope='module')
def swept() -> tuple[Scene, RetrievalResult, ArmSphereModel, Attachment, NGR]:
    scene = load_reference_scene('100000')
    kin = default_arm()
    planner = RetrievalPlannerImpl(kin, NumericIK(), ArmCollisionWorld())
    result = planner.plan_retrieval(
        scene,
        frozenset(o.id for o in scene.immovables),
        np.array(HOME_ARM_POSITIONS),
        Deadline(30.0),
        np.random.default_rng(2),
    )
    assert result.succeeded, result.message
    assert result.trajectory is not None
    q = np.array([p.positions for p in result.trajectory.points])
    spheres = ArmSphereModel(
        scene,
        ArmCollisionOptions(object_ids=frozenset(), virtual_table=False, self_collision=False),
    )
    held = Attachment(
        scene.ooi,
        GRASP_FRAME,
        Pose.from_matrix(
            np.linalg.inv(kin.fk(q[result.grasp_index], GRASP_FRAME)) @ scene.ooi.pose.matrix()
        ),
    )
    ngr = build_ngr(q, spheres, kin, held, result.attach_index, OPTIONS)
    return scene, result, spheres, held, ngr


def in_bounds(point: np.ndarray) -> bool:
    return bool(
        np.all(point > np.asarray(OPTIONS.bounds_min) + 0.01)
        and np.all(point < np.asarray(OPTIONS.bounds_max) - 0.01)
    )


def test_objects_anywhere_on_the_swept_arm_are_inside(swept) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    _scene, result, spheres, _, ngr = swept
    q = np.array([p.positions for p in result.trajectory.points])
    rng = np.random.default_rng(0)
    space = JointSpace.pr2_right_arm()
    checked = 0
    for _ in range(400):
        k = int(rng.integers(len(q) - 1))
        state = q[k] + rng.uniform() * space.difference(q[k], q[k + 1])  # between waypoints
        centres = spheres.sphere_centres(state[None])[0]
        s = int(rng.integers(len(centres)))
        direction = rng.normal(size=3)
        point = centres[s] + direction / np.linalg.norm(direction) * spheres.radii[
            s
        ] * rng.uniform(0, 0.999)
        if not in_bounds(point):
            continue
        checked += 1
        assert not ngr.is_outside(probe(point, half=0.001)), (k, s, point)
    assert checked > 50


def test_objects_on_the_carried_ooi_path_are_inside(swept) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    _scene, result, _, held, ngr = swept
    q = np.array([p.positions for p in result.trajectory.points])
    kin, rng = default_arm(), np.random.default_rng(1)
    space = JointSpace.pr2_right_arm()
    half = np.asarray(held.object.half_extents)
    for _ in range(200):
        k = int(rng.integers(result.attach_index, len(q) - 1))
        state = q[k] + rng.uniform() * space.difference(q[k], q[k + 1])
        pose = kin.fk(state, GRASP_FRAME) @ held.frame_to_object.matrix()
        local = rng.uniform(-1, 1, 3) * half * 0.99
        if held.object.shape is Shape.CYLINDER:
            local[:2] *= 0.7
        point = pose[:3, :3] @ local + pose[:3, 3]
        if in_bounds(point):
            assert not ngr.is_outside(probe(point, half=0.001))


def test_far_objects_are_outside_and_footprint_and_export_agree(swept) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    scene, result, spheres, _, ngr = swept
    q = np.array([p.positions for p in result.trajectory.points])
    space = JointSpace.pr2_right_arm()
    dense = np.vstack(
        [q[:1]] + [space.interpolate(a, b, math.radians(0.5)) for a, b in itertools.pairwise(q)]
    )
    centres = spheres.sphere_centres(dense).reshape(-1, 3)
    radii = np.tile(spheres.radii, len(dense))
    rng = np.random.default_rng(3)
    far = 0
    for _ in range(300):
        point = rng.uniform(OPTIONS.bounds_min, OPTIONS.bounds_max)
        gap = np.min(np.linalg.norm(centres - point, axis=1) - radii) - 0.02 * math.sqrt(3)
        ooi_gap = np.linalg.norm(point - np.asarray(scene.ooi.pose.position)) - 0.3
        if gap > 0.05 and ooi_gap > 0:
            far += 1
            assert ngr.is_outside(probe(point, half=0.02))
    assert far > 20
    grid = ngr.to_voxel_grid()
    assert len(grid.occupied) == int(ngr.occupancy.sum()) > 0
    cells = ngr.footprint_cells()
    assert ngr.occupancy[cells[:, 0], cells[:, 1]].any(axis=1).all()
    assert len(cells) == int(ngr.occupancy.any(axis=2).sum())


def test_overlapping_objects_match_individual_tests(swept) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    scene, _, _, _, ngr = swept
    expected = {o.id for o in scene.movables if not ngr.is_outside(o)}
    assert ngr.overlapping_objects(scene) == expected
    # Immovables cannot overlap π̂ (it was planned around them), except the OoI itself.
    assert ngr.overlapping_objects(scene, kinds=(ObjectKind.IMMOVABLE,)) == frozenset()
    assert not ngr.is_outside(scene.ooi)


def test_shrinking_the_robot_spheres_gives_a_smaller_region(swept) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    _scene, result, spheres, held, ngr = swept
    q = np.array([p.positions for p in result.trajectory.points])
    shrunk = build_ngr(
        q, spheres, default_arm(), held, result.attach_index, NGROptions(robot_shrink=0.01)
    )
    assert shrunk.volume < ngr.volume
    assert not (shrunk.occupancy & ~ngr.occupancy).any()


def test_the_goal_region_of_the_loop_also_covers_the_open_gripper(swept) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    # NgrFromRetrieval (the M4M loop's NGR) with open_gripper also sweeps the fingers open on
    # the segment from the opening state to the grasp state: it contains the closed-finger
    # sweep (the default), and more.
    from m4m_core.planning.m4m.stages import NgrFromRetrieval

    scene, result, _, _, _ = swept
    kin = default_arm()
    closed = NgrFromRetrieval(kin, OPTIONS).goal_region(scene, result)
    opened = NgrFromRetrieval(kin, OPTIONS, open_gripper=True).goal_region(scene, result)
    assert closed.ngr.occupancy.sum() < opened.ngr.occupancy.sum()  # type: ignore[attr-defined]  # the NGR port is the concrete NGR here
    assert np.all(opened.ngr.occupancy[closed.ngr.occupancy])  # type: ignore[attr-defined]  # the NGR port is the concrete NGR here
    wide = ArmSphereModel(scene, ArmCollisionOptions(object_ids=frozenset(), finger_angle=0.5))
    # Every open-finger sphere centre (within the grid) from the opening state to the grasp
    # state is inside the loop's NGR.
    for index in (result.grasp_index, result.attach_index):
        q = np.asarray(result.trajectory.arm_positions(index))
        centres = [c for c in wide.sphere_centres(q[None, :])[0] if in_bounds(c)]
        assert centres
        for centre in centres:
            tip = probe(centre, half=0.003)
            assert not opened.ngr.is_outside(tip, tip.pose)  # type: ignore[attr-defined]  # the NGR port is the concrete NGR here
