"""The project's PR2 and shelf descriptions: loadable anywhere, faithful to the reference PR2."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet
import pytest
import yourdfpy
from numpy.typing import NDArray

from m4m_core.robot.pr2 import (
    ARM_JOINTS,
    ARM_LIMITS,
    GRASP_FRAME,
    GRIPPER_JOINTS,
    LEFT_ARM_JOINTS,
    TOOL_FRAME,
    TORSO_JOINT,
)
from m4m_core.robot.reference_fk import reference_fk_path, reference_poses
from m4m_core.robot.urdf_model import load_urdf, project_urdf_path
from m4m_core.scene.shelf import SHELF_BOXES, SHELF_PART_NAMES

PR2_URDF = project_urdf_path('pr2.urdf')
SHELF_URDF = project_urdf_path('shelf.urdf')
REFERENCE_URDF = Path('/work/shared/reference/pr2_description/pr2.urdf')
POSITION_TOLERANCE = 1e-3  # m
ANGLE_TOLERANCE = math.radians(0.1)

# Mesh AABBs of the reference collision meshes (docs/reference.md §9.3), link frame, metres.
MESH_AABBS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    'shoulder_pan_link': ((-0.127, -0.127, -0.491), (0.229, 0.127, 0.142)),
    'shoulder_lift_link': ((-0.127, -0.077, -0.127), (0.122, 0.076, 0.127)),
    'upper_arm_roll_link': ((0.119, -0.072, -0.072), (0.140, 0.072, 0.072)),
    'upper_arm_link': ((-0.052, -0.077, -0.086), (0.484, 0.076, 0.083)),
    'elbow_flex_link': ((-0.080, -0.047, -0.080), (0.093, 0.046, 0.080)),
    'forearm_roll_link': ((-0.0245, -0.041, -0.041), (0.1065, 0.041, 0.041)),
    'forearm_link': ((0.0945, -0.060, -0.054), (0.357, 0.060, 0.066)),
    'wrist_flex_link': ((-0.037, -0.021, -0.0405), (0.0275, 0.021, 0.0374)),
    'wrist_roll_link': ((0.0248, -0.019, -0.019), (0.0417, 0.019, 0.019)),
    'gripper_palm_link': ((0.029, -0.050, -0.024), (0.125, 0.051, 0.024)),
    'gripper_l_finger_link': ((-0.009, -0.009, -0.0275), (0.095, 0.046, 0.0275)),
    'gripper_r_finger_link': ((-0.009, -0.046, -0.0275), (0.095, 0.009, 0.0275)),
    'gripper_l_finger_tip_link': ((-0.026, -0.016, -0.011), (0.031, 0.029, 0.011)),
    'gripper_r_finger_tip_link': ((-0.026, -0.029, -0.011), (0.031, 0.016, 0.011)),
}
BODY_AABBS = {
    'base_link': ((-0.334, -0.334, 0.0), (0.334, 0.334, 0.656)),
    'torso_lift_link': ((-0.288, -0.264, -0.506), (0.112, 0.264, 0.314)),
}
ARM_DAMPING = (10.0, 10.0, 0.1, 1.0, 0.1, 0.1, 0.1)


def rotation_angle(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    cosine = (np.einsum('...ij,...ij->...', a[..., :3, :3], b[..., :3, :3]) - 1.0) / 2.0
    angle: NDArray[np.float64] = np.arccos(np.clip(cosine, -1.0, 1.0))
    return angle


def assert_poses_close(actual: NDArray[np.float64], expected: NDArray[np.float64]) -> None:
    position_error = np.linalg.norm(actual[..., :3, 3] - expected[..., :3, 3], axis=-1)
    assert position_error.max() < POSITION_TOLERANCE
    assert rotation_angle(actual, expected).max() < ANGLE_TOLERANCE


@pytest.fixture(scope='module')
def reference() -> dict[str, NDArray[np.float64]]:
    with np.load(reference_fk_path()) as data:
        return {key: data[key] for key in ('q', 'torso', 'tool', 'grasp')}


def test_description_has_only_primitive_geometry() -> None:
    root = ET.parse(PR2_URDF).getroot()
    assert root.findall('.//mesh') == []
    for element in root.iter('visual'):
        assert element.find('geometry') is not None
    for link in root.findall('link'):
        for collision in link.findall('collision'):
            shape = collision.find('geometry')
            assert shape is not None
            assert [child.tag for child in shape] in (['box'], ['cylinder'], ['sphere'])


def test_loads_in_pybullet_from_any_directory_with_the_reference_joints(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(PR2_URDF), useFixedBase=True, physicsClientId=client)
        info = {}
        for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
            joint = pybullet.getJointInfo(body, i, physicsClientId=client)
            info[joint[1].decode()] = joint
        for name in (TORSO_JOINT, *ARM_JOINTS, *GRIPPER_JOINTS, *LEFT_ARM_JOINTS):
            assert info[name][2] != pybullet.JOINT_FIXED, name
        assert info[TORSO_JOINT][2] == pybullet.JOINT_PRISMATIC
        expected_axes = (
            (0, 0, 1),
            (0, 1, 0),
            (1, 0, 0),
            (0, 1, 0),
            (1, 0, 0),
            (0, 1, 0),
            (1, 0, 0),
        )
        for name, limit, axis in zip(ARM_JOINTS, ARM_LIMITS, expected_axes, strict=True):
            joint = info[name]
            assert joint[13] == pytest.approx(axis)
            if limit.continuous:
                assert joint[8] > joint[9]  # PyBullet's encoding of "no limits"
            else:
                assert (joint[8], joint[9]) == pytest.approx((limit.lower, limit.upper))
            assert joint[10] == pytest.approx(limit.effort)
            assert joint[11] == pytest.approx(limit.velocity)
        # every arm and gripper link of both arms has collision geometry (no phantom left arm)
        for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
            link = pybullet.getJointInfo(body, i, physicsClientId=client)[12].decode()
            if link[2:] in MESH_AABBS:
                shapes = pybullet.getCollisionShapeData(body, i, physicsClientId=client)
                assert len(shapes) >= 1, link
    finally:
        pybullet.disconnect(client)


def test_soft_limits_and_damping_match_the_reference_table() -> None:
    model = load_urdf(PR2_URDF)
    for name, limit, damping in zip(ARM_JOINTS, ARM_LIMITS, ARM_DAMPING, strict=True):
        joint = model.joint(name)
        assert (joint.soft_lower, joint.soft_upper) == pytest.approx(
            (limit.soft_lower, limit.soft_upper)
        )
        assert joint.damping == pytest.approx(damping)
    torso = model.joint(TORSO_JOINT)
    assert (torso.lower, torso.upper, torso.soft_lower, torso.soft_upper) == pytest.approx(
        (0.0, 0.33, 0.0115, 0.325)
    )
    for name in GRIPPER_JOINTS[1:]:
        mimic = model.joint(name).mimic
        assert mimic is not None
        assert mimic.joint == GRIPPER_JOINTS[0]


@pytest.mark.parametrize('side', ['r', 'l'])
def test_collision_primitives_cover_the_mesh_bounding_boxes(side: str) -> None:
    model = load_urdf(PR2_URDF)
    for suffix, (lower, upper) in {**MESH_AABBS, **BODY_AABBS}.items():
        link = suffix if suffix in BODY_AABBS else f'{side}_{suffix}'
        shapes = model.link_collisions(link)
        assert len(shapes) == 1, link
        shape = shapes[0]
        centre = np.array(shape.origin.position)
        if shape.kind == 'box':
            assert shape.origin.orientation == pytest.approx((0, 0, 0, 1))
            half = np.array(shape.size) / 2
            assert np.all(centre - half <= np.array(lower) + 1e-9), link
            assert np.all(centre + half >= np.array(upper) - 1e-9), link
        else:  # round roll links: a cylinder along the link's x axis
            assert shape.kind == 'cylinder'
            axis = shape.origin.rotation()[:, 2]
            assert abs(axis[0]) == pytest.approx(1.0)
            radius, length = shape.size
            assert centre[0] - length / 2 <= lower[0] + 1e-9
            assert centre[0] + length / 2 >= upper[0] - 1e-9
            assert radius >= max(abs(v) for v in (*lower[1:], *upper[1:])) - 1e-9


def test_yourdfpy_forward_kinematics_matches_the_reference(
    reference: dict[str, NDArray[np.float64]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    poses = reference_poses(PR2_URDF, reference['q'], reference['torso'])
    assert_poses_close(poses[:, 0], reference['tool'])
    assert_poses_close(poses[:, 1], reference['grasp'])


def test_pybullet_forward_kinematics_matches_the_reference(
    reference: dict[str, NDArray[np.float64]],
) -> None:
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(PR2_URDF), useFixedBase=True, physicsClientId=client)
        index = {}
        for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
            joint = pybullet.getJointInfo(body, i, physicsClientId=client)
            index[joint[1].decode()] = i
            index[joint[12].decode()] = i
        frames = (index[TOOL_FRAME], index[GRASP_FRAME])
        count = 300
        poses = np.zeros((count, 2, 4, 4))
        for n in range(count):
            pybullet.resetJointState(
                body, index[TORSO_JOINT], reference['torso'][n], physicsClientId=client
            )
            for name, value in zip(ARM_JOINTS, reference['q'][n], strict=True):
                pybullet.resetJointState(body, index[name], value, physicsClientId=client)
            for k, link in enumerate(frames):
                state = pybullet.getLinkState(
                    body, link, computeForwardKinematics=True, physicsClientId=client
                )
                rotation = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
                poses[n, k, :3, :3] = rotation
                poses[n, k, :3, 3] = state[4]
                poses[n, k, 3, 3] = 1.0
        assert_poses_close(poses[:, 0], reference['tool'][:count])
        assert_poses_close(poses[:, 1], reference['grasp'][:count])
    finally:
        pybullet.disconnect(client)


def test_reference_file_spans_torso_heights_and_joint_ranges(
    reference: dict[str, NDArray[np.float64]],
) -> None:
    assert reference['q'].shape == (1000, 7)
    assert np.count_nonzero(reference['torso'] == 0.1) >= 500
    assert reference['torso'].min() >= 0.0
    assert reference['torso'].max() <= 0.33
    assert np.ptp(reference['torso'][500:]) > 0.25


@pytest.mark.skipif(not REFERENCE_URDF.is_file(), reason='reference PR2 URDF not on this machine')
def test_stored_reference_values_agree_with_the_reference_urdf(
    reference: dict[str, NDArray[np.float64]],
) -> None:
    picks = np.array([0, 1, 2, 499, 500, 777, 999])
    poses = reference_poses(REFERENCE_URDF, reference['q'][picks], reference['torso'][picks])
    np.testing.assert_allclose(poses[:, 0], reference['tool'][picks], atol=1e-9)
    np.testing.assert_allclose(poses[:, 1], reference['grasp'][picks], atol=1e-9)


def test_tool_and_grasp_frames_sit_ahead_of_the_wrist() -> None:
    robot = yourdfpy.URDF.load(str(PR2_URDF), load_meshes=False, build_collision_scene_graph=False)
    tool = robot.get_transform(frame_to=TOOL_FRAME, frame_from='r_wrist_roll_link')
    grasp = robot.get_transform(frame_to=GRASP_FRAME, frame_from='r_wrist_roll_link')
    np.testing.assert_allclose(tool[:3, 3], (0.18, 0, 0), atol=1e-12)
    np.testing.assert_allclose(grasp[:3, 3], (0.20, 0, 0), atol=1e-12)


def test_shelf_description_matches_the_shelf_module(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(SHELF_URDF), useFixedBase=True, physicsClientId=client)
        assert pybullet.getNumJoints(body, physicsClientId=client) == len(SHELF_BOXES)
        for i, (name, (centre, half)) in enumerate(
            zip(SHELF_PART_NAMES, SHELF_BOXES, strict=True)
        ):
            assert pybullet.getJointInfo(body, i, physicsClientId=client)[12].decode() == (
                f'shelf_{name}'
            )
            state = pybullet.getLinkState(body, i, physicsClientId=client)
            assert state[0] == pytest.approx(centre)
            shape = pybullet.getCollisionShapeData(body, i, physicsClientId=client)[0]
            assert shape[2] == pybullet.GEOM_BOX
            assert shape[3] == pytest.approx(tuple(2 * h for h in half))
    finally:
        pybullet.disconnect(client)
