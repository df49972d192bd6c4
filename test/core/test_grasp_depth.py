"""GraspDepth: grasp offsets keeping the gripper off the OoI, checked with the arm checker."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from m4m_core.collision.arm_exact import ExactArmChecker
from m4m_core.collision.arm_world import ArmCollisionOptions
from m4m_core.geometry import Pose
from m4m_core.planning.grasp_depth import GraspDepth, support
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import Scene, SceneObject, Shape
from m4m_core.scene.shelf import FLOOR_TOP_Z
from m4m_core.wiring import NumericIK

OPEN = 0.5
"""Finger angle of the open gripper (the validator's), rad."""
CLEARANCE = 0.005
GRASP_Z = FLOOR_TOP_Z + 0.085


@pytest.fixture(scope='module')
def depth() -> GraspDepth:
    return GraspDepth.from_robot(default_arm(), OPEN)


def approach_yaw(scene: Scene) -> float:
    assert scene.pregrasp is not None
    (cx, cy, _), (gx, gy, _) = scene.ooi.pose.position, scene.pregrasp.position
    return math.atan2(cy - gy, cx - gx)


def ooi_scene(scene: Scene, ooi: SceneObject) -> Scene:
    return scene.with_objects([ooi if o.id == ooi.id else o for o in scene.objects])


def grasp_state(ooi: SceneObject, yaw: float, offset: float) -> np.ndarray:
    cx, cy, _ = ooi.pose.position
    pose = Pose.from_xyz_rpy(
        cx + offset * math.cos(yaw), cy + offset * math.sin(yaw), GRASP_Z, 0.0, 0.0, yaw
    )
    found = NumericIK().solutions(pose, GRASP_FRAME, np.random.default_rng(0), None, 1)
    assert found, f'no IK solution for the grasp pose at offset {offset:.3f} m'
    return np.asarray(found[0])


def touches(
    scene: Scene, ids: frozenset[int], q: np.ndarray, angle: float, padding: float
) -> bool:
    """Does the arm at `q`, fingers at `angle` rad, come within `padding` m of objects `ids`?"""
    options = ArmCollisionOptions(
        object_ids=ids,
        padding=padding,
        virtual_table=False,
        self_collision=False,
        finger_angle=angle,
    )
    return bool(ExactArmChecker(scene, options).in_collision(q[None, :])[0])


def touches_ooi(scene: Scene, q: np.ndarray, finger_angle: float, padding: float) -> bool:
    return touches(scene, frozenset({scene.ooi_id}), q, finger_angle, padding)


def test_the_open_fingertips_leave_the_gap_of_the_urdf_boxes(depth: GraspDepth) -> None:
    # The fingertip boxes are the meshes' bounding boxes (docs/reference.md §9.3): at 0.5 rad
    # their inner faces are about 8.4 cm apart.
    assert 0.038 < depth.tip_half_gap < 0.046


@pytest.mark.parametrize('scene_id', ['000000', '000032', '000052', '000063', '000082', '000088'])
def test_the_gripper_at_the_offset_is_clear_of_the_ooi_and_no_deeper_grasp_is(
    depth: GraspDepth, scene_id: str
) -> None:
    scene = load_reference_scene(scene_id)
    ooi, yaw = scene.ooi, approach_yaw(scene)
    offset = depth.offset(ooi, yaw, GRASP_Z, 0.025, CLEARANCE, 0.02)
    assert offset is not None
    across = support(ooi, (-math.sin(yaw), math.cos(yaw), 0.0))
    encloses = across + CLEARANCE <= depth.tip_half_gap
    # The fingers close around an object that fits between them; otherwise they close in
    # front of it, and neither the open nor the closed gripper touches it.
    angle = OPEN if encloses else 0.0
    assert not touches_ooi(scene, grasp_state(ooi, yaw, offset), angle, CLEARANCE - 1e-3)
    if not encloses:
        assert not touches_ooi(scene, grasp_state(ooi, yaw, offset), OPEN, CLEARANCE - 1e-3)
    if offset < 0.025:
        deeper = grasp_state(ooi, yaw, offset + 0.003)
        assert touches_ooi(scene, deeper, angle, CLEARANCE)


def test_a_slim_object_is_grasped_as_deep_as_wanted(depth: GraspDepth) -> None:
    scene = load_reference_scene('000000')
    slim = dataclasses.replace(scene.ooi, shape=Shape.CYLINDER, half_extents=(0.02, 0.02, 0.07))
    assert depth.offset(slim, approach_yaw(scene), GRASP_Z, 0.025, CLEARANCE, 0.02) == 0.025


def test_no_offset_when_even_the_shallowest_grasp_touches(depth: GraspDepth) -> None:
    scene = load_reference_scene('000082')
    yaw = approach_yaw(scene)
    # Too wide to enclose, and no stand-off allowed in front of it: the closed fingertips
    # reach to within 1 mm of the grasp frame, inside the clearance.
    assert depth.offset(scene.ooi, yaw, GRASP_Z, 0.025, CLEARANCE, 0.0) is None
    assert depth.offset(scene.ooi, yaw, GRASP_Z, 0.025, CLEARANCE, 0.02) is not None


def test_the_grasp_stops_before_the_gripper_meets_a_static_obstacle(depth: GraspDepth) -> None:
    # A slim OoI (2 cm radius), wanted 4 cm deep, with an immovable box 1 cm behind it: the
    # fingertips' front ends, 1.4 cm behind the grasp frame, would come within 4 mm of it.
    scene = load_reference_scene('000000')
    slim = dataclasses.replace(scene.ooi, shape=Shape.CYLINDER, half_extents=(0.02, 0.02, 0.07))
    yaw = approach_yaw(scene)
    cx, cy, cz = slim.pose.position
    behind = 0.02 + 0.01 + 0.02  # OoI radius, a 1 cm gap, the box's half depth
    wall = dataclasses.replace(
        scene[7] if scene[7].id != scene.ooi_id else scene[8],
        shape=Shape.BOX,
        half_extents=(0.02, 0.06, 0.07),
        pose=Pose.from_xyz_rpy(
            cx + behind * math.cos(yaw), cy + behind * math.sin(yaw), cz, 0.0, 0.0, yaw
        ),
    )
    near = ooi_scene(ooi_scene(scene, slim), wall)
    assert depth.offset(slim, yaw, GRASP_Z, 0.04, CLEARANCE, 0.02) == 0.04
    offset = depth.offset(slim, yaw, GRASP_Z, 0.04, CLEARANCE, 0.02, [wall])
    assert offset is not None and 0.0 < offset < 0.04
    q = grasp_state(slim, yaw, offset)
    assert not touches(near, frozenset({wall.id}), q, OPEN, CLEARANCE - 1e-3)
    deeper = grasp_state(slim, yaw, offset + 0.003)
    assert touches(near, frozenset({wall.id}), deeper, OPEN, CLEARANCE)


def _cylinder_ooi(scene: Scene, radius: float) -> Scene:
    x, y, _ = scene.ooi.pose.position
    ooi = dataclasses.replace(
        scene.ooi,
        shape=Shape.CYLINDER,
        half_extents=(radius, radius, 0.08),
        pose=scene.ooi.pose.with_position(x, y, FLOOR_TOP_Z + 0.08),
    )
    return ooi_scene(scene, ooi)


def test_closing_fingers_stop_where_they_first_touch_the_ooi(depth: GraspDepth) -> None:
    base = load_reference_scene('000000')
    yaw = approach_yaw(base)
    angles = {}
    for radius in (0.02, 0.03):  # both fit between the open fingertips
        scene = _cylinder_ooi(base, radius)
        ooi = scene.ooi
        cx, cy, _ = ooi.pose.position
        offset = depth.offset(ooi, yaw, GRASP_Z, 0.04, CLEARANCE, 0.05)
        assert offset is not None
        grasp = Pose.from_xyz_rpy(
            cx + offset * math.cos(yaw), cy + offset * math.sin(yaw), GRASP_Z, 0.0, 0.0, yaw
        )
        angle = depth.held_finger_angle(ooi, grasp)
        q = grasp_state(ooi, yaw, offset)
        # The arm checker (an independent model) agrees: clear there, touching one sample in.
        step = OPEN / 25
        assert 0.0 < angle < OPEN
        assert not touches_ooi(scene, q, angle, 0.0)
        assert touches_ooi(scene, q, angle - step, 0.0)
        angles[radius] = angle
        far = Pose.from_xyz_rpy(cx - 0.5, cy, GRASP_Z, 0.0, 0.0, yaw)
        assert depth.held_finger_angle(ooi, far) == 0.0  # nothing between the fingers
    assert angles[0.03] > angles[0.02]
