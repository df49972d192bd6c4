"""Joint-space motion planning: seeded bidirectional RRT-Connect with path shortcutting.

The reference planned every retrieval phase with MHA* on a 1° joint lattice (docs/reference.md
§3.1-3.3). This module is the sampling-based replacement: RRT-Connect (Kuffner & LaValle, ICRA
2000) between two joint states, every edge checked densely (at most `collision_step` per joint
between checked states, all states of an edge checked in one batch), then randomised shortcutting
of the found path. Continuous joints (PR2 forearm roll and wrist roll) wrap: distances and
interpolation take the short way round, and returned paths are unwrapped so consecutive states
never jump by 2π. All randomness comes from the injected generator, so the same seed, checker and
query give the same path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from m4m_core.deadline import Deadline
from m4m_core.options import bound, check_options
from m4m_core.planning.ports import ArmCollisionChecker
from m4m_core.planning.status import PlanningStatus
from m4m_core.robot.pr2 import ARM_LIMITS

FloatArray = NDArray[np.float64]

CONTINUOUS_SAMPLE_RANGE = (-math.pi, math.pi)
"""Interval in radians from which continuous joints are sampled."""

PREFIX_FIRST_BATCH = 2
"""States of an extension checked in the first collision batch (`JointPlanner._free_prefix`)."""


@dataclass(frozen=True, slots=True)
class JointSpace:
    """A box of joint positions, some joints continuous (unbounded, wrapping).

    Attributes:
        lower: lower bound per joint in rad (ignored for continuous joints).
        upper: upper bound per joint in rad (ignored for continuous joints).
        continuous: True for joints without position limits.
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    continuous: tuple[bool, ...]

    def __post_init__(self) -> None:
        if not len(self.lower) == len(self.upper) == len(self.continuous) > 0:
            msg = (
                f'lower ({len(self.lower)}), upper ({len(self.upper)}) and continuous '
                f'({len(self.continuous)}) need the same, non-zero length'
            )
            raise ValueError(msg)
        for index, (lo, hi, wraps) in enumerate(
            zip(self.lower, self.upper, self.continuous, strict=True)
        ):
            if not wraps and not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                msg = f'joint {index}: need finite bounds lower < upper, got [{lo}, {hi}]'
                raise ValueError(msg)

    @classmethod
    def pr2_right_arm(cls, *, soft_limits: bool = True) -> JointSpace:
        """The PR2 right arm within its soft (default) or hard limits (docs/reference.md §9.1)."""
        return cls(
            lower=tuple(lim.soft_lower if soft_limits else lim.lower for lim in ARM_LIMITS),
            upper=tuple(lim.soft_upper if soft_limits else lim.upper for lim in ARM_LIMITS),
            continuous=tuple(lim.continuous for lim in ARM_LIMITS),
        )

    @property
    def dimension(self) -> int:
        """Number of joints."""
        return len(self.lower)

    def difference(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """Return b - a per joint in rad, continuous joints the short way round (broadcasts)."""
        delta = np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64)
        wraps = np.asarray(self.continuous)
        if wraps.any():
            delta = delta.copy()
            delta[..., wraps] = np.mod(delta[..., wraps] + math.pi, 2.0 * math.pi) - math.pi
        return delta

    def distance(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """Euclidean joint-space distance in rad (continuous joints wrapped; broadcasts)."""
        return np.asarray(np.linalg.norm(self.difference(a, b), axis=-1), dtype=np.float64)

    def within_limits(self, q: FloatArray, tolerance: float = 1e-9) -> bool:
        """True if every bounded joint of `q` (or of every row of `q`) is within bounds."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        bounded = ~np.asarray(self.continuous)
        lower = np.asarray(self.lower)[bounded] - tolerance
        upper = np.asarray(self.upper)[bounded] + tolerance
        values = q[:, bounded]
        return bool(np.all((values >= lower) & (values <= upper)))

    def sample(self, rng: np.random.Generator) -> FloatArray:
        """A uniformly random state (continuous joints in `CONTINUOUS_SAMPLE_RANGE`)."""
        wraps = np.asarray(self.continuous)
        lower = np.where(wraps, CONTINUOUS_SAMPLE_RANGE[0], self.lower)
        upper = np.where(wraps, CONTINUOUS_SAMPLE_RANGE[1], self.upper)
        return np.asarray(rng.uniform(lower, upper), dtype=np.float64)

    def unwrap(self, states: FloatArray) -> FloatArray:
        """The same states with continuous joints shifted by multiples of 2π to never jump.

        The first state is kept; each next one becomes previous + the short-way difference.
        """
        states = np.array(states, dtype=np.float64, copy=True)
        for k in range(1, len(states)):
            states[k] = states[k - 1] + self.difference(states[k - 1], states[k])
        return states

    def interpolate(self, a: FloatArray, b: FloatArray, max_step: float) -> FloatArray:
        """States from `a` (excluded) to `b` (included), at most `max_step` rad per joint apart.

        Continuous joints go the short way; the last row is `a` + difference(a, b).
        """
        delta = self.difference(a, b)
        count = max(1, math.ceil(float(np.max(np.abs(delta))) / max_step - 1e-9))
        fractions = np.arange(1, count + 1, dtype=np.float64) / count
        return np.asarray(a + fractions[:, None] * delta[None, :], dtype=np.float64)


@dataclass(frozen=True, slots=True)
class JointPlannerOptions:
    """Options of `JointPlanner`.

    Attributes:
        max_extension: longest tree edge added by one extension, Euclidean joint distance in
            rad (> 0).
        collision_step: largest change of any joint between two collision-checked states of an
            edge, in rad (> 0; 1° by default, the reference lattice resolution).
        max_iterations: RRT-Connect iterations (samples) before giving up with NO_PATH (>= 1).
        shortcut_attempts: random shortcut attempts on a found path (>= 0).
        try_direct_first: check the straight segment start → goal before growing trees.
    """

    max_extension: float = field(
        default=0.6, metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    collision_step: float = field(
        default=math.radians(1.0),
        metadata=bound(unit='rad', min=0.0, max=math.pi, min_exclusive=True),
    )
    max_iterations: int = field(default=4000, metadata=bound(min=1))
    shortcut_attempts: int = field(default=60, metadata=bound(min=0))
    try_direct_first: bool = True

    def __post_init__(self) -> None:
        check_options(self)


@dataclass(frozen=True, slots=True)
class JointPath:
    """Result of a joint-space query.

    Attributes:
        status: SUCCESS, TIMEOUT, NO_PATH, or INVALID_INPUT (start or goal invalid).
        states: the path, start first, goal (possibly shifted by 2π on continuous joints) last;
            empty unless SUCCESS. Rows of joint positions in rad.
        message: what happened, in words.
        iterations: RRT-Connect iterations used (0 if the direct segment was free).
        tree_sizes: number of states in the start and goal trees when the search ended.
    """

    status: PlanningStatus
    states: tuple[tuple[float, ...], ...] = ()
    message: str = ''
    iterations: int = 0
    tree_sizes: tuple[int, int] = (0, 0)

    def as_array(self) -> FloatArray:
        """The states as an (N, joints) array in rad."""
        return np.asarray(self.states, dtype=np.float64)


class SearchTree:
    """States and parent links of one RRT tree, in a growing array (also `LevelPlanner`'s)."""

    def __init__(self, root: FloatArray) -> None:
        self._states = np.empty((256, root.shape[0]), dtype=np.float64)
        self._states[0] = root
        self.parents: list[int] = [-1]

    def __len__(self) -> int:
        return len(self.parents)

    @property
    def states(self) -> FloatArray:
        """The tree's states, (n, d) rad, in the order they were added (a view)."""
        return self._states[: len(self.parents)]

    def add(self, state: FloatArray, parent: int) -> int:
        """Add `state` under the state at index `parent`; returns its index."""
        size = len(self.parents)
        if size == self._states.shape[0]:
            self._states = np.concatenate([self._states, np.empty_like(self._states)])
        self._states[size] = state
        self.parents.append(parent)
        return size

    def branch(self, index: int) -> list[FloatArray]:
        """States from the root to `index`."""
        out = []
        while index >= 0:
            out.append(self._states[index].copy())
            index = self.parents[index]
        return out[::-1]


class JointPlanner:
    """RRT-Connect between two joint states, with shortcutting.

    Args:
        space: the joint box searched (e.g. `JointSpace.pr2_right_arm()`).
        options: planner options.
    """

    def __init__(self, space: JointSpace, options: JointPlannerOptions | None = None) -> None:
        self.space = space
        self.options = options if options is not None else JointPlannerOptions()

    def segment_free(self, a: FloatArray, b: FloatArray, checker: ArmCollisionChecker) -> bool:
        """True if every state of the densely interpolated segment a → b (a excluded) is free."""
        states = self.space.interpolate(a, b, self.options.collision_step)
        return not bool(np.any(checker.in_collision(states)))

    def _free_prefix(
        self, a: FloatArray, b: FloatArray, checker: ArmCollisionChecker
    ) -> tuple[FloatArray | None, bool]:
        """The farthest checked state toward b reachable from a, and whether b was reached.

        The states are checked in batches of `PREFIX_FIRST_BATCH`, then twice as many each
        time, up to the first batch with a collision: the result is that of checking them all
        at once. Measured on the retrievals of the level-2/3 scenes 200000-200001 and
        300000-300002, 86 % of the extensions hit an obstacle, most at their first state (a
        tree's frontier states lie at obstacle boundaries), and three quarters of the states
        checked in one batch lay past the first hit.
        """
        states = self.space.interpolate(a, b, self.options.collision_step)
        start, size = 0, PREFIX_FIRST_BATCH
        while start < len(states):
            hits = np.flatnonzero(checker.in_collision(states[start : start + size]))
            if hits.size:
                first = start + int(hits[0])
                return (states[first - 1] if first > 0 else None), False
            start, size = start + size, 2 * size
        return states[-1], True

    def _steer(self, a: FloatArray, b: FloatArray) -> FloatArray:
        delta = self.space.difference(a, b)
        length = float(np.linalg.norm(delta))
        if length <= self.options.max_extension:
            return np.asarray(a + delta, dtype=np.float64)
        return np.asarray(a + delta * (self.options.max_extension / length), dtype=np.float64)

    def _nearest(self, tree: SearchTree, state: FloatArray) -> int:
        return int(np.argmin(self.space.distance(tree.states, state[None, :])))

    def _extend(
        self, tree: SearchTree, target: FloatArray, checker: ArmCollisionChecker
    ) -> tuple[int, bool]:
        """One bounded step toward target; (new index or -1 if trapped, target reached)."""
        near = self._nearest(tree, target)
        goal = self._steer(tree.states[near], target)
        reached_goal = np.allclose(self.space.difference(goal, target), 0.0, atol=1e-12)
        state, reached = self._free_prefix(tree.states[near], goal, checker)
        if state is None:
            return -1, False
        return tree.add(state, near), reached and reached_goal

    def _connect(
        self, tree: SearchTree, target: FloatArray, checker: ArmCollisionChecker
    ) -> tuple[int, bool]:
        """Greedy extension toward target until it is reached or blocked."""
        index, reached = -1, False
        while True:
            new, reached = self._extend(tree, target, checker)
            if new < 0:
                return index, False
            index = new
            if reached:
                return index, True

    def plan(
        self,
        start: Sequence[float] | FloatArray,
        goal: Sequence[float] | FloatArray,
        checker: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
        max_iterations: int | None = None,
    ) -> JointPath:
        """A collision-free path from start to goal.

        Args:
            start: start joint positions in rad.
            goal: goal joint positions in rad.
            checker: the collision test applied to every checked state.
            deadline: the search stops with TIMEOUT once it expires.
            rng: the only source of randomness.
            max_iterations: RRT-Connect iterations of this query (>= 1; default
                `JointPlannerOptions.max_iterations`). An iteration limit, unlike a time limit,
                keeps the result a function of the inputs and the generator state.

        Returns:
            A `JointPath`; on SUCCESS its states start at `start` and end at `goal` (continuous
            joints possibly shifted by a multiple of 2π), are unwrapped, within the space's
            limits and collision-free at `collision_step` resolution.
        """
        q_start = np.asarray(start, dtype=np.float64)
        q_goal = np.asarray(goal, dtype=np.float64)
        for label, q in (('start', q_start), ('goal', q_goal)):
            if q.shape != (self.space.dimension,) or not np.all(np.isfinite(q)):
                msg = f'{label} must be {self.space.dimension} finite joint positions'
                return JointPath(PlanningStatus.INVALID_INPUT, message=msg)
            if not self.space.within_limits(q):
                return JointPath(PlanningStatus.INVALID_INPUT, message=f'{label} is out of limits')
        colliding = checker.in_collision(np.stack([q_start, q_goal]))
        if colliding[0]:
            return JointPath(PlanningStatus.INVALID_INPUT, message='start is in collision')
        if colliding[1]:
            return JointPath(PlanningStatus.INVALID_INPUT, message='goal is in collision')
        if self.options.try_direct_first and self.segment_free(q_start, q_goal, checker):
            states = self.space.unwrap(np.stack([q_start, q_goal]))
            return JointPath(PlanningStatus.SUCCESS, as_rows(states), 'direct segment', 0, (1, 1))
        limit = self.options.max_iterations if max_iterations is None else max_iterations
        if limit < 1:
            return JointPath(PlanningStatus.INVALID_INPUT, message='max_iterations must be >= 1')
        raw, iterations, sizes, status = self._search(
            q_start, q_goal, checker, deadline, rng, limit
        )
        if raw is None:
            word = 'time budget exhausted' if status is PlanningStatus.TIMEOUT else 'no path'
            msg = f'{word} after {iterations} iterations (trees of {sizes[0]} and {sizes[1]})'
            return JointPath(status, message=msg, iterations=iterations, tree_sizes=sizes)
        path = self.shortcut(raw, checker, deadline, rng)
        msg = f'RRT-Connect, {iterations} iterations, {len(path)} states after shortcutting'
        return JointPath(PlanningStatus.SUCCESS, as_rows(path), msg, iterations, sizes)

    def _search(
        self,
        q_start: FloatArray,
        q_goal: FloatArray,
        checker: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
        max_iterations: int,
    ) -> tuple[FloatArray | None, int, tuple[int, int], PlanningStatus]:
        start_tree, goal_tree = SearchTree(q_start), SearchTree(q_goal)
        grow, other = start_tree, goal_tree
        for iteration in range(1, max_iterations + 1):
            if deadline.expired:
                sizes = (len(start_tree), len(goal_tree))
                return None, iteration - 1, sizes, PlanningStatus.TIMEOUT
            target = self.space.sample(rng)
            new, _ = self._extend(grow, target, checker)
            if new >= 0:
                joint, reached = self._connect(other, grow.states[new], checker)
                if reached:
                    a, b = grow.branch(new), other.branch(joint)
                    if grow is goal_tree:
                        a, b = b, a
                    # The two branches meet at the same state (up to 2π): drop the duplicate.
                    path = np.asarray([*a, *b[::-1][1:]], dtype=np.float64)
                    sizes = (len(start_tree), len(goal_tree))
                    return self.space.unwrap(path), iteration, sizes, PlanningStatus.SUCCESS
            grow, other = other, grow
        sizes = (len(start_tree), len(goal_tree))
        return None, max_iterations, sizes, PlanningStatus.NO_PATH

    def shortcut(
        self,
        path: FloatArray,
        checker: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> FloatArray:
        """A shorter path with the same ends: random shortcuts between points on the path.

        Each attempt picks two points (by arc length, on any segments) and replaces the part
        between them by a straight segment if that segment is collision-free. Stops early when
        the deadline expires; the result is unwrapped and collision-free like the input.
        """
        path = np.asarray(path, dtype=np.float64)
        for _ in range(self.options.shortcut_attempts):
            if len(path) < 3 or deadline.expired:
                break
            lengths = self.space.distance(path[:-1], path[1:])
            cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
            total = float(cumulative[-1])
            if total <= 0:
                break
            s1, s2 = np.sort(rng.uniform(0.0, total, size=2))
            i = int(np.searchsorted(cumulative, s1, side='right') - 1)
            j = int(np.searchsorted(cumulative, s2, side='right') - 1)
            i, j = min(i, len(path) - 2), min(j, len(path) - 2)
            if j <= i:
                continue
            p1 = _point_on(self.space, path[i], path[i + 1], s1 - cumulative[i], lengths[i])
            p2 = _point_on(self.space, path[j], path[j + 1], s2 - cumulative[j], lengths[j])
            if self.segment_free(p1, p2, checker):
                path = self.space.unwrap(np.vstack([path[: i + 1], p1, p2, path[j + 1 :]]))
                path = _drop_duplicates(self.space, path)
        return path


def _point_on(
    space: JointSpace, a: FloatArray, b: FloatArray, offset: float, length: float
) -> FloatArray:
    fraction = 0.0 if length <= 0 else min(1.0, max(0.0, offset / length))
    return np.asarray(a + fraction * space.difference(a, b), dtype=np.float64)


def _drop_duplicates(space: JointSpace, path: FloatArray, tolerance: float = 1e-9) -> FloatArray:
    keep = [0]
    for k in range(1, len(path)):
        if float(space.distance(path[keep[-1]], path[k])) > tolerance or k == len(path) - 1:
            keep.append(k)
    if len(keep) > 2 and float(space.distance(path[keep[-2]], path[keep[-1]])) <= tolerance:
        keep.pop(-2)
    return path[keep]


def as_rows(states: FloatArray) -> tuple[tuple[float, ...], ...]:
    """`JointPath.states` from an (n, d) array: one tuple of floats per state."""
    return tuple(tuple(float(v) for v in row) for row in states)
