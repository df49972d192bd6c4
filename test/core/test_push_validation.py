"""Push validation: the first push in isolation, later ones by replaying the committed pushes,
time estimates that leave out what a simulator resumes, and a choice among the candidates that
depends only on their order (the same for one worker or several)."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

import numpy as np
import pytest

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.planning.push import PushCandidate
from m4m_core.planning.push_validation import PushValidation, choose
from m4m_core.planning.simulator_pool import ProcessSimulatorPool
from m4m_core.sim.constraints import Violation, ViolationKind
from m4m_core.sim.report import PushOutcome, PushStatus, SimulationReport

OBJECT = 10
START = Pose((0.75, -0.5, 0.85))


class ScriptedSimulator:
    """Reads the outcome from the trajectory's first point.

    positions[:5] = (valid alone, valid in the replay, delay s, final x, final y). It claims
    snapshots of the first ``resumable`` steps of any run.
    """

    def __init__(self, resumable: int = 0) -> None:
        self.isolated = 0
        self.replays = 0
        self.resumable = resumable

    def _result(self, trajectory: JointTrajectory) -> tuple[bool, bool, Pose]:
        alone, replayed, delay, x, y = trajectory.points[0].positions[:5]
        time.sleep(delay)
        return alone > 0, replayed > 0, Pose((x, y, 0.85))

    def simulate_push(
        self,
        scene_poses: Mapping[int, Pose],
        arm_start: Sequence[float],
        trajectory: JointTrajectory,
        pushed_object_id: int,
    ) -> PushOutcome:
        self.isolated += 1
        alone, _, final = self._result(trajectory)
        assert list(arm_start) == list(trajectory.arm_positions(0))
        status = PushStatus.VALID if alone else PushStatus.NOT_MOVED
        poses = {**scene_poses, pushed_object_id: final}
        return PushOutcome(status, (), poses, 0.1, 3.0, 0.0)

    def run(self, steps: Sequence[PlanStep], *, stop_at_first: bool = False) -> SimulationReport:
        self.replays += 1
        *prefix, last = steps
        assert all(s.kind is StepKind.PUSH for s in steps)
        _, replayed, final = self._result(last.trajectory)
        violations: tuple[Violation, ...] = ()
        if not replayed:
            violation = Violation(ViolationKind.SHELF_CONTACT, 1, 2.0, len(prefix), 'toy')
            violations = (violation,)
        poses = {OBJECT: final}
        return SimulationReport(violations, poses, False, False, 5.0, 0.0, 1200, False)

    def resumable_steps(self, steps: Sequence[PlanStep]) -> int:
        return min(self.resumable, len(steps))


def candidate(
    alone: bool, replayed: bool, delay: float, final_xy: tuple[float, float]
) -> PushCandidate:
    row = [float(alone), float(replayed), delay, *final_xy, 0.0, 0.0]
    trajectory = JointTrajectory.from_arrays([0.0], [row])
    return PushCandidate(
        object_id=OBJECT,
        trajectory=trajectory,
        waypoints=np.array([row]),
        approach_end=0,
        push_end=0,
        push_points=((0.0, 0.0, 0.8),),
        goal_xy=(0.7, -0.3),
    )


POSES = {OBJECT: START}
COMMITTED = (PlanStep(StepKind.PUSH, JointTrajectory.from_arrays([0.0], [[0.0] * 7]), 11),)


def batch() -> list[PushCandidate]:
    # 1 and 3 are valid (3 ends closest to the goal); 4 is valid alone but not in the replay
    # and would be closest of all. The earliest are the slowest, so in a pool later ones
    # finish first.
    return [
        candidate(False, False, 0.3, (0.75, -0.45)),
        candidate(True, True, 0.2, (0.70, -0.40)),
        candidate(False, True, 0.05, (0.75, -0.45)),
        candidate(True, True, 0.0, (0.70, -0.31)),
        candidate(True, False, 0.0, (0.70, -0.30)),
    ]


@pytest.mark.parametrize('selection', ['first', 'closest'])
def test_one_and_two_workers_choose_the_same_candidate(selection: str) -> None:
    results = []
    for workers in (1, 2):
        pool = ProcessSimulatorPool(ScriptedSimulator, workers)
        with PushValidation(pool, selection) as pv:  # type: ignore[arg-type]  # a parametrised str
            results.append(pv.validate(batch(), COMMITTED, POSES, Deadline(30)))
    serial, parallel = results
    expected = 1 if selection == 'first' else 3
    assert serial.chosen == parallel.chosen == expected
    assert serial.outcome is not None and parallel.outcome is not None
    assert serial.outcome.poses[OBJECT] == parallel.outcome.poses[OBJECT]


def test_after_committed_pushes_every_candidate_is_judged_by_its_replay_alone() -> None:
    sim = ScriptedSimulator()
    with PushValidation(ProcessSimulatorPool(lambda: sim), selection='closest') as pv:
        result = pv.validate(batch(), COMMITTED, POSES, Deadline(30))
    assert sim.isolated == 0 and sim.replays == 5
    assert result.outcomes[4].status is PushStatus.VIOLATION  # valid alone, not in the replay
    assert result.outcomes[2].valid  # invalid alone, valid in the replay
    assert result.chosen == 3


def test_without_committed_pushes_the_isolated_simulation_is_the_replay() -> None:
    sim = ScriptedSimulator()
    with PushValidation(ProcessSimulatorPool(lambda: sim)) as pv:
        result = pv.validate(batch()[4:], (), POSES, Deadline(30))
    assert sim.replays == 0 and sim.isolated == 1 and result.chosen == 0


def test_serial_first_valid_stops_simulating_after_the_choice() -> None:
    sim = ScriptedSimulator()
    with PushValidation(ProcessSimulatorPool(lambda: sim)) as pv:
        result = pv.validate(batch(), COMMITTED, POSES, Deadline(30))
    assert result.chosen == 1
    assert sim.replays == 2 and result.simulated == 2
    assert sorted(result.outcomes) == [0, 1]


def test_no_valid_candidate_is_reported_with_reasons() -> None:
    invalid = [candidate(False, False, 0.0, (0.75, -0.45)) for _ in range(3)]
    with PushValidation(ProcessSimulatorPool(ScriptedSimulator, 1)) as pv:
        result = pv.validate(invalid, COMMITTED, POSES, Deadline(30))
    assert result.chosen is None and result.outcome is None
    assert result.describe().count('violation (shelf_contact)') == 3
    with PushValidation(ProcessSimulatorPool(ScriptedSimulator, 1)) as pv:
        result = pv.validate(invalid, (), POSES, Deadline(30))
    assert result.describe().count('not_moved') == 3


def test_an_expired_deadline_simulates_nothing() -> None:
    with PushValidation(ProcessSimulatorPool(ScriptedSimulator, 1)) as pv:
        result = pv.validate(batch(), COMMITTED, POSES, Deadline(0.0))
    assert result.chosen is None and result.timed_out and result.simulated == 0


def test_the_pool_returns_by_the_deadline() -> None:
    slow = [candidate(True, True, 1.5, (0.7, -0.3)) for _ in range(2)]
    quick = [candidate(False, False, 0.0, (0.0, 0.0))] * 2
    with PushValidation(ProcessSimulatorPool(ScriptedSimulator, 2)) as pv:
        pv.validate(quick, COMMITTED, POSES, Deadline(30))  # start the workers
        started = time.monotonic()
        result = pv.validate(slow, COMMITTED, POSES, Deadline(0.5))
        waited = time.monotonic() - started
    assert result.timed_out and result.chosen is None
    assert waited < 1.0


def test_closest_breaks_ties_by_candidate_order() -> None:
    same = [candidate(True, True, 0.0, (0.7, -0.35)) for _ in range(3)]
    sim = ScriptedSimulator()
    outcomes = {
        i: sim.simulate_push(POSES, c.trajectory.arm_positions(0), c.trajectory, OBJECT)
        for i, c in enumerate(same)
    }
    assert choose(same, outcomes, 'closest') == 0
    assert choose(same, {2: outcomes[2], 1: outcomes[1]}, 'closest') == 1


def test_bad_arguments_are_rejected() -> None:
    with pytest.raises(ValueError, match='workers'):
        PushValidation(ProcessSimulatorPool(ScriptedSimulator, 0))
    with pytest.raises(ValueError, match='selection'):
        PushValidation(ProcessSimulatorPool(ScriptedSimulator), selection='best')  # type: ignore[arg-type]  # deliberately unknown


def test_nothing_is_simulated_that_would_end_after_the_deadline() -> None:
    sim = ScriptedSimulator()
    long_push = candidate(True, True, 0.0, (0.7, -0.3))
    ten_seconds = JointTrajectory.from_arrays([0.0, 10.0], [[1.0, 1.0, 0.0, 0.7, -0.3, 0, 0]] * 2)
    long_push = PushCandidate(
        OBJECT, ten_seconds, long_push.waypoints, 0, 0, ((0, 0, 0.8),), (0.7, -0.3)
    )
    with PushValidation(ProcessSimulatorPool(lambda: sim)) as pv:
        # (10 s + 4 s allowance) x 0.25 wall s per simulated s = 3.5 s > 1 s left.
        assert pv.expected_wall_time([COMMITTED[0]]) == pytest.approx(1.0)
        result = pv.validate([long_push], (), POSES, Deadline(1.0))
        assert result.timed_out and sim.isolated == 0
        step = PlanStep(StepKind.PUSH, ten_seconds, OBJECT)
        assert pv.simulate([step], Deadline(1.0)) is None and sim.replays == 0
        assert pv.simulate([step], Deadline(30.0)) is not None and sim.replays == 1


def test_steps_a_simulator_resumes_are_not_counted_against_the_deadline() -> None:
    ten_seconds = JointTrajectory.from_arrays([0.0, 10.0], [[1.0, 1.0, 0.0, 0.7, -0.3, 0, 0]] * 2)
    committed = tuple(PlanStep(StepKind.PUSH, ten_seconds, 11) for _ in range(3))
    push = candidate(True, True, 0.0, (0.7, -0.3))  # 0 s + 4 s allowance: 1 s expected
    retrieval = PlanStep(StepKind.PUSH, push.trajectory, OBJECT)
    for resumable, simulated in ((0, False), (3, True)):
        # The whole replay: 3 x 3.5 s + 1 s expected; without the 3 resumed pushes 1 s.
        sim = ScriptedSimulator(resumable)
        with PushValidation(ProcessSimulatorPool(lambda: sim)) as pv:  # noqa: B023 (used in the loop)
            result = pv.validate([push], committed, POSES, Deadline(5.0))
            assert (result.chosen == 0) is simulated and result.timed_out is not simulated
            final = pv.simulate([*committed, retrieval], Deadline(5.0))
            assert (final is not None) is simulated
            assert sim.replays == 2 * simulated
