"""SimulatePush over several candidates, in-process or on a pool of simulator processes.

Reference notes §2.5: a candidate push (approach, push, retreat, 2 s settle, every interaction
constraint checked) counts only if nothing is violated and the pushed object moved more than
1 cm. The reference simulated each candidate in isolation from the recorded object poses with the
arm teleported to its start. Here each candidate is simulated *after replaying the pushes
already committed*, from the scene's initial state, exactly as the finished plan will be
replayed (`m4m simulate`): in isolation the arm starts at its planned state, while in the replay
it carries the small tracking error of the previous trajectories, and pushes 3 cm above the floor
that were valid in isolation were seen to touch the shelf in the replay. The replay costs about
what the isolated simulation does: a simulator keeps a snapshot of the world after each
committed push (`m4m_core.sim.validator`) and resumes from it, so only the candidate is
stepped. (A pool worker that did not simulate the committed prefix itself replays it from the
start, with the same result.) The first push, with nothing committed, is the reference's check:
from the scene's poses with the arm at its planned start. Among the valid candidates one is
chosen:

- ``'first'``: the first valid candidate in candidate order (the paper: the first valid push is
  committed);
- ``'closest'``: the valid candidate that leaves the object's centre closest (in x, y) to the end
  of its MAPF path, ties broken by candidate order (the reference code).

The choice depends only on the candidates' order and the simulation results, never on which
simulation finishes first, so the outcome is the same for one worker or many. A pool worker
holds its own simulator (one PyBullet client per process), built once by a picklable factory.
"""

from __future__ import annotations

import concurrent.futures
import math
import multiprocessing
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.planning.push import PushCandidate
from m4m_core.sim.report import PushOutcome, SimulationReport

Selection = Literal['first', 'closest']


class PlanSimulator(Protocol):
    """Simulates pushes in isolation and plans from the initial state (`Validator`)."""

    def run(self, steps: Sequence[PlanStep], *, stop_at_first: bool = False) -> SimulationReport:
        """Execute the steps in order, each followed by the settle; report every violation."""
        ...

    def simulate_push(
        self,
        scene_poses: Mapping[int, Pose],
        arm_start: Sequence[float],
        trajectory: JointTrajectory,
        pushed_object_id: int,
    ) -> PushOutcome:
        """Simulate one push from the given object poses with the arm teleported to its start."""
        ...


class ResumingSimulator(PlanSimulator, Protocol):
    """A `PlanSimulator` that resumes runs from snapshots and tells how far (`Validator`)."""

    def resumable_steps(self, steps: Sequence[PlanStep]) -> int:
        """How many leading steps ``run(steps)`` would resume from a snapshot, not simulate."""
        ...


SimulatorFactory = Callable[[], ResumingSimulator]
"""A picklable callable building one simulator (e.g. ``functools.partial(Validator, scene)``)."""

MIN_DISPLACEMENT = 0.01
"""A push is valid only if the pushed object's centre moved more than this, metres (§2.5)."""

SETTLE_ALLOWANCE = 4.0
"""Simulated seconds allowed per trajectory beyond its duration (the 2 s settle, the grasp's
1 s opening and 1 s closing), for the wall-time estimate."""

INITIAL_SLOWNESS = 0.25
"""Wall seconds per simulated second assumed before any simulation was measured. PyBullet ran
the benchmark's scenes at 10-15x real time on an idle core here, 3-5x on a shared one."""


TIME_MARGIN = 1.3
"""A simulation starts only if its expected wall time times this factor fits in the time left:
the load of a shared machine changes, and a started simulation cannot be cut short."""


def allowed_simulated_time(steps: Sequence[PlanStep]) -> float:
    """Simulated seconds allowed for ``steps``: durations plus `SETTLE_ALLOWANCE` each."""
    return sum(s.trajectory.duration + SETTLE_ALLOWANCE for s in steps)


def push_outcome(
    report: SimulationReport, object_id: int, before: Pose, min_displacement: float
) -> PushOutcome:
    """The outcome of a push from the simulation of the committed prefix plus the push.

    The same judgement as `Validator.simulate_push` (`PushOutcome.judge`).
    """
    return PushOutcome.judge(report, object_id, before, min_displacement)


@dataclass(frozen=True, slots=True)
class ValidationResult:
    """Outcome of simulating a batch of candidate pushes.

    Attributes:
        chosen: index of the chosen candidate, or None if no valid one (or time ran out).
        outcomes: the simulation outcome per candidate index, for those whose result was used.
        simulated: number of simulations that ran to completion (speculative ones included).
        wall_time: wall-clock seconds spent, waiting for the pool included.
        timed_out: the deadline expired before a choice could be made.
    """

    chosen: int | None
    outcomes: Mapping[int, PushOutcome]
    simulated: int
    wall_time: float
    timed_out: bool = False

    @property
    def outcome(self) -> PushOutcome | None:
        """The chosen candidate's outcome."""
        return None if self.chosen is None else self.outcomes[self.chosen]

    def describe(self) -> str:
        """A one-line summary of why candidates were rejected."""
        if self.chosen is not None:
            return f'candidate {self.chosen} valid'
        reasons = []
        for index in sorted(self.outcomes):
            outcome = self.outcomes[index]
            kinds = sorted({v.kind.name.lower() for v in outcome.violations})
            reasons.append(
                f'{index}: {outcome.status.value}' + (f' ({", ".join(kinds)})' if kinds else '')
            )
        tail = '; time ran out' if self.timed_out else ''
        return (
            'no valid candidate: ' + '; '.join(reasons) if reasons else 'nothing simulated'
        ) + tail


def _distance_to_goal(candidate: PushCandidate, outcome: PushOutcome) -> float:
    pose = outcome.poses[candidate.object_id]
    return math.hypot(
        pose.position[0] - candidate.goal_xy[0], pose.position[1] - candidate.goal_xy[1]
    )


def choose(
    candidates: Sequence[PushCandidate], outcomes: Mapping[int, PushOutcome], selection: Selection
) -> int | None:
    """The chosen index among simulated candidates (see the module docstring), or None."""
    valid = [i for i in sorted(outcomes) if outcomes[i].valid]
    if not valid:
        return None
    if selection == 'first':
        return valid[0]
    return min(valid, key=lambda i: (_distance_to_goal(candidates[i], outcomes[i]), i))


class PushValidation:
    """Simulates candidate pushes, in-process (``workers=1``) or on a process pool.

    Args:
        factory: builds a simulator; called once in-process, or once per pool worker.
        workers: number of simulator processes (>= 1; 1 = no pool, simulate in this process).
        selection: ``'first'`` or ``'closest'`` (module docstring).
        min_displacement: least displacement of the pushed object of a valid push, metres.
    """

    def __init__(
        self,
        factory: SimulatorFactory,
        workers: int = 1,
        selection: Selection = 'first',
        min_displacement: float = MIN_DISPLACEMENT,
    ) -> None:
        if workers < 1:
            msg = f'workers must be >= 1, got {workers}'
            raise ValueError(msg)
        if selection not in ('first', 'closest'):
            msg = f"selection must be 'first' or 'closest', got {selection!r}"
            raise ValueError(msg)
        self.workers = workers
        self.selection: Selection = selection
        self.min_displacement = min_displacement
        self._factory = factory
        self._local: ResumingSimulator | None = None
        self._slowness = INITIAL_SLOWNESS
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None

    def close(self) -> None:
        """Stop the pool: pending simulations are cancelled, running ones finish unwaited."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
        self._local = None

    def __enter__(self) -> PushValidation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def simulate(self, steps: Sequence[PlanStep], deadline: Deadline) -> SimulationReport | None:
        """Simulate a whole plan (e.g. the final one) in this process.

        Returns None, without simulating, if the simulation is not expected to finish before
        the deadline with `TIME_MARGIN` to spare (see `expected_wall_time`).
        """
        if self._local is None:
            self._local = self._factory()
        resumed = self._local.resumable_steps(steps)
        if self.expected_wall_time(steps[resumed:]) * TIME_MARGIN > deadline.remaining:
            return None
        report = self._local.run(steps)
        self._learn(report.simulated_time - report.resumed_time, report.wall_time)
        return report

    def expected_wall_time(self, steps: Sequence[PlanStep]) -> float:
        """Wall time a simulation of ``steps`` is expected to take, seconds.

        Simulated time (trajectory durations plus `SETTLE_ALLOWANCE` per step) times the
        largest wall-time-per-simulated-second seen so far (initially `INITIAL_SLOWNESS`).
        Steps a simulator resumes from a snapshot cost nothing: leave them out.
        """
        return allowed_simulated_time(steps) * self._slowness

    def _expected(self, simulator: ResumingSimulator, task: _Task) -> float:
        """Expected wall time of a task on ``simulator``: the steps it cannot resume."""
        steps = task.steps
        return self.expected_wall_time(steps[simulator.resumable_steps(steps) :])

    def _learn(self, stepped_time: float, wall_time: float) -> None:
        """Update the slowness from a simulation that stepped ``stepped_time`` s (not resumed)."""
        if stepped_time > 1.0:
            self._slowness = max(self._slowness, wall_time / stepped_time)

    def validate(
        self,
        candidates: Sequence[PushCandidate],
        committed: Sequence[PlanStep],
        poses: Mapping[int, Pose],
        deadline: Deadline,
    ) -> ValidationResult:
        """Simulate each candidate after the committed pushes, and choose one.

        Args:
            candidates: the pushes, in the order that decides ties.
            committed: the pushes already in the plan, replayed first.
            poses: every non-shelf object's pose after the committed pushes (the displacement
                of the pushed object is measured from here).
            deadline: no new simulation starts after it expires.
        """
        started = time.perf_counter()
        plain_poses = dict(poses)
        tasks = [
            _Task(tuple(committed), c.trajectory, c.object_id, plain_poses, self.min_displacement)
            for c in candidates
        ]
        if self.workers == 1 or len(candidates) <= 1:
            outcomes, simulated, timed_out = self._serial(tasks, deadline)
        else:
            outcomes, simulated, timed_out = self._parallel(tasks, deadline)
        # A 'closest' choice needs every result: a partial set would make it timing-dependent.
        complete = not (timed_out and self.selection == 'closest')
        chosen = choose(candidates, outcomes, self.selection) if complete else None
        elapsed = time.perf_counter() - started
        return ValidationResult(chosen, outcomes, simulated, elapsed, timed_out and chosen is None)

    def _serial(
        self, tasks: Sequence[_Task], deadline: Deadline
    ) -> tuple[dict[int, PushOutcome], int, bool]:
        if self._local is None:
            self._local = self._factory()
        outcomes: dict[int, PushOutcome] = {}
        for index, task in enumerate(tasks):
            expected = self._expected(self._local, task)
            if deadline.expired or expected * TIME_MARGIN > deadline.remaining:
                return outcomes, len(outcomes), True
            outcome = _evaluate(self._local, task)
            self._learn(outcome.simulated_time - outcome.resumed_time, outcome.wall_time)
            outcomes[index] = outcome
            if outcome.valid and self.selection == 'first':
                break
        return outcomes, len(outcomes), False

    def _parallel(
        self, tasks: Sequence[_Task], deadline: Deadline
    ) -> tuple[dict[int, PushOutcome], int, bool]:
        if self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context('spawn'),
                initializer=_init_worker,
                initargs=(self._factory,),
            )
        futures = [self._pool.submit(_simulate, task) for task in tasks]
        outcomes: dict[int, PushOutcome] = {}
        timed_out = False
        try:
            for index, future in enumerate(futures):
                try:
                    outcomes[index] = future.result(timeout=deadline.remaining)
                except concurrent.futures.TimeoutError:
                    timed_out = True
                    break
                if outcomes[index].valid and self.selection == 'first':
                    break
        finally:
            for future in futures:
                future.cancel()
        simulated = sum(1 for f in futures if f.done() and not f.cancelled())
        return outcomes, simulated, timed_out


@dataclass(frozen=True, slots=True)
class _Task:
    """One candidate to simulate (picklable, for the pool)."""

    committed: tuple[PlanStep, ...]
    trajectory: JointTrajectory
    object_id: int
    poses: dict[int, Pose]
    min_displacement: float

    @property
    def steps(self) -> tuple[PlanStep, ...]:
        """The committed pushes, then this candidate."""
        push = PlanStep(StepKind.PUSH, self.trajectory, object_id=self.object_id)
        return (*self.committed, push)


def _evaluate(simulator: PlanSimulator, task: _Task) -> PushOutcome:
    """The first push in isolation; a later one by replaying the committed prefix before it."""
    if not task.committed:  # the push alone, from the scene's poses: the plan's own first push
        arm_start = task.trajectory.arm_positions(0)
        return simulator.simulate_push(task.poses, arm_start, task.trajectory, task.object_id)
    report = simulator.run(task.steps, stop_at_first=True)
    return push_outcome(report, task.object_id, task.poses[task.object_id], task.min_displacement)


_worker_simulator: ResumingSimulator | None = None
"""The simulator of this pool worker process (built by `_init_worker`)."""


def _init_worker(factory: SimulatorFactory) -> None:
    global _worker_simulator  # one simulator per worker process, by design
    _worker_simulator = factory()


def _simulate(task: _Task) -> PushOutcome:
    if _worker_simulator is None:
        msg = 'pool worker used before its initializer ran'
        raise RuntimeError(msg)
    return _evaluate(_worker_simulator, task)
