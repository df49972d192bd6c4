"""Rigid-body poses and rotation helpers (SI units, quaternions as x, y, z, w)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Vector3 = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]

UNIT_QUATERNION_TOLERANCE = 1e-6
"""Largest accepted deviation of a quaternion's norm from 1."""


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> Quaternion:
    """Quaternion (x, y, z, w) of fixed-axis roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)).

    Args:
        roll: rotation about x, in radians.
        pitch: rotation about y, in radians.
        yaw: rotation about z, in radians.
    """
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def rpy_from_quaternion(q: Quaternion) -> Vector3:
    """Fixed-axis roll, pitch, yaw in radians of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    sin_pitch = max(-1.0, min(1.0, 2 * (w * y - z * x)))
    pitch = math.asin(sin_pitch)
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def rotation_matrix(q: Quaternion) -> NDArray[np.float64]:
    """3x3 rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_matrix(m: NDArray[np.float64]) -> Quaternion:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix, with w >= 0."""
    trace = float(m[0, 0] + m[1, 1] + m[2, 2])
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = (
            (m[2, 1] - m[1, 2]) / s,
            (m[0, 2] - m[2, 0]) / s,
            (m[1, 0] - m[0, 1]) / s,
            0.25 * s,
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    norm = math.sqrt(sum(c * c for c in q))
    x, y, z, w = (float(c) / norm for c in q)
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    return x, y, z, w


def wrap_angle(angle: float) -> float:
    """The angle, radians, wrapped into [-π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def tilt_angle(q_from: Quaternion, q_to: Quaternion) -> float:
    """Angle in radians between the body z axes of two orientations (0 = equally upright)."""
    z_from = rotation_matrix(q_from)[:, 2]
    z_to = rotation_matrix(q_to)[:, 2]
    return math.acos(max(-1.0, min(1.0, float(z_from @ z_to))))


@dataclass(frozen=True, slots=True)
class Pose:
    """A rigid-body pose in SE(3): position in metres, orientation as a unit quaternion.

    Attributes:
        position: (x, y, z) in metres, in the planning frame (`base_footprint`).
        orientation: (x, y, z, w), unit norm.
    """

    position: Vector3 = (0.0, 0.0, 0.0)
    orientation: Quaternion = (0.0, 0.0, 0.0, 1.0)

    @classmethod
    def from_xyz_rpy(
        cls, x: float, y: float, z: float, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0
    ) -> Pose:
        """Pose from a position in metres and fixed-axis roll, pitch, yaw in radians."""
        return cls((float(x), float(y), float(z)), quaternion_from_rpy(roll, pitch, yaw))

    @classmethod
    def from_matrix(cls, matrix: NDArray[np.float64]) -> Pose:
        """Pose from a 4x4 homogeneous transform."""
        p = matrix[:3, 3]
        return cls((float(p[0]), float(p[1]), float(p[2])), quaternion_from_matrix(matrix[:3, :3]))

    @property
    def rpy(self) -> Vector3:
        """Fixed-axis roll, pitch, yaw in radians."""
        return rpy_from_quaternion(self.orientation)

    @property
    def yaw(self) -> float:
        """Yaw in radians."""
        return self.rpy[2]

    def rotation(self) -> NDArray[np.float64]:
        """3x3 rotation matrix."""
        return rotation_matrix(self.orientation)

    def matrix(self) -> NDArray[np.float64]:
        """4x4 homogeneous transform."""
        out = np.eye(4)
        out[:3, :3] = self.rotation()
        out[:3, 3] = self.position
        return out

    def with_position(self, x: float, y: float, z: float) -> Pose:
        """The same orientation at another position in metres."""
        return Pose((float(x), float(y), float(z)), self.orientation)

    def quaternion_norm_error(self) -> float:
        """Absolute deviation of the quaternion's norm from 1."""
        return abs(math.sqrt(sum(c * c for c in self.orientation)) - 1.0)
