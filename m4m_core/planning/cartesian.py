"""Straight-line Cartesian motions of one arm frame, by damped least-squares IK stepping.

Used for the retrieval's straight phases (docs/reference.md §3.4-3.5): pre-grasp → grasp, the lift
and the extraction out of the shelf. The frame's position is interpolated linearly and its
orientation by slerp in steps of at most `position_step` / `angle_step`; each intermediate pose
is reached from the previous joint state by damped least-squares iterations (Wampler 1986) on the
geometric Jacobian, within the soft limits. A step that needs a large joint change (a branch
flip) or does not converge ends the motion with a failure instead of jumping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from m4m_core.options import bound, check_options
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import ForwardKinematics

FloatArray = NDArray[np.float64]


@runtime_checkable
class PoseJacobianKinematics(Protocol):
    """Kinematics that also give a frame's pose and Jacobian from one pass down the chain."""

    def fk(self, q: FloatArray, frame: str) -> FloatArray:
        """As `ForwardKinematics.fk`."""
        ...

    def jacobian(self, q: FloatArray, frame: str) -> FloatArray:
        """As `ForwardKinematics.jacobian`."""
        ...

    def pose_and_jacobian(self, q: FloatArray, frame: str) -> tuple[FloatArray, FloatArray]:
        """``(fk(q, frame), jacobian(q, frame))``, the same values."""
        ...


@dataclass(frozen=True, slots=True)
class CartesianOptions:
    """Options of `straight_line`.

    Attributes:
        position_step: largest frame translation between consecutive states, metres (> 0).
        angle_step: largest frame rotation between consecutive states, rad (> 0).
        position_tolerance: accepted position error of each state, metres (> 0).
        angle_tolerance: accepted orientation error of each state, rad (> 0).
        max_iterations: damped least-squares iterations per state (>= 1).
        damping: damping factor λ of the least-squares step (>= 0), in m.
        max_joint_step: largest change of any joint between consecutive states, rad (> 0);
            a larger one is treated as a kinematic branch flip and fails the motion.
    """

    position_step: float = field(
        default=0.01, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    angle_step: float = field(
        default=math.radians(2.0), metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    position_tolerance: float = field(
        default=1e-3, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    angle_tolerance: float = field(
        default=0.01, metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    max_iterations: int = field(default=30, metadata=bound(min=1))
    damping: float = field(default=0.02, metadata=bound(min=0.0))
    max_joint_step: float = field(
        default=0.25, metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )

    def __post_init__(self) -> None:
        check_options(self)


@dataclass(frozen=True, slots=True)
class CartesianPath:
    """Result of `straight_line`.

    Attributes:
        reached: True if every intermediate pose, the target included, was reached.
        states: (N, 7) joint states, the start first; on failure, the reached prefix.
        message: why the motion stopped, if it failed.
    """

    reached: bool
    states: FloatArray
    message: str = ''


ORTHONORMAL_TOLERANCE = 1e-13
"""Largest deviation of R Rᵀ from the identity for which `rotation_vector` uses its own
arithmetic (SciPy projects a matrix onto the rotations first once it deviates by 1e-12)."""


def rotation_vector(rotation: FloatArray) -> FloatArray:
    """(3,) rotation vector in rad of a 3x3 rotation matrix.

    The value of SciPy's ``Rotation.from_matrix(rotation).as_rotvec()``, bit for bit: the
    quaternion from the largest of the diagonal and the trace (Markley 2008), normalised, made
    canonical (w >= 0), then angle = 2 atan2(|xyz|, w) and the vector |xyz| scaled to it (a
    Taylor series below 1e-3 rad), in the same order of floating-point operations. Computed on
    Python floats it takes about 2 µs instead of SciPy's 45-120 µs, mostly call overhead, which
    was over a quarter of the time of a damped least-squares iteration of `solve_near`
    (profiled on the retrievals of the level-3 scene 300001). A matrix that is not orthonormal
    to `ORTHONORMAL_TOLERANCE` (or is a reflection) goes to SciPy itself.
    """
    rows = rotation.tolist()
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = rows
    gram = max(
        abs(m00 * m00 + m01 * m01 + m02 * m02 - 1.0),
        abs(m10 * m10 + m11 * m11 + m12 * m12 - 1.0),
        abs(m20 * m20 + m21 * m21 + m22 * m22 - 1.0),
        abs(m00 * m10 + m01 * m11 + m02 * m12),
        abs(m00 * m20 + m01 * m21 + m02 * m22),
        abs(m10 * m20 + m11 * m21 + m12 * m22),
    )
    determinant = (
        m00 * (m11 * m22 - m12 * m21)
        - m01 * (m10 * m22 - m12 * m20)
        + m02 * (m10 * m21 - m11 * m20)
    )
    if not (gram <= ORTHONORMAL_TOLERANCE and determinant > 0):
        return np.asarray(Rotation.from_matrix(rotation).as_rotvec(), dtype=np.float64)
    trace = m00 + m11 + m22
    choice, largest = 0, m00
    for index, value in ((1, m11), (2, m22), (3, trace)):
        if value > largest:
            choice, largest = index, value
    quat = [0.0, 0.0, 0.0, 0.0]
    if choice == 3:
        quat = [m21 - m12, m02 - m20, m10 - m01, 1 + trace]
    else:
        i = choice
        j = (i + 1) % 3
        k = (j + 1) % 3
        quat[i] = 1 - trace + 2 * rows[i][i]
        quat[j] = rows[j][i] + rows[i][j]
        quat[k] = rows[k][i] + rows[i][k]
        quat[3] = rows[k][j] - rows[j][k]
    x, y, z, w = quat
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    if w < 0 or (w == 0 and (x < 0 or (x == 0 and (y < 0 or (y == 0 and z < 0))))):
        x, y, z, w = -x, -y, -z, -w
    angle = 2 * math.atan2(math.sqrt(x * x + y * y + z * z), w)
    if angle <= 1e-3:
        squared = angle * angle
        scale = 2 + squared / 12 + 7 * squared * squared / 2880
    else:
        scale = angle / math.sin(angle / 2)
    return np.array([scale * x, scale * y, scale * z])


def pose_error(current: FloatArray, target: FloatArray) -> FloatArray:
    """(6,) error (position m, rotation vector rad) from one 4x4 pose to another, base frame."""
    rotation = target[:3, :3] @ current[:3, :3].T
    return np.concatenate([target[:3, 3] - current[:3, 3], rotation_vector(rotation)])


def solve_near(
    kinematics: ForwardKinematics,
    q_seed: FloatArray,
    target: FloatArray,
    frame: str,
    space: JointSpace,
    options: CartesianOptions,
) -> FloatArray | None:
    """Joint state near `q_seed` placing `frame` at the 4x4 `target`, or None.

    Damped least squares from `q_seed`, clamped to the space's bounds on bounded joints. With
    `PoseJacobianKinematics`, each iteration takes the pose and the Jacobian from one
    `pose_and_jacobian` call: the same values as `fk` and `jacobian`, in 0.26 ms instead of
    0.45 ms on the PR2 (the Jacobian of the converged iteration is then computed unused).
    """
    q = np.array(q_seed, dtype=np.float64, copy=True)
    lower, upper = np.asarray(space.lower), np.asarray(space.upper)
    bounded = ~np.asarray(space.continuous)
    damping2 = options.damping**2
    joint = kinematics if isinstance(kinematics, PoseJacobianKinematics) else None
    for _ in range(options.max_iterations):
        if joint is not None:
            pose, jac = joint.pose_and_jacobian(q, frame)
        else:
            pose, jac = kinematics.fk(q, frame), None
        error = pose_error(pose, target)
        if (
            np.linalg.norm(error[:3]) <= options.position_tolerance
            and np.linalg.norm(error[3:]) <= options.angle_tolerance
        ):
            return q
        if jac is None:
            jac = kinematics.jacobian(q, frame)
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping2 * np.eye(6), error)
        q = q + step
        q[bounded] = np.clip(q[bounded], lower[bounded], upper[bounded])
    error = pose_error(kinematics.fk(q, frame), target)
    if (
        np.linalg.norm(error[:3]) <= options.position_tolerance
        and np.linalg.norm(error[3:]) <= options.angle_tolerance
    ):
        return q
    return None


def straight_line(
    kinematics: ForwardKinematics,
    q_start: FloatArray,
    target: FloatArray,
    frame: str,
    space: JointSpace,
    options: CartesianOptions | None = None,
) -> CartesianPath:
    """Joint states moving `frame` on a straight line from its pose at `q_start` to `target`.

    Args:
        kinematics: forward kinematics and Jacobians.
        q_start: (7,) start state in rad.
        target: 4x4 goal pose of `frame` in the base frame.
        frame: the moving frame (e.g. the grasp frame).
        space: joint limits (bounded joints are kept inside).
        options: step sizes and tolerances.
    """
    options = options if options is not None else CartesianOptions()
    q_start = np.asarray(q_start, dtype=np.float64)
    start = kinematics.fk(q_start, frame)
    distance = float(np.linalg.norm(target[:3, 3] - start[:3, 3]))
    angle = float(np.linalg.norm(pose_error(start, target)[3:]))
    count = max(1, math.ceil(max(distance / options.position_step, angle / options.angle_step)))
    rotations = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([start[:3, :3], target[:3, :3]])))
    fractions = np.arange(1, count + 1, dtype=np.float64) / count
    orientations = rotations(fractions).as_matrix()
    states = [q_start]
    for k, fraction in enumerate(fractions):
        waypoint = np.eye(4)
        waypoint[:3, :3] = orientations[k]
        waypoint[:3, 3] = start[:3, 3] + fraction * (target[:3, 3] - start[:3, 3])
        q = solve_near(kinematics, states[-1], waypoint, frame, space, options)
        if q is None:
            msg = f'IK did not converge at {fraction * distance:.3f} m of {distance:.3f} m'
            return CartesianPath(False, np.asarray(states), msg)
        jump = float(np.max(np.abs(space.difference(states[-1], q))))
        if jump > options.max_joint_step:
            msg = f'joint jump of {jump:.3f} rad at {fraction * distance:.3f} m (branch flip)'
            return CartesianPath(False, np.asarray(states), msg)
        states.append(states[-1] + space.difference(states[-1], q))
    return CartesianPath(True, np.asarray(states))
