"""The Dogar baseline: backward search over the negative goal region (paper §V).

docs/reference.md §8.2 says how the reference adapted it.

Dogar & Srinivasa (2012) as adapted by the M4M paper (§V "Baselines"):

1. π̂ = the OoI retrieval planned with only the immovables as obstacles (the same retrieval
   planner as M4M); its swept volume is the NGR, and the movables overlapping it are the
   objects to rearrange. The OoI is an obstacle throughout.
2. For an object to rearrange, the closest cell (1 cm grid, the object's height and orientation
   kept) outside the latest NGR is found, goal points are sampled around it (N(cell, σ² I)), and
   the object is pushed toward them with M4M's push actions (`m4m_core.planning.push`). A push
   is simulated from the initial poses (the search runs backwards in time, so every object not
   yet rearranged is still where it started); it rearranges the object if the simulation shows
   no violation and leaves the object outside the latest NGR.
3. A rearranged object becomes an obstacle at its *initial* pose (every push found later in the
   search happens earlier in time, before the object moved); the push's swept volume is added
   to the NGR, and the objects to rearrange become the movables still overlapping it.
4. When no movable overlaps the NGR, the pushes are put in execution order (the reverse of the
   order found) followed by π̂ and the whole plan is simulated; if π̂ does not replay, the
   retrieval is replanned once with every object (at its simulated pose) as an obstacle. Nothing
   is executed before that point (the paper: Dogar "never executes a potential trajectory until
   no movable overlaps the NGR"). A plan that fails the simulation restarts the search.

Every push trajectory returns the arm to its start (approach, push, retreat, then the approach
reversed), so pushes found in any order chain into one plan that starts at the home state. The
search samples objects in id order and keeps sampling until the budget runs out (the paper's
"naive" push sampling); it does not backtrack over committed pushes except by restarting.

One `Deadline` bounds everything; all randomness comes from one generator seeded with the seed.
Lengths in metres, angles in radians, times in seconds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from m4m_core.baselines.status import RETRIEVAL_FAILURES, BaselineStatus
from m4m_core.bench.algorithms import AlgorithmRun, baseline_run
from m4m_core.collision.arm_spheres import ArmSphereModel
from m4m_core.collision.arm_world import ArmCollisionOptions
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.plan.model import Plan, PlanStep, StepKind
from m4m_core.planning.m4m.ports import PushPlannerPort, RetrievalAttempt, RetrievalPort
from m4m_core.planning.m4m.stages import NgrFromRetrieval, SceneGoalRegion
from m4m_core.planning.ngr import NGR, NGROptions, build_ngr
from m4m_core.planning.ports import ForwardKinematics
from m4m_core.planning.push import PushCandidate, PushOptions
from m4m_core.planning.push_ports import ObjectCollision
from m4m_core.planning.push_validation import INITIAL_SLOWNESS, allowed_simulated_time
from m4m_core.planning.simulator_pool import PlanSimulator
from m4m_core.planning.status import PlanningStatus
from m4m_core.planning.trajectory import TimingOptions, profile
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.scene.shelf import INTERIOR_MAX, INTERIOR_MIN
from m4m_core.sim.report import SimulationReport

JointArray = NDArray[np.float64]
XY = tuple[float, float]


@dataclass(frozen=True, slots=True)
class DogarOptions:
    """Options of `plan_dogar`.

    Attributes:
        goal_sigma: standard deviation of the goal points sampled around the closest cell
            outside the NGR, per axis, metres (>= 0).
        pushes_per_object: push goals tried for one object before moving to the next object
            to rearrange (>= 1).
        cell_resolution: spacing of the candidate cells, metres (> 0; the MAPF grid's 0.01).
        search_radius: farthest cell considered from the object's centre, metres (> 0).
        retrieval_attempts: retrievals planned with every object as an obstacle when π̂ does
            not replay after the pushes (>= 0).
        push: the push action parameters (M4M's).
        timing: time profiling of the push trajectories with their return motion.
        ngr: grid and sweep options of the NGR and of the push sweeps.
        start_q: the arm's start state, radians (default the home state).
    """

    goal_sigma: float = field(default=0.025, metadata=bound(unit='m', min=0.0))
    pushes_per_object: int = field(default=1, metadata=bound(min=1))
    cell_resolution: float = field(
        default=0.01, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    search_radius: float = field(
        default=0.6, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    retrieval_attempts: int = field(default=1, metadata=bound(min=0))
    push: PushOptions = field(default_factory=PushOptions)
    timing: TimingOptions = field(default_factory=TimingOptions)
    ngr: NGROptions = field(default_factory=NGROptions)
    start_q: tuple[float, ...] = field(
        default=HOME_ARM_POSITIONS, metadata=bound(unit='rad', length=len(HOME_ARM_POSITIONS))
    )

    def __post_init__(self) -> None:
        check_options(self)


class SweptVolumes(Protocol):
    """Builds NGRs: the volume swept by the retrieval π̂, or by any arm trajectory."""

    def retrieval_region(self, scene: Scene, retrieval: RetrievalAttempt) -> NGR:
        """The NGR of π̂ (arm and carried OoI)."""
        ...

    def trajectory_region(self, scene: Scene, states: JointArray) -> NGR:
        """The volume the arm sweeps along (N, 7) joint states, on the same grid."""
        ...


@dataclass(frozen=True, slots=True)
class DogarPorts:
    """The stages Dogar calls.

    Attributes:
        retrieval: PlanRetrieval (π̂ and the fallback final retrieval).
        regions: the NGR builder.
        push_planner: PlanPush (M4M's push actions).
        simulator: push and plan simulation (`m4m_core.sim.validator.Validator`).
        object_collision: moved-object checks against the static world, for the target cells.
    """

    retrieval: RetrievalPort
    regions: SweptVolumes
    push_planner: PushPlannerPort
    simulator: PlanSimulator
    object_collision: ObjectCollision


@dataclass(frozen=True, slots=True)
class DogarResult:
    """Outcome of `plan_dogar`.

    Attributes:
        status: SUCCESS or why not.
        message: the stage and object concerned, and the reason.
        plan: the pushes in execution order, then (on SUCCESS) the retrieval.
        planning_time: wall time of the call, seconds.
        simulation_time: wall time spent simulating, seconds.
        pushes: pushes in the plan.
        pushes_simulated: push candidates simulated.
        restarts: times the search started over after a plan failed its simulation.
        seed: the seed used.
    """

    status: BaselineStatus
    message: str
    plan: Plan
    planning_time: float
    simulation_time: float
    pushes: int
    pushes_simulated: int
    restarts: int
    seed: int

    @property
    def succeeded(self) -> bool:
        """True if the plan retrieves the OoI."""
        return self.status is BaselineStatus.SUCCESS


class SimulationBudget:
    """Wall time spent simulating, and whether a simulation still fits in the budget.

    A simulation is started only if it is expected to end before the deadline: simulated time
    (trajectory durations plus `SETTLE_ALLOWANCE` per step) times the largest wall seconds per
    simulated second seen so far (initially `INITIAL_SLOWNESS`), as M4M's push validation does.
    """

    def __init__(self) -> None:
        self.total = 0.0
        self.slowness = INITIAL_SLOWNESS

    def fits(self, steps: Sequence[PlanStep], deadline: Deadline) -> bool:
        """True if simulating ``steps`` is expected to finish before ``deadline``."""
        simulated = allowed_simulated_time(steps)
        return simulated * self.slowness <= deadline.remaining

    @contextmanager
    def timing(self) -> Iterator[None]:
        """Add the wall time of the block to `total`."""
        started = time.perf_counter()
        try:
            yield
        finally:
            self.total += time.perf_counter() - started

    def learn(self, simulated_time: float, wall_time: float) -> None:
        """Update the slowness from one finished simulation (seconds)."""
        if simulated_time > 1.0:
            self.slowness = max(self.slowness, wall_time / simulated_time)


# NGR bookkeeping ---------------------------------------------------------------------------


def merge_regions(first: NGR, second: NGR) -> NGR:
    """The union of two NGRs on the same grid.

    Raises:
        ValueError: the grids differ (shape, origin or resolution).
    """
    same = (
        first.shape == second.shape
        and first.resolution == second.resolution
        and np.allclose(first.origin, second.origin)
    )
    if not same:
        msg = 'cannot merge NGRs built on different grids'
        raise ValueError(msg)
    return NGR(first.occupancy | second.occupancy, first.origin, first.resolution)


def objects_to_rearrange(scene: Scene, region: NGR, rearranged: frozenset[int]) -> tuple[int, ...]:
    """Movables (at their poses in ``scene``) overlapping ``region`` and not yet rearranged."""
    inside = region.overlapping_objects(scene)
    return tuple(sorted(inside - rearranged))


def with_obstacles(scene: Scene, object_ids: frozenset[int]) -> Scene:
    """``scene`` with the given objects made immovable obstacles where they stand in it.

    Called on the initial scene, so a rearranged object is an obstacle at its initial pose.
    """
    return scene.with_objects(
        replace(o, kind=ObjectKind.IMMOVABLE) if o.id in object_ids else o for o in scene.objects
    )


def closest_outside_cell(
    scene: Scene,
    object_id: int,
    region: NGR,
    object_collision: ObjectCollision,
    resolution: float,
    search_radius: float,
) -> XY | None:
    """The cell centre closest to the object's centre where it is outside ``region``.

    Cells lie on a grid of ``resolution`` anchored at the world origin; the object keeps its
    height and orientation; a cell is usable if the centre is inside the shelf interior, the
    object there touches no static body of ``scene`` (its immovables, the OoI, the shelf) and
    it is outside the region. Ties in distance go to the lower (x, y) index.

    Returns:
        The cell (x, y) in metres, or None if no cell within ``search_radius`` is usable.
    """
    obj = scene[object_id]
    x, y, z = obj.pose.position
    reach = math.ceil(search_radius / resolution)
    ix0, iy0 = round(x / resolution), round(y / resolution)
    offsets = np.arange(-reach, reach + 1)
    ix, iy = np.meshgrid(ix0 + offsets, iy0 + offsets, indexing='ij')
    cx, cy = ix.ravel() * resolution, iy.ravel() * resolution
    distance = np.hypot(cx - x, cy - y)
    keep = (
        (distance <= search_radius)
        & (cx >= INTERIOR_MIN[0])
        & (cx <= INTERIOR_MAX[0])
        & (cy >= INTERIOR_MIN[1])
        & (cy <= INTERIOR_MAX[1])
    )
    candidates = np.flatnonzero(keep)
    order = candidates[np.lexsort((cy[candidates], cx[candidates], distance[candidates]))]
    for k in order:
        pose = obj.pose.with_position(float(cx[k]), float(cy[k]), z)
        if not region.is_outside(obj, pose):
            continue
        if object_collision.object_collides(scene, object_id, pose):
            continue
        return float(cx[k]), float(cy[k])
    return None


def returning_push(candidate: PushCandidate, timing: TimingOptions) -> tuple[JointArray, PlanStep]:
    """The push's waypoints followed by its approach reversed, and the timed step.

    The arm ends where the push's approach started, so pushes chain in any order.
    """
    waypoints = np.asarray(candidate.waypoints, dtype=np.float64)
    back = waypoints[: candidate.approach_end + 1][::-1]
    full = np.vstack([waypoints, back[1:]]) if len(back) > 1 else waypoints
    trajectory, _ = profile(full, timing)
    return full, PlanStep(StepKind.PUSH, trajectory, object_id=candidate.object_id)


# The search ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Rearranged:
    """One push found by the search (in search order, i.e. reverse execution order)."""

    object_id: int
    step: PlanStep
    pose: Pose
    sweep: JointArray = field(compare=False)


class _Search:
    """State of one call: budget, generator, timers and the current backward search."""

    def __init__(
        self, scene: Scene, ports: DogarPorts, options: DogarOptions, budget: float, seed: int
    ) -> None:
        self.scene = scene
        self.ports = ports
        self.options = options
        self.seed = seed
        self.deadline = Deadline(budget)
        self.rng = np.random.default_rng(seed)
        self.start_q = np.asarray(options.start_q, dtype=np.float64)
        self.simulation = SimulationBudget()
        self.pushes_simulated = 0
        self.restarts = 0
        self.last_failure = ''

    def simulate(self, steps: Sequence[PlanStep]) -> SimulationReport | None:
        """Run the steps from the initial state, or None if they would overrun the budget."""
        if not self.simulation.fits(steps, self.deadline):
            self.last_failure = 'stage simulation: not enough time left to simulate'
            return None
        with self.simulation.timing():
            report = self.ports.simulator.run(steps, stop_at_first=True)
        self.simulation.learn(report.simulated_time, report.wall_time)
        return report

    def result(
        self, status: BaselineStatus, message: str, steps: Sequence[PlanStep] = ()
    ) -> DogarResult:
        plan = Plan(scene=self.scene.name, steps=tuple(steps), seed=self.seed, algorithm='dogar')
        pushes = sum(1 for s in steps if s.kind is StepKind.PUSH)
        return DogarResult(
            status,
            message,
            plan,
            self.deadline.elapsed,
            self.simulation.total,
            pushes,
            self.pushes_simulated,
            self.restarts,
            self.seed,
        )

    def timeout(self, stage: str) -> DogarResult:
        detail = f'; last failure: {self.last_failure}' if self.last_failure else ''
        message = f'time budget of {self.deadline.budget:g} s ran out in stage {stage}{detail}'
        return self.result(BaselineStatus.TIMEOUT, message)

    def try_rearrange(
        self, object_id: int, region: NGR, obstacles: frozenset[int]
    ) -> _Rearranged | None:
        """Push one object toward goals around its closest cell outside ``region``."""
        planning_scene = with_obstacles(self.scene, obstacles)
        cell = closest_outside_cell(
            planning_scene,
            object_id,
            region,
            self.ports.object_collision,
            self.options.cell_resolution,
            self.options.search_radius,
        )
        if cell is None:
            self.last_failure = (
                f'stage target cell, object {object_id}: no free cell outside the NGR'
            )
            return None
        start = self.scene[object_id].pose.position
        poses = {o.id: o.pose for o in self.scene.objects if o.kind is not ObjectKind.SHELF}
        for _ in range(self.options.pushes_per_object):
            if self.deadline.expired:
                return None
            noise = self.rng.normal(0.0, self.options.goal_sigma, size=2)
            goal = (cell[0] + float(noise[0]), cell[1] + float(noise[1]))
            planned = self.ports.push_planner.plan_push(
                planning_scene,
                object_id,
                [(start[0], start[1]), goal],
                self.start_q,
                self.rng,
                self.deadline,
            )
            if planned.candidate is None:
                self.last_failure = f'stage PlanPush, object {object_id}: {planned.describe()}'
                continue
            waypoints, step = returning_push(planned.candidate, self.options.timing)
            if not self.simulation.fits([step], self.deadline):
                self.last_failure = (
                    f'stage SimulatePush, object {object_id}: not enough time left to simulate'
                )
                return None
            with self.simulation.timing():
                outcome = self.ports.simulator.simulate_push(
                    poses, tuple(self.start_q), step.trajectory, object_id
                )
            self.simulation.learn(outcome.simulated_time, outcome.wall_time)
            self.pushes_simulated += 1
            if not outcome.valid:
                self.last_failure = (
                    f'stage SimulatePush, object {object_id}: {outcome.status.name.lower()}'
                )
                continue
            moved = outcome.poses[object_id]
            if not region.is_outside(self.scene[object_id], moved):
                self.last_failure = (
                    f'stage SimulatePush, object {object_id}: the push leaves it in the NGR'
                )
                continue
            return _Rearranged(object_id, step, moved, waypoints)
        return None

    def finish(self, simple: RetrievalAttempt, found: Sequence[_Rearranged]) -> DogarResult | None:
        """Simulate the pushes in execution order then π̂ (or a replanned retrieval)."""
        assert simple.trajectory is not None
        pushes = [r.step for r in reversed(found)]
        retrieve = PlanStep(StepKind.RETRIEVE, simple.trajectory, grasp_index=simple.grasp_index)
        report = self.simulate([*pushes, retrieve])
        if report is None:
            return None
        if report.ok:
            return self.result(BaselineStatus.SUCCESS, 'retrieval found', [*pushes, retrieve])
        self.last_failure = _describe(report, self.scene.ooi_id, 'π̂ after the pushes')
        if not self.options.retrieval_attempts:
            return None
        after = self.simulate(pushes) if pushes else report
        if after is None:
            return None
        if pushes and not after.ok:
            self.last_failure = _describe(after, self.scene.ooi_id, 'the pushes in order')
            return None
        poses = {oid: p for oid, p in after.final_poses.items() if oid in self.scene}
        settled = self.scene.with_poses(poses) if pushes else self.scene
        every = frozenset(o.id for o in self.scene.objects if o.kind is not ObjectKind.SHELF)
        for _ in range(self.options.retrieval_attempts):
            if self.deadline.expired:
                return None
            attempt = self.ports.retrieval.plan_retrieval(
                settled, every, self.start_q, self.deadline, self.rng
            )
            if attempt.status is not PlanningStatus.SUCCESS or attempt.trajectory is None:
                self.last_failure = f'stage PlanRetrieval(O_I ∪ O_M): {attempt.message}'
                return None
            final = PlanStep(
                StepKind.RETRIEVE, attempt.trajectory, grasp_index=attempt.grasp_index
            )
            report = self.simulate([*pushes, final])
            if report is None:
                return None
            if report.ok:
                return self.result(BaselineStatus.SUCCESS, 'retrieval found', [*pushes, final])
            self.last_failure = _describe(report, self.scene.ooi_id, 'the replanned retrieval')
        return None


def _describe(report: SimulationReport, ooi_id: int, what: str) -> str:
    violations = report.violations
    found = '; '.join(f'{v.kind.name.lower()} (object {v.object_id})' for v in violations[:3])
    return (
        f'stage final simulation, object {ooi_id} (OoI): {what} does not replay: '
        f'{found or "the OoI was not extracted"}'
    )


def plan_dogar(
    scene: Scene,
    budget: float,
    seed: int,
    options: DogarOptions | None = None,
    *,
    ports: DogarPorts | None = None,
) -> DogarResult:
    """Plan the retrieval of ``scene.ooi`` with the Dogar baseline (see the module docstring).

    Args:
        scene: the problem at its initial poses.
        budget: planning time budget, seconds (> 0), simulation included.
        seed: seed of the run's only random generator (>= 0).
        options: search options.
        ports: the stages (default: `m4m_core.wiring.dogar_ports`).

    Raises:
        ValueError: a budget that is not a finite number > 0 or a negative seed.
    """
    if not (math.isfinite(budget) and budget > 0):
        msg = f'plan_dogar budget must be a finite number of seconds > 0, got {budget}'
        raise ValueError(msg)
    if seed < 0:
        msg = f'plan_dogar seed must be >= 0, got {seed}'
        raise ValueError(msg)
    options = options or DogarOptions()
    if ports is None:
        from m4m_core.wiring import dogar_ports

        with dogar_ports(scene, options) as built:
            return _plan(scene, budget, seed, options, built)
    return _plan(scene, budget, seed, options, ports)


def _plan(
    scene: Scene, budget: float, seed: int, options: DogarOptions, ports: DogarPorts
) -> DogarResult:
    search = _Search(scene, ports, options, budget, seed)
    immovable_ids = frozenset(o.id for o in scene.immovables)
    simple = ports.retrieval.plan_retrieval(
        scene, immovable_ids, search.start_q, search.deadline, search.rng
    )
    if simple.status is not PlanningStatus.SUCCESS or simple.trajectory is None:
        if simple.status is PlanningStatus.TIMEOUT or search.deadline.expired:
            return search.timeout('PlanRetrieval(O_I) (π̂)')
        status = RETRIEVAL_FAILURES.get(simple.status, BaselineStatus.NO_RETRIEVAL_PATH)
        message = f'stage PlanRetrieval(O_I) (π̂), object {scene.ooi_id} (OoI): {simple.message}'
        return search.result(status, message)
    base = ports.regions.retrieval_region(scene, simple)
    while not search.deadline.expired:
        region = base
        found: list[_Rearranged] = []
        rearranged: frozenset[int] = frozenset()
        pending = objects_to_rearrange(scene, region, rearranged)
        while pending and not search.deadline.expired:
            progress = None
            for object_id in pending:
                progress = search.try_rearrange(object_id, region, rearranged)
                if progress is not None or search.deadline.expired:
                    break
            if progress is None:
                continue
            found.append(progress)
            rearranged |= {progress.object_id}
            region = merge_regions(region, ports.regions.trajectory_region(scene, progress.sweep))
            pending = objects_to_rearrange(scene, region, rearranged)
        if search.deadline.expired:
            break
        finished = search.finish(simple, found)
        if finished is not None:
            return finished
        search.restarts += 1
    return search.timeout('Dogar search')


# Bindings to the project's planners -----------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RobotSweep:
    """The `SweptVolumes` port over `build_ngr` and M4M's `NgrFromRetrieval`.

    Attributes:
        kinematics: the arm.
        options: NGR grid and sweep options (the same grid for π̂ and the pushes).
    """

    kinematics: ForwardKinematics
    options: NGROptions = field(default_factory=NGROptions)

    def retrieval_region(self, scene: Scene, retrieval: RetrievalAttempt) -> NGR:
        """M4M's NGR of π̂ (arm spheres and the carried OoI)."""
        region = NgrFromRetrieval(self.kinematics, self.options).goal_region(scene, retrieval)
        assert isinstance(region, SceneGoalRegion)
        return region.ngr

    def trajectory_region(self, scene: Scene, states: JointArray) -> NGR:
        """The arm spheres swept along the states."""
        spheres = ArmSphereModel(scene, ArmCollisionOptions(object_ids=frozenset()))
        return build_ngr(states, spheres, self.kinematics, options=self.options)


# Benchmark adapter ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class DogarAlgorithm:
    """Dogar as a benchmark algorithm (`m4m_core.bench.algorithms.BenchmarkAlgorithm`).

    Attributes:
        options: search options (the benchmark gives budget and seed).
    """

    options: DogarOptions = field(default_factory=DogarOptions)

    @property
    def name(self) -> str:
        """The registered name."""
        return 'dogar'

    def solve(self, scene: Scene, budget: float, seed: int) -> AlgorithmRun:
        """Run `plan_dogar` with the project's planners."""
        result = plan_dogar(scene, budget, seed, self.options)
        return baseline_run(result, result.pushes)


def dogar_algorithm() -> DogarAlgorithm:
    """The benchmark's ``dogar`` algorithm (picklable factory)."""
    return DogarAlgorithm()


__all__ = [
    'DogarAlgorithm',
    'DogarOptions',
    'DogarPorts',
    'DogarResult',
    'RobotSweep',
    'SweptVolumes',
    'closest_outside_cell',
    'dogar_algorithm',
    'merge_regions',
    'objects_to_rearrange',
    'plan_dogar',
    'returning_push',
    'with_obstacles',
]
