"""The SelSim baseline: selective simulation with planning and tracking phases (paper §V).

Selective Simulation as adapted by the M4M paper (§V "Baselines", docs/reference.md §8.2):

- **Planning phase**: the OoI retrieval (approach, grasp, lift, extraction) is planned with only
  the simple joint motion primitives of the reference lattice (docs/reference.md §3.2, §12.8): each
  joint ±`LatticeOptions.long_step` (7°, joints 1-4) away from the start and goal, ±`short_step`
  (4°, all joints) near them, on a 1° lattice, plus a snap to the goal state. Only the *relevant*
  objects are modelled: the immovables, the shelf and the movables found relevant so far. Here a
  relevant movable is an obstacle the motion keeps clear of (the paper's planner simulated
  interactions with it; with only these primitives it could not use them for a rearrangement
  anyway, see the paper's results), the others are ignored.
- **Tracking phase**: the planned retrieval is executed in simulation with every object. If it
  replays, the plan is found. Otherwise the object that violated a constraint (the first
  violation naming a movable; failing that, the movables the arm displaced) joins the relevant
  set and planning starts again.

Its successes in the paper are the scenes where the first planned trajectory already works.

One `Deadline` bounds everything; all randomness comes from one generator seeded with the seed.
Angles in radians, lengths in metres, times in seconds.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from m4m_core.baselines.dogar import SimulationBudget
from m4m_core.baselines.status import RETRIEVAL_FAILURES, BaselineStatus
from m4m_core.bench.algorithms import AlgorithmRun, baseline_run
from m4m_core.deadline import Deadline
from m4m_core.options import bound, check_options
from m4m_core.plan.model import Plan, PlanStep, StepKind
from m4m_core.planning.joint_planner import JointPath, JointPlanner, JointSpace
from m4m_core.planning.m4m.ports import RetrievalPort
from m4m_core.planning.ports import ArmCollisionChecker
from m4m_core.planning.status import PlanningStatus
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.model import Scene
from m4m_core.sim.report import SimulationReport

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LatticeOptions:
    """The simple motion primitives and their search (docs/reference.md §3.2-3.3).

    Attributes:
        resolution: lattice cell of every joint, rad (> 0; reference 1°).
        long_step: the long primitives' joint change, rad (> 0; reference 7°).
        long_joints: number of leading joints with long primitives (1..7; reference 4).
        short_step: the short primitives' joint change, rad (> 0; reference 4°).
        short_radius: distance from the start or goal over the long-primitive joints
            (Euclidean) within which only the short primitives are used, rad (>= 0; the
            reference switched at 0.1 m of end-effector travel).
        snap_radius: largest per-joint distance to the goal from which the goal is reached by
            one straight segment (the snap primitive), rad (> 0).
        epsilon: heuristic weight of the weighted A* (>= 1; reference 100).
        max_expansions: states expanded per query before giving up (>= 1).
        collision_step: largest joint change between collision-checked states, rad (> 0).
    """

    resolution: float = field(
        default=math.radians(1.0), metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    long_step: float = field(
        default=math.radians(7.0), metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    long_joints: int = field(default=4, metadata=bound(min=1, max=7))
    short_step: float = field(
        default=math.radians(4.0), metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    short_radius: float = field(default=0.2, metadata=bound(unit='rad', min=0.0))
    snap_radius: float = field(
        default=math.radians(8.0), metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    epsilon: float = field(default=100.0, metadata=bound(min=1.0, finite=False))
    max_expansions: int = field(default=4000, metadata=bound(min=1))
    collision_step: float = field(
        default=math.radians(1.0), metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )

    def __post_init__(self) -> None:
        check_options(self)


def primitives(options: LatticeOptions, dimension: int = 7) -> tuple[FloatArray, FloatArray]:
    """The long and short primitives as (K, dimension) joint changes, rad, on the lattice."""
    long_cells = round(options.long_step / options.resolution) * options.resolution
    short_cells = round(options.short_step / options.resolution) * options.resolution
    eye = np.eye(dimension)
    long_moves = np.vstack([eye[: options.long_joints], -eye[: options.long_joints]]) * long_cells
    short_moves = np.vstack([eye, -eye]) * short_cells
    return long_moves, short_moves


class PrimitiveLattice(JointPlanner):
    """Weighted A* over the joint lattice with the simple motion primitives only.

    Edge cost is the joint-space length of the primitive, the heuristic the Euclidean joint
    distance to the goal (weighted by ``epsilon``); every edge is collision-checked every
    ``collision_step``. Deterministic: the generator is not used.

    Args:
        space: joint limits.
        options: primitives and search limits.
    """

    def __init__(self, space: JointSpace, options: LatticeOptions | None = None) -> None:
        super().__init__(space)
        self.lattice = options if options is not None else LatticeOptions()
        self.long_moves, self.short_moves = primitives(self.lattice, space.dimension)

    def plan(
        self,
        start: Sequence[float] | FloatArray,
        goal: Sequence[float] | FloatArray,
        checker: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
        max_iterations: int | None = None,
    ) -> JointPath:
        """A path of primitives (and a final snap) from start to goal; see `JointPlanner.plan`."""
        del rng, max_iterations  # deterministic; bounded by `LatticeOptions.max_expansions`
        q_start = np.asarray(start, dtype=np.float64)
        q_goal = np.asarray(goal, dtype=np.float64)
        for label, q in (('start', q_start), ('goal', q_goal)):
            if q.shape != (self.space.dimension,) or not self.space.within_limits(q):
                return JointPath(PlanningStatus.INVALID_INPUT, message=f'{label} is out of limits')
        colliding = checker.in_collision(np.stack([q_start, q_goal]))
        if colliding[0] or colliding[1]:
            which = 'start' if colliding[0] else 'goal'
            return JointPath(PlanningStatus.INVALID_INPUT, message=f'{which} is in collision')
        options = self.lattice
        limit = options.max_expansions
        res = options.resolution
        origin = q_start

        def state(key: tuple[int, ...]) -> FloatArray:
            return np.asarray(origin + np.asarray(key, dtype=np.float64) * res, dtype=np.float64)

        def to_goal(q: FloatArray) -> float:
            return float(np.linalg.norm(self.space.difference(q, q_goal)))

        start_key = (0,) * self.space.dimension
        parents: dict[tuple[int, ...], tuple[int, ...] | None] = {start_key: None}
        cost = {start_key: 0.0}
        frontier = [(options.epsilon * to_goal(q_start), 0, start_key)]
        closed: set[tuple[int, ...]] = set()
        counter = 0
        expansions = 0
        while frontier:
            if deadline.expired:
                return JointPath(PlanningStatus.TIMEOUT, message='time budget exhausted')
            if expansions >= limit:
                break
            _, _, key = heapq.heappop(frontier)
            if key in closed:
                continue
            closed.add(key)
            expansions += 1
            q = state(key)
            gap = self.space.difference(q, q_goal)
            if float(np.max(np.abs(gap))) <= options.snap_radius and self.segment_free(
                q, q_goal, checker
            ):
                path = [q_goal]
                cursor: tuple[int, ...] | None = key
                while cursor is not None:
                    path.append(state(cursor))
                    cursor = parents[cursor]
                states = self.space.unwrap(np.asarray(path[::-1]))
                rows = tuple(tuple(float(v) for v in row) for row in states)
                message = f'{expansions} lattice expansions'
                return JointPath(PlanningStatus.SUCCESS, rows, message, expansions)
            arm = options.long_joints
            near = (
                min(
                    float(np.linalg.norm((q - q_start)[:arm])),
                    float(np.linalg.norm(gap[:arm])),
                )
                <= options.short_radius
            )
            moves = self.short_moves if near else self.long_moves
            for move, child in zip(moves, self._free_children(q, moves, checker), strict=True):
                if not child:
                    continue
                step = np.rint(move / res).astype(np.int64)
                child_key = tuple(int(a + b) for a, b in zip(key, step, strict=True))
                g = cost[key] + float(np.linalg.norm(move))
                if child_key in closed or g >= cost.get(child_key, math.inf):
                    continue
                cost[child_key] = g
                parents[child_key] = key
                counter += 1
                f = g + options.epsilon * to_goal(q + move)
                heapq.heappush(frontier, (f, counter, child_key))
        message = f'no path with the motion primitives after {expansions} expansions'
        return JointPath(PlanningStatus.NO_PATH, message=message, iterations=expansions)

    def _free_children(
        self, q: FloatArray, moves: FloatArray, checker: ArmCollisionChecker
    ) -> list[bool]:
        """Per move: the child is within limits and the edge to it is collision-free."""
        edges: list[FloatArray] = []
        valid: list[bool] = []
        for move in moves:
            child = q + move
            ok = self.space.within_limits(child)
            valid.append(ok)
            if ok:
                edges.append(self.space.interpolate(q, child, self.lattice.collision_step))
        if not edges:
            return valid
        hits = checker.in_collision(np.vstack(edges))
        out: list[bool] = []
        offset = 0
        index = 0
        for ok in valid:
            if not ok:
                out.append(False)
                continue
            count = len(edges[index])
            out.append(not bool(np.any(hits[offset : offset + count])))
            offset += count
            index += 1
        return out


class TrackingSimulator(Protocol):
    """Executes a plan with every object (`m4m_core.sim.validator.Validator.run`)."""

    def run(self, steps: Sequence[PlanStep], *, stop_at_first: bool = False) -> SimulationReport:
        """Simulate the steps from the scene's initial state."""
        ...


@dataclass(frozen=True, slots=True)
class SelSimPorts:
    """The stages SelSim calls.

    Attributes:
        planner: the planning phase (a retrieval planner using the motion primitives).
        simulator: the tracking phase.
    """

    planner: RetrievalPort
    simulator: TrackingSimulator


@dataclass(frozen=True, slots=True)
class SelSimOptions:
    """Options of `plan_selsim`.

    Attributes:
        lattice: the motion primitives and their search.
        displacement: a movable that moved more than this in a failed tracking phase is
            relevant when no violation names a movable, metres (> 0).
        start_q: the arm's start state, radians (default the home state).
    """

    lattice: LatticeOptions = field(default_factory=LatticeOptions)
    displacement: float = field(
        default=0.01, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    start_q: tuple[float, ...] = field(
        default=HOME_ARM_POSITIONS, metadata=bound(unit='rad', length=len(HOME_ARM_POSITIONS))
    )

    def __post_init__(self) -> None:
        check_options(self)


@dataclass(frozen=True, slots=True)
class SelSimResult:
    """Outcome of `plan_selsim`.

    Attributes:
        status: SUCCESS or why not.
        message: the phase and object concerned, and the reason.
        plan: the retrieval (on SUCCESS; SelSim never pushes on purpose).
        planning_time: wall time of the call, seconds.
        simulation_time: wall time of the tracking phases, seconds.
        relevant: the relevant movables at the end, in the order they were added.
        phases: planning phases run.
        seed: the seed used.
    """

    status: BaselineStatus
    message: str
    plan: Plan
    planning_time: float
    simulation_time: float
    relevant: tuple[int, ...]
    phases: int
    seed: int

    @property
    def succeeded(self) -> bool:
        """True if the plan retrieves the OoI."""
        return self.status is BaselineStatus.SUCCESS


def violating_objects(
    scene: Scene, report: SimulationReport, relevant: Sequence[int], displacement: float
) -> tuple[int, ...]:
    """The movables a failed tracking phase makes relevant (not already relevant).

    The first violation naming a movable gives it; otherwise every movable displaced more than
    ``displacement`` metres (the arm disturbed it, e.g. into an immovable), in id order.
    """
    known = set(relevant)
    for violation in report.violations:
        oid = violation.object_id
        if oid is not None and oid in scene and scene[oid].is_movable and oid not in known:
            return (oid,)
    moved = []
    for obj in scene.movables:
        after = report.final_poses.get(obj.id)
        if obj.id in known or after is None:
            continue
        if math.dist(after.position, obj.pose.position) > displacement:
            moved.append(obj.id)
    return tuple(moved)


def plan_selsim(
    scene: Scene,
    budget: float,
    seed: int,
    options: SelSimOptions | None = None,
    *,
    ports: SelSimPorts | None = None,
) -> SelSimResult:
    """Plan the retrieval of ``scene.ooi`` with SelSim (see the module docstring).

    Args:
        scene: the problem at its initial poses.
        budget: planning time budget, seconds (> 0), tracking simulations included.
        seed: seed of the run's only random generator (>= 0).
        options: lattice and tracking options.
        ports: the phases (default: `m4m_core.wiring.selsim_ports`: the project's retrieval
            planner on the primitive lattice and a PyBullet validator).

    Raises:
        ValueError: a budget that is not a finite number > 0 or a negative seed.
    """
    if not (math.isfinite(budget) and budget > 0):
        msg = f'plan_selsim budget must be a finite number of seconds > 0, got {budget}'
        raise ValueError(msg)
    if seed < 0:
        msg = f'plan_selsim seed must be >= 0, got {seed}'
        raise ValueError(msg)
    options = options or SelSimOptions()
    if ports is not None:
        return _plan(scene, budget, seed, options, ports)
    from m4m_core.wiring import selsim_ports

    with selsim_ports(scene, options) as built:
        return _plan(scene, budget, seed, options, built)


def _plan(
    scene: Scene, budget: float, seed: int, options: SelSimOptions, ports: SelSimPorts
) -> SelSimResult:
    deadline = Deadline(budget)
    rng = np.random.default_rng(seed)
    start_q = np.asarray(options.start_q, dtype=np.float64)
    relevant: list[int] = []
    simulation = SimulationBudget()
    phases = 0
    last_failure = ''

    def result(
        status: BaselineStatus, message: str, steps: Sequence[PlanStep] = ()
    ) -> SelSimResult:
        plan = Plan(scene=scene.name, steps=tuple(steps), seed=seed, algorithm='selsim')
        return SelSimResult(
            status,
            message,
            plan,
            deadline.elapsed,
            simulation.total,
            tuple(relevant),
            phases,
            seed,
        )

    immovable_ids = frozenset(o.id for o in scene.immovables)
    while not deadline.expired:
        phases += 1
        attempt = ports.planner.plan_retrieval(
            scene, immovable_ids | frozenset(relevant), start_q, deadline, rng
        )
        if attempt.status is not PlanningStatus.SUCCESS or attempt.trajectory is None:
            if attempt.status is PlanningStatus.TIMEOUT or deadline.expired:
                break
            status = RETRIEVAL_FAILURES.get(attempt.status, BaselineStatus.NO_RETRIEVAL_PATH)
            message = (
                f'planning phase {phases}, object {scene.ooi_id} (OoI), relevant '
                f'{sorted(relevant)}: {attempt.message}'
            )
            return result(status, message)
        step = PlanStep(StepKind.RETRIEVE, attempt.trajectory, grasp_index=attempt.grasp_index)
        if not simulation.fits([step], deadline):
            last_failure = f'tracking phase {phases}: not enough time left to simulate'
            break
        with simulation.timing():
            report = ports.simulator.run([step], stop_at_first=True)
        simulation.learn(report.simulated_time, report.wall_time)
        if report.ok:
            return result(BaselineStatus.SUCCESS, 'retrieval found', [step])
        found = '; '.join(
            f'{v.kind.name.lower()} (object {v.object_id})' for v in report.violations[:3]
        )
        last_failure = (
            f'tracking phase {phases}, object {scene.ooi_id} (OoI): '
            f'{found or "the OoI was not extracted"}'
        )
        added = violating_objects(scene, report, relevant, options.displacement)
        if not added:
            return result(BaselineStatus.FAILED, f'{last_failure}; no new relevant object')
        relevant.extend(added)
    detail = f'; last failure: {last_failure}' if last_failure else ''
    return result(
        BaselineStatus.TIMEOUT,
        f'time budget of {budget:g} s ran out after {phases} planning phase(s){detail}',
    )


@dataclass(frozen=True, slots=True)
class SelSimAlgorithm:
    """SelSim as a benchmark algorithm (`m4m_core.bench.algorithms.BenchmarkAlgorithm`).

    Attributes:
        options: lattice and tracking options (the benchmark gives budget and seed).
    """

    options: SelSimOptions = field(default_factory=SelSimOptions)

    @property
    def name(self) -> str:
        """The registered name."""
        return 'selsim'

    def solve(self, scene: Scene, budget: float, seed: int) -> AlgorithmRun:
        """Run `plan_selsim` with the project's planners."""
        return baseline_run(plan_selsim(scene, budget, seed, self.options))


def selsim_algorithm() -> SelSimAlgorithm:
    """The benchmark's ``selsim`` algorithm (picklable factory)."""
    return SelSimAlgorithm()


__all__ = [
    'LatticeOptions',
    'PrimitiveLattice',
    'SelSimAlgorithm',
    'SelSimOptions',
    'SelSimPorts',
    'SelSimResult',
    'TrackingSimulator',
    'plan_selsim',
    'primitives',
    'selsim_algorithm',
    'violating_objects',
]
