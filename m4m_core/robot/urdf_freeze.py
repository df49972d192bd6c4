"""Edits of a URDF for a simulated copy: joints made fixed, rigid parts folded, meshes absolute.

The simulator freezes joints for the parts of the PR2 that never move in a plan (the torso lift and
the tucked left arm): a fixed joint has no degree of freedom, so the physics engine neither
integrates it nor solves a motor for it. The child links keep the pose they had at the given
position, because the joint's rotation (or translation) is folded into its ``<origin>``.

A frozen part that hangs from the fixed base through fixed joints only is then part of the base:
`fold_fixed_subtree` removes its links and keeps only their visuals, on the link it hangs from.
Each link costs the engine work every step, moving or not (the tucked left arm's 16 links made a
step of a level-3 scene at rest about 8 % slower), and a link of a fixed base has no dynamics to
lose. The edited copy is loaded from another folder, hence `absolute_mesh_paths`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from m4m_core.geometry import (
    quaternion_from_matrix,
    quaternion_from_rpy,
    rotation_matrix,
    rpy_from_quaternion,
)
from m4m_core.robot.errors import UrdfError

_MOVING_KINDS = frozenset({'revolute', 'continuous', 'prismatic'})
_DOF_ELEMENTS = ('axis', 'limit', 'dynamics', 'mimic', 'safety_controller', 'calibration')
"""Children of ``<joint>`` that only a joint with a degree of freedom has."""


def _axis_rotation(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotation matrix of ``angle`` radians about the unit vector ``axis`` (Rodrigues)."""
    x, y, z = axis
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    rotation: NDArray[np.float64] = (
        np.eye(3) + math.sin(angle) * skew + (1.0 - math.cos(angle)) * (skew @ skew)
    )
    return rotation


def _vector(text: str | None, default: str, what: str, source: str) -> NDArray[np.float64]:
    values = (text if text is not None else default).split()
    if len(values) != 3:
        msg = f'{what}: expected 3 numbers, got {text!r}'
        raise UrdfError(msg, source)
    return np.array([float(v) for v in values])


def freeze_joints(urdf_text: str, positions: Mapping[str, float], *, source: str) -> str:
    """Return the URDF with every joint of ``positions`` made fixed at its position.

    Args:
        urdf_text: the robot description (XML text).
        positions: joint name -> position to freeze it at, in radians (revolute, continuous)
            or metres (prismatic).
        source: where the text came from, for error messages.

    Returns:
        The modified description as XML text; every other joint and link is unchanged.

    Raises:
        UrdfError: a named joint does not exist or is not a moving joint, or a vector of it is
            malformed.
    """
    root = ET.fromstring(urdf_text)
    remaining = dict(positions)
    for joint in root.iter('joint'):
        name = joint.get('name', '')
        if name not in remaining:
            continue
        position = remaining.pop(name)
        kind = joint.get('type', '')
        if kind not in _MOVING_KINDS:
            msg = f'joint {name!r} is {kind!r}; only moving joints can be frozen'
            raise UrdfError(msg, source)
        axis_element = joint.find('axis')
        axis = _vector(
            None if axis_element is None else axis_element.get('xyz'),
            '1 0 0',
            f'joint {name!r} axis',
            source,
        )
        axis /= np.linalg.norm(axis)
        motion = np.eye(4)
        if kind == 'prismatic':
            motion[:3, 3] = axis * position
        else:
            motion[:3, :3] = _axis_rotation(axis, position)
        origin = _origin_transform(joint.find('origin'), f'joint {name!r}', source)
        _set_origin(joint, origin @ motion)
        joint.set('type', 'fixed')
        for tag in _DOF_ELEMENTS:
            for element in joint.findall(tag):
                joint.remove(element)
    if remaining:
        msg = f'no joint named {sorted(remaining)} to freeze'
        raise UrdfError(msg, source)
    return ET.tostring(root, encoding='unicode')


def _origin_transform(element: ET.Element | None, what: str, source: str) -> NDArray[np.float64]:
    """The 4 x 4 transform of an ``<origin>`` element (identity when there is none)."""
    transform = np.eye(4)
    if element is None:
        return transform
    roll, pitch, yaw = _vector(element.get('rpy'), '0 0 0', f'{what} origin rpy', source)
    transform[:3, :3] = rotation_matrix(quaternion_from_rpy(roll, pitch, yaw))
    transform[:3, 3] = _vector(element.get('xyz'), '0 0 0', f'{what} origin xyz', source)
    return transform


def _set_origin(element: ET.Element, transform: NDArray[np.float64]) -> None:
    origin = element.find('origin')
    if origin is None:
        origin = ET.Element('origin')
        element.insert(0, origin)
    origin.set('xyz', ' '.join(repr(float(v)) for v in transform[:3, 3]))
    rpy = rpy_from_quaternion(quaternion_from_matrix(transform[:3, :3]))
    origin.set('rpy', ' '.join(repr(v) for v in rpy))


def fold_fixed_subtree(urdf_text: str, joint_name: str, *, source: str) -> str:
    """Return the URDF without the links below a joint, their visuals moved to its parent link.

    For a robot loaded with a fixed base only: the joint, every joint below it and every joint
    between the root link and the joint's parent link must be fixed, so that the removed links
    are rigidly part of the base, whose mass and inertia play no part in the dynamics. Their
    ``<visual>`` elements move to the joint's parent link, at the same place; their collision and
    inertial elements are dropped, so the folded part collides with nothing.

    Args:
        urdf_text: the robot description (XML text).
        joint_name: the joint whose child link and descendants are folded.
        source: where the text came from, for error messages.

    Raises:
        UrdfError: there is no such joint, or a joint of the subtree or above it is not fixed.
    """
    root = ET.fromstring(urdf_text)
    links = {link.get('name', ''): link for link in root.findall('link')}
    ends: dict[str, tuple[str, str]] = {}
    """Joint name -> (parent link, child link)."""
    by_name: dict[str, ET.Element] = {}
    for joint in root.findall('joint'):
        name = joint.get('name', '')
        parent, child = joint.find('parent'), joint.find('child')
        if parent is None or child is None:
            msg = f'joint {name!r} lacks its parent or child link'
            raise UrdfError(msg, source)
        ends[name] = parent.get('link', ''), child.get('link', '')
        by_name[name] = joint
    if joint_name not in ends:
        msg = f'no joint named {joint_name!r} to fold'
        raise UrdfError(msg, source)
    joint_above = {child: name for name, (_, child) in ends.items()}
    anchor = ends[joint_name][0]
    link = anchor
    while link in joint_above:
        name = joint_above[link]
        if by_name[name].get('type') != 'fixed':
            msg = f'joint {name!r} above {joint_name!r} is not fixed'
            raise UrdfError(msg, source)
        link = ends[name][0]
    # (joint, pose of its parent link in the anchor link's frame), depth first.
    pending = [(joint_name, np.eye(4))]
    while pending:
        name, parent_in_anchor = pending.pop()
        joint = by_name[name]
        if joint.get('type') != 'fixed':
            msg = f'joint {name!r} below {joint_name!r} is not fixed'
            raise UrdfError(msg, source)
        child_in_anchor = parent_in_anchor @ _origin_transform(
            joint.find('origin'), f'joint {name!r}', source
        )
        child_name = ends[name][1]
        child = links[child_name]
        for visual in child.findall('visual'):
            local = _origin_transform(visual.find('origin'), f'link {child_name!r} visual', source)
            _set_origin(visual, child_in_anchor @ local)
            links[anchor].append(visual)
        root.remove(joint)
        root.remove(child)
        pending.extend(
            (below, child_in_anchor) for below, (parent, _) in ends.items() if parent == child_name
        )
    return ET.tostring(root, encoding='unicode')


def absolute_mesh_paths(urdf_text: str, folder: Path) -> str:
    """Return the URDF with every relative ``<mesh filename>`` resolved against ``folder``.

    Absolute paths and ``package://`` or other URLs are left as they are.
    """
    root = ET.fromstring(urdf_text)
    changed = False
    for mesh in root.iter('mesh'):
        filename = mesh.get('filename', '')
        if filename and '://' not in filename and not Path(filename).is_absolute():
            mesh.set('filename', str((folder / filename).resolve()))
            changed = True
    return ET.tostring(root, encoding='unicode') if changed else urdf_text
