"""Freezing URDF joints: the frozen description places every link where the original did."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient
from sim_scenes import lane_scene

from m4m_core.geometry import quaternion_from_rpy, rotation_matrix
from m4m_core.robot.errors import UrdfError
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import LEFT_ARM_JOINTS
from m4m_core.robot.urdf_freeze import absolute_mesh_paths, fold_fixed_subtree, freeze_joints
from m4m_core.robot.urdf_model import project_urdf_path
from m4m_core.sim.world import SimWorld
from m4m_core.sim.world_build import RIGID_JOINTS, quiet_stdout

PR2 = project_urdf_path()


def _link_poses(
    urdf: Path, positions: dict[str, float]
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World poses of every link after loading ``urdf`` in PyBullet and setting ``positions``."""
    with quiet_stdout():
        client = BulletClient(connection_mode=pybullet.DIRECT)
        body = client.loadURDF(str(urdf), useFixedBase=True)
    poses = {}
    try:
        count = client.getNumJoints(body)
        index = {client.getJointInfo(body, i)[1].decode(): i for i in range(count)}
        for name, value in positions.items():
            client.resetJointState(body, index[name], value)
        for i in range(count):
            state = client.getLinkState(body, i, computeForwardKinematics=True)
            link = client.getJointInfo(body, i)[12].decode()
            poses[link] = (np.array(state[4]), np.array(state[5]))
    finally:
        client.disconnect()
    return poses


def test_frozen_pr2_places_every_link_like_the_original_at_those_positions(
    tmp_path: Path,
) -> None:
    arm = {'r_shoulder_pan_joint': -0.4, 'r_elbow_flex_joint': -1.1, 'r_wrist_roll_joint': 2.0}
    frozen = tmp_path / 'pr2.urdf'
    frozen.write_text(freeze_joints(PR2.read_text(), RIGID_JOINTS, source=str(PR2)))
    original = _link_poses(PR2, {**RIGID_JOINTS, **arm})
    rigid = _link_poses(frozen, arm)
    assert set(rigid) == set(original)
    moved = 0
    for link, (position, orientation) in original.items():
        np.testing.assert_allclose(rigid[link][0], position, atol=1e-6, err_msg=link)
        assert abs(float(np.dot(rigid[link][1], orientation))) == pytest.approx(1.0, abs=1e-6)
        moved += int(np.linalg.norm(position - _link_poses(PR2, arm)[link][0]) > 1e-3)
    assert moved > 10  # the frozen positions matter: the torso and left arm really moved


def test_frozen_joints_lose_their_degree_of_freedom_and_others_are_kept() -> None:
    text = freeze_joints(PR2.read_text(), {'torso_lift_joint': 0.2}, source='pr2')
    before = {j.get('name'): j for j in ET.fromstring(PR2.read_text()).iter('joint')}
    after = {j.get('name'): j for j in ET.fromstring(text).iter('joint')}
    assert set(after) == set(before)
    torso = after['torso_lift_joint']
    assert torso.get('type') == 'fixed'
    assert torso.find('limit') is None
    assert torso.find('axis') is None
    z = float(torso.find('origin').get('xyz').split()[2])  # type: ignore[union-attr]  # the frozen URDF has these elements; find() may return None
    z_before = float(before['torso_lift_joint'].find('origin').get('xyz').split()[2])  # type: ignore[union-attr]  # the frozen URDF has these elements; find() may return None
    assert z == pytest.approx(z_before + 0.2)
    for name, joint in before.items():
        if name != 'torso_lift_joint':
            assert ET.tostring(after[name]) == ET.tostring(joint), name


def test_a_revolute_joint_turns_its_origin_by_the_angle() -> None:
    urdf = (
        '<robot name="r"><link name="a"/><link name="b"/>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        '<origin xyz="1 0 0" rpy="0 0 0.5"/><axis xyz="0 0 1"/>'
        '<limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>'
    )
    joint = ET.fromstring(freeze_joints(urdf, {'j': 0.25}, source='toy')).find('joint')
    assert joint is not None
    origin = joint.find('origin')
    assert origin is not None
    assert [float(v) for v in origin.get('xyz', '').split()] == [1.0, 0.0, 0.0]
    roll, pitch, yaw = (float(v) for v in origin.get('rpy', '').split())
    assert (roll, pitch) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert yaw == pytest.approx(0.75)
    assert math.isclose(yaw, 0.75)


@pytest.mark.parametrize(
    ('positions', 'reason'),
    [
        ({'no_such_joint': 0.0}, "no joint named ['no_such_joint']"),
        ({'r_gripper_tool_joint': 0.0}, "joint 'r_gripper_tool_joint' is 'fixed'"),
    ],
)
def test_unknown_or_fixed_joints_are_refused_by_name(
    positions: dict[str, float], reason: str
) -> None:
    with pytest.raises(UrdfError, match=r'pr2\.urdf') as error:
        freeze_joints(PR2.read_text(), positions, source=str(PR2))
    assert reason in str(error.value)


def _origin(element: ET.Element) -> np.ndarray:
    transform = np.eye(4)
    origin = element.find('origin')
    if origin is not None:
        roll, pitch, yaw = (float(v) for v in origin.get('rpy', '0 0 0').split())
        transform[:3, :3] = rotation_matrix(quaternion_from_rpy(roll, pitch, yaw))
        transform[:3, 3] = [float(v) for v in origin.get('xyz', '0 0 0').split()]
    return transform


def _visuals(
    root: ET.Element, placed: dict[str, np.ndarray], links: set[str]
) -> list[tuple[bytes, np.ndarray]]:
    """(geometry XML, base-frame pose) of every visual of the named links."""
    return [
        (ET.tostring(visual.find('geometry')), placed[link.get('name', '')] @ _origin(visual))  # type: ignore[arg-type]  # the frozen URDF has these elements; find() may return None
        for link in root.iter('link')
        if link.get('name') in links
        for visual in link.findall('visual')
    ]


def test_a_folded_left_arm_keeps_its_visuals_where_they_were_and_loses_its_links() -> None:
    frozen = freeze_joints(PR2.read_text(), RIGID_JOINTS, source='pr2')
    folded = ET.fromstring(fold_fixed_subtree(frozen, LEFT_ARM_JOINTS[0], source='pr2'))
    original = ET.fromstring(frozen)
    left = {
        j.find('child').get('link', '')  # type: ignore[union-attr]  # the frozen URDF has these elements; find() may return None
        for j in original.iter('joint')
        if j.get('name', '').startswith('l_')
    }
    kept = {link.get('name') for link in folded.iter('link')}
    assert len(left) == 16
    assert not left & kept
    assert kept | left == {link.get('name') for link in original.iter('link')}
    assert not any(j.get('name', '').startswith('l_') for j in folded.iter('joint'))
    assert not any(
        c.get('name') == 'torso_lift_link' and len(c.findall('collision')) != 1
        for c in folded.iter('link')
    )
    placed = default_arm().tree_transforms()  # the torso and left arm at their rest positions
    moved = _visuals(original, placed, left)
    torso_before = _visuals(original, placed, {'torso_lift_link'})
    torso_after = _visuals(folded, placed, {'torso_lift_link'})
    assert len(moved) > 10
    assert len(torso_after) == len(torso_before) + len(moved)
    unmatched = list(torso_after)
    for geometry, pose in torso_before + moved:
        match = next(
            i
            for i, (other, other_pose) in enumerate(unmatched)
            if other == geometry and np.allclose(other_pose, pose, atol=1e-9)
        )
        del unmatched[match]


@pytest.mark.parametrize(
    ('joint', 'reason'),
    [
        ('no_such_joint', "no joint named 'no_such_joint' to fold"),
        ('torso_lift_joint', "below 'torso_lift_joint' is not fixed"),
        ('r_gripper_palm_joint', "joint 'r_wrist_roll_joint' above 'r_gripper_palm_joint'"),
    ],
)
def test_only_a_part_rigidly_fixed_to_the_base_can_be_folded(joint: str, reason: str) -> None:
    frozen = freeze_joints(PR2.read_text(), RIGID_JOINTS, source=str(PR2))
    with pytest.raises(UrdfError, match=r'pr2\.urdf') as error:
        fold_fixed_subtree(frozen, joint, source=str(PR2))
    assert reason in str(error.value)


def test_relative_mesh_paths_become_absolute_and_others_are_kept(tmp_path: Path) -> None:
    urdf = (
        '<robot name="r"><link name="a"><collision><geometry>'
        '<mesh filename="meshes/a.obj"/></geometry></collision>'
        '<visual><geometry><mesh filename="package://pr2/b.dae"/></geometry></visual>'
        '<collision><geometry><mesh filename="/abs/c.stl"/></geometry></collision></link></robot>'
    )
    meshes = [
        m.get('filename') for m in ET.fromstring(absolute_mesh_paths(urdf, tmp_path)).iter('mesh')
    ]
    assert meshes == [
        str(tmp_path.resolve() / 'meshes' / 'a.obj'),
        'package://pr2/b.dae',
        '/abs/c.stl',
    ]
    assert absolute_mesh_paths(PR2.read_text(), tmp_path) == PR2.read_text()  # primitives only


def test_the_simulator_loads_a_description_with_relative_mesh_paths(tmp_path: Path) -> None:
    (tmp_path / 'meshes').mkdir()
    corners = [(x, y, z) for z in (-0.02, 0.02) for y in (-0.02, 0.02) for x in (-0.02, 0.02)]
    faces = ('1 2 4 3', '5 6 8 7', '1 2 6 5', '2 4 8 6', '4 3 7 8', '3 1 5 7')
    lines = [f'v {x} {y} {z}' for x, y, z in corners] + [f'f {f}' for f in faces]
    (tmp_path / 'meshes' / 'cube.obj').write_text('\n'.join(lines) + '\n')
    root = ET.fromstring(PR2.read_text())
    palm = next(link for link in root.iter('link') if link.get('name') == 'r_gripper_palm_link')
    geometry = palm.find('collision/geometry')
    assert geometry is not None
    for child in list(geometry):
        geometry.remove(child)
    ET.SubElement(geometry, 'mesh', filename='meshes/cube.obj')
    description = tmp_path / 'pr2.urdf'
    description.write_text(ET.tostring(root, encoding='unicode'))
    world = SimWorld(lane_scene(), robot_urdf=description)
    try:
        count = world.client.getNumJoints(world.robot.body)
        links = {
            world.client.getJointInfo(world.robot.body, i)[12].decode(): i for i in range(count)
        }
        (shape,) = world.client.getCollisionShapeData(
            world.robot.body, links['r_gripper_palm_link']
        )
        assert shape[2] == pybullet.GEOM_MESH
        assert Path(shape[4].decode()) == (tmp_path / 'meshes' / 'cube.obj').resolve()
    finally:
        world.close()
