"""The M4M loop (paper Algorithm 1) and M4M-hat (paper §V), written against small ports.

M4M (Algorithm 1):

1. π̂ = PlanRetrieval(O_I): retrieve the object of interest with only the immovables as obstacles;
   the negative goal region (NGR) is the volume the arm sweeps along π̂.
2. While time remains: if ``replan``, try PlanRetrieval(O_I ∪ O_M) from the arm's current state;
   success ends the search. Otherwise call CBS on the movables' latest poses with the NGR as
   goal condition, and clear ``replan``. Then, for each object that moves in the MAPF solution,
   PlanPush along its path and SimulatePush; the first valid push is committed to Ψ, every
   object takes its simulated pose, the arm its end state, ``replan`` is set, and the loop
   restarts.

Object order: ``'paper'`` loops over the moving objects in MAPF problem (object id) order, as
Algorithm 1; ``'random'`` makes one push attempt per iteration for a uniformly drawn moving
object, as the reference code (notes §7.2).

M4M-hat (paper §V, reference notes §7.3): CBS is called once. Push attempts then go along the
first CBS paths — an object already pushed is pushed from where it is toward its first MAPF goal,
and skipped once it is outside the NGR — and the final retrieval is tried after every committed
push.

One `Deadline` flows through every stage; all randomness comes from one generator seeded with
`M4MOptions.seed`, and the stages are bounded by work limits (RRT iterations, grasp and push
samples), not by wall-clock sub-budgets, so the same scene, options and seed give the same plan
however loaded the machine is, as long as the overall deadline does not expire (the result is
then TIMEOUT). CBS still has its own wall-time limit (`CbsOptions.time_limit`, 30 s), which the
benchmark's problems stay far below. A final simulation that would not end before the deadline
is not started and the run ends as TIMEOUT.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.arm import ArmCollisionOptions, ArmSphereModel
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose, wrap_angle
from m4m_core.mapf.cbs import MapfResult, MapfStatus
from m4m_core.mapf.cbs import solve as cbs_solve
from m4m_core.mapf.options import CbsOptions
from m4m_core.mapf.ports import GoalRegion
from m4m_core.mapf.prioritised import PrioritisedOptions, solve_prioritised
from m4m_core.mapf.problem import MapfProblem
from m4m_core.mapf.scene_adapter import SceneCollisionModel
from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind
from m4m_core.planning.adapters import ArmCollisionWorld, NumericIK
from m4m_core.planning.joint_planner import JointPlanner, JointSpace
from m4m_core.planning.ngr import NGR, NGROptions, build_ngr
from m4m_core.planning.ports import ArmKinematics as ArmKinematicsModel
from m4m_core.planning.ports import Attachment
from m4m_core.planning.push import (
    FclObjectCollision,
    PushCandidate,
    PushOptions,
    PushPlanner,
    PushPlanResult,
    PushPorts,
)
from m4m_core.planning.push_room import (
    ForbiddenDirections,
    PushRoomGoalRegion,
    PushRoomOptions,
)
from m4m_core.planning.push_validation import PushValidation, Selection, ValidationResult
from m4m_core.planning.retrieval import RetrievalPlannerImpl
from m4m_core.planning.simulator_pool import ProcessSimulatorPool
from m4m_core.planning.status import PlanningStatus
from m4m_core.robot.ik import IKOptions, IKSolver
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import GRASP_FRAME, HOME_ARM_POSITIONS
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.validator import ExecutionOptions, SimulationReport, Validator

JointArray = NDArray[np.float64]
Algorithm = Literal['m4m', 'm4m_hat']
ObjectOrder = Literal['paper', 'random']
XY = tuple[float, float]


class RetrievalAttempt(Protocol):
    """What the loop reads from a retrieval planning result."""

    @property
    def status(self) -> PlanningStatus:
        """SUCCESS, or why no retrieval was found."""
        ...

    @property
    def message(self) -> str:
        """What happened, in words."""
        ...

    @property
    def trajectory(self) -> JointTrajectory | None:
        """Approach, grasp, lift and extraction (None unless SUCCESS)."""
        ...

    @property
    def grasp_index(self) -> int | None:
        """Index of the trajectory point where the gripper opens (None unless SUCCESS)."""
        ...


class RetrievalPort(Protocol):
    """PlanRetrieval of Algorithm 1."""

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: JointArray,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> RetrievalAttempt:
        """Retrieve ``scene.ooi`` from ``start_q`` avoiding the shelf and ``obstacle_ids``."""
        ...


class NgrPort(Protocol):
    """Builds the negative goal region from the retrieval π̂ (paper §IV)."""

    def goal_region(self, scene: Scene, retrieval: RetrievalAttempt) -> GoalRegion:
        """The NGR 𝒱(π̂): movables must end outside it."""
        ...


class RearrangementPort(Protocol):
    """CBS over the movables of a scene (paper §IV-A)."""

    def solve(self, scene: Scene, goal_region: GoalRegion, deadline: Deadline) -> MapfResult:
        """Paths for every movable of ``scene`` (latest poses) ending outside the NGR."""
        ...


class PushPlannerPort(Protocol):
    """PlanPush of Algorithm 1 (`m4m_core.planning.push.plan_push` with its ports)."""

    def plan_push(
        self,
        scene: Scene,
        object_id: int,
        path: Sequence[XY],
        q_start: JointArray,
        rng: np.random.Generator,
        deadline: Deadline,
    ) -> PushPlanResult:
        """A kinematically valid push of ``object_id`` along its MAPF ``path``, or why not."""
        ...


class PushValidationPort(Protocol):
    """SimulatePush of Algorithm 1 over a batch of candidates (`PushValidation`)."""

    def validate(
        self,
        candidates: Sequence[PushCandidate],
        committed: Sequence[PlanStep],
        poses: Mapping[int, Pose],
        deadline: Deadline,
    ) -> ValidationResult:
        """Simulate each candidate after the committed pushes and choose one (or none)."""
        ...

    def simulate(self, steps: Sequence[PlanStep], deadline: Deadline) -> SimulationReport | None:
        """Simulate a plan from the initial state; None if it would end after the deadline."""
        ...


@dataclass(frozen=True, slots=True)
class M4MPorts:
    """The stages the loop calls.

    Attributes:
        retrieval: PlanRetrieval.
        ngr: the NGR builder.
        mapf: CBS.
        push_planner: PlanPush.
        push_validation: SimulatePush.
    """

    retrieval: RetrievalPort
    ngr: NgrPort
    mapf: RearrangementPort
    push_planner: PushPlannerPort
    push_validation: PushValidationPort


@dataclass(frozen=True, slots=True)
class M4MOptions:
    """Options of `plan_m4m`.

    Attributes:
        budget: total planning time, seconds (> 0; paper 120, reference HEAD 300).
        seed: seed of the one random generator (any integer >= 0).
        algorithm: ``'m4m'`` (Algorithm 1) or ``'m4m_hat'`` (CBS once).
        object_order: ``'paper'`` (every moving object in order until a valid push) or
            ``'random'`` (one uniformly drawn moving object per iteration, the reference).
        candidates_per_push: push candidates planned per object and simulated as one batch
            (>= 1; 1 is the paper's one ψ per PlanPush). The plan depends on this, not on
            ``workers``.
        workers: simulator processes validating a batch in parallel (>= 1).
        selection: which valid candidate of a batch is committed: ``'first'`` in candidate
            order or ``'closest'`` to the MAPF goal (see `m4m_core.planning.push_validation`).
        simulate_final: simulate the whole plan before accepting a retrieval (the reference
            did not at HEAD); a plan then succeeds only if it replays without violation.
        retrieval_attempts: retrievals planned per final attempt while the simulation rejects
            them (>= 1).
        reuse_simple_retrieval: while no push is committed (the arm at its start), the first
            final attempt takes π̂ itself as PlanRetrieval(O_I ∪ O_M) when every movable object
            is outside its NGR, which holds the arm's conservative sphere model and the carried
            OoI along π̂, so π̂ then misses the movables too. With ``simulate_final`` the plan is
            simulated as any other, and a π̂ that fails there is replanned. Unlike a planned
            retrieval, π̂ keeps no clearance from the movables beyond the NGR's (the planner
            pads the arm by 5 mm), and the open fingers are not part of the default NGR, which
            only the simulation then checks. False: Algorithm 1's call. Our addition.
        clear_retrieval_rounds: when CBS moves no object (every movable is outside the NGR)
            but the final retrieval failed, it is tried again this many more rounds before the
            run ends with NO_RETRIEVAL_PATH (>= 0). Algorithm 1 does not cover this case (it
            would loop without replanning until the time runs out); the failure then comes
            from sampling (grasp, approach) or the simulation, so another round can succeed.
        replan_after: M4M loop iterations in a row without a valid push after which CBS
            replans with, for every object it moved, the goals in the direction the pushes
            failed forbidden (`m4m_core.planning.push_room.ForbiddenDirections`); >= 0, 0 never
            (Algorithm 1, which then retries the same goals until the budget runs out). The
            forbidden directions are dropped when a push is committed, or when CBS finds no
            solution with them. Our addition.
        forbidden_half_angle: half the opening of each forbidden cone of directions, radians,
            in (0, π] (used when ``probe_directions`` is 0).
        probe_directions: when CBS replans around failed pushes, PlanPush is first tried, for
            every object whose pushes failed, toward this many evenly spaced directions
            (>= 0; 0: only the failed direction is forbidden). The directions with no push
            are forbidden too, each with a cone of half-angle π / ``probe_directions``, so CBS
            learns which moves the arm can make (`_blocked_headings`). Our addition.
        probe_distance: length of each probe's straight move, metres (> 0).
        max_undone_pushes: when CBS finds no solution after a committed push (the push left
            the objects where CBS cannot clear the NGR), or its replanning around failed
            pushes (``replan_after``) comes back to a restriction it already answered in this
            scene (every answer CBS can give here has failed: the push left the objects where
            the arm cannot push them), the last push is undone: the scene, the arm and the
            plan return to before it, and CBS replans with that push's direction of motion
            forbidden for the pushed object. At most this many pushes are undone per run
            (>= 0; 0: the paper, whose loop has no undo, ends with the MAPF failure, or keeps
            retrying the failed answer). Our addition. (Measured on level-3 problem 300013:
            without the second case the loop spent 102 of its 120 s planning pushes (1,795
            rounds, 4 pushes committed); with it the problem was solved in 89-92 s.)
        push: PlanPush parameters.
        start_q: the arm's start configuration, radians (default the home configuration).
    """

    budget: float = 120.0
    seed: int = 0
    algorithm: Algorithm = 'm4m'
    object_order: ObjectOrder = 'paper'
    candidates_per_push: int = 1
    workers: int = 1
    selection: Selection = 'first'
    simulate_final: bool = True
    retrieval_attempts: int = 2
    reuse_simple_retrieval: bool = True
    clear_retrieval_rounds: int = 2
    replan_after: int = 20
    forbidden_half_angle: float = math.radians(45.0)
    probe_directions: int = 8
    probe_distance: float = 0.05
    max_undone_pushes: int = 8
    push: PushOptions = field(default_factory=PushOptions)
    start_q: tuple[float, ...] = HOME_ARM_POSITIONS

    def __post_init__(self) -> None:
        if not (self.budget > 0 and math.isfinite(self.budget)):
            msg = f'M4MOptions.budget must be a finite number of seconds > 0, got {self.budget}'
            raise ValueError(msg)
        if self.seed < 0:
            msg = f'M4MOptions.seed must be >= 0, got {self.seed}'
            raise ValueError(msg)
        if self.algorithm not in ('m4m', 'm4m_hat'):
            msg = f"M4MOptions.algorithm must be 'm4m' or 'm4m_hat', got {self.algorithm!r}"
            raise ValueError(msg)
        if self.object_order not in ('paper', 'random'):
            msg = f"M4MOptions.object_order must be 'paper' or 'random', got {self.object_order!r}"
            raise ValueError(msg)
        if self.candidates_per_push < 1:
            msg = f'M4MOptions.candidates_per_push must be >= 1, got {self.candidates_per_push}'
            raise ValueError(msg)
        if self.workers < 1:
            msg = f'M4MOptions.workers must be >= 1, got {self.workers}'
            raise ValueError(msg)
        if self.selection not in ('first', 'closest'):
            msg = f"M4MOptions.selection must be 'first' or 'closest', got {self.selection!r}"
            raise ValueError(msg)
        if self.retrieval_attempts < 1:
            msg = f'M4MOptions.retrieval_attempts must be >= 1, got {self.retrieval_attempts}'
            raise ValueError(msg)
        if self.clear_retrieval_rounds < 0:
            msg = (
                'M4MOptions.clear_retrieval_rounds must be >= 0, got '
                f'{self.clear_retrieval_rounds}'
            )
            raise ValueError(msg)
        if self.replan_after < 0:
            msg = f'M4MOptions.replan_after must be >= 0, got {self.replan_after}'
            raise ValueError(msg)
        if not 0 < self.forbidden_half_angle <= math.pi:
            msg = (
                'M4MOptions.forbidden_half_angle must be in (0, π] rad, got '
                f'{self.forbidden_half_angle}'
            )
            raise ValueError(msg)
        if self.probe_directions < 0:
            msg = f'M4MOptions.probe_directions must be >= 0, got {self.probe_directions}'
            raise ValueError(msg)
        if not (math.isfinite(self.probe_distance) and self.probe_distance > 0):
            distance = self.probe_distance
            msg = f'M4MOptions.probe_distance must be a finite number > 0 m, got {distance}'
            raise ValueError(msg)
        if self.max_undone_pushes < 0:
            msg = f'M4MOptions.max_undone_pushes must be >= 0, got {self.max_undone_pushes}'
            raise ValueError(msg)
        if len(self.start_q) != len(HOME_ARM_POSITIONS) or not all(
            math.isfinite(v) for v in self.start_q
        ):
            msg = f'M4MOptions.start_q must be 7 finite joint positions (rad), got {self.start_q}'
            raise ValueError(msg)


@dataclass(frozen=True, slots=True)
class M4MStats:
    """Where the time went, and how much work was done.

    Attributes:
        planning_time: wall time of the whole call, seconds.
        retrieval_time: time in PlanRetrieval (π̂ and the final attempts), seconds.
        mapf_time: time in CBS, seconds.
        push_planning_time: time in PlanPush, seconds.
        simulation_time: time in SimulatePush (waiting for the pool included), seconds.
        cbs_calls: number of CBS calls.
        retrieval_calls: number of PlanRetrieval calls.
        pushes_planned: push candidates PlanPush produced.
        pushes_probed: PlanPush calls made to probe directions (`M4MOptions.probe_directions`).
        pushes_simulated: push simulations completed.
        pushes_committed: pushes in the plan.
        pushes_undone: committed pushes undone because CBS found no solution after them
            (`M4MOptions.max_undone_pushes`); they are not in the plan.
        iterations: iterations of the outer loop.
    """

    planning_time: float = 0.0
    retrieval_time: float = 0.0
    mapf_time: float = 0.0
    push_planning_time: float = 0.0
    simulation_time: float = 0.0
    cbs_calls: int = 0
    retrieval_calls: int = 0
    pushes_planned: int = 0
    pushes_probed: int = 0
    pushes_simulated: int = 0
    pushes_committed: int = 0
    pushes_undone: int = 0
    iterations: int = 0

    def to_dict(self) -> dict[str, float | int]:
        """The statistics as a JSON-ready dictionary (seconds and counts)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


@dataclass(frozen=True, slots=True)
class M4MTrace:
    """Intermediate results of a run.

    Attributes:
        goal_region: the NGR built from π̂ (None if π̂ failed).
        simple_retrieval: π̂, the retrieval with the immovables only (None before it ran).
        mapf: every CBS result, in call order.
        scenes: the scene before the first push and after each committed push.
        pushes: the committed push candidates, in order.
    """

    goal_region: GoalRegion | None = None
    simple_retrieval: RetrievalAttempt | None = None
    mapf: tuple[MapfResult, ...] = ()
    scenes: tuple[Scene, ...] = ()
    pushes: tuple[PushCandidate, ...] = ()


@dataclass(frozen=True, slots=True)
class M4MResult:
    """Outcome of `plan_m4m`.

    Attributes:
        status: SUCCESS, TIMEOUT, NO_GRASP, NO_RETRIEVAL_PATH, MAPF_FAILED or INVALID_INPUT.
        message: the stage and object concerned, and the reason.
        plan: Ψ: the committed pushes, then (on SUCCESS only) the retrieval.
        stats: timing and counts.
        seed: the seed the run used.
        algorithm: ``'m4m'`` or ``'m4m_hat'``.
        poses: every non-shelf object's pose after the committed pushes (as simulated).
        trace: what the search saw, for figures and debugging.
    """

    status: PlanningStatus
    message: str
    plan: Plan
    stats: M4MStats
    seed: int
    algorithm: Algorithm
    poses: Mapping[int, Pose] = field(hash=False, default_factory=dict)
    trace: M4MTrace = field(hash=False, compare=False, default_factory=M4MTrace)

    @property
    def succeeded(self) -> bool:
        """True if the plan retrieves the object of interest."""
        return self.status is PlanningStatus.SUCCESS


class _Clock:
    """Accumulates per-stage wall time."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        started = time.perf_counter()
        try:
            yield
        finally:
            self.totals[name] = self.totals.get(name, 0.0) + time.perf_counter() - started


class _Run:
    """The state of one planning call: scene, arm, committed pushes and counters."""

    def __init__(self, scene: Scene, ports: M4MPorts, options: M4MOptions) -> None:
        self.scene = scene
        self.ports = ports
        self.options = options
        self.deadline = Deadline(options.budget)
        self.rng = np.random.default_rng(options.seed)
        self.q = np.asarray(options.start_q, dtype=np.float64)
        self.steps: list[PlanStep] = []
        self.clock = _Clock()
        self.counts = {
            'cbs_calls': 0,
            'retrieval_calls': 0,
            'pushes_planned': 0,
            'pushes_probed': 0,
            'pushes_simulated': 0,
            'pushes_undone': 0,
            'iterations': 0,
        }
        self.last_failure = ''
        self.goal_region: GoalRegion | None = None
        self.simple: RetrievalAttempt | None = None
        self.mapf_results: list[MapfResult] = []
        self.scenes: list[Scene] = [scene]
        self.pushes: list[PushCandidate] = []
        self.moves: list[tuple[JointArray, int, float, dict[int, list[float]]]] = []
        """Per committed push, to undo it: the arm state before it, the pushed object, the
        direction of motion CBS asked for (radians), and ``undone`` of the scene before it."""
        self.undone: dict[int, list[float]] = {}
        """The moves undone from the current scene (object id -> directions of motion, radians),
        forbidden whenever CBS replans here."""
        self.out_of_time = False
        """Set when a simulation was not started because it would end after the deadline: the
        run then ends as TIMEOUT, so that what it returns never depends on the machine's speed."""

    # Stages -------------------------------------------------------------------------------

    def retrieve(self, obstacle_ids: frozenset[int]) -> RetrievalAttempt:
        self.counts['retrieval_calls'] += 1
        with self.clock.stage('retrieval'):
            return self.ports.retrieval.plan_retrieval(
                self.scene, obstacle_ids, self.q, self.deadline, self.rng
            )

    def cbs(self, goal_region: GoalRegion) -> MapfResult:
        self.counts['cbs_calls'] += 1
        with self.clock.stage('mapf'):
            result = self.ports.mapf.solve(self.scene, goal_region, self.deadline)
        self.mapf_results.append(result)
        return result

    def try_push(self, object_id: int, path: Sequence[XY]) -> bool:
        """Plan a batch of candidates for one object, simulate, commit the chosen one."""
        candidates: list[PushCandidate] = []
        with self.clock.stage('push_planning'):
            for _ in range(self.options.candidates_per_push):
                if self.deadline.expired:
                    break
                planned = self.ports.push_planner.plan_push(
                    self.scene, object_id, path, self.q, self.rng, self.deadline
                )
                if planned.candidate is not None:
                    candidates.append(planned.candidate)
                else:
                    self.last_failure = f'stage PlanPush, object {object_id}: {planned.describe()}'
        self.counts['pushes_planned'] += len(candidates)
        if not candidates or self.deadline.expired:
            return False
        poses = {o.id: o.pose for o in self.scene.objects if o.kind is not ObjectKind.SHELF}
        with self.clock.stage('simulation'):
            validation = self.ports.push_validation.validate(
                candidates, self.steps, poses, self.deadline
            )
        self.counts['pushes_simulated'] += validation.simulated
        self.out_of_time = self.out_of_time or validation.timed_out
        outcome = validation.outcome
        if validation.chosen is None or outcome is None:
            self.last_failure = f'stage SimulatePush, object {object_id}: {validation.describe()}'
            return False
        chosen = candidates[validation.chosen]
        heading = math.atan2(path[-1][1] - path[0][1], path[-1][0] - path[0][0])
        self.moves.append((self.q, object_id, heading, self.undone))
        self.undone = {}
        self.steps.append(PlanStep(StepKind.PUSH, chosen.trajectory, object_id=object_id))
        known = {oid: pose for oid, pose in outcome.poses.items() if oid in self.scene}
        self.scene = self.scene.with_poses(known)
        self.q = chosen.final_configuration
        self.scenes.append(self.scene)
        self.pushes.append(chosen)
        return True

    def undo_push(self) -> None:
        """Drop the last committed push; its move joins ``undone`` of the scene before it.

        The scene, the arm state and the plan return to what they were before the push.
        """
        self.steps.pop()
        self.pushes.pop()
        self.scenes.pop()
        self.scene = self.scenes[-1]
        self.q, object_id, heading, self.undone = self.moves.pop()
        self.undone.setdefault(object_id, []).append(heading)
        self.counts['pushes_undone'] += 1

    # Results ------------------------------------------------------------------------------

    def result(
        self, status: PlanningStatus, message: str, retrieval: RetrievalAttempt | None = None
    ) -> M4MResult:
        steps = list(self.steps)
        if retrieval is not None and retrieval.trajectory is not None:
            steps.append(
                PlanStep(
                    StepKind.RETRIEVE, retrieval.trajectory, grasp_index=retrieval.grasp_index
                )
            )
        totals = self.clock.totals
        stats = M4MStats(
            planning_time=self.deadline.elapsed,
            retrieval_time=totals.get('retrieval', 0.0),
            mapf_time=totals.get('mapf', 0.0),
            push_planning_time=totals.get('push_planning', 0.0),
            simulation_time=totals.get('simulation', 0.0),
            pushes_committed=len(self.steps),
            **self.counts,
        )
        plan = Plan(
            scene=self.scene.name,
            steps=tuple(steps),
            seed=self.options.seed,
            algorithm=self.options.algorithm,
        )
        poses = {o.id: o.pose for o in self.scene.objects if o.kind is not ObjectKind.SHELF}
        trace = M4MTrace(
            self.goal_region,
            self.simple,
            tuple(self.mapf_results),
            tuple(self.scenes),
            tuple(self.pushes),
        )
        return M4MResult(
            status, message, plan, stats, self.options.seed, self.options.algorithm, poses, trace
        )

    def timeout(self, stage: str) -> M4MResult:
        detail = f'; last failure: {self.last_failure}' if self.last_failure else ''
        message = (
            f'time budget of {self.options.budget:g} s ran out in stage {stage} after '
            f'{len(self.steps)} committed push(es){detail}'
        )
        return self.result(PlanningStatus.TIMEOUT, message)


def _retrieval_failure(run: _Run, attempt: RetrievalAttempt, stage: str) -> M4MResult:
    status = attempt.status
    if status is PlanningStatus.SUCCESS:  # a success without a trajectory
        status = PlanningStatus.NO_RETRIEVAL_PATH
    if status is PlanningStatus.TIMEOUT or run.deadline.expired:
        return run.timeout(stage)
    if status not in (
        PlanningStatus.NO_GRASP,
        PlanningStatus.NO_RETRIEVAL_PATH,
        PlanningStatus.INVALID_INPUT,
    ):
        status = PlanningStatus.NO_RETRIEVAL_PATH
    message = f'stage {stage}, object {run.scene.ooi_id} (OoI): {attempt.message}'
    return run.result(status, message)


def _mapf_failure(run: _Run, mapf: MapfResult) -> M4MResult:
    if mapf.status is MapfStatus.TIMEOUT and run.deadline.expired:
        return run.timeout('CBS')
    which = f', object {mapf.failed_agent}' if mapf.failed_agent is not None else ''
    message = f'stage CBS{which}: {mapf.status.value}: {mapf.message}'
    return run.result(PlanningStatus.MAPF_FAILED, message)


def _agent_path_xy(mapf: MapfResult, object_id: int) -> list[XY]:
    path = mapf.path(object_id)
    return [(path.pose(t).position[0], path.pose(t).position[1]) for t in range(len(path.cells))]


def plan_m4m(scene: Scene, ports: M4MPorts, options: M4MOptions | None = None) -> M4MResult:
    """Plan the retrieval of ``scene.ooi`` with M4M or M4M-hat (see the module docstring).

    Args:
        scene: the problem, with the objects' initial poses.
        ports: the stages (retrieval, NGR, CBS, PlanPush, SimulatePush).
        options: budget, seed, algorithm and stage options.

    Returns:
        The result; on SUCCESS its plan is the committed pushes followed by the retrieval.
    """
    options = options or M4MOptions()
    run = _Run(scene, ports, options)
    immovable_ids = frozenset(o.id for o in scene.immovables)
    every_id = frozenset(o.id for o in scene.objects if o.kind is not ObjectKind.SHELF)
    simple = run.retrieve(immovable_ids)
    run.simple = simple
    if simple.status is not PlanningStatus.SUCCESS or simple.trajectory is None:
        return _retrieval_failure(run, simple, 'PlanRetrieval(O_I) (π̂)')
    with run.clock.stage('retrieval'):
        goal_region = ports.ngr.goal_region(run.scene, simple)
    run.goal_region = goal_region
    if options.algorithm == 'm4m':
        return _m4m_loop(run, goal_region, every_id)
    return _m4m_hat_loop(run, goal_region, every_id)


def _final_retrieval(run: _Run, every_id: frozenset[int]) -> RetrievalAttempt | None:
    """PlanRetrieval(O_I ∪ O_M) from the current state; the attempt if it succeeded.

    With `M4MOptions.simulate_final`, the whole plan (committed pushes, then this retrieval) is
    also simulated, and a retrieval that violates a constraint or fails to extract the OoI is
    replanned, up to `M4MOptions.retrieval_attempts` times.
    """
    for number in range(run.options.retrieval_attempts):
        if run.deadline.expired:
            return None
        reused = _reusable_simple_retrieval(run) if number == 0 else None
        attempt = reused if reused is not None else run.retrieve(every_id)
        if attempt.status is not PlanningStatus.SUCCESS or attempt.trajectory is None:
            run.last_failure = f'stage PlanRetrieval(O_I ∪ O_M): {attempt.message}'
            return None
        if not run.options.simulate_final:
            return attempt
        step = PlanStep(StepKind.RETRIEVE, attempt.trajectory, grasp_index=attempt.grasp_index)
        with run.clock.stage('simulation'):
            report = run.ports.push_validation.simulate([*run.steps, step], run.deadline)
        if report is None:
            run.last_failure = 'stage final simulation: not enough time left to simulate the plan'
            run.out_of_time = True
            return None
        if report.ok:
            return attempt
        found = '; '.join(
            f'{v.kind.name.lower()} (object {v.object_id})' for v in report.violations[:3]
        )
        run.last_failure = (
            f'stage final simulation, object {run.scene.ooi_id} (OoI): the retrieval found '
            f'does not replay: {found or "the OoI was not extracted"}'
        )
    return None


def _reusable_simple_retrieval(run: _Run) -> RetrievalAttempt | None:
    """π̂, if it is a retrieval among every object (`M4MOptions.reuse_simple_retrieval`)."""
    region = run.goal_region
    if not run.options.reuse_simple_retrieval or run.steps or region is None:
        return None
    clear = all(region.is_outside(o.id, o.pose) for o in run.scene.movables)
    return run.simple if clear else None


def _moving_objects(run: _Run, mapf: MapfResult) -> list[int]:
    moved = list(mapf.moved_agents)
    if run.options.object_order == 'random' and moved:
        return [moved[int(run.rng.integers(len(moved)))]]
    return moved


def _m4m_loop(run: _Run, goal_region: GoalRegion, every_id: frozenset[int]) -> M4MResult:
    replan = True
    clear_rounds = 0
    mapf: MapfResult | None = None
    forbidden: dict[int, list[float]] = {}
    answers: dict[_Restriction, MapfResult] = {}
    restrictions: set[_Restriction] = set()
    probes: dict[int, tuple[float, ...]] = {}
    failed_rounds = 0
    while not run.deadline.expired:
        run.counts['iterations'] += 1
        if replan:
            final = _final_retrieval(run, every_id)
            if final is not None:
                return run.result(PlanningStatus.SUCCESS, 'retrieval found', final)
            if run.deadline.expired or run.out_of_time:
                break
        if replan or mapf is None:
            mapf = _cbs_without(run, goal_region, forbidden, answers, probes)
            asked = _restriction(forbidden)
            revisited = bool(mapf) and asked in restrictions
            restrictions.add(asked)
            if (not mapf or revisited) and _can_undo(run, mapf):
                run.undo_push()
                forbidden = {agent: list(h) for agent, h in run.undone.items()}
                answers.clear()
                probes.clear()
                restrictions.clear()
                failed_rounds = 0
                replan, mapf = False, None
                continue
            if not mapf:
                return _mapf_failure(run, mapf)
            replan = False
            if not mapf.moved_agents:
                if clear_rounds < run.options.clear_retrieval_rounds:
                    clear_rounds += 1
                    replan = True
                    continue
                message = (
                    f'stage PlanRetrieval(O_I ∪ O_M), object {run.scene.ooi_id} (OoI): CBS '
                    'moves no object (all are outside the NGR) but no retrieval avoids them; '
                    f'{run.last_failure}'
                )
                return run.result(PlanningStatus.NO_RETRIEVAL_PATH, message)
        for object_id in _moving_objects(run, mapf):
            if run.deadline.expired or run.out_of_time:
                break
            if run.try_push(object_id, _agent_path_xy(mapf, object_id)):
                replan = True
                break
        if run.out_of_time:
            break
        if replan:
            forbidden.clear()
            answers.clear()
            probes.clear()
            restrictions.clear()
            failed_rounds = 0
            continue
        failed_rounds += 1
        if run.options.replan_after and failed_rounds >= run.options.replan_after:
            _forbid_failed_moves(run, mapf, forbidden, probes)
            failed_rounds = 0
            mapf = None
    return run.timeout('M4M loop')


def _can_undo(run: _Run, mapf: MapfResult) -> bool:
    """Undo the last push after this CBS answer (`M4MOptions.max_undone_pushes`)?

    Asked when CBS failed, or answered a restriction it had already answered in this scene.
    Not when the deadline ended CBS, nor for invalid input, which no push causes.
    """
    return (
        bool(run.moves)
        and run.counts['pushes_undone'] < run.options.max_undone_pushes
        and mapf.status is not MapfStatus.INVALID_INPUT
        and not run.deadline.expired
    )


def _forbid_failed_moves(
    run: _Run,
    mapf: MapfResult,
    forbidden: dict[int, list[float]],
    probes: dict[int, tuple[float, ...]],
) -> None:
    """Forbid, for every object CBS moved, the direction its pushes failed in.

    With `M4MOptions.probe_directions`, the object's directions with no push
    (`_blocked_headings`, probed once per scene: ``probes`` is emptied with every committed
    push) are forbidden as well.
    """
    for path in mapf.paths:
        if path.agent_id not in mapf.moved_agents:
            continue
        start, end = path.start.position, path.final_pose.position
        failed = [math.atan2(end[1] - start[1], end[0] - start[0])]
        if run.options.probe_directions:
            if path.agent_id not in probes:
                probes[path.agent_id] = _blocked_headings(run, path.agent_id)
            failed += probes[path.agent_id]
        headings = forbidden.setdefault(path.agent_id, [])
        headings.extend(h for h in dict.fromkeys(failed) if h not in headings)


def _probe_headings(count: int) -> tuple[float, ...]:
    """``count`` evenly spaced directions of motion, radians in [-π, π), starting at 0."""
    return tuple(wrap_angle(2.0 * math.pi * k / count) for k in range(count))


def _blocked_headings(run: _Run, object_id: int) -> tuple[float, ...]:
    """The probe directions (`_probe_headings`) in which PlanPush finds no push of the object.

    Each probe asks PlanPush for one push (its usual samples) along a straight move of
    `M4MOptions.probe_distance` from the object's current position; nothing is simulated. A
    direction whose push start the arm cannot reach collision-free, or whose push line it cannot
    follow, is blocked. (Measured on level-3 problem 300016: with only the failed directions
    forbidden, 1,470 push attempts in 120 s found 3 pushes, none valid; with the probes, CBS
    chose goals the arm could push toward, and the problem was solved in 61-70 s in three runs.)
    """
    here = run.scene[object_id].pose.position
    distance = run.options.probe_distance
    blocked = []
    for heading in _probe_headings(run.options.probe_directions):
        if run.deadline.expired:
            break
        path = [
            (here[0], here[1]),
            (here[0] + distance * math.cos(heading), here[1] + distance * math.sin(heading)),
        ]
        run.counts['pushes_probed'] += 1
        with run.clock.stage('push_planning'):
            planned = run.ports.push_planner.plan_push(
                run.scene, object_id, path, run.q, run.rng, run.deadline
            )
        if planned.candidate is None:
            blocked.append(heading)
    return tuple(blocked)


_Restriction = tuple[tuple[int, tuple[float, ...]], ...]
"""Forbidden push directions in a canonical form: (agent id, headings), by agent id."""


def _restriction(forbidden: Mapping[int, Sequence[float]]) -> _Restriction:
    """``forbidden`` in its canonical form."""
    return tuple(sorted((agent, tuple(h)) for agent, h in forbidden.items()))


def _cbs_without(
    run: _Run,
    goal_region: GoalRegion,
    forbidden: dict[int, list[float]],
    answers: dict[_Restriction, MapfResult],
    probes: Mapping[int, tuple[float, ...]],
) -> MapfResult:
    """CBS with the ``forbidden`` push directions, relaxed while it finds no solution.

    The restrictions tried, in order: all of ``forbidden``; without the objects every probe
    direction of which is blocked (``probes``: such an object cannot move at all, so if it is
    inside the NGR no restriction of it has a solution); none. ``forbidden`` keeps the first
    restriction with a solution.

    CBS is deterministic, so its answers for the current scene (``answers``, keyed by the
    restriction, ``()`` for none; the loop empties it when a push is committed) are reused
    rather than recomputed. (Measured on level-3 problem 300017: the same restricted CBS call,
    ending at the low-level work limit after about 7 s, was made 8 times in one 120 s run.)
    """
    half_angle = (
        math.pi / run.options.probe_directions
        if run.options.probe_directions
        else run.options.forbidden_half_angle
    )
    stuck = {
        agent for agent, blocked in probes.items() if len(blocked) == run.options.probe_directions
    }
    tiers = [dict(forbidden), {a: h for a, h in forbidden.items() if a not in stuck}, {}]
    mapf: MapfResult | None = None
    tried: set[_Restriction] = set()
    for tier in tiers:
        restriction = _restriction(tier)
        if restriction in tried:
            continue
        tried.add(restriction)
        if restriction in answers:
            mapf = answers[restriction]
        else:
            region = (
                ForbiddenDirections(goal_region, run.scene, tier, half_angle)
                if tier
                else goal_region
            )
            mapf = run.cbs(region)
            if run.deadline.expired:  # a search the deadline cut short is no answer
                return mapf
            answers[restriction] = mapf
        if mapf:
            forbidden.clear()
            forbidden.update({a: list(h) for a, h in tier.items()})
            return mapf
    assert mapf is not None
    return mapf


def _m4m_hat_loop(run: _Run, goal_region: GoalRegion, every_id: frozenset[int]) -> M4MResult:
    final = _final_retrieval(run, every_id)
    if final is not None:
        return run.result(PlanningStatus.SUCCESS, 'retrieval found', final)
    if run.deadline.expired or run.out_of_time:
        return run.timeout('PlanRetrieval(O_I ∪ O_M)')
    mapf = run.cbs(goal_region)
    if not mapf:
        return _mapf_failure(run, mapf)
    if not mapf.moved_agents:
        message = (
            f'stage PlanRetrieval(O_I ∪ O_M), object {run.scene.ooi_id} (OoI): CBS moves no '
            f'object but no retrieval avoids them; {run.last_failure}'
        )
        return run.result(PlanningStatus.NO_RETRIEVAL_PATH, message)
    pushed: set[int] = set()
    while not (run.deadline.expired or run.out_of_time):
        run.counts['iterations'] += 1
        for object_id in _moving_objects(run, mapf):
            if run.deadline.expired or run.out_of_time:
                break
            path = _hat_path(run, mapf, object_id, pushed, goal_region)
            if path is None or not run.try_push(object_id, path):
                continue
            pushed.add(object_id)
            final = _final_retrieval(run, every_id)
            if final is not None:
                return run.result(PlanningStatus.SUCCESS, 'retrieval found', final)
            if run.out_of_time:
                return run.timeout('final simulation')
    return run.timeout('M4M-hat loop')


def _hat_path(
    run: _Run, mapf: MapfResult, object_id: int, pushed: set[int], goal_region: GoalRegion
) -> list[XY] | None:
    """The first CBS path, or for an object already pushed: from where it is to its goal."""
    if object_id not in pushed:
        return _agent_path_xy(mapf, object_id)
    pose = run.scene[object_id].pose
    if goal_region.is_outside(object_id, pose):
        return None
    goal = mapf.path(object_id).final_pose.position
    here = (pose.position[0], pose.position[1])
    if math.dist(here, goal[:2]) < 0.01:
        return None
    return [here, (goal[0], goal[1])]


# Bindings of the ports to the project's planners ----------------------------------------------


class SceneGoalRegion:
    """The MAPF `GoalRegion` port over an `NGR`: agents are the scene's objects by id.

    Args:
        scene: the scene whose objects (shapes and sizes) the agent ids name.
        ngr: the negative goal region.
    """

    def __init__(self, scene: Scene, ngr: NGR) -> None:
        self.scene = scene
        self.ngr = ngr

    def is_outside(self, agent_id: int, pose: Pose) -> bool:
        """True if object ``agent_id`` at ``pose`` does not touch the NGR."""
        return self.ngr.is_outside(self.scene[agent_id], pose)


@dataclass(frozen=True, slots=True)
class NgrFromRetrieval:
    """The `NgrPort`: the volume the arm's spheres and the carried OoI sweep along π̂.

    The fingers are closed along π̂ (the reference's NGR). With `open_gripper` they are open to
    `finger_opening` on the segment from the opening state (``grasp_index``) to the grasp
    state, as the executor moves them: an object next to the OoI that only the open fingers
    touch is then inside the NGR. (Seen on 100002: such an object is left in place by CBS and
    the final retrievals keep failing for want of room to open the gripper; but the larger NGR
    also asks for pushes that may be harder, so it is an option.)

    Attributes:
        kinematics: the arm, for the grasp frame's pose (the OoI is attached at the grasp).
        options: NGR grid and sweep options.
        open_gripper: also sweep the open gripper over the opening segment.
        finger_opening: finger angle of the open gripper, rad, in [0, 0.548] (the retrieval
            planner's `RetrievalOptions.finger_opening`).
    """

    kinematics: ArmKinematicsModel
    options: NGROptions = field(default_factory=NGROptions)
    open_gripper: bool = False
    finger_opening: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 <= self.finger_opening <= 0.548:
            msg = (
                'NgrFromRetrieval.finger_opening must be in [0, 0.548] rad, got '
                f'{self.finger_opening}'
            )
            raise ValueError(msg)

    def goal_region(self, scene: Scene, retrieval: RetrievalAttempt) -> GoalRegion:
        """`build_ngr` over π̂, the OoI held from the grasp state (the point after ``grasp_index``).

        The gripper opens at ``grasp_index`` and closes on the OoI at ``grasp_index + 1``, so the
        held object's transform is taken at the closing point.
        """
        trajectory = retrieval.trajectory
        grasp_index = retrieval.grasp_index
        if trajectory is None or grasp_index is None or grasp_index < 0:
            msg = 'the NGR needs a successful retrieval with a grasp index'
            raise ValueError(msg)
        states = np.array([trajectory.arm_positions(i) for i in range(len(trajectory.points))])
        attach_index = grasp_index + 1
        grasp_frame = self.kinematics.fk(states[attach_index], GRASP_FRAME)
        in_frame = Pose.from_matrix(np.linalg.inv(grasp_frame) @ scene.ooi.pose.matrix())
        held = Attachment(scene.ooi, GRASP_FRAME, in_frame)
        spheres = ArmSphereModel(scene, ArmCollisionOptions(object_ids=frozenset()))
        ngr = build_ngr(states, spheres, self.kinematics, held, attach_index, self.options)
        if not self.open_gripper:
            return SceneGoalRegion(scene, ngr)
        open_spheres = ArmSphereModel(
            scene, ArmCollisionOptions(object_ids=frozenset(), finger_angle=self.finger_opening)
        )
        opened = build_ngr(
            states[grasp_index : attach_index + 1],
            open_spheres,
            self.kinematics,
            options=self.options,
        )
        union = NGR(ngr.occupancy | opened.occupancy, ngr.origin, ngr.resolution)
        return SceneGoalRegion(scene, union)


@dataclass(frozen=True, slots=True)
class CbsRearrangement:
    """The `RearrangementPort`: CBS over the scene's movables at their latest poses.

    Attributes:
        options: CBS options.
        push_room: the goal test's room to push (`m4m_core.planning.push_room`; our addition,
            disable it for the paper's goal test).
        fallback: prioritised planning when CBS reaches its limits (`solve`; our addition,
            disable it for the paper's CBS alone).
    """

    options: CbsOptions = field(default_factory=CbsOptions)
    push_room: PushRoomOptions = field(default_factory=PushRoomOptions)
    fallback: PrioritisedOptions = field(default_factory=PrioritisedOptions)

    def solve(self, scene: Scene, goal_region: GoalRegion, deadline: Deadline) -> MapfResult:
        """`m4m_core.mapf.cbs.solve` on `MapfProblem.from_scene`, then the fallback.

        Prioritised planning (`m4m_core.mapf.prioritised`) runs when CBS ends without a
        solution but not because an agent has no reachable goal or the deadline passed: at
        its work limits, or with every constraint-tree node pruned (the default geometric
        constraints can prune every solution).
        """
        problem = MapfProblem.from_scene(scene)
        if self.push_room.enabled:
            goal_region = PushRoomGoalRegion(goal_region, scene, self.push_room)
        collision = SceneCollisionModel(scene)
        result = cbs_solve(problem, collision, goal_region, self.options, deadline)
        if (
            result
            or not self.fallback.enabled
            or result.status is MapfStatus.INVALID_INPUT
            or result.failed_agent is not None
            or deadline.expired
        ):
            return result
        backup = solve_prioritised(
            problem,
            collision,
            goal_region,
            self.options,
            self.fallback,
            deadline.sub(self.options.time_limit),
        )
        return backup if backup else result


def stage_seed(rng: np.random.Generator) -> int:
    """The seed (32 bits) of one retrieval or push planning call, drawn from the loop's generator.

    Every such call plans with its own ``default_rng(stage_seed(rng))``, so a stage's result does
    not depend on how many numbers the stages before it drew, and a remote planner (the ROS
    planner node sends the seed with each request) plans exactly what the in-process one does.
    """
    return int(rng.integers(2**32))


@dataclass(frozen=True, slots=True)
class ReseededRetrieval:
    """A `RetrievalPort` calling ``inner`` with its own generator per call (`stage_seed`)."""

    inner: RetrievalPort

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: JointArray,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> RetrievalAttempt:
        """See `RetrievalPort`."""
        stage = np.random.default_rng(stage_seed(rng))
        return self.inner.plan_retrieval(scene, obstacle_ids, start_q, deadline, stage)


@dataclass(frozen=True, slots=True)
class ReseededPushPlanner:
    """A `PushPlannerPort` calling ``inner`` with its own generator per call (`stage_seed`)."""

    inner: PushPlannerPort

    def plan_push(
        self,
        scene: Scene,
        object_id: int,
        path: Sequence[XY],
        q_start: JointArray,
        rng: np.random.Generator,
        deadline: Deadline,
    ) -> PushPlanResult:
        """See `PushPlannerPort`."""
        stage = np.random.default_rng(stage_seed(rng))
        return self.inner.plan_push(scene, object_id, path, q_start, stage, deadline)


PUSH_IK_RESTARTS = 32
"""IK restarts per push-start orientation of the project's push planner."""


def default_push_ports(ik_restarts: int = PUSH_IK_RESTARTS) -> PushPorts:
    """The project's PlanPush ports (`m4m plan` and the arm_planner node).

    The arm is checked with its fingers at the validator's push opening
    (`ExecutionOptions.push_finger_position`, 0.2 rad): planned with closed fingers, pushes
    passed the planner's checks while the opened fingers touched an immovable in simulation.

    Args:
        ik_restarts: IK restarts per push-start orientation (>= 1).
    """
    kinematics = default_arm()
    return PushPorts(
        kinematics,
        NumericIK(IKSolver(kinematics, IKOptions(restarts=ik_restarts))),
        ArmCollisionWorld(finger_angle=ExecutionOptions().push_finger_position),
        FclObjectCollision(),
        JointPlanner(JointSpace.pr2_right_arm()),
        closed_world=ArmCollisionWorld(),
    )


def default_ports(scene: Scene, options: M4MOptions) -> tuple[M4MPorts, PushValidation]:
    """The project's planners bound to the ports, for one scene.

    Retrieval and push planning get a generator per call (`stage_seed`), as over ROS.

    Returns:
        The ports, and the push validation (close it when done: it may hold a process pool).
    """
    kinematics = default_arm()
    retrieval = RetrievalPlannerImpl(kinematics, NumericIK(), ArmCollisionWorld())
    pool = ProcessSimulatorPool(functools.partial(Validator, scene), options.workers)
    validation = PushValidation(pool, options.selection)
    ports = M4MPorts(
        retrieval=ReseededRetrieval(retrieval),
        ngr=NgrFromRetrieval(kinematics),
        mapf=CbsRearrangement(),
        push_planner=ReseededPushPlanner(PushPlanner(default_push_ports(), options.push)),
        push_validation=validation,
    )
    return ports, validation


def plan_scene(scene: Scene, options: M4MOptions | None = None) -> M4MResult:
    """Plan with M4M or M4M-hat using the project's planners (`default_ports`)."""
    options = options or M4MOptions()
    ports, validation = default_ports(scene, options)
    with validation:
        return plan_m4m(scene, ports, options)
