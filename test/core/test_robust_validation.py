"""Robust validation: a push or plan is accepted only if it holds in the perturbed worlds too.

A toy simulator per world reads, from a candidate's first trajectory point, the set of worlds
in which it violates a constraint (a bit mask), so each test states exactly what happens where.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial

import numpy as np
import pytest

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.planning.push import PushCandidate
from m4m_core.planning.push_validation import PushValidation
from m4m_core.planning.robustness import Robustness
from m4m_core.planning.simulator_pool import ProcessSimulatorPool
from m4m_core.sim.constraints import Violation, ViolationKind
from m4m_core.sim.report import PushOutcome, PushStatus, SimulationReport

OBJECT = 10
START = Pose((0.75, -0.5, 0.85))
WORLDS = 3


class WorldSimulator:
    """The simulator of one world: positions[0] of a trajectory = worlds it violates in."""

    def __init__(self, world: int, log: list[tuple[int, str]]) -> None:
        self.world = world
        self.log = log

    def _violated(self, trajectory: JointTrajectory) -> bool:
        mask = int(trajectory.points[0].positions[0])
        return bool(mask >> self.world & 1)

    def _violations(self, trajectory: JointTrajectory, step: int) -> tuple[Violation, ...]:
        if not self._violated(trajectory):
            return ()
        return (Violation(ViolationKind.IMMOVABLE_CONTACT, 7, 1.0, step, f'world {self.world}'),)

    def simulate_push(
        self,
        scene_poses: Mapping[int, Pose],
        arm_start: Sequence[float],
        trajectory: JointTrajectory,
        pushed_object_id: int,
    ) -> PushOutcome:
        self.log.append((self.world, 'push'))
        violations = self._violations(trajectory, 0)
        status = PushStatus.VIOLATION if violations else PushStatus.VALID
        return PushOutcome(status, violations, dict(scene_poses), 0.05, 3.0, 0.0)

    def run(self, steps: Sequence[PlanStep], *, stop_at_first: bool = False) -> SimulationReport:
        self.log.append((self.world, 'run'))
        violations = tuple(
            v for i, s in enumerate(steps) for v in self._violations(s.trajectory, i)
        )
        retrieving = steps[-1].kind is StepKind.RETRIEVE
        final = {OBJECT: Pose((0.8, -0.5, 0.85))}
        return SimulationReport(
            violations, final, retrieving, retrieving and not violations, 5.0, 0.0, 1200, False
        )

    def resumable_steps(self, steps: Sequence[PlanStep]) -> int:
        return 0


def trajectory(mask: int) -> JointTrajectory:
    return JointTrajectory.from_arrays([0.0, 1.0], [[float(mask)] + [0.0] * 6] * 2)


def candidate(mask: int, goal: tuple[float, float] = (0.7, -0.3)) -> PushCandidate:
    path = trajectory(mask)
    return PushCandidate(
        object_id=OBJECT,
        trajectory=path,
        waypoints=np.array([path.arm_positions(i) for i in range(2)]),
        approach_end=0,
        push_end=1,
        push_points=((0.0, 0.0, 0.8),),
        goal_xy=goal,
    )


def validation(
    log: list[tuple[int, str]],
    workers: int = 1,
    min_fraction: float = 1.0,
    selection: str = 'first',
    worlds: int = WORLDS,
) -> PushValidation:
    factories = [partial(WorldSimulator, k, log) for k in range(worlds + 1)]
    pool = ProcessSimulatorPool(factories[0], workers, factories[1:])
    poses = tuple({OBJECT: START} for _ in range(worlds))
    robustness = Robustness(poses, min_fraction) if worlds else None
    return PushValidation(pool, selection, robustness=robustness)  # type: ignore[arg-type]  # a parametrised str


def test_a_push_that_fails_in_a_perturbed_world_is_not_robust_and_the_next_is_tried() -> None:
    log: list[tuple[int, str]] = []
    # candidate 0 violates in world 2 only; candidate 1 holds everywhere.
    with validation(log) as pv:
        result = pv.validate([candidate(0b100), candidate(0)], (), {OBJECT: START}, Deadline(30))
    assert result.chosen == 1
    assert result.outcomes[0].status is PushStatus.NOT_ROBUST
    assert result.outcomes[0].violations[0].detail == 'world 2'
    assert result.outcomes[1].valid
    assert result.simulated == 8  # 2 nominal + 3 worlds each
    assert sorted(w for w, _ in log) == [0, 0, 1, 1, 2, 2, 3, 3]


def test_a_nominal_violation_is_not_simulated_in_the_worlds() -> None:
    log: list[tuple[int, str]] = []
    with validation(log) as pv:
        result = pv.validate([candidate(0b1), candidate(0)], (), {OBJECT: START}, Deadline(30))
    assert result.chosen == 1 and result.outcomes[0].status is PushStatus.VIOLATION
    assert log.count((0, 'push')) == 2 and len(log) == 5


def test_the_min_fraction_sets_how_many_worlds_must_hold() -> None:
    log: list[tuple[int, str]] = []
    with validation(log, min_fraction=0.6) as pv:  # 2 of 3 worlds
        held = pv.validate([candidate(0b100)], (), {OBJECT: START}, Deadline(30))
        failed = pv.validate([candidate(0b110)], (), {OBJECT: START}, Deadline(30))
    assert held.chosen == 0
    assert failed.chosen is None and failed.outcomes[0].status is PushStatus.NOT_ROBUST
    assert Robustness(({},) * 3, 0.6).required == 2
    assert Robustness(({},) * 3, 1.0).required == 3


@pytest.mark.parametrize('selection', ['first', 'closest'])
def test_one_and_two_workers_choose_the_same_robust_candidate(selection: str) -> None:
    batch = [candidate(0b1000, (0.7, -0.5)), candidate(0, (0.9, -0.9)), candidate(0, (0.7, -0.5))]
    chosen = []
    for workers in (1, 2):
        with validation([], workers=workers, selection=selection) as pv:
            result = pv.validate(batch, (), {OBJECT: START}, Deadline(60))
        chosen.append(result.chosen)
        assert result.outcomes[0].status is PushStatus.NOT_ROBUST
    # 'first': 1 is the first that holds; 'closest': 0 ends closest but fails in world 3.
    assert chosen == [1, 1] if selection == 'first' else chosen == [2, 2]


def test_a_final_plan_must_replay_in_every_world() -> None:
    push = PlanStep(StepKind.PUSH, trajectory(0), object_id=OBJECT)
    good = PlanStep(StepKind.RETRIEVE, trajectory(0), grasp_index=0)
    bad = PlanStep(StepKind.RETRIEVE, trajectory(0b10), grasp_index=0)
    log: list[tuple[int, str]] = []
    with validation(log) as pv:
        held = pv.simulate([push, good], Deadline(30))
        failed = pv.simulate([push, bad], Deadline(30))
    assert held is not None and held.ok
    assert failed is not None and not failed.ok
    assert failed.violations[0].detail == 'world 1'
    assert log.count((0, 'run')) == 2


def test_no_world_simulation_starts_that_would_end_after_the_deadline() -> None:
    with validation([]) as pv:
        # Nominal fits (1 s trajectory + 4 s settle at 0.25 s/s = 1.25 s, x1.3); 3 worlds do not.
        result = pv.validate([candidate(0)], (), {OBJECT: START}, Deadline(2.5))
    assert result.chosen is None and result.timed_out


def test_without_worlds_validation_is_the_nominal_one() -> None:
    log: list[tuple[int, str]] = []
    with validation(log, worlds=0) as pv:
        result = pv.validate([candidate(0b10)], (), {OBJECT: START}, Deadline(30))
    assert result.chosen == 0 and log == [(0, 'push')]


def test_a_bad_min_fraction_is_refused() -> None:
    with pytest.raises(ValueError, match=r'min_fraction must be in \(0, 1\]'):
        Robustness(({},), 0.0)
