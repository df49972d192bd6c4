"""The M4M loop (Algorithm 1) and M4M-hat against toy ports.

The toy world: the NGR is a rectangle of the shelf floor; the final retrieval succeeds once no
movable's centre is inside it; CBS moves every movable inside it straight along +y until it is
out; a push moves the object to the end of its path (or fails, as configured)."""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from m4m_core.cli import plan_cmd
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.mapf.cbs import MapfResult, MapfStatus
from m4m_core.mapf.ports import GoalRegion
from m4m_core.mapf.problem import AgentPath, cell_of
from m4m_core.plan.io import plan_from_json, plan_to_json, read_plan
from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.planning.m4m.loop import plan_m4m
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.m4m.ports import M4MPorts, RetrievalAttempt
from m4m_core.planning.push import PushCandidate, PushFailure, PushPlanResult
from m4m_core.planning.push_room import ForbiddenDirections
from m4m_core.planning.push_validation import PushValidation, ValidationResult
from m4m_core.planning.simulator_pool import ProcessSimulatorPool
from m4m_core.planning.status import PlanningStatus
from m4m_core.render.figures import write_ngr_figure, write_sequence
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import FLOOR_TOP_Z, shelf_part_poses
from m4m_core.sim.constraints import Violation, ViolationKind
from m4m_core.sim.report import PushOutcome, PushStatus, SimulationReport
from m4m_core.sim.validator import Validator
from m4m_core.wiring import default_ports, plan_scene

NGR_X = (0.6, 0.9)
NGR_Y = (-0.6, -0.4)
OOI = 6


def _box(oid: int, kind: ObjectKind, x: float, y: float) -> SceneObject:
    return SceneObject(
        oid, Shape.BOX, kind, Pose((x, y, FLOOR_TOP_Z + 0.08)), (0.03, 0.03, 0.08), 0.3, 1.0
    )


def toy_scene(*movables: tuple[int, float, float]) -> Scene:
    shelf = [
        SceneObject(i, Shape.BOX, ObjectKind.SHELF, pose, half, 0.0, 0.8)
        for i, _, pose, half in shelf_part_poses()
    ]
    objects = [*shelf, _box(OOI, ObjectKind.IMMOVABLE, 1.0, -0.5)]
    objects += [_box(oid, ObjectKind.MOVABLE, x, y) for oid, x, y in movables]
    return Scene(tuple(objects), ooi_id=OOI, name='toy')


def inside(pose: Pose) -> bool:
    x, y, _ = pose.position
    return NGR_X[0] < x < NGR_X[1] and NGR_Y[0] < y < NGR_Y[1]


def trajectory(*rows: Sequence[float]) -> JointTrajectory:
    return JointTrajectory.from_arrays([0.5 * i for i in range(len(rows))], rows)


@dataclass(frozen=True)
class Attempt:
    status: PlanningStatus
    message: str
    trajectory: JointTrajectory | None = None
    grasp_index: int | None = None


class ToyRetrieval:
    def __init__(
        self,
        simple: PlanningStatus = PlanningStatus.SUCCESS,
        delay: float = 0.0,
        unlucky_final: int = 0,
    ) -> None:
        self.simple = simple
        self.delay = delay
        self.unlucky_final = unlucky_final  # final retrievals that fail although unblocked
        self.calls: list[frozenset[int]] = []

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: np.ndarray,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> Attempt:
        self.calls.append(obstacle_ids)
        time.sleep(self.delay)
        movables = [o for o in scene.movables if o.id in obstacle_ids]
        if not movables and self.simple is not PlanningStatus.SUCCESS:
            return Attempt(self.simple, 'toy: no grasp of the OoI')
        blocking = [o.id for o in movables if inside(o.pose)]
        if blocking:
            return Attempt(PlanningStatus.NO_RETRIEVAL_PATH, f'toy: blocked by {blocking}')
        if movables and self.unlucky_final > 0:
            self.unlucky_final -= 1
            return Attempt(PlanningStatus.NO_RETRIEVAL_PATH, 'toy: unlucky approach')
        start = [float(v) for v in start_q]
        return Attempt(PlanningStatus.SUCCESS, 'ok', trajectory(start, [0.1] * 7, [0.2] * 7), 1)


class ToyNgr:
    def goal_region(self, scene: Scene, retrieval: RetrievalAttempt) -> ToyNgr:
        assert retrieval.status is PlanningStatus.SUCCESS
        return self

    def is_outside(self, agent_id: int, pose: Pose) -> bool:
        return not inside(pose)


class ToyMapf:
    def __init__(self, fail: bool = False) -> None:
        self.fail = fail
        self.calls = 0

    def solve(self, scene: Scene, goal_region: ToyNgr, deadline: Deadline) -> MapfResult:
        self.calls += 1
        if self.fail:
            return MapfResult(MapfStatus.NO_SOLUTION, 'toy: agent boxed in', failed_agent=11)
        paths = []
        for obj in scene.movables:
            x, y, _ = obj.pose.position
            cells = [cell_of(x, y)]
            # Out of the NGR with a 2 cm margin (pushes land within millimetres of the goal).
            while inside(obj.pose) and cells[-1][1] * 0.01 < NGR_Y[1] + 0.02:
                cells.append((cells[-1][0], cells[-1][1] + 1))
            paths.append(AgentPath(obj.id, obj.pose, tuple(cells), float(len(cells))))
        return MapfResult(MapfStatus.SUCCESS, paths=tuple(paths))


class ToyPushPlanner:
    """One candidate per call: the end point carries Gaussian noise (1 mm) from the generator."""

    def __init__(self, fail_for: frozenset[int] = frozenset()) -> None:
        self.fail_for = fail_for
        self.calls: list[int] = []

    def refuses(self, scene: Scene, object_id: int, path: Sequence[tuple[float, float]]) -> bool:
        """Does this push fail at its start (as if no push start were collision-free)?"""
        return False

    def plan_push(
        self,
        scene: Scene,
        object_id: int,
        path: Sequence[tuple[float, float]],
        q_start: np.ndarray,
        rng: np.random.Generator,
        deadline: Deadline,
    ) -> PushPlanResult:
        self.calls.append(object_id)
        if object_id in self.fail_for:
            return PushPlanResult(object_id, None, (PushFailure.PUSH_IK,))
        if self.refuses(scene, object_id, path):
            return PushPlanResult(object_id, None, (PushFailure.START_IK,))
        end = np.array(path[-1]) + rng.normal(0.0, 0.001, 2)
        q_end = [float(end[0]), float(end[1]), 0.0, 0.0, 0.0, 0.0, 0.0]
        waypoints = np.array([q_start, q_end])
        return PushPlanResult(
            object_id,
            PushCandidate(
                object_id,
                trajectory(*waypoints.tolist()),
                waypoints,
                0,
                1,
                ((0.0, 0.0, 0.8),),
                (float(path[-1][0]), float(path[-1][1])),
            ),
        )


class ToyValidation:
    """Moves the object to the tool's end point (q[0:2]); or every push fails.

    The final plan replays fine unless ``reject_final`` retrievals are to be rejected first.
    """

    def __init__(
        self, always_fail: bool = False, reject_final: int = 0, no_time_to_simulate: bool = False
    ) -> None:
        self.always_fail = always_fail
        self.reject_final = reject_final
        self.no_time_to_simulate = no_time_to_simulate
        self.replayed: list[int] = []

    def validate(
        self,
        candidates: Sequence[PushCandidate],
        committed: Sequence[PlanStep],
        poses: Mapping[int, Pose],
        deadline: Deadline,
    ) -> ValidationResult:
        time.sleep(0.01)
        cand = candidates[0]
        if committed:
            end = committed[-1].trajectory.arm_positions(-1)
            assert np.allclose(cand.waypoints[0], end)
        new = dict(poses)
        x, y = cand.waypoints[-1][:2]
        new[cand.object_id] = poses[cand.object_id].with_position(x, y, 0.85)
        status = PushStatus.VIOLATION if self.always_fail else PushStatus.VALID
        outcome = PushOutcome(status, (), new, 0.1, 3.0, 0.01)
        return ValidationResult(None if self.always_fail else 0, {0: outcome}, 1, 0.01)

    def simulate(self, steps: Sequence[PlanStep], deadline: Deadline) -> SimulationReport | None:
        self.replayed.append(len(steps))
        assert steps[-1].kind is StepKind.RETRIEVE
        if self.no_time_to_simulate:
            return None
        violations: tuple[Violation, ...] = ()
        if self.reject_final > 0:
            self.reject_final -= 1
            violations = (Violation(ViolationKind.IMMOVABLE_CONTACT, OOI, 1.0, 0, 'toy'),)
        ok = not violations
        return SimulationReport(violations, {}, True, ok, 10.0, 0.0, 2400, False)


def toy_ports(**kw: object) -> tuple[M4MPorts, dict[str, object]]:
    parts: dict[str, object] = {
        'retrieval': ToyRetrieval(),
        'ngr': ToyNgr(),
        'mapf': ToyMapf(),
        'push_planner': ToyPushPlanner(),
        'push_validation': ToyValidation(),
    }
    parts.update(kw)
    return M4MPorts(**parts), parts  # type: ignore[arg-type]  # the parts are test doubles of the ports


TWO_BLOCKERS = ((11, 0.75, -0.5), (12, 0.68, -0.45), (13, 0.7, -0.2))


def test_the_loop_commits_valid_pushes_replans_and_retrieves() -> None:
    scene = toy_scene(*TWO_BLOCKERS)
    ports, parts = toy_ports()
    result = plan_m4m(scene, ports, M4MOptions(budget=10, seed=1))
    assert result.status is PlanningStatus.SUCCESS, result.message
    kinds = [s.kind for s in result.plan.steps]
    assert kinds == [StepKind.PUSH, StepKind.PUSH, StepKind.RETRIEVE]
    # Paper order: object 11 first; after its push CBS is called again on the new poses.
    assert [s.object_id for s in result.plan.steps[:2]] == [11, 12]
    assert result.stats.cbs_calls == 2 == parts['mapf'].calls  # type: ignore[attr-defined]  # the part is a test double that records its calls
    assert result.stats.pushes_committed == 2
    # π̂ with the immovables only, then the final retrieval with every object, three times.
    calls = parts['retrieval'].calls  # type: ignore[attr-defined]  # the part is a test double that records its calls
    assert calls[0] == frozenset({OOI})
    assert calls[1:] == [frozenset({OOI, 11, 12, 13})] * 3
    # Every step starts where the previous one ended; objects end outside the NGR.
    steps = result.plan.steps
    for before, after in itertools.pairwise(steps):
        assert after.trajectory.arm_positions(0) == before.trajectory.arm_positions(-1)
    assert not any(inside(result.poses[i]) for i in (11, 12, 13))
    assert result.poses[13] == scene[13].pose  # never in the way, never pushed
    assert result.seed == 1 and result.plan.seed == 1 and result.plan.algorithm == 'm4m'


def test_no_rearrangement_needed_gives_just_the_retrieval() -> None:
    ports, _ = toy_ports()
    result = plan_m4m(toy_scene((13, 0.7, -0.2)), ports, M4MOptions(budget=5))
    assert result.succeeded
    assert [s.kind for s in result.plan.steps] == [StepKind.RETRIEVE]
    assert result.stats.cbs_calls == 0


def test_a_push_simulator_that_always_fails_times_out_within_the_budget() -> None:
    ports, _ = toy_ports(push_validation=ToyValidation(always_fail=True))
    started = time.monotonic()
    options = M4MOptions(budget=0.5, replan_after=0)  # the paper's loop: CBS only after a push
    result = plan_m4m(toy_scene(*TWO_BLOCKERS), ports, options)
    elapsed = time.monotonic() - started
    assert result.status is PlanningStatus.TIMEOUT
    assert elapsed < 0.5 + 1.0
    assert 'SimulatePush' in result.message and 'object 1' in result.message
    assert result.stats.pushes_committed == 0 and result.stats.pushes_simulated > 2
    assert result.stats.cbs_calls == 1  # nothing committed: CBS is not called again
    assert result.plan.steps == ()


def test_a_failing_push_planner_for_one_object_moves_on_to_the_next() -> None:
    planner = ToyPushPlanner(fail_for=frozenset({11}))
    ports, _ = toy_ports(push_planner=planner)
    result = plan_m4m(toy_scene(*TWO_BLOCKERS), ports, M4MOptions(budget=0.5))
    # Object 11 can never be pushed, so the retrieval never frees up: time runs out.
    assert result.status is PlanningStatus.TIMEOUT
    assert [s.object_id for s in result.plan.steps] == [12]
    assert 'PlanPush, object 11' in result.message
    assert planner.calls[:3] == [11, 12, 11]


COMPASS = {'+y': (0.0, 1.0), '-y': (0.0, -1.0), '-x': (-1.0, 0.0)}


class CompassMapf:
    """Each object in the NGR goes straight out of it, in the first allowed of ``directions``."""

    def __init__(self, directions: Sequence[str] = tuple(COMPASS)) -> None:
        self.directions = directions
        self.goals: list[dict[int, str]] = []  # per call: object id -> direction

    def solve(self, scene: Scene, goal_region: GoalRegion, deadline: Deadline) -> MapfResult:
        paths, chosen = [], {}
        for obj in scene.movables:
            x, y, z = obj.pose.position
            cells = [cell_of(x, y)]
            if inside(obj.pose):
                for name in self.directions:
                    dx, dy = COMPASS[name]
                    cells = [cell_of(x, y)]
                    while inside(Pose((cells[-1][0] * 0.01, cells[-1][1] * 0.01, z))):
                        cells.append((cells[-1][0] + int(dx), cells[-1][1] + int(dy)))
                    for _ in range(2):  # a 2 cm margin
                        cells.append((cells[-1][0] + int(dx), cells[-1][1] + int(dy)))
                    goal = obj.pose.with_position(cells[-1][0] * 0.01, cells[-1][1] * 0.01, z)
                    if goal_region.is_outside(obj.id, goal):
                        chosen[obj.id] = name
                        break
                else:
                    return MapfResult(MapfStatus.NO_SOLUTION, 'toy: no goal', failed_agent=obj.id)
            paths.append(AgentPath(obj.id, obj.pose, tuple(cells), float(len(cells))))
        self.goals.append(chosen)
        return MapfResult(MapfStatus.SUCCESS, paths=tuple(paths))


class PushesOnlyTowardMinusY(ToyPushPlanner):
    """Pushes of ``object_id`` in +y always fail (as if no push start were collision-free)."""

    def __init__(self, object_id: int) -> None:
        super().__init__()
        self.object_id = object_id

    def refuses(self, scene: Scene, object_id: int, path: Sequence[tuple[float, float]]) -> bool:
        return object_id == self.object_id and path[-1][1] > path[0][1]


def test_cbs_replans_without_the_direction_every_push_failed_in() -> None:
    mapf, planner = CompassMapf(('+y', '-y')), PushesOnlyTowardMinusY(11)
    ports, _ = toy_ports(mapf=mapf, push_planner=planner)
    scene = toy_scene((11, 0.75, -0.5))
    result = plan_m4m(scene, ports, M4MOptions(budget=10, seed=0, replan_after=3))
    assert result.status is PlanningStatus.SUCCESS, result.message
    # Three rounds of failed +y pushes, then CBS again with +y forbidden for object 11.
    assert mapf.goals[:2] == [{11: '+y'}, {11: '-y'}]
    assert planner.calls[:4] == [11, 11, 11, 11]
    assert result.poses[11].position[1] < NGR_Y[0]
    assert [s.object_id for s in result.plan.steps[:-1]] == [11]


def test_without_replanning_the_loop_keeps_the_goal_no_push_reaches() -> None:
    mapf, planner = CompassMapf(('+y', '-y')), PushesOnlyTowardMinusY(11)
    ports, _ = toy_ports(mapf=mapf, push_planner=planner)
    options = M4MOptions(budget=0.5, seed=0, replan_after=0)
    result = plan_m4m(toy_scene((11, 0.75, -0.5)), ports, options)
    assert result.status is PlanningStatus.TIMEOUT
    assert mapf.goals == [{11: '+y'}]
    assert 'no collision-free IK' in result.message


class NoSolutionWhenRestricted(CompassMapf):
    """`CompassMapf` that finds no solution once any push direction is forbidden."""

    def __init__(self) -> None:
        super().__init__(('+y', '-y'))
        self.restricted_calls = 0

    def solve(self, scene: Scene, goal_region: GoalRegion, deadline: Deadline) -> MapfResult:
        if isinstance(goal_region, ForbiddenDirections):
            self.restricted_calls += 1
            return MapfResult(MapfStatus.TIMEOUT, 'toy: work limit', failed_agent=11)
        return super().solve(scene, goal_region, deadline)


def test_cbs_is_not_asked_the_same_question_twice_for_one_scene() -> None:
    mapf, planner = NoSolutionWhenRestricted(), ToyPushPlanner(fail_for=frozenset({11}))
    ports, _ = toy_ports(mapf=mapf, push_planner=planner)
    options = M4MOptions(budget=0.3, seed=0, replan_after=2)
    result = plan_m4m(toy_scene((11, 0.75, -0.5)), ports, options)
    assert result.status is PlanningStatus.TIMEOUT
    rounds = len(planner.calls)
    assert rounds >= 6  # several times replan_after failed rounds
    # One answer per question: the plain CBS once, the restricted one once (no solution).
    assert (len(mapf.goals), mapf.restricted_calls) == (1, 1)
    assert result.stats.cbs_calls == 2


class DirectionalPushPlanner(ToyPushPlanner):
    """Pushes succeed only within 30° of each object's ``allowed`` directions (unit xy)."""

    def __init__(self, allowed: Mapping[int, Sequence[tuple[float, float]]]) -> None:
        super().__init__()
        self.allowed = allowed
        self.headings: list[tuple[int, float]] = []

    def refuses(self, scene: Scene, object_id: int, path: Sequence[tuple[float, float]]) -> bool:
        dx, dy = path[-1][0] - path[0][0], path[-1][1] - path[0][1]
        self.headings.append((object_id, math.atan2(dy, dx)))
        unit = (dx / math.hypot(dx, dy), dy / math.hypot(dx, dy))
        return not any(
            unit[0] * a + unit[1] * b > math.cos(math.radians(30))
            for a, b in self.allowed.get(object_id, ())
        )


def test_probes_tell_cbs_every_direction_no_push_reaches() -> None:
    # Object 11 can only be pushed toward -x; CBS's first choices are +y, then -y.
    mapf = CompassMapf()
    planner = DirectionalPushPlanner({11: [COMPASS['-x']]})
    ports, _ = toy_ports(mapf=mapf, push_planner=planner)
    result = plan_m4m(toy_scene((11, 0.75, -0.5)), ports, M4MOptions(budget=10, replan_after=3))
    assert result.status is PlanningStatus.SUCCESS, result.message
    # Three failed +y rounds, eight probes (0°, 45°, ..., -45°), then CBS skips -y for -x.
    assert mapf.goals == [{11: '+y'}, {11: '-x'}]
    probes = [round(math.degrees(h)) % 360 for _, h in planner.headings[3:11]]
    assert probes == [0, 45, 90, 135, 180, 225, 270, 315]
    assert result.stats.pushes_probed == 8
    assert result.poses[11].position[0] < NGR_X[0]


def test_with_probes_off_only_the_failed_directions_are_forbidden() -> None:
    mapf = CompassMapf()
    planner = DirectionalPushPlanner({11: [COMPASS['-x']]})
    ports, _ = toy_ports(mapf=mapf, push_planner=planner)
    options = M4MOptions(budget=10, replan_after=3, probe_directions=0)
    result = plan_m4m(toy_scene((11, 0.75, -0.5)), ports, options)
    assert result.status is PlanningStatus.SUCCESS, result.message
    assert mapf.goals == [{11: '+y'}, {11: '-y'}, {11: '-x'}]
    assert result.stats.pushes_probed == 0


def test_an_object_no_probe_can_push_does_not_block_the_others_restrictions() -> None:
    # 11 cannot be pushed at all; 12 only toward -x. With 11's restriction CBS has no
    # solution (11 must leave the NGR); 12's restriction is kept, so 12 is pushed toward -x.
    mapf = CompassMapf()
    planner = DirectionalPushPlanner({12: [COMPASS['-x']]})
    ports, _ = toy_ports(mapf=mapf, push_planner=planner)
    scene = toy_scene((11, 0.75, -0.5), (12, 0.68, -0.45))
    result = plan_m4m(scene, ports, M4MOptions(budget=1.0, replan_after=2))
    assert result.status is PlanningStatus.TIMEOUT  # 11 never moves
    assert mapf.goals[:2] == [{11: '+y', 12: '+y'}, {11: '+y', 12: '-x'}]
    assert [s.object_id for s in result.plan.steps] == [12]
    assert result.poses[12].position[0] < NGR_X[0]


@pytest.mark.parametrize(('unlucky', 'succeeds'), [(2, True), (3, False)])
def test_an_unblocked_retrieval_that_fails_is_retried_a_bounded_number_of_rounds(
    unlucky: int, succeeds: bool
) -> None:
    # Nothing is in the NGR, CBS moves nothing, yet the final retrieval fails `unlucky` times:
    # it is retried `clear_retrieval_rounds` (2) more times, then the run ends at once.
    retrieval = ToyRetrieval(unlucky_final=unlucky)
    ports, parts = toy_ports(retrieval=retrieval)
    options = M4MOptions(budget=10, reuse_simple_retrieval=False)
    result = plan_m4m(toy_scene((13, 0.7, -0.2)), ports, options)
    assert result.succeeded is succeeds
    assert result.stats.pushes_committed == 0
    assert len(retrieval.calls) == 1 + min(unlucky + 1, 3)  # π̂, then 1 + 2 rounds at most
    assert parts['mapf'].calls == 1  # type: ignore[attr-defined]  # same scene, same answer
    if not succeeds:
        assert result.status is PlanningStatus.NO_RETRIEVAL_PATH
        assert 'CBS moves no object' in result.message and 'unlucky' in result.message


def test_cbs_failure_is_mapf_failed_naming_the_object() -> None:
    ports, _ = toy_ports(mapf=ToyMapf(fail=True))
    result = plan_m4m(toy_scene(*TWO_BLOCKERS), ports, M4MOptions(budget=5))
    assert result.status is PlanningStatus.MAPF_FAILED
    assert 'CBS' in result.message and 'object 11' in result.message


class DeadEndMapf(CompassMapf):
    """`CompassMapf` with no solution once 11 is above the NGR while 12 is still inside it."""

    def __init__(self) -> None:
        super().__init__(('+y', '-y'))
        self.failures = 0

    def solve(self, scene: Scene, goal_region: GoalRegion, deadline: Deadline) -> MapfResult:
        if scene[11].pose.position[1] > NGR_Y[1] and inside(scene[12].pose):
            self.failures += 1
            return MapfResult(MapfStatus.NO_SOLUTION, 'toy: 12 boxed in', failed_agent=12)
        return super().solve(scene, goal_region, deadline)


DEAD_END_SCENE = ((11, 0.75, -0.5), (12, 0.68, -0.45))


def test_a_push_after_which_cbs_has_no_solution_is_undone_and_its_direction_forbidden() -> None:
    mapf = DeadEndMapf()
    ports, _ = toy_ports(mapf=mapf)
    result = plan_m4m(toy_scene(*DEAD_END_SCENE), ports, M4MOptions(budget=10, seed=0))
    assert result.status is PlanningStatus.SUCCESS, result.message
    # 11 pushed +y leaves 12 boxed in: that push is undone, and CBS sends 11 the other way.
    assert mapf.failures == 1
    assert mapf.goals == [{11: '+y', 12: '+y'}, {11: '-y', 12: '+y'}, {12: '+y'}]
    assert [s.object_id for s in result.plan.steps] == [11, 12, None]
    assert result.stats.pushes_undone == 1 and result.stats.pushes_committed == 2
    # The plan starts from the start state again; every step starts where the last one ended.
    steps = result.plan.steps
    assert steps[0].trajectory.arm_positions(0) == pytest.approx(HOME_ARM_POSITIONS)
    for before, after in itertools.pairwise(steps):
        assert after.trajectory.arm_positions(0) == before.trajectory.arm_positions(-1)
    assert result.poses[11].position[1] < NGR_Y[0]
    assert not inside(result.poses[12])
    assert [p.object_id for p in result.trace.pushes] == [11, 12]
    assert len(result.trace.scenes) == 3
    assert result.trace.scenes[1][11].pose.position[1] < NGR_Y[0]


def test_without_undo_a_dead_end_push_ends_in_mapf_failure() -> None:
    ports, _ = toy_ports(mapf=DeadEndMapf())
    options = M4MOptions(budget=10, seed=0, max_undone_pushes=0)
    result = plan_m4m(toy_scene(*DEAD_END_SCENE), ports, options)
    assert result.status is PlanningStatus.MAPF_FAILED
    assert 'object 12' in result.message and '12 boxed in' in result.message
    assert [s.object_id for s in result.plan.steps] == [11]
    assert result.stats.pushes_undone == 0


def test_pushes_are_undone_at_most_max_undone_pushes_times() -> None:
    # 11 can only be pushed +y, into the dead end, and 12 not at all: undone once, then MAPF
    # failure.
    mapf = DeadEndMapf()
    planner = DirectionalPushPlanner({11: [COMPASS['+y']]})
    ports, _ = toy_ports(mapf=mapf, push_planner=planner)
    options = M4MOptions(budget=10, seed=0, max_undone_pushes=1, replan_after=2)
    result = plan_m4m(toy_scene(*DEAD_END_SCENE), ports, options)
    assert result.status is PlanningStatus.MAPF_FAILED, result.message
    assert result.stats.pushes_undone == 1
    assert mapf.failures == 2
    assert [s.object_id for s in result.plan.steps] == [11]


class BlockedWhileAbove(ToyPushPlanner):
    """Pushes of 12 fail while 11 is above the NGR: 11 pushed +y is where 12's push starts are."""

    def refuses(self, scene: Scene, object_id: int, path: Sequence[tuple[float, float]]) -> bool:
        return object_id == 12 and scene[11].pose.position[1] > NGR_Y[1]


def test_a_push_after_which_replanning_only_returns_to_failed_answers_is_undone() -> None:
    # After 11 is pushed +y, 12 cannot be pushed at all: the replanning around its failed
    # pushes has no solution with 12 restricted and falls back to the answer that already
    # failed. That push is undone, and CBS sends 11 the other way.
    mapf = CompassMapf(('+y', '-y'))
    ports, _ = toy_ports(mapf=mapf, push_planner=BlockedWhileAbove())
    options = M4MOptions(budget=10, seed=0, replan_after=2)
    result = plan_m4m(toy_scene(*DEAD_END_SCENE), ports, options)
    assert result.status is PlanningStatus.SUCCESS, result.message
    assert mapf.goals == [{11: '+y', 12: '+y'}, {12: '+y'}, {11: '-y', 12: '+y'}, {12: '+y'}]
    assert [s.object_id for s in result.plan.steps] == [11, 12, None]
    assert result.stats.pushes_undone == 1 and result.stats.pushes_committed == 2
    assert result.poses[11].position[1] < NGR_Y[0]


def test_without_undo_the_loop_keeps_retrying_the_answer_that_failed() -> None:
    mapf = CompassMapf(('+y', '-y'))
    ports, _ = toy_ports(mapf=mapf, push_planner=BlockedWhileAbove())
    options = M4MOptions(budget=0.5, seed=0, replan_after=2, max_undone_pushes=0)
    result = plan_m4m(toy_scene(*DEAD_END_SCENE), ports, options)
    assert result.status is PlanningStatus.TIMEOUT
    assert mapf.goals == [{11: '+y', 12: '+y'}, {12: '+y'}]
    assert [s.object_id for s in result.plan.steps] == [11]
    assert 'PlanPush, object 12' in result.message


@pytest.mark.parametrize(
    'status',
    [PlanningStatus.NO_GRASP, PlanningStatus.NO_RETRIEVAL_PATH, PlanningStatus.INVALID_INPUT],
)
def test_a_failed_simple_retrieval_keeps_its_status_and_names_the_ooi(
    status: PlanningStatus,
) -> None:
    ports, parts = toy_ports(retrieval=ToyRetrieval(simple=status))
    result = plan_m4m(toy_scene(*TWO_BLOCKERS), ports, M4MOptions(budget=5))
    assert result.status is status
    assert 'π̂' in result.message and f'object {OOI}' in result.message
    assert parts['retrieval'].calls == [frozenset({OOI})]  # type: ignore[attr-defined]  # the part is a test double that records its calls


def test_a_budget_spent_in_the_first_retrieval_is_a_timeout() -> None:
    ports, _ = toy_ports(retrieval=ToyRetrieval(delay=0.3))
    result = plan_m4m(toy_scene(*TWO_BLOCKERS), ports, M4MOptions(budget=0.2))
    assert result.status is PlanningStatus.TIMEOUT


@pytest.mark.parametrize('order', ['paper', 'random'])
def test_same_seed_same_plan_and_another_seed_another_plan(order: str) -> None:
    def run(seed: int) -> str:
        ports, _ = toy_ports()
        options = M4MOptions(budget=10, seed=seed, object_order=order)  # type: ignore[arg-type]  # the order is parametrised as a plain str
        result = plan_m4m(toy_scene(*TWO_BLOCKERS), ports, options)
        assert result.succeeded
        return plan_to_json(result.plan)

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_m4m_hat_calls_cbs_once_and_retrieves_after_each_push() -> None:
    ports, parts = toy_ports()
    options = M4MOptions(budget=10, algorithm='m4m_hat')
    result = plan_m4m(toy_scene(*TWO_BLOCKERS), ports, options)
    assert result.succeeded, result.message
    assert result.stats.cbs_calls == 1
    assert [s.object_id for s in result.plan.steps[:-1]] == [11, 12]
    calls = parts['retrieval'].calls  # type: ignore[attr-defined]  # the part is a test double that records its calls
    assert len(calls) == 1 + 1 + 2  # π̂, before CBS, after each committed push
    assert result.plan.algorithm == 'm4m_hat'


def test_m4m_hat_times_out_when_pushes_keep_failing() -> None:
    ports, _ = toy_ports(push_validation=ToyValidation(always_fail=True))
    options = M4MOptions(budget=0.3, algorithm='m4m_hat')
    result = plan_m4m(toy_scene(*TWO_BLOCKERS), ports, options)
    assert result.status is PlanningStatus.TIMEOUT and result.stats.cbs_calls == 1


@pytest.mark.parametrize(
    ('field', 'value'),
    [
        ('budget', 0.0),
        ('budget', math.inf),
        ('seed', -1),
        ('algorithm', 'dogar'),
        ('object_order', 'alphabetical'),
        ('candidates_per_push', 0),
        ('workers', 0),
        ('retrieval_attempts', 0),
        ('selection', 'best'),
        ('start_q', (0.0,) * 6),
        ('probe_directions', -1),
        ('probe_distance', 0.0),
        ('probe_distance', math.nan),
        ('max_undone_pushes', -1),
    ],
)
def test_bad_options_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=f'M4MOptions.{field}'):
        M4MOptions(**{field: value})  # type: ignore[arg-type]  # a deliberately invalid value, of any type


@pytest.mark.parametrize('reuse', [False, True])
def test_a_retrieval_that_does_not_replay_is_replanned(reuse: bool) -> None:
    # Reused or planned, the first retrieval is rejected by the simulation and replanned.
    validation = ToyValidation(reject_final=1)
    ports, parts = toy_ports(push_validation=validation)
    options = M4MOptions(budget=5, reuse_simple_retrieval=reuse)
    result = plan_m4m(toy_scene((13, 0.7, -0.2)), ports, options)
    assert result.succeeded
    assert validation.replayed == [1, 1]  # the plan is just the retrieval, simulated twice
    assert parts['retrieval'].calls == [  # type: ignore[attr-defined]  # the part is a test double that records its calls
        frozenset({OOI}),
        *[frozenset({OOI, 13})] * (1 if reuse else 2),
    ]


def test_pi_hat_is_the_retrieval_when_every_movable_is_outside_its_ngr() -> None:
    # The planned retrievals among every object would all fail; π̂ misses 13 (outside the NGR).
    retrieval = ToyRetrieval(unlucky_final=10)
    validation = ToyValidation()
    ports, _ = toy_ports(retrieval=retrieval, push_validation=validation)
    result = plan_m4m(toy_scene((13, 0.7, -0.2)), ports, M4MOptions(budget=5))
    assert result.succeeded, result.message
    assert retrieval.calls == [frozenset({OOI})]  # π̂ only
    assert validation.replayed == [1]  # and simulated as any retrieval
    assert result.stats.retrieval_calls == 1
    off = plan_m4m(
        toy_scene((13, 0.7, -0.2)),
        toy_ports(retrieval=ToyRetrieval(unlucky_final=10))[0],
        M4MOptions(budget=5, reuse_simple_retrieval=False),
    )
    assert off.status is PlanningStatus.NO_RETRIEVAL_PATH


def test_retrievals_that_never_replay_end_without_success_naming_the_ooi() -> None:
    ports, _ = toy_ports(push_validation=ToyValidation(reject_final=100))
    result = plan_m4m(toy_scene((13, 0.7, -0.2)), ports, M4MOptions(budget=5))
    assert result.status is PlanningStatus.NO_RETRIEVAL_PATH
    assert 'final simulation' in result.message and f'object {OOI}' in result.message


@pytest.mark.parametrize('algorithm', ['m4m', 'm4m_hat'])
def test_a_final_simulation_skipped_for_lack_of_time_is_a_timeout(algorithm: str) -> None:
    # The retrieval is found but the plan cannot be simulated before the deadline: the run
    # ends as a timeout at once (not as 'no retrieval path', nor by pushing on).
    validation = ToyValidation(no_time_to_simulate=True)
    ports, _ = toy_ports(push_validation=validation)
    options = M4MOptions(budget=5, algorithm=algorithm)  # type: ignore[arg-type]  # the algorithm is parametrised as a plain str
    result = plan_m4m(toy_scene((13, 0.7, -0.2)), ports, options)
    assert result.status is PlanningStatus.TIMEOUT
    assert 'final simulation' in result.message
    assert validation.replayed == [1] and result.stats.cbs_calls == 0


def test_without_final_simulation_the_first_retrieval_is_accepted() -> None:
    validation = ToyValidation(reject_final=100)
    ports, _ = toy_ports(push_validation=validation)
    options = M4MOptions(budget=5, simulate_final=False)
    assert plan_m4m(toy_scene((13, 0.7, -0.2)), ports, options).succeeded
    assert validation.replayed == []


# With the project's planners, on reference problems -------------------------------------------


def _replay(scene: Scene, plan_json: str) -> SimulationReport:
    """Replay a plan, read back from its JSON, in a fresh validator (the `m4m simulate` path)."""
    with Validator(scene) as validator:
        return validator.simulate_plan(plan_from_json(plan_json))


@pytest.mark.slow
@pytest.mark.parametrize('scene_id', ['100000', '100002', '200002'])
def test_a_reference_plan_replays_from_scratch_and_retrieves_the_ooi(scene_id: str) -> None:
    scene = load_reference_scene(scene_id)
    # Generous: these solve in 10-60 s on the 2-core VM, and a loaded machine must not fail them.
    budget = 300.0
    started = time.monotonic()
    result = plan_scene(scene, M4MOptions(budget=budget, seed=0))
    assert time.monotonic() - started < budget + 1.0
    assert result.status is PlanningStatus.SUCCESS, result.message
    assert result.plan.steps[-1].kind is StepKind.RETRIEVE
    report = _replay(scene, plan_to_json(result.plan))
    assert report.violations == ()
    assert report.retrieved


def test_the_budget_holds_on_a_reference_problem() -> None:
    scene = load_reference_scene('200000')
    started = time.monotonic()
    result = plan_scene(scene, M4MOptions(budget=2.0, seed=0))
    assert time.monotonic() - started < 2.0 + 1.0
    assert result.stats.planning_time < 3.0
    if result.status is not PlanningStatus.SUCCESS:
        assert result.status is PlanningStatus.TIMEOUT
        assert 'time budget of 2 s ran out' in result.message


@pytest.mark.slow
def test_same_seed_and_scene_give_the_same_plan_json() -> None:
    # The stages are bounded by iterations and sample counts, not by wall time, so a loaded
    # machine changes how long this takes, not the plan (the generous budget is never reached).
    scene = load_reference_scene('100001')
    results = [plan_scene(scene, M4MOptions(budget=600, seed=5)) for _ in range(2)]
    assert all(r.succeeded for r in results), [r.message for r in results]
    plans = [plan_to_json(r.plan) for r in results]
    assert plans[0] == plans[1]
    assert '"retrieve"' in plans[0]


@pytest.mark.slow
def test_one_or_two_simulator_processes_choose_the_same_real_push() -> None:
    scene = load_reference_scene('100000')
    ports, _ = default_ports(scene, M4MOptions())
    home = np.asarray(HOME_ARM_POSITIONS)
    candidates = []
    for object_id in (13, 11):  # both can be pushed deeper into the shelf (+x)
        x, y, _ = scene[object_id].pose.position
        path = [(x + 0.01 * k, y) for k in range(11)]
        rng = np.random.default_rng(object_id)
        for _ in range(4):
            planned = ports.push_planner.plan_push(scene, object_id, path, home, rng, Deadline(30))
            if planned.candidate is not None:
                candidates.append(planned.candidate)
    assert len(candidates) >= 2
    poses = {o.id: o.pose for o in scene.objects if o.kind is not ObjectKind.SHELF}
    chosen = []
    for workers in (1, 2):
        factory = functools.partial(Validator, scene)
        with PushValidation(ProcessSimulatorPool(factory, workers), 'closest') as validation:
            result = validation.validate(candidates, (), poses, Deadline(120))
        assert result.chosen is not None and result.outcome is not None
        chosen.append((result.chosen, result.outcome.poses))
    (first, poses_1), (second, poses_2) = chosen
    assert first == second
    for object_id, pose in poses_1.items():
        assert pose.position == pytest.approx(poses_2[object_id].position, abs=1e-9)


# The command ----------------------------------------------------------------------------------


def _cli(*argv: str) -> int:
    parser = argparse.ArgumentParser(prog='m4m')
    plan_cmd.register(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(['plan', *argv])
    code: int = args.func(args)
    return code


def test_plan_command_writes_a_replayable_plan_and_a_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'plan.json'
    code = _cli('100001', '--budget', '60', '--seed', '3', '--out', str(out))
    summary = json.loads(capsys.readouterr().out)
    assert code == 0
    assert summary['status'] == 'success' and summary['seed'] == 3
    assert summary['cbs_calls'] == 0 and summary['pushes_committed'] == 0
    assert summary['planning_time'] < 61
    plan = read_plan(out)
    assert plan.seed == 3 and plan.algorithm == 'm4m' and plan.retrieval is not None
    report = _replay(load_reference_scene('100001'), out.read_text(encoding='utf-8'))
    assert report.ok and report.retrieved


def test_plan_command_reports_a_timeout_with_exit_status_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'plan.json'
    code = _cli('300000', '--budget', '0.5', '--out', str(out), '--algorithm', 'm4m_hat')
    summary = json.loads(capsys.readouterr().out)
    assert code == 1 and summary['status'] == 'timeout'
    assert read_plan(out).retrieval is None


@pytest.mark.parametrize(
    ('argv', 'expected'),
    [
        (('no_such_scene.txt', '--out', 'x.json'), 'no_such_scene'),
        (('100000', '--budget', '-1', '--out', 'x.json'), 'budget'),
        (('100000', '--workers', '0', '--out', 'x.json'), 'workers'),
    ],
)
def test_plan_command_rejects_bad_input_with_exit_status_2(
    argv: tuple[str, ...], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _cli(*argv) == 2
    assert expected in capsys.readouterr().err


def test_the_sequence_figures_show_every_stage(tmp_path: Path) -> None:
    ports, _ = toy_ports()
    result = plan_m4m(toy_scene(*TWO_BLOCKERS), ports, M4MOptions(budget=10))
    files = write_sequence(result, tmp_path)
    names = [f.name for f in files]
    assert names == ['00_initial.png', '01_push_11.png', '02_push_12.png', '03_retrieval.png']
    for f in files:
        assert f.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # Toy NGRs are no voxel grids: there is nothing to draw for Figure 4.
    assert write_ngr_figure(result, tmp_path / 'ngr.png') is None
