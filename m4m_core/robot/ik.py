"""Inverse kinematics of the PR2 right arm for the tool and grasp frames.

A numeric solver: damped least squares (Levenberg-Marquardt steps with fixed damping) on the
geometric Jacobian, from many random starts solved together as one numpy batch, with the joints
clipped to their limits after every step. It replaces the reference planner's KDL
``ChainIkSolverPos_NR_JL`` with a free-angle search over the upper-arm roll (reference notes
§3.6): the random starts cover the redundancy the same way, and the distinct converged starts are
the several solutions a caller may choose from. All randomness comes from the caller's generator.

Why numeric rather than the analytic ``pr2-ikfast`` (40 µs a call, platform notes): ikfast solves
only for ``r_gripper_tool_frame`` from ``base_link`` at given free joints (torso, upper-arm roll),
its solutions are not limit-filtered, and it is a C++ extension built from an sdist on every user
machine. This solver handles both frames, soft or hard limits and any torso height directly, has
no compiled dependency, and measured 100 % success on reachable shelf targets at a few ms per call
(``m4m bench-ik``, ``bench/results/ik.md``), well inside the reference's 5 ms-per-grasp KDL budget
order of magnitude.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from m4m_core.geometry import Pose
from m4m_core.robot.kinematics import ArmKinematics, LimitKind, cross, default_arm
from m4m_core.robot.pr2 import GRASP_FRAME, TOOL_FRAME, TORSO_POSITION

FloatArray = NDArray[np.float64]

IK_FRAMES = (GRASP_FRAME, TOOL_FRAME)
"""Frames the solver accepts targets for."""

TORSO_RANGE = (0.0, 0.33)
"""Hard limits of the torso lift in metres (reference notes §9.1)."""


class IKStatus(enum.Enum):
    """Outcome of an IK query."""

    SUCCESS = 'success'
    """At least one solution within tolerance and limits."""
    NO_SOLUTION = 'no_solution'
    """No start converged: the target is out of reach (or too hard for the given budget)."""


@dataclass(frozen=True, slots=True)
class IKOptions:
    """Settings of the numeric IK solver.

    Attributes:
        position_tolerance: accepted position error of the frame, in m (> 0).
        orientation_tolerance: accepted rotation angle between reached and wanted orientation,
            in rad (> 0).
        max_iterations: damped least-squares steps per start (>= 1).
        restarts: random starts in total, seed included (>= 1).
        batch_size: starts iterated together as one numpy batch (>= 1).
        damping: damping factor of the least-squares step, in m (> 0); larger is slower but
            steadier near singularities.
        max_step: largest change of any joint per step, in rad (> 0).
        limits: 'soft' (safety-controller limits, as the reference planner) or 'hard'.
        distinct_tolerance: two solutions are the same if no joint differs by more than this, in
            rad (> 0; continuous joints compared modulo 2 pi).
        torso: torso lift in m, within [0, 0.33].
    """

    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    max_iterations: int = 60
    restarts: int = 96
    batch_size: int = 16
    damping: float = 0.02
    max_step: float = 1.0
    limits: LimitKind = 'soft'
    distinct_tolerance: float = 0.05
    torso: float = TORSO_POSITION

    def __post_init__(self) -> None:
        positive = {
            'position_tolerance': self.position_tolerance,
            'orientation_tolerance': self.orientation_tolerance,
            'damping': self.damping,
            'max_step': self.max_step,
            'distinct_tolerance': self.distinct_tolerance,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                message = f'IKOptions.{name} must be a positive finite number, got {value}'
                raise ValueError(message)
        for name, count in (
            ('max_iterations', self.max_iterations),
            ('restarts', self.restarts),
            ('batch_size', self.batch_size),
        ):
            if count < 1:
                message = f'IKOptions.{name} must be at least 1, got {count}'
                raise ValueError(message)
        if self.limits not in ('soft', 'hard'):
            message = f"IKOptions.limits must be 'soft' or 'hard', got {self.limits!r}"
            raise ValueError(message)
        if not TORSO_RANGE[0] <= self.torso <= TORSO_RANGE[1]:
            message = f'IKOptions.torso must be within {TORSO_RANGE} m, got {self.torso}'
            raise ValueError(message)


@dataclass(frozen=True, slots=True)
class IKSolution:
    """One arm configuration that reaches the target.

    Attributes:
        positions: the seven joint positions in rad, `ARM_JOINTS` order.
        position_error: remaining position error in m.
        orientation_error: remaining rotation angle in rad.
    """

    positions: tuple[float, ...]
    position_error: float
    orientation_error: float


@dataclass(frozen=True, slots=True)
class IKResult:
    """Outcome of `IKSolver.solve`.

    Attributes:
        status: SUCCESS when `solutions` is not empty.
        solutions: distinct solutions, nearest to the seed first (or in order found without one).
        starts: how many starts were iterated.
    """

    status: IKStatus
    solutions: tuple[IKSolution, ...]
    starts: int

    @property
    def best(self) -> IKSolution | None:
        """The first solution, if any."""
        return self.solutions[0] if self.solutions else None


class IKSolver:
    """Numeric IK of the right arm for `IK_FRAMES`.

    Args:
        kinematics: the arm model (default: the project's PR2).
        options: solver settings.
    """

    def __init__(
        self, kinematics: ArmKinematics | None = None, options: IKOptions | None = None
    ) -> None:
        self.kinematics = kinematics if kinematics is not None else default_arm()
        self.options = options if options is not None else IKOptions()
        lower, upper = self.kinematics.limits(self.options.limits)
        self._continuous = ~np.isfinite(lower)
        self._lower = np.where(self._continuous, -math.pi, lower)
        self._upper = np.where(self._continuous, math.pi, upper)

    def solve(
        self,
        target: Pose | ArrayLike,
        rng: np.random.Generator,
        frame: str = GRASP_FRAME,
        seed_q: ArrayLike | None = None,
        max_solutions: int = 1,
    ) -> IKResult:
        """Arm configurations placing `frame` at `target`.

        Args:
            target: wanted pose of `frame` in ``base_footprint`` (a `Pose` or a 4x4 matrix).
            rng: source of the random starts.
            frame: the grasp frame (default) or the tool frame.
            seed_q: a configuration to start from first and to sort solutions by (rad, (7,)).
            max_solutions: stop once this many distinct solutions are found (>= 1).

        Returns:
            The result; solutions lie within the chosen limits and the tolerances.

        Raises:
            ValueError: an unsupported frame, a malformed target or seed, or max_solutions < 1.
        """
        goal = _target_matrix(target)
        if frame not in IK_FRAMES:
            message = f'IK frame must be one of {IK_FRAMES}, got {frame!r}'
            raise ValueError(message)
        if max_solutions < 1:
            message = f'max_solutions must be at least 1, got {max_solutions}'
            raise ValueError(message)
        seed = None
        if seed_q is not None:
            seed = np.asarray(seed_q, dtype=np.float64)
            if seed.shape != self._lower.shape or not np.all(np.isfinite(seed)):
                message = f'seed_q must be 7 finite joint positions, got {seed_q!r}'
                raise ValueError(message)
        options = self.options
        found: list[FloatArray] = []
        errors: list[tuple[float, float]] = []
        starts = 0
        while starts < options.restarts and len(found) < max_solutions:
            count = min(options.batch_size, options.restarts - starts)
            batch = rng.uniform(self._lower, self._upper, size=(count, self._lower.size))
            if starts == 0 and seed is not None:
                batch[0] = np.clip(seed, self._lower, self._upper)
                batch[0, self._continuous] = seed[self._continuous]
            starts += count
            q, position_error, angle_error = self._iterate(
                batch, goal, frame, max_solutions - len(found)
            )
            ok = (position_error <= options.position_tolerance) & (
                angle_error <= options.orientation_tolerance
            )
            for i in np.flatnonzero(ok):
                candidate = self._normalise(q[i], seed)
                if not any(self._same(candidate, other) for other in found):
                    found.append(candidate)
                    errors.append((float(position_error[i]), float(angle_error[i])))
                if len(found) >= max_solutions:
                    break
        solutions = [
            IKSolution(tuple(float(v) for v in q), p, a)
            for q, (p, a) in zip(found, errors, strict=True)
        ]
        if seed is not None:
            solutions.sort(key=lambda s: float(np.linalg.norm(np.array(s.positions) - seed)))
        status = IKStatus.SUCCESS if solutions else IKStatus.NO_SOLUTION
        return IKResult(status, tuple(solutions), starts)

    def _iterate(
        self, q: FloatArray, goal: FloatArray, frame: str, wanted: int
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Damped least-squares steps from a batch of starts; returns q and final errors.

        Stops early once `wanted` starts have converged.
        """
        options = self.options
        kinematics = self.kinematics
        goal_rotation = goal[:3, :3]
        goal_position = goal[:3, 3]
        damping = options.damping**2 * np.eye(6)
        active = np.ones(q.shape[0], dtype=bool)
        position_error = np.full(q.shape[0], np.inf)
        angle_error = np.full(q.shape[0], np.inf)
        for _ in range(options.max_iterations + 1):
            index = np.flatnonzero(active)
            if index.size == 0:
                break
            pose, jacobian = kinematics.pose_and_jacobian(q[index], frame, options.torso)
            linear = goal_position - pose[:, :3, 3]
            angular = _rotation_error(pose[:, :3, :3], goal_rotation)
            position_error[index] = np.linalg.norm(linear, axis=1)
            angle_error[index] = _rotation_angle(pose[:, :3, :3], goal_rotation)
            done = (position_error[index] <= options.position_tolerance) & (
                angle_error[index] <= options.orientation_tolerance
            )
            active[index[done]] = False
            if np.count_nonzero(~active) >= wanted:
                break  # only converged starts are ever deactivated
            keep = ~done
            index, jacobian = index[keep], jacobian[keep]
            if index.size == 0:
                break
            error = np.concatenate([linear[keep], angular[keep]], axis=1)
            normal = jacobian @ jacobian.transpose(0, 2, 1) + damping
            step = np.einsum(
                'nji,nj->ni', jacobian, np.linalg.solve(normal, error[:, :, None])[..., 0]
            )
            largest = np.max(np.abs(step), axis=1, keepdims=True)
            step *= np.minimum(1.0, options.max_step / np.maximum(largest, 1e-12))
            moved = q[index] + step
            limited = ~self._continuous
            moved[:, limited] = np.clip(
                moved[:, limited], self._lower[limited], self._upper[limited]
            )
            q[index] = moved
        return q, position_error, angle_error

    def _normalise(self, q: FloatArray, seed: FloatArray | None) -> FloatArray:
        """Continuous joints wrapped to within pi of the seed (of 0 without one)."""
        out = q.copy()
        centre = np.zeros_like(q) if seed is None else seed
        wrapped = centre + (q - centre + math.pi) % (2 * math.pi) - math.pi
        out[self._continuous] = wrapped[self._continuous]
        return out

    def _same(self, a: FloatArray, b: FloatArray) -> bool:
        difference = np.abs(a - b)
        cyclic = np.minimum(difference, 2 * math.pi - difference % (2 * math.pi))
        difference = np.where(self._continuous, cyclic, difference)
        return bool(np.max(difference) <= self.options.distinct_tolerance)


def solve(
    target: Pose | ArrayLike,
    rng: np.random.Generator,
    frame: str = GRASP_FRAME,
    seed_q: ArrayLike | None = None,
    max_solutions: int = 1,
    options: IKOptions | None = None,
) -> IKResult:
    """`IKSolver.solve` with the project's PR2 model; see there."""
    return IKSolver(options=options).solve(target, rng, frame, seed_q, max_solutions)


def _target_matrix(target: Pose | ArrayLike) -> FloatArray:
    if isinstance(target, Pose):
        return target.matrix()
    matrix = np.asarray(target, dtype=np.float64)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        message = f'IK target must be a Pose or a finite 4x4 matrix, got shape {matrix.shape}'
        raise ValueError(message)
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6):
        message = 'IK target rotation is not orthonormal'
        raise ValueError(message)
    return matrix


def _rotation_error(rotation: FloatArray, goal: FloatArray) -> FloatArray:
    """(N, 3) world-frame rotation vector that turns each `rotation` towards `goal`.

    Half the sum of the column cross products: sin(angle) * axis, exact in direction and
    first-order in size, which is what a Gauss-Newton step needs.
    """
    columns = rotation.transpose(0, 2, 1)  # (N, column, component)
    cross_sum: FloatArray = 0.5 * cross(columns, goal.T[None]).sum(axis=1)
    return cross_sum


def _rotation_angle(rotation: FloatArray, goal: FloatArray) -> FloatArray:
    """(N,) angle in rad between each `rotation` and `goal`."""
    cosine = (np.einsum('nij,ij->n', rotation, goal) - 1.0) / 2.0
    angle: FloatArray = np.arccos(np.clip(cosine, -1.0, 1.0))
    return angle
