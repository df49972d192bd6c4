"""Joint-space paths that hold a frame level: RRT-Connect with projection onto the constraint.

The reference planned the final extraction from the lift state back to the home state with the
held object's roll and pitch within 5°, yaw free (docs/reference.md §3.5), so a carried object is
not tipped on the way out. This planner keeps that constraint in joint space. The two trees grow
as in RRT-Connect (`m4m_core.planning.joint_planner`), greedily toward a uniform sample and then
toward each other, but every step of at most `LevelPlannerOptions.step` rad is projected back onto
the constraint before it is checked (the constrained bidirectional RRT of Berenson, Srinivasa,
Ferguson and Kuffner, ICRA 2009). The projection is damped least squares on the two horizontal
rows of the frame's angular Jacobian, which turn the frame's z axis back toward the world's.

The constraint is the frame's tilt, the angle between its z axis and the world's: a tilt within
`tolerance` bounds roll and pitch (Z-Y-X angles) by `tolerance` each, as cos(tilt) = cos(roll)
cos(pitch). Every checked state of every edge, shortcuts included, keeps to it. All randomness
comes from the injected generator, so the same query and seed give the same path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from m4m_core.deadline import Deadline
from m4m_core.options import bound, check_options
from m4m_core.planning.joint_planner import (
    JointPath,
    JointPlanner,
    JointSpace,
    SearchTree,
    as_rows,
)
from m4m_core.planning.ports import ArmCollisionChecker, ForwardKinematics
from m4m_core.planning.status import PlanningStatus

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MIN_PROGRESS = 0.1
"""A projected step must bring the tree this fraction of `LevelPlannerOptions.step` closer."""


@dataclass(frozen=True, slots=True)
class LevelPlannerOptions:
    """Options of `LevelPlanner`.

    Attributes:
        tolerance: largest tilt of the frame's z axis from the world's along the path, rad, in
            (0, π/2) (reference 5°, on roll and pitch each).
        step: largest Euclidean joint distance between consecutive tree states, rad (> 0).
        projection_iterations: damped least-squares iterations projecting one state onto the
            constraint (>= 1).
        damping: damping factor of the projection, rad (>= 0).
    """

    tolerance: float = field(
        default=math.radians(5.0),
        metadata=bound(
            unit='rad', min=0.0, max=math.pi / 2, min_exclusive=True, max_exclusive=True
        ),
    )
    step: float = field(default=0.1, metadata=bound(unit='rad', min=0.0, min_exclusive=True))
    projection_iterations: int = field(default=20, metadata=bound(min=1))
    damping: float = field(default=0.05, metadata=bound(min=0.0))

    def __post_init__(self) -> None:
        check_options(self)


def tilt(kinematics: ForwardKinematics, q: FloatArray, frame: str) -> FloatArray:
    """The angle between `frame`'s z axis and the world's at each state of `q` (n, 7), rad."""
    z = kinematics.fk(np.atleast_2d(q), frame)[:, 2, 2]
    return np.arccos(np.clip(z, -1.0, 1.0))


class LevelChecker:
    """An `ArmCollisionChecker` that also counts a state tilting `frame` too far as a collision.

    Args:
        inner: the collision checker.
        kinematics: forward kinematics of `frame`.
        frame: the frame held level.
        tolerance: the largest tilt allowed, rad.
    """

    def __init__(
        self,
        inner: ArmCollisionChecker,
        kinematics: ForwardKinematics,
        frame: str,
        tolerance: float,
    ) -> None:
        self.inner = inner
        self.kinematics = kinematics
        self.frame = frame
        self.tolerance = tolerance

    def in_collision(self, q_batch: FloatArray) -> BoolArray:
        """True per state that collides or tilts the frame more than `tolerance`."""
        tilted = tilt(self.kinematics, q_batch, self.frame) > self.tolerance
        return np.asarray(tilted | self.inner.in_collision(q_batch), dtype=bool)

    def colliding_objects(self, q: FloatArray) -> frozenset[int]:
        """The objects `q` collides with (a tilt names none)."""
        return self.inner.colliding_objects(q)


class LevelPlanner:
    """Bidirectional RRT with projection: joint paths that keep a frame's tilt bounded.

    Args:
        kinematics: forward kinematics and Jacobians of `frame`.
        frame: the frame held level (the grasp frame for a held object).
        space: the joint limits searched.
        options: planner options.
        edges: checks edges densely and shortcuts found paths (its `collision_step` and
            `shortcut_attempts`); default a `JointPlanner` over `space`.
    """

    def __init__(
        self,
        kinematics: ForwardKinematics,
        frame: str,
        space: JointSpace,
        options: LevelPlannerOptions | None = None,
        edges: JointPlanner | None = None,
    ) -> None:
        self.kinematics = kinematics
        self.frame = frame
        self.space = space
        self.options = options if options is not None else LevelPlannerOptions()
        self.edges = edges if edges is not None else JointPlanner(space)
        self._lower = np.where(space.continuous, -np.inf, space.lower)
        self._upper = np.where(space.continuous, np.inf, space.upper)

    def project(self, q: FloatArray) -> FloatArray | None:
        """`q` moved onto the constraint (tilt within half the tolerance), or None.

        A state already within half the tolerance is returned unchanged. A query's start and
        goal are never projected: they need only be within the tolerance.
        """
        options = self.options
        target = 0.5 * options.tolerance
        state = np.asarray(q, dtype=np.float64)
        for _ in range(options.projection_iterations):
            rotation = self.kinematics.fk(state, self.frame)[:3, :3]
            z_axis = rotation[:, 2]
            if math.acos(min(1.0, max(-1.0, float(z_axis[2])))) <= target:
                return state
            # Rotating by ω turns z_axis by ω × z_axis; ω = z_axis × ẑ turns it toward ẑ.
            error = np.array([z_axis[1], -z_axis[0]])
            angular = self.kinematics.jacobian(state, self.frame)[3:5, :]
            gram = angular @ angular.T + options.damping**2 * np.eye(2)
            state = np.clip(
                state + angular.T @ np.linalg.solve(gram, error), self._lower, self._upper
            )
        return None

    def plan(
        self,
        start: FloatArray,
        goal: FloatArray,
        checker: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
        max_iterations: int,
    ) -> JointPath:
        """A path from `start` to `goal` whose checked states are free and level.

        Args:
            start: start joint positions, rad (7,); its tilt must be within the tolerance.
            goal: goal joint positions, rad (7,); likewise.
            checker: the collision test of every checked state.
            deadline: the search stops with TIMEOUT once it expires.
            rng: the only source of randomness.
            max_iterations: samples drawn before giving up with NO_PATH (>= 1).

        Returns:
            A `JointPath` as `JointPlanner.plan` gives, every state of its edges at the
            edges' `collision_step` free under `checker` and level within the tolerance.
        """
        level = LevelChecker(checker, self.kinematics, self.frame, self.options.tolerance)
        q_start = np.asarray(start, dtype=np.float64)
        q_goal = np.asarray(goal, dtype=np.float64)
        for label, q in (('start', q_start), ('goal', q_goal)):
            if q.shape != (self.space.dimension,) or not self.space.within_limits(q):
                msg = f'{label} must be {self.space.dimension} joint positions within limits'
                return JointPath(PlanningStatus.INVALID_INPUT, message=msg)
            if level.in_collision(q[None, :])[0]:
                msg = f'{label} is in collision or tilts {self.frame} beyond the tolerance'
                return JointPath(PlanningStatus.INVALID_INPUT, message=msg)
        if max_iterations < 1:
            return JointPath(PlanningStatus.INVALID_INPUT, message='max_iterations must be >= 1')
        if self.edges.segment_free(q_start, q_goal, level):
            states = self.space.unwrap(np.stack([q_start, q_goal]))
            return JointPath(PlanningStatus.SUCCESS, as_rows(states), 'direct segment', 0, (1, 1))
        trees = SearchTree(q_start), SearchTree(q_goal)
        for iteration in range(1, max_iterations + 1):
            if deadline.expired:
                return self._failed(PlanningStatus.TIMEOUT, iteration - 1, trees)
            grow, other = trees[(iteration - 1) % 2], trees[iteration % 2]
            new, _ = self._grow(grow, self.space.sample(rng), level)
            if new < 0:
                continue
            joint, reached = self._grow(other, grow.states[new], level)
            if reached:
                path = [*grow.branch(new), *other.branch(joint)[::-1]]
                if grow is trees[1]:
                    path.reverse()
                raw = self.space.unwrap(np.asarray(path, dtype=np.float64))
                smooth = self.edges.shortcut(raw, level, deadline, rng)
                msg = f'level RRT-Connect, {iteration} iterations, {len(smooth)} states'
                sizes = (len(trees[0]), len(trees[1]))
                return JointPath(PlanningStatus.SUCCESS, as_rows(smooth), msg, iteration, sizes)
        return self._failed(PlanningStatus.NO_PATH, max_iterations, trees)

    def _grow(self, tree: SearchTree, target: FloatArray, level: LevelChecker) -> tuple[int, bool]:
        """Projected steps from the tree's nearest state toward `target` until blocked.

        Returns:
            The index of the last state added (-1 if none) and whether `target` was joined: a
            free, level straight edge from the last state to it.
        """
        near = int(np.argmin(self.space.distance(tree.states, target[None, :])))
        index, current = near, tree.states[near].copy()
        added = -1
        remaining = float(self.space.distance(current, target))
        while True:
            if remaining <= self.options.step and self.edges.segment_free(current, target, level):
                return index, True
            delta = self.space.difference(current, target)
            stepped = self.project(current + delta * min(1.0, self.options.step / remaining))
            if stepped is None:
                return added, False
            after = float(self.space.distance(stepped, target))
            stalled = after > remaining - MIN_PROGRESS * self.options.step
            if stalled or not self.edges.segment_free(current, stepped, level):
                return added, False
            index = added = tree.add(stepped, index)
            current, remaining = stepped, after

    @staticmethod
    def _failed(
        status: PlanningStatus,
        iterations: int,
        trees: tuple[SearchTree, SearchTree],
    ) -> JointPath:
        sizes = (len(trees[0]), len(trees[1]))
        word = 'time budget exhausted' if status is PlanningStatus.TIMEOUT else 'no level path'
        msg = f'{word} after {iterations} iterations (trees of {sizes[0]} and {sizes[1]})'
        return JointPath(status, message=msg, iterations=iterations, tree_sizes=sizes)
