"""SimulatePush over several candidates: what is simulated, in what order, and which is chosen.

Paper §IV-C and docs/reference.md §2.5: a candidate push (approach, push, retreat, 2 s settle,
every interaction constraint checked) counts only if nothing is violated and the pushed object
moved more than 1 cm. A first push is simulated alone from the scene's poses; a later one after
replaying the pushes already committed (`m4m_core.planning.simulator_pool.evaluate`). Among the
valid candidates one is chosen:

- ``'first'``: the first valid candidate in candidate order (the paper: the first valid push is
  committed);
- ``'closest'``: the valid candidate that leaves the object's centre closest (in x, y) to the end
  of its MAPF path, ties broken by candidate order (the reference code).

The choice depends only on the candidates' order and the simulation results, never on which
simulation finishes first, so the outcome is the same for one simulator or many. A simulation
started one at a time starts only if its expected wall time, with `TIME_MARGIN` to spare, fits
in the time left.

Where the simulations run is the `SimulatorPool` port (`m4m_core.planning.simulator_pool`): a
process pool in-process, the ``sim_validator`` nodes over ROS. This module holds the one
implementation of the decisions above for both.
"""

from __future__ import annotations

import concurrent.futures
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import PlanStep
from m4m_core.planning.push import PushCandidate
from m4m_core.planning.robustness import Estimate, Learn, Robustness
from m4m_core.planning.simulator_pool import PushTask, SimulatorPool
from m4m_core.sim.report import PushOutcome, SimulationReport

Selection = Literal['first', 'closest']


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
    """`PushValidationPort`: candidate pushes simulated on a `SimulatorPool`, and one chosen.

    Args:
        pool: where the simulations run (closed with this object).
        selection: ``'first'`` or ``'closest'`` (module docstring).
        min_displacement: least displacement of the pushed object of a valid push, metres.
        robustness: the perturbed worlds a push or plan must also hold in (robust validation,
            `m4m_core.planning.robustness`); None: the nominal world alone (the paper).
    """

    def __init__(
        self,
        pool: SimulatorPool,
        selection: Selection = 'first',
        min_displacement: float = MIN_DISPLACEMENT,
        robustness: Robustness | None = None,
    ) -> None:
        if selection not in ('first', 'closest'):
            msg = f"selection must be 'first' or 'closest', got {selection!r}"
            raise ValueError(msg)
        self.pool = pool
        self.selection: Selection = selection
        self.min_displacement = min_displacement
        self.robustness = robustness if robustness is not None and robustness.worlds else None
        self._slowness = INITIAL_SLOWNESS

    def close(self) -> None:
        """Close the pool: pending simulations are dropped."""
        self.pool.close()

    def __enter__(self) -> PushValidation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def simulate(self, steps: Sequence[PlanStep], deadline: Deadline) -> SimulationReport | None:
        """Simulate a whole plan (e.g. the final one).

        Returns None, without simulating, if the simulation is not expected to finish before
        the deadline with `TIME_MARGIN` to spare (see `expected_wall_time`).
        """
        resumed = self.pool.resumable_steps(steps)
        if self.expected_wall_time(steps[resumed:]) * TIME_MARGIN > deadline.remaining:
            return None
        report = self.pool.run(steps)
        self._learn(report.simulated_time - report.resumed_time, report.wall_time)
        if self.robustness is None or not report.ok:
            return report
        return self.robustness.check_plan(self.pool, steps, report, deadline, self._cost)

    @property
    def _cost(self) -> tuple[Estimate, Learn, float]:
        """What the robustness checks need to respect the deadline and learn the slowness."""
        return self.expected_wall_time, self._learn, TIME_MARGIN

    def expected_wall_time(self, steps: Sequence[PlanStep]) -> float:
        """Wall time a simulation of ``steps`` is expected to take, seconds.

        Simulated time (trajectory durations plus `SETTLE_ALLOWANCE` per step) times the
        largest wall-time-per-simulated-second seen so far (initially `INITIAL_SLOWNESS`).
        Steps a simulator resumes from a snapshot cost nothing: leave them out.
        """
        return allowed_simulated_time(steps) * self._slowness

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
            PushTask(
                tuple(committed), c.trajectory, c.object_id, plain_poses, self.min_displacement
            )
            for c in candidates
        ]
        checked: set[int] = set()
        if self.pool.parallel == 1 or len(candidates) <= 1:
            outcomes, simulated, timed_out = self._serial(tasks, deadline, checked)
        else:
            outcomes, simulated, timed_out = self._parallel(tasks, deadline)
        # A 'closest' choice needs every result: a partial set would make it timing-dependent.
        complete = not (timed_out and self.selection == 'closest')
        chosen = None
        if complete:
            chosen, extra, late = self._robust_choice(
                candidates, tasks, outcomes, checked, deadline
            )
            simulated, timed_out = simulated + extra, timed_out or late
        elapsed = time.perf_counter() - started
        return ValidationResult(chosen, outcomes, simulated, elapsed, timed_out and chosen is None)

    def _serial(
        self, tasks: Sequence[PushTask], deadline: Deadline, checked: set[int]
    ) -> tuple[dict[int, PushOutcome], int, bool]:
        """One candidate at a time, each only if its expected time fits (`TIME_MARGIN`).

        With ``'first'`` and robust validation, a nominally valid candidate is judged in the
        perturbed worlds at once (its index joins ``checked``), and the next one is tried if
        it does not hold there.
        """
        outcomes: dict[int, PushOutcome] = {}
        simulated = 0
        for index, task in enumerate(tasks):
            steps = task.steps
            expected = self.expected_wall_time(steps[self.pool.resumable_steps(steps) :])
            if deadline.expired or expected * TIME_MARGIN > deadline.remaining:
                return outcomes, simulated, True
            outcome = self.pool.simulate(task)
            simulated += 1
            self._learn(outcome.simulated_time - outcome.resumed_time, outcome.wall_time)
            if outcome.valid and self.selection == 'first' and self.robustness is not None:
                judged, count = self.robustness.check_push(
                    self.pool, task, outcome, deadline, self._cost
                )
                simulated += count
                if judged is None:
                    return outcomes, simulated, True
                outcome = judged
                checked.add(index)
            outcomes[index] = outcome
            if outcome.valid and self.selection == 'first':
                break
        return outcomes, simulated, False

    def _robust_choice(
        self,
        candidates: Sequence[PushCandidate],
        tasks: Sequence[PushTask],
        outcomes: dict[int, PushOutcome],
        checked: set[int],
        deadline: Deadline,
    ) -> tuple[int | None, int, bool]:
        """The choice among the outcomes, each chosen one judged in the perturbed worlds.

        Returns:
            The chosen index (None: none holds), the simulations run, and whether one would
            not have fitted in the time left.
        """
        simulated = 0
        while True:
            index = choose(candidates, outcomes, self.selection)
            if index is None or self.robustness is None or index in checked:
                return index, simulated, False
            judged, count = self.robustness.check_push(
                self.pool, tasks[index], outcomes[index], deadline, self._cost
            )
            simulated += count
            if judged is None:
                return None, simulated, True
            outcomes[index] = judged
            checked.add(index)

    def _parallel(
        self, tasks: Sequence[PushTask], deadline: Deadline
    ) -> tuple[dict[int, PushOutcome], int, bool]:
        """Every candidate at once; the results are taken in candidate order."""
        futures = [self.pool.submit(task) for task in tasks]
        outcomes: dict[int, PushOutcome] = {}
        timed_out = False
        try:
            for index, future in enumerate(futures):
                try:
                    outcomes[index] = future.result(timeout=deadline.remaining)
                except concurrent.futures.TimeoutError:
                    timed_out = True
                    break
                if outcomes[index].valid and self.selection == 'first' and not self.robustness:
                    break
        finally:
            for future in futures:
                future.cancel()
        simulated = sum(1 for f in futures if f.done() and not f.cancelled())
        return outcomes, simulated, timed_out
