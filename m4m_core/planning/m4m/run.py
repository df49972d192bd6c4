"""The state of one M4M planning call and the steps both loops share."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np

from m4m_core.deadline import Deadline
from m4m_core.mapf.cbs import MapfResult, MapfStatus
from m4m_core.mapf.ports import GoalRegion
from m4m_core.plan.model import Plan, PlanStep, StepKind
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.m4m.ports import XY, JointArray, M4MPorts, RetrievalAttempt
from m4m_core.planning.m4m.results import M4MResult, M4MStats, M4MTrace
from m4m_core.planning.push import PushCandidate
from m4m_core.planning.status import PlanningStatus
from m4m_core.scene.model import ObjectKind, Scene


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


class Run:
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
        """PlanRetrieval from the arm's current state, avoiding ``obstacle_ids``."""
        self.counts['retrieval_calls'] += 1
        with self.clock.stage('retrieval'):
            return self.ports.retrieval.plan_retrieval(
                self.scene, obstacle_ids, self.q, self.deadline, self.rng
            )

    def cbs(self, goal_region: GoalRegion) -> MapfResult:
        """CBS on the current scene toward ``goal_region``; the result is traced."""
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
        """The run's result: the committed pushes, then ``retrieval`` if given."""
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
        """A TIMEOUT result naming ``stage`` and the last failure."""
        detail = f'; last failure: {self.last_failure}' if self.last_failure else ''
        message = (
            f'time budget of {self.options.budget:g} s ran out in stage {stage} after '
            f'{len(self.steps)} committed push(es){detail}'
        )
        return self.result(PlanningStatus.TIMEOUT, message)


def retrieval_failure(run: Run, attempt: RetrievalAttempt, stage: str) -> M4MResult:
    """The result of a failed PlanRetrieval in ``stage`` (TIMEOUT if the deadline passed)."""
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


def mapf_failure(run: Run, mapf: MapfResult) -> M4MResult:
    """The result of a CBS call without a solution (TIMEOUT if the deadline ended it)."""
    if mapf.status is MapfStatus.TIMEOUT and run.deadline.expired:
        return run.timeout('CBS')
    which = f', object {mapf.failed_agent}' if mapf.failed_agent is not None else ''
    message = f'stage CBS{which}: {mapf.status.value}: {mapf.message}'
    return run.result(PlanningStatus.MAPF_FAILED, message)


def agent_path_xy(mapf: MapfResult, object_id: int) -> list[XY]:
    """The (x, y) positions of ``object_id`` along its MAPF path, metres."""
    path = mapf.path(object_id)
    return [(path.pose(t).position[0], path.pose(t).position[1]) for t in range(len(path.cells))]


def final_retrieval(run: Run, every_id: frozenset[int]) -> RetrievalAttempt | None:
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


def _reusable_simple_retrieval(run: Run) -> RetrievalAttempt | None:
    """π̂, if it is a retrieval among every object (`M4MOptions.reuse_simple_retrieval`)."""
    region = run.goal_region
    if not run.options.reuse_simple_retrieval or run.steps or region is None:
        return None
    clear = all(region.is_outside(o.id, o.pose) for o in run.scene.movables)
    return run.simple if clear else None


def moving_objects(run: Run, mapf: MapfResult) -> list[int]:
    """The objects to try pushing this iteration (`M4MOptions.object_order`)."""
    moved = list(mapf.moved_agents)
    if run.options.object_order == 'random' and moved:
        return [moved[int(run.rng.integers(len(moved)))]]
    return moved
