"""Batched numpy forward kinematics and Jacobians of the PR2 right arm."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from m4m_core.geometry import Pose
from m4m_core.robot.errors import UrdfError
from m4m_core.robot.kinematics import ArmKinematics, default_arm
from m4m_core.robot.pr2 import (
    ARM_JOINTS,
    ARM_LIMITS,
    GRASP_FRAME,
    GRIPPER_JOINTS,
    HOME_ARM_POSITIONS,
    LEFT_ARM_JOINTS,
    TOOL_FRAME,
    TORSO_JOINT,
)
from m4m_core.robot.reference_fk import reference_fk_path
from m4m_core.robot.urdf_model import load_urdf, project_urdf_path

FloatArray = NDArray[np.float64]


def random_configurations(rng: np.random.Generator, count: int) -> FloatArray:
    lower = np.array([-math.pi if lim.continuous else lim.lower for lim in ARM_LIMITS])
    upper = np.array([math.pi if lim.continuous else lim.upper for lim in ARM_LIMITS])
    return rng.uniform(lower, upper, size=(count, 7))


def rotation_log(rotation: FloatArray) -> FloatArray:
    """Rotation vector of a 3x3 rotation (angle < pi)."""
    angle = math.acos(max(-1.0, min(1.0, (np.trace(rotation) - 1) / 2)))
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array(
        [
            rotation[2, 1] - rotation[1, 2],
            rotation[0, 2] - rotation[2, 0],
            rotation[1, 0] - rotation[0, 1],
        ]
    ) / (2 * math.sin(angle))
    out: FloatArray = angle * axis
    return out


@pytest.mark.parametrize(('frame', 'key'), [(TOOL_FRAME, 'tool'), (GRASP_FRAME, 'grasp')])
def test_fk_matches_the_reference_urdf(frame: str, key: str) -> None:
    arm = default_arm()
    with np.load(reference_fk_path()) as data:
        q, torso, expected = data['q'], data['torso'], data[key]
    for lift in np.unique(torso):
        rows = torso == lift
        poses = arm.fk(q[rows], frame, torso=float(lift))
        position_error = np.linalg.norm(poses[:, :3, 3] - expected[rows, :3, 3], axis=1)
        cosine = (np.einsum('nij,nij->n', poses[:, :3, :3], expected[rows, :3, :3]) - 1) / 2
        assert position_error.max() < 1e-3
        assert np.degrees(np.arccos(np.clip(cosine, -1, 1))).max() < 0.1


def test_home_pose_and_torso_match_the_reference_notes() -> None:
    # docs/reference.md §1.1: torso_lift_link at (-0.05, 0, 0.8907) with torso 0.1; at home the
    # planning link is near (0.375, -0.578, 0.920), roll 0.3°, pitch 1.6°, yaw 35°.
    arm = default_arm()
    np.testing.assert_allclose(arm.root_transform(0.1)[:3, 3], (-0.05, 0, 0.890675), atol=1e-9)
    pose = Pose.from_matrix(arm.fk(HOME_ARM_POSITIONS))
    np.testing.assert_allclose(pose.position, (0.375, -0.578, 0.920), atol=2e-3)
    np.testing.assert_allclose(np.degrees(pose.rpy), (0.3, 1.6, 35.0), atol=0.5)


def test_single_and_batched_calls_agree() -> None:
    arm = default_arm()
    q = random_configurations(np.random.default_rng(3), 5)
    batch = arm.fk(q, TOOL_FRAME, torso=0.2)
    assert batch.shape == (5, 4, 4)
    for row, pose in zip(q, batch, strict=True):
        np.testing.assert_allclose(arm.fk(row, TOOL_FRAME, torso=0.2), pose, atol=1e-12)
    assert arm.jacobian(q[0]).shape == (6, 7)
    np.testing.assert_allclose(arm.jacobian(q)[0], arm.jacobian(q[0]), atol=1e-12)


def test_link_transforms_agree_with_a_walk_of_the_whole_tree() -> None:
    arm = default_arm()
    q = random_configurations(np.random.default_rng(4), 3)
    finger = 0.3
    batched = arm.link_transforms(q, torso=0.05, finger_angle=finger)
    assert set(batched) == set(arm.links)
    assert {TOOL_FRAME, GRASP_FRAME, 'r_gripper_r_finger_tip_link'} <= set(batched)
    for n in range(q.shape[0]):
        state = dict(zip(ARM_JOINTS, q[n], strict=True))
        state[TORSO_JOINT] = 0.05
        state[GRIPPER_JOINTS[0]] = finger
        tree = arm.tree_transforms(state)
        for link, poses in batched.items():
            np.testing.assert_allclose(poses[n], tree[link], atol=1e-12, err_msg=link)


def test_fingers_open_symmetrically() -> None:
    arm = default_arm()
    closed = arm.link_transforms(np.zeros(7), finger_angle=0.0)
    opened = arm.link_transforms(np.zeros(7), finger_angle=0.4)
    palm = np.linalg.inv(closed['r_gripper_palm_link'])
    left = (palm @ opened['r_gripper_l_finger_tip_link'])[:3, 3]
    right = (palm @ opened['r_gripper_r_finger_tip_link'])[:3, 3]
    assert left[1] > 0.03
    np.testing.assert_allclose(right, left * (1, -1, 1), atol=1e-12)
    left_closed = (palm @ closed['r_gripper_l_finger_tip_link'])[:3, 3]
    np.testing.assert_allclose(left_closed, (0.16828, 0.01495, 0), atol=1e-9)


@pytest.mark.parametrize('frame', [GRASP_FRAME, TOOL_FRAME, 'r_elbow_flex_link'])
def test_jacobian_matches_finite_differences(frame: str) -> None:
    arm = default_arm()
    step = 1e-6
    for q in random_configurations(np.random.default_rng(5), 4):
        jacobian = arm.jacobian(q, frame)
        pose = arm.fk(q, frame)
        numeric = np.zeros((6, 7))
        for j in range(7):
            moved = q.copy()
            moved[j] += step
            other = arm.fk(moved, frame)
            numeric[:3, j] = (other[:3, 3] - pose[:3, 3]) / step
            numeric[3:, j] = rotation_log(other[:3, :3] @ pose[:3, :3].T) / step
        np.testing.assert_allclose(jacobian, numeric, atol=1e-5)


def test_collision_primitives_cover_every_body_and_flag_the_moving_ones() -> None:
    arm = default_arm()
    primitives = arm.collision_primitives()
    by_link = {p.link: p for p in primitives}
    arm_bodies = {
        f'{side}_{suffix}'
        for side in 'rl'
        for suffix in (
            'shoulder_pan_link',
            'shoulder_lift_link',
            'upper_arm_roll_link',
            'upper_arm_link',
            'elbow_flex_link',
            'forearm_roll_link',
            'forearm_link',
            'wrist_flex_link',
            'wrist_roll_link',
            'gripper_palm_link',
            'gripper_l_finger_link',
            'gripper_r_finger_link',
            'gripper_l_finger_tip_link',
            'gripper_r_finger_tip_link',
        )
    }
    assert set(by_link) == {'base_link', 'torso_lift_link', *arm_bodies}
    assert {p.link for p in primitives if p.moves_with_arm} == {
        link for link in arm_bodies if link.startswith('r_')
    }
    for link in ('r_upper_arm_link', 'r_gripper_palm_link', 'r_gripper_l_finger_tip_link'):
        assert by_link[link].moves_with_arm
    for link in ('base_link', 'torso_lift_link', 'l_upper_arm_link', 'l_gripper_palm_link'):
        assert not by_link[link].moves_with_arm
    forearm = by_link['r_forearm_roll_link']
    assert forearm.kind == 'cylinder'
    assert forearm.origin.shape == (4, 4)
    np.testing.assert_allclose(forearm.origin[:3, 2], (1, 0, 0), atol=1e-12)
    assert hash(forearm) == hash(by_link['r_forearm_roll_link'])


def test_left_arm_is_placed_by_the_tree_walk() -> None:
    arm = default_arm()
    tree = arm.tree_transforms()
    shoulder = tree['l_shoulder_pan_link'][:3, 3]
    np.testing.assert_allclose(shoulder, (-0.05, 0.188, 0.890675), atol=1e-9)
    assert set(LEFT_ARM_JOINTS) <= {j.name for j in arm.model.joints}


def test_bad_input_is_rejected_with_a_clear_error(tmp_path: Path) -> None:
    arm = default_arm()
    with pytest.raises(ValueError, match=r'shape \(7,\) or \(N, 7\)'):
        arm.fk(np.zeros(6))
    with pytest.raises(KeyError, match='l_upper_arm_link'):
        arm.fk(np.zeros(7), 'l_upper_arm_link')
    meshy = tmp_path / 'meshy.urdf'
    meshy.write_text(
        '<robot name="r"><link name="a"><collision><geometry><mesh filename="x.stl"/>'
        '</geometry></collision></link></robot>'
    )
    with pytest.raises(UrdfError, match=r"link 'a' collision: <mesh> is not a supported"):
        load_urdf(meshy)
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="r"><link name="a"></robot>')
    with pytest.raises(UrdfError, match='not valid XML'):
        load_urdf(broken)


def test_a_chain_that_is_not_the_arm_is_rejected() -> None:
    model = load_urdf(project_urdf_path())
    with pytest.raises(ValueError, match="'r_shoulder_lift_joint' moves with the arm"):
        ArmKinematics(model, arm_joints=(ARM_JOINTS[0], ARM_JOINTS[2]))
