"""Edits of a URDF for a simulated copy: chosen joints made fixed, relative mesh paths absolute.

The simulator freezes joints for the parts of the PR2 that never move in a plan (the torso lift and
the tucked left arm): a fixed joint has no degree of freedom, so the physics engine neither
integrates it nor solves a motor for it. The child links keep the pose they had at the given
position, because the joint's rotation (or translation) is folded into its ``<origin>``. The
edited copy is loaded from another folder, hence `absolute_mesh_paths`.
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
from m4m_core.robot.urdf_model import UrdfError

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
        origin = joint.find('origin')
        if origin is None:
            origin = ET.SubElement(joint, 'origin')
        xyz = _vector(origin.get('xyz'), '0 0 0', f'joint {name!r} origin xyz', source)
        roll, pitch, yaw = _vector(
            origin.get('rpy'), '0 0 0', f'joint {name!r} origin rpy', source
        )
        rotation = rotation_matrix(quaternion_from_rpy(roll, pitch, yaw))
        if kind == 'prismatic':
            xyz = xyz + rotation @ (axis * position)
        else:
            rotation = rotation @ _axis_rotation(axis, position)
        origin.set('xyz', ' '.join(repr(float(v)) for v in xyz))
        origin.set(
            'rpy', ' '.join(repr(v) for v in rpy_from_quaternion(quaternion_from_matrix(rotation)))
        )
        joint.set('type', 'fixed')
        for tag in _DOF_ELEMENTS:
            for element in joint.findall(tag):
                joint.remove(element)
    if remaining:
        msg = f'no joint named {sorted(remaining)} to freeze'
        raise UrdfError(msg, source)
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
