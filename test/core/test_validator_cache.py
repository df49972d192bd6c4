"""Validator snapshots: a run that begins with pushes an earlier run simulated resumes after them.

The results must be bit-for-bit those of a run from scratch in a fresh validator (as in another
process), whatever ran before. The plan checked is a real one: three pushes on reference scene
100000, each planned by the project's push planner and committed by push validation after the
pushes before it (the M4M commit step), then a step that starts off the arm's state (a
violation at the end of the run).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np
import pytest
from sim_scenes import LANE_Y, box, cylinder, lane_push, lane_scene, still

from m4m_core.deadline import Deadline
from m4m_core.plan.model import PlanStep, StepKind
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.push_validation import PushValidation
from m4m_core.planning.simulator_pool import ProcessSimulatorPool
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.constraints import ViolationKind
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.report import SimulationReport
from m4m_core.sim.validator import Validator
from m4m_core.wiring import default_ports

PUSHES = 3
"""Pushes committed on scene 100000 (at least 2 must be), each of the next movable (round robin
by id, two rounds) that can be pushed 7 cm deeper into the shelf (+x) from where the arm is."""


@dataclass
class CommittedPlan:
    """Pushes committed by push validation, the validator that validated them, references.

    Attributes:
        scene: reference scene 100000.
        pushes: the number of pushes.
        steps: the pushes, then a 0.5 s hold of the last push's final configuration with the
            first joint turned 0.3 rad (a discontinuous trajectory).
        validation: the push validation that committed the pushes.
        validator: its simulator.
        reference: the steps simulated in a fresh validator keeping no snapshots.
        stopped: the same, stopping at the first violation.
    """

    scene: Scene
    pushes: int
    steps: list[PlanStep]
    validation: PushValidation
    validator: Validator
    reference: SimulationReport
    stopped: SimulationReport


def _from_scratch(scene: Scene, steps: list[PlanStep], *, stop_at_first: bool) -> SimulationReport:
    with Validator(scene, max_snapshots=0) as validator:
        return validator.run(steps, stop_at_first=stop_at_first)


@pytest.fixture(scope='module')
def plan() -> Iterator[CommittedPlan]:
    scene = load_reference_scene('100000')
    ports, _ = default_ports(scene, M4MOptions())
    made: list[Validator] = []

    def factory() -> Validator:
        made.append(Validator(scene))
        return made[-1]

    validation = PushValidation(ProcessSimulatorPool(factory))
    rng = np.random.default_rng(0)
    q = np.asarray(HOME_ARM_POSITIONS)
    current, pushes = scene, list[PlanStep]()
    tries = [o.id for o in scene.movables] * 4
    while tries and len(pushes) < PUSHES:
        object_id = tries.pop(0)
        x, y, _ = current[object_id].pose.position
        path = [(x + 0.01 * k, y) for k in range(8)]
        planned = ports.push_planner.plan_push(current, object_id, path, q, rng, Deadline(30))
        if planned.candidate is None:
            continue
        poses = {o.id: o.pose for o in current.objects if o.kind is not ObjectKind.SHELF}
        result = validation.validate([planned.candidate], pushes, poses, Deadline(120))
        if result.outcome is None:
            continue
        pushes.append(PlanStep(StepKind.PUSH, planned.candidate.trajectory, object_id=object_id))
        current = current.with_poses(dict(result.outcome.poses))
        q = planned.candidate.final_configuration
    assert len(pushes) >= 2
    turned = (float(q[0]) + 0.3, *(float(v) for v in q[1:]))
    jump = PlanStep(StepKind.PUSH, still(turned, 0.5), object_id=pushes[0].object_id)
    steps = [*pushes, jump]
    (validator,) = made
    yield CommittedPlan(
        scene,
        len(pushes),
        steps,
        validation,
        validator,
        _from_scratch(scene, steps, stop_at_first=False),
        _from_scratch(scene, steps, stop_at_first=True),
    )
    validation.close()
    validator.close()


def _stepped(report: SimulationReport) -> int:
    """Physics steps a report's run stepped through (its fast-forwarded steps not counted)."""
    return report.steps_executed - report.fast_forwarded_steps


def _assert_identical(report: SimulationReport, reference: SimulationReport) -> None:
    """Exact equality of everything but the wall time."""
    assert report.final_poses == reference.final_poses
    assert report.violations == reference.violations
    assert report.simulated_time == reference.simulated_time
    assert report.steps_executed == reference.steps_executed
    assert report.retrieved == reference.retrieved
    assert report.stopped_early == reference.stopped_early
    assert report.fast_forwarded_steps == reference.fast_forwarded_steps


def test_the_references_are_a_plan_of_valid_pushes_then_a_discontinuity(
    plan: CommittedPlan,
) -> None:
    for report in (plan.reference, plan.stopped):
        kinds = [(v.kind, v.step_index) for v in report.violations]
        assert kinds == [(ViolationKind.DISCONTINUOUS_TRAJECTORY, plan.pushes)]
    assert plan.stopped.stopped_early
    # Stopped before the last step: the pushes only, each with its 2 s settle.
    assert plan.stopped.steps_executed > plan.pushes * 480
    assert plan.reference.steps_executed == plan.stopped.steps_executed + 0.5 * 240 + 480


def test_the_final_simulation_resumes_after_the_committed_pushes(plan: CommittedPlan) -> None:
    validator = plan.validator
    # Every replay after the first push resumed after the pushes before it (the first push,
    # screened from the scene's own poses, kept a snapshot too).
    assert validator.resumed_runs >= plan.pushes - 1
    resumed, stepped = validator.resumed_runs, validator.physics_steps
    report = plan.validation.simulate(plan.steps, Deadline(120))
    assert report is not None
    assert validator.resumed_runs == resumed + 1
    # Only the last step was simulated: the last replay had ended with the last push.
    simulated = validator.physics_steps - stepped
    assert simulated == _stepped(plan.reference) - _stepped(plan.stopped)
    _assert_identical(report, plan.reference)


def test_replays_with_the_reference_multibodies_are_bit_identical(plan: CommittedPlan) -> None:
    # PyBullet restores that world's saved state (`SimWorld.restore_state`); an unrelated run
    # (the pushes from other poses) in between must not matter either.
    execution = ExecutionOptions(maximal_coordinates=False)
    with Validator(plan.scene, max_snapshots=0, execution=execution) as fresh:
        reference = fresh.run(plan.steps)
    assert reference.final_poses != plan.reference.final_poses  # other physics
    pushed = plan.steps[0].object_id
    assert pushed is not None
    x, y, z = plan.scene[pushed].pose.position
    other = {pushed: plan.scene[pushed].pose.with_position(x + 0.02, y, z)}
    first = plan.steps[0].trajectory
    with Validator(plan.scene, execution=execution) as validator:
        for _ in range(3):
            _assert_identical(validator.run(plan.steps), reference)
            validator.simulate_push(other, first.arm_positions(0), first, pushed)


def test_replays_of_one_plan_in_one_world_are_bit_identical(plan: CommittedPlan) -> None:
    # Without snapshots every replay restores the built world: whatever the runs before left
    # behind must not matter (a rigid left arm with collision shapes once made it matter).
    with Validator(plan.scene, max_snapshots=0) as validator:
        for _ in range(3):
            _assert_identical(validator.run(plan.steps), plan.reference)


def test_a_run_resumed_after_unrelated_runs_is_bit_identical_to_one_from_scratch(
    plan: CommittedPlan,
) -> None:
    steps, pushed = plan.steps, plan.steps[0].object_id
    assert pushed is not None
    with Validator(plan.scene) as validator:
        prefix = validator.run(steps[:2])
        # Unrelated runs: other start poses, another first step, the jump after one push.
        x, y, z = plan.scene[pushed].pose.position
        poses = {pushed: plan.scene[pushed].pose.with_position(x + 0.02, y, z)}
        first = steps[0].trajectory
        validator.simulate_push(poses, first.arm_positions(0), first, pushed)
        validator.run(steps[1:2])
        validator.run([steps[0], steps[-1]])
        resumed, stepped = validator.resumed_runs, validator.physics_steps
        report = validator.run(steps)
        assert validator.resumed_runs == resumed + 1
        assert validator.physics_steps - stepped == _stepped(report) - _stepped(prefix)
        _assert_identical(report, plan.reference)
        # Resumes after the last push (kept by the run just before).
        _assert_identical(validator.run(steps, stop_at_first=True), plan.stopped)
        assert validator.resumed_runs == resumed + 2


def _lane() -> tuple[Scene, list[PlanStep]]:
    """A push of a cylinder along the lane, then two holds where it ended."""
    pushed = replace(cylinder(7, ObjectKind.MOVABLE, 0.55, LANE_Y, 0.05, 0.15), friction=0.4)
    scene = lane_scene(pushed, box(8, ObjectKind.MOVABLE, 0.9, -0.2, (0.03, 0.03, 0.09)))
    first = lane_push(0.53, speed=0.1)
    end = first.arm_positions(len(first.points) - 1)
    pushes = [first, still(end, 0.2), still(end, 0.3)]
    return scene, [PlanStep(StepKind.PUSH, t, object_id=7) for t in pushes]


@pytest.mark.parametrize('kept', [1, 2])
def test_a_run_resumed_after_a_push_from_other_poses_is_bit_identical(kept: int) -> None:
    # Restoring a PyBullet state saved with the arm against the cylinder after this history
    # would not give the same contacts (`SimWorld.save_state`).
    scene, steps = _lane()
    reference = _from_scratch(scene, steps, stop_at_first=False)
    x, y, z = scene[7].pose.position
    poses = {7: scene[7].pose.with_position(x - 0.01, y + 0.01, z)}
    first = steps[0].trajectory
    with Validator(scene) as validator:
        validator.run(steps[:kept])
        validator.simulate_push(poses, first.arm_positions(0), first, 7)
        _assert_identical(validator.run(steps), reference)
        assert validator.resumed_runs == 1


def test_a_first_push_screened_from_the_scene_poses_is_resumed_by_the_plan() -> None:
    scene, steps = _lane()
    reference = _from_scratch(scene, steps, stop_at_first=False)
    first = steps[0].trajectory
    poses = {o.id: o.pose for o in scene.objects if o.kind is not ObjectKind.SHELF}
    with Validator(scene) as validator:
        screened = validator.simulate_push(poses, first.arm_positions(0), first, 7)
        assert screened.valid and validator.snapshot_count == 1
        _assert_identical(validator.run(steps), reference)
        assert validator.resumed_runs == 1
        # The screening and the resumed run together stepped what one run does: the push was
        # not simulated twice.
        assert validator.physics_steps == _stepped(reference)


def test_snapshots_are_bounded_and_kept_only_after_violation_free_pushes() -> None:
    scene, steps = _lane()
    with Validator(scene, max_snapshots=2) as validator:
        full = validator.run(steps)
        assert full.violations == ()
        assert validator.snapshot_count == 2  # after steps 1 and 2; the one after 0 dropped
        stepped = validator.physics_steps
        one = validator.run(steps[:1])
        assert validator.resumed_runs == 0  # simulated again
        assert validator.physics_steps - stepped == _stepped(one)
        stepped = validator.physics_steps
        two = validator.run(steps[:2])
        assert validator.resumed_runs == 1  # after step 0, kept by the run before
        assert validator.physics_steps - stepped == _stepped(two) - _stepped(one)
        assert two.steps_executed - one.steps_executed == 0.2 * 240 + 480
        # The same steps again: nothing left to simulate.
        stepped = validator.physics_steps
        again = validator.run(steps[:2])
        assert validator.physics_steps == stepped and validator.resumed_runs == 2
        assert again.final_poses == two.final_poses
        assert again.steps_executed == two.steps_executed
        # Runs from other poses keep nothing; neither do runs after a violation.
        count = validator.snapshot_count
        x, y, z = scene[8].pose.position
        validator.run(steps, poses={8: scene[8].pose.with_position(x + 0.01, y, z)})
        jump = PlanStep(StepKind.PUSH, still(HOME_ARM_POSITIONS, 0.1), object_id=7)
        jumped = validator.run([steps[0], jump, steps[1]])
        assert [v.kind for v in jumped.violations] == [ViolationKind.DISCONTINUOUS_TRAJECTORY]
        assert validator.snapshot_count == count
    with Validator(scene, max_snapshots=0) as validator:
        assert validator.run(steps).final_poses == full.final_poses
        assert validator.run(steps[:2]).final_poses == two.final_poses
        assert validator.snapshot_count == validator.resumed_runs == 0


def test_a_negative_snapshot_count_is_rejected() -> None:
    scene, _ = _lane()
    with pytest.raises(ValueError, match='max_snapshots must be >= 0, got -1'):
        Validator(scene, max_snapshots=-1)


def test_resumable_steps_tell_what_a_run_resumes_and_its_report_says_how_long() -> None:
    scene, steps = _lane()
    with Validator(scene) as validator:
        assert validator.resumable_steps(steps) == 0
        fresh = validator.run(steps[:1])
        assert fresh.resumed_time == 0.0
        two = validator.run(steps[:2])
        assert two.resumed_time == fresh.simulated_time
        # After steps 0 and 1; a run whose first step differs resumes nothing.
        assert validator.resumable_steps(steps) == 2
        assert validator.resumable_steps(steps[1:]) == 0
        resumed = validator.run(steps)
        assert validator.resumed_runs == 2
        assert resumed.resumed_time == two.simulated_time
    with Validator(scene, max_snapshots=0) as validator:
        validator.run(steps)
        assert validator.resumable_steps(steps) == 0
