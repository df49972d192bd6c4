"""Inverse kinematics of the PR2 right arm for the tool and grasp frames.

A numeric solver: damped least squares (Levenberg-Marquardt steps with fixed damping) on the
geometric Jacobian, from many random starts solved together as one numpy batch, with the joints
clipped to their limits after every step. It replaces the reference planner's KDL
``ChainIkSolverPos_NR_JL`` with a free-angle search over the upper-arm roll (docs/reference.md
§3.6): the random starts cover the redundancy the same way, and the distinct converged starts are
the several solutions a caller may choose from. All randomness comes from the caller's generator.

The starts form batches of `IKOptions.batch_size`; each batch stops once it holds the solutions
still missing, the search once it has them all. The batches are not run one after another but
side by side, each settled when the batches before it are (`_BatchSearch`): the solutions, and
the draws from the generator, are those of running them in turn (bit for bit), while a step of
all the starts costs about what a step of one batch did, since the kinematics call dominates
(measured: the 80 grasp IK solves of a final retrieval of the level-2 scene 200000, 2.7 batches
each on average, in 36 % of the CPU time; solves that the first batch settles cost about the
same as before). `IKSolver.solve_many` takes the steps of several targets' starts together.

Why numeric rather than the analytic ``pr2-ikfast`` (about 40 µs a call): ikfast solves
only for ``r_gripper_tool_frame`` from ``base_link`` at given free joints (torso, upper-arm roll),
its solutions are not limit-filtered, and it is a C++ extension built from an sdist on every user
machine. This solver handles both frames, soft or hard limits and any torso height directly, has
no compiled dependency, and measured 100 % success on reachable shelf targets at a few ms per call
(``m4m bench-ik``, ``bench/results/ik.md``), well inside the reference's 5 ms-per-grasp KDL budget
order of magnitude.
"""

from __future__ import annotations

import copy
import enum
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.robot.kinematics import ArmKinematics, LimitKind, cross, default_arm
from m4m_core.robot.pr2 import GRASP_FRAME, TOOL_FRAME, TORSO_POSITION

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

MANY_TARGETS_WINDOW = 2
"""Batches of each target running at once in `IKSolver.solve_many` with several targets (one
target runs all its batches at once: then the steps, not the starts, cost the time)."""

IK_FRAMES = (GRASP_FRAME, TOOL_FRAME)
"""Frames the solver accepts targets for."""

TORSO_RANGE = (0.0, 0.33)
"""Hard limits of the torso lift in metres (docs/reference.md §9.1)."""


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
        restarts: random starts in total, seed included (>= 1); all of them may be iterated at
            once (module docstring), so keep it to a few batches.
        batch_size: starts per batch, the unit in which the search stops once it has the
            solutions wanted (>= 1).
        damping: damping factor of the least-squares step, in m (> 0); larger is slower but
            steadier near singularities.
        max_step: largest change of any joint per step, in rad (> 0).
        limits: 'soft' (safety-controller limits, as the reference planner) or 'hard'.
        distinct_tolerance: two solutions are the same if no joint differs by more than this, in
            rad (> 0; continuous joints compared modulo 2 pi).
        torso: torso lift in m, within [0, 0.33].
    """

    position_tolerance: float = field(
        default=1e-4, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    orientation_tolerance: float = field(
        default=1e-3, metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    max_iterations: int = field(default=60, metadata=bound(min=1))
    restarts: int = field(default=96, metadata=bound(min=1))
    batch_size: int = field(default=16, metadata=bound(min=1))
    damping: float = field(default=0.02, metadata=bound(unit='m', min=0.0, min_exclusive=True))
    max_step: float = field(default=1.0, metadata=bound(unit='rad', min=0.0, min_exclusive=True))
    limits: LimitKind = 'soft'
    distinct_tolerance: float = field(
        default=0.05, metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    torso: float = field(
        default=TORSO_POSITION, metadata=bound(unit='m', min=TORSO_RANGE[0], max=TORSO_RANGE[1])
    )

    def __post_init__(self) -> None:
        check_options(self)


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
        self._reach_centre, self._reach_radius = self.kinematics.wrist_reach(self.options.torso)
        self._wrist_in = {frame: self.kinematics.wrist_in(frame) for frame in IK_FRAMES}

    def solve(
        self,
        target: Pose | ArrayLike,
        rng: np.random.Generator,
        frame: str = GRASP_FRAME,
        seed_q: ArrayLike | None = None,
        max_solutions: int = 1,
    ) -> IKResult:
        """Arm configurations placing `frame` at `target`.

        The random starts are iterated in batches of `IKOptions.batch_size`, each batch
        stopping once it has the solutions still missing, the search once it has
        `max_solutions`; all batches run side by side (`_BatchSearch`), with the results, and
        the starts drawn from `rng`, of running them one after another.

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
        return self.solve_many([target], [rng], frame, [seed_q], max_solutions)[0]

    def solve_many(
        self,
        targets: Sequence[Pose | ArrayLike],
        rngs: Sequence[np.random.Generator],
        frame: str = GRASP_FRAME,
        seeds: Sequence[ArrayLike | None] | None = None,
        max_solutions: int = 1,
    ) -> list[IKResult]:
        """`solve` for several targets, each with its own generator (and seed), in one search.

        The result for each target is the one `solve` gives it, and each generator is
        advanced as `solve` would; only the damped least-squares steps of all the targets'
        starts are taken together, one kinematics call per step. That call costs about as
        much for a hundred starts as for one (0.18 ms for 1 start, 0.23 ms for 16, 0.31 ms for
        160 on the PR2), so a step of many targets costs little more than a step of one. With
        several targets, each runs `MANY_TARGETS_WINDOW` of its batches at a time (one target
        runs all of them at once).

        Args:
            targets: wanted poses of `frame` in ``base_footprint``.
            rngs: one generator per target.
            frame: the grasp frame (default) or the tool frame.
            seeds: per target, a configuration to start from and sort by, or None.
            max_solutions: distinct solutions wanted per target (>= 1).

        Raises:
            ValueError: as `solve`, or `rngs` (or `seeds`) not one per target.
        """
        goals = [_target_matrix(target) for target in targets]
        if frame not in IK_FRAMES:
            message = f'IK frame must be one of {IK_FRAMES}, got {frame!r}'
            raise ValueError(message)
        if max_solutions < 1:
            message = f'max_solutions must be at least 1, got {max_solutions}'
            raise ValueError(message)
        wanted_seeds = [None] * len(goals) if seeds is None else list(seeds)
        if not len(rngs) == len(wanted_seeds) == len(goals):
            message = (
                f'need one generator and seed per target: {len(goals)} targets, '
                f'{len(rngs)} generators, {len(wanted_seeds)} seeds'
            )
            raise ValueError(message)
        checked_seeds = [self._checked_seed(seed_q) for seed_q in wanted_seeds]
        near = [k for k, goal in enumerate(goals) if self._within_reach(goal, frame)]
        solved = self._solve(
            [goals[k] for k in near],
            [rngs[k] for k in near],
            frame,
            [checked_seeds[k] for k in near],
            max_solutions,
        )
        results = dict(zip(near, solved, strict=True))
        for k, rng in enumerate(rngs):
            if k not in results:  # every start would have been iterated, none converged
                starts = self.options.restarts
                rng.uniform(self._lower, self._upper, size=(starts, self._lower.size))
                results[k] = IKResult(IKStatus.NO_SOLUTION, (), starts)
        return [results[k] for k in range(len(goals))]

    def _within_reach(self, goal: FloatArray, frame: str) -> bool:
        """Could a solution place `frame` at the 4x4 `goal`, as far as the arm's reach goes?

        The wrist link's origin of a solution lies in the ball of
        `ArmKinematics.wrist_reach`, and within the tolerances' worth (position, plus the
        orientation's turn of the wrist's offset) of where `goal` puts it. A goal farther than
        that has no solution (the solver would iterate every start in vain).
        """
        wrist = self._wrist_in[frame]
        placed = goal[:3, :3] @ wrist + goal[:3, 3]
        options = self.options
        slack = options.position_tolerance + options.orientation_tolerance * _norm(wrist)
        return _norm(placed - self._reach_centre) <= self._reach_radius + slack + 1e-9

    def _solve(
        self,
        goals: list[FloatArray],
        rngs: Sequence[np.random.Generator],
        frame: str,
        checked_seeds: list[FloatArray | None],
        max_solutions: int,
    ) -> list[IKResult]:
        """The batched search of `solve_many` over checked goals and seeds."""
        if not goals:
            return []
        options = self.options
        sizes = [
            min(options.batch_size, options.restarts - first)
            for first in range(0, options.restarts, options.batch_size)
        ]
        count = options.restarts
        window = len(sizes) if len(goals) == 1 else MANY_TARGETS_WINDOW
        q = np.empty((len(goals) * count, self._lower.size))
        running = np.zeros(len(goals) * count, dtype=bool)
        searches = []
        for k, (rng, seed) in enumerate(zip(rngs, checked_seeds, strict=True)):
            rows = slice(k * count, (k + 1) * count)
            # The starts of every batch, drawn as the batch-by-batch search would draw them,
            # from a copy of the generator: `rng` itself is advanced below by the batches used.
            q[rows] = copy.deepcopy(rng).uniform(self._lower, self._upper, size=q[rows].shape)
            if seed is not None:
                q[k * count] = np.clip(seed, self._lower, self._upper)
                q[k * count, self._continuous] = seed[self._continuous]
            found = _Found(self, q[rows], seed, max_solutions)
            searches.append(
                _BatchSearch(
                    sizes, max_solutions, options.max_iterations, running[rows], found, window
                )
            )
        self._iterate(q, np.stack(goals), frame, running, searches)
        results = []
        for rng, seed, search in zip(rngs, checked_seeds, searches, strict=True):
            starts = sum(sizes[: search.batches_used])
            rng.uniform(self._lower, self._upper, size=(starts, self._lower.size))
            solutions = search.found.solutions()
            if seed is not None:
                solutions.sort(key=lambda s: float(np.linalg.norm(np.array(s.positions) - seed)))
            status = IKStatus.SUCCESS if solutions else IKStatus.NO_SOLUTION
            results.append(IKResult(status, tuple(solutions), starts))
        return results

    def _checked_seed(self, seed_q: ArrayLike | None) -> FloatArray | None:
        if seed_q is None:
            return None
        seed = np.asarray(seed_q, dtype=np.float64)
        if seed.shape != self._lower.shape or not np.all(np.isfinite(seed)):
            message = f'seed_q must be 7 finite joint positions, got {seed_q!r}'
            raise ValueError(message)
        return seed

    def _iterate(
        self,
        q: FloatArray,
        goals: FloatArray,
        frame: str,
        running: BoolArray,
        searches: list[_BatchSearch],
    ) -> None:
        """Damped least-squares steps of all running starts at once, in place, until all end.

        Target ``k`` (pose ``goals[k]``) has the rows of `q` from ``k * restarts`` on and
        ``searches[k]``; `running` (the searches' flags, side by side) marks the starts
        stepped: begun, not converged, their batch not settled.
        """
        options = self.options
        kinematics = self.kinematics
        count = options.restarts
        offsets = np.arange(len(searches) + 1) * count
        damping = options.damping**2 * np.eye(6)
        limited = ~self._continuous
        for round_index in itertools.count():
            index = np.flatnonzero(running)
            if index.size == 0:
                return
            pose, jacobian = kinematics.pose_and_jacobian(q[index], frame, options.torso)
            goal = goals[index // count]
            linear = goal[:, :3, 3] - pose[:, :3, 3]
            angular = _rotation_error(pose[:, :3, :3], goal[:, :3, :3])
            position_error = np.linalg.norm(linear, axis=1)
            angle_error = _rotation_angle(pose[:, :3, :3], goal[:, :3, :3])
            done = (position_error <= options.position_tolerance) & (
                angle_error <= options.orientation_tolerance
            )
            cuts = np.searchsorted(index, offsets).tolist()
            for k, (a, b) in enumerate(itertools.pairwise(cuts)):
                if a < b:
                    searches[k].evaluated(
                        round_index,
                        index[a:b] - offsets[k],
                        position_error[a:b],
                        angle_error[a:b],
                        done[a:b],
                    )
            keep = running[index]
            if not keep.any():
                continue  # only batches begun for the next round run on
            index, jacobian = index[keep], jacobian[keep]
            error = np.concatenate([linear[keep], angular[keep]], axis=1)
            normal = jacobian @ jacobian.transpose(0, 2, 1) + damping
            step = np.einsum(
                'nji,nj->ni', jacobian, np.linalg.solve(normal, error[:, :, None])[..., 0]
            )
            largest = np.max(np.abs(step), axis=1, keepdims=True)
            step *= np.minimum(1.0, options.max_step / np.maximum(largest, 1e-12))
            moved = q[index] + step
            moved[:, limited] = np.clip(
                moved[:, limited], self._lower[limited], self._upper[limited]
            )
            q[index] = moved

    def _normalise(self, q: FloatArray, seed: FloatArray | None) -> FloatArray:
        """Continuous joints wrapped to within pi of the seed (of 0 without one)."""
        out = q.copy()
        centre = np.zeros_like(q) if seed is None else seed
        wrapped = centre + (q - centre + math.pi) % (2 * math.pi) - math.pi
        out[self._continuous] = wrapped[self._continuous]
        return out

    def _same_as_any(self, q: FloatArray, others: FloatArray) -> bool:
        """True if `q` is the same solution as a row of the (M, 7) `others`."""
        difference = np.abs(others - q)
        cyclic = np.minimum(difference, 2 * math.pi - difference % (2 * math.pi))
        difference = np.where(self._continuous, cyclic, difference)
        return bool(np.any(np.max(difference, axis=1) <= self.options.distinct_tolerance))


class _Found:
    """The distinct solutions of one target, gathered as its batches settle.

    Args:
        solver: the solver (its normalisation and sameness of solutions).
        q: the target's starts, (restarts, 7) rad, updated in place by the search.
        seed: the target's seed, or None.
        wanted: solutions wanted (>= 1).
    """

    def __init__(
        self, solver: IKSolver, q: FloatArray, seed: FloatArray | None, wanted: int
    ) -> None:
        self.solver, self.q, self.seed, self.wanted = solver, q, seed, wanted
        self.found: list[FloatArray] = []
        self.errors: list[tuple[float, float]] = []

    def add(self, converged: list[int], search: _BatchSearch) -> int:
        """Add a settled batch's converged starts in order; return how many are still wanted."""
        for i in converged:
            candidate = self.solver._normalise(self.q[i], self.seed)
            if not self.found or not self.solver._same_as_any(candidate, np.stack(self.found)):
                self.found.append(candidate)
                self.errors.append((float(search.position_error[i]), float(search.angle_error[i])))
            if len(self.found) >= self.wanted:
                break
        return self.wanted - len(self.found)

    def solutions(self) -> list[IKSolution]:
        """The solutions, in the order found."""
        return [
            IKSolution(tuple(float(v) for v in q), p, a)
            for q, (p, a) in zip(self.found, self.errors, strict=True)
        ]


class _BatchSearch:
    """Which starts of `IKSolver.solve` count, as if their batches had run one after another.

    Batch ``b`` (the starts from ``sum(sizes[:b])`` on) of the batch-by-batch search wants the
    solutions still missing after the batches before it, and stops at the first evaluation at
    which that many of its starts (or all of them) have converged, or after ``max_iterations``
    steps; the search ends with the batch that completes the solutions, or with the last one.
    A start's path depends on that start only, so up to `window` batches run side by side,
    the later ones ahead of their turn: a batch is settled as soon as the batches before it
    are and its own stop is known, its starts then stop moving and the next batch begins. A
    settled batch's starts converged up to its stop are what the batch-by-batch search found,
    with the same values.

    Args:
        sizes: starts per batch.
        wanted: solutions wanted (>= 1).
        max_iterations: damped least-squares steps per start.
        running: one flag per start, all False, set while a start is stepped (a view into the
            flags of every target searched together).
        found: where a settled batch's converged starts go.
        window: batches running at once (>= 1).
    """

    def __init__(
        self,
        sizes: list[int],
        wanted: int,
        max_iterations: int,
        running: BoolArray,
        found: _Found,
        window: int,
    ) -> None:
        self.max_iterations = max_iterations
        self.found = found
        self.window = window
        self.bounds = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        count = int(self.bounds[-1])
        self.running = running
        self.begun = np.full(len(sizes), -1, dtype=np.int64)
        """Round at which each batch took its first evaluation (-1: not begun)."""
        self.converged_at = np.full(count, -1, dtype=np.int64)
        """Evaluations a start took before it converged (-1: not converged)."""
        self.position_error = np.full(count, np.inf)
        """Position error of each converged start, m."""
        self.angle_error = np.full(count, np.inf)
        """Orientation error of each converged start, rad."""
        self.wanted = wanted
        self.batches_used = 0
        self.finished = False
        for batch in range(min(window, len(sizes))):
            self._begin(batch, 0)

    def _begin(self, batch: int, round_index: int) -> None:
        self.begun[batch] = round_index
        self.running[self.bounds[batch] : self.bounds[batch + 1]] = True

    def evaluated(
        self,
        round_index: int,
        index: IntArray,
        position_error: FloatArray,
        angle_error: FloatArray,
        done: BoolArray,
    ) -> None:
        """Record the starts of `index` converged at one round; settle batches.

        Args:
            round_index: rounds of evaluations before this one (a batch begun in round r has
                taken ``round_index - r`` steps).
            index: the starts evaluated (all running).
            position_error: their position errors, m.
            angle_error: their orientation errors, rad.
            done: which of them are within both tolerances (they stop there).
        """
        current = self.batches_used
        settles = round_index - int(self.begun[current]) == self.max_iterations
        if done.any():
            newly = index[done]
            self.position_error[newly] = position_error[done]
            self.angle_error[newly] = angle_error[done]
            batch_of = np.searchsorted(self.bounds, newly, side='right') - 1
            self.converged_at[newly] = round_index - self.begun[batch_of]
            self.running[newly] = False
            settles = settles or bool(np.any(batch_of == current))
        if not settles:
            return  # only a convergence in the current batch, or its last step, settles it
        while not self.finished:
            batch = self.batches_used
            lo, hi = int(self.bounds[batch]), int(self.bounds[batch + 1])
            steps = round_index - int(self.begun[batch])
            at = self.converged_at[lo:hi]
            times = np.sort(at[at >= 0])
            needed = min(self.wanted, hi - lo)
            if times.size >= needed:
                stop = int(times[needed - 1])
            elif steps == self.max_iterations:
                stop = steps
            else:
                return
            self.running[lo:hi] = False
            self.batches_used += 1
            settled = (lo + np.flatnonzero((at >= 0) & (at <= stop))).tolist()
            self.wanted = self.found.add(settled, self)
            self.finished = self.wanted <= 0 or self.batches_used == len(self.begun)
            if self.finished:
                self.running[:] = False
                return
            following = self.batches_used + self.window - 1
            if following < len(self.begun) and self.begun[following] < 0:
                self._begin(following, round_index + 1)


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
    """(N, 3) world-frame rotation vector that turns each `rotation` towards its `goal`.

    Half the sum of the column cross products: sin(angle) * axis, exact in direction and
    first-order in size, which is what a Gauss-Newton step needs. `goal` is (N, 3, 3).
    """
    columns = rotation.transpose(0, 2, 1)  # (N, column, component)
    cross_sum: FloatArray = 0.5 * cross(columns, goal.transpose(0, 2, 1)).sum(axis=1)
    return cross_sum


def _rotation_angle(rotation: FloatArray, goal: FloatArray) -> FloatArray:
    """(N,) angle in rad between each `rotation` and its `goal` ((N, 3, 3))."""
    cosine = (np.einsum('nij,nij->n', rotation, goal) - 1.0) / 2.0
    angle: FloatArray = np.arccos(np.clip(cosine, -1.0, 1.0))
    return angle


def _norm(vector: FloatArray) -> float:
    return math.sqrt(float(vector @ vector))
