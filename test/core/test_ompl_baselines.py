"""The OMPL RRT and KPIECE1 baselines: steering, grasp tails, goal, budget and replay."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence

import numpy as np
import pytest

from m4m_core.baselines.ompl_mamo import OmplAlgorithm, plan_ompl_mamo
from m4m_core.baselines.ompl_mamo_search import MamoSteering, SearchCounters
from m4m_core.baselines.ompl_mamo_tails import GraspTail, grasp_tail_from_retrieval
from m4m_core.baselines.ompl_mamo_types import (
    OmplMamoOptions,
    OmplMamoPorts,
    OmplMamoResult,
    OmplMamoStatus,
)
from m4m_core.collision.arm_world import Attachment
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.planning.ports import ArmCollisionChecker
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import ARM_JOINTS, HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import Scene
from m4m_core.sim.constraints import Violation, ViolationKind
from m4m_core.sim.report import SimulationReport
from m4m_core.sim.validator import Validator
from m4m_core.sim.world import STEPS_PER_SECOND

HOME = np.asarray(HOME_ARM_POSITIONS)
STEP = math.radians(1.0)
CLEAR_SCENE = '000000'
"""A level-0 scene whose OoI RRT reaches in a few seconds."""
HARD_SCENE = '100000'
"""A level-1 scene neither planner solves within 60 s."""
RRT_BUDGET = 40.0
"""Seconds; RRT solves `CLEAR_SCENE` in 2-13 s (idle vs loaded machine) and stops there."""


class _Threshold:
    """A toy checker: a configuration collides when joint `joint` exceeds `limit`."""

    def __init__(self, joint: int, limit: float, ids: frozenset[int]) -> None:
        self.joint = joint
        self.limit = limit
        self.ids = ids

    def in_collision(self, q_batch: object) -> np.ndarray:
        return np.atleast_2d(np.asarray(q_batch))[:, self.joint] > self.limit

    def colliding_objects(self, q: object) -> frozenset[int]:
        return self.ids if np.asarray(q)[self.joint] > self.limit else frozenset()


class _ToyWorld:
    """Checkers of one joint threshold, whatever the obstacles asked for."""

    def __init__(self, joint: int, limit: float) -> None:
        self.joint = joint
        self.limit = limit
        self.scenes: list[Scene] = []

    def checker(
        self, scene: Scene, obstacle_ids: frozenset[int], attached: Attachment | None
    ) -> ArmCollisionChecker:
        self.scenes.append(scene)
        return _Threshold(self.joint, self.limit, obstacle_ids)


class _RecordingSimulator:
    """A simulator that moves `moved_id` 5 cm along x (or reports a violation)."""

    def __init__(self, moved_id: int, *, violate: bool = False) -> None:
        self.moved_id = moved_id
        self.violate = violate
        self.calls: list[tuple[Mapping[int, Pose], tuple[float, ...], PlanStep]] = []

    def run(
        self,
        steps: Sequence[PlanStep],
        *,
        poses: Mapping[int, Pose] | None = None,
        arm_start: Sequence[float] | None = None,
        stop_at_first: bool = False,
    ) -> SimulationReport:
        given = dict(poses or {})
        self.calls.append((given, tuple(arm_start or ()), steps[0]))
        before = given.get(self.moved_id, Pose((0.8, -0.5, 0.85)))
        x, y, z = before.position
        violations = (
            (Violation(ViolationKind.TILT, self.moved_id, 0.1, 0, 'toy tilt'),)
            if self.violate
            else ()
        )
        return SimulationReport(
            violations=violations,
            final_poses={**given, self.moved_id: before.with_position(x + 0.05, y, z)},
            retrieval_attempted=False,
            retrieved=False,
            simulated_time=1.0,
            wall_time=0.01,
            steps_executed=240,
            stopped_early=False,
        )


@pytest.fixture(scope='module')
def level1_scene() -> Scene:
    return load_reference_scene(HARD_SCENE)


def toy_steering(
    scene: Scene,
    immovable: _ToyWorld,
    movable: _ToyWorld,
    simulator: _RecordingSimulator,
) -> MamoSteering:
    ports = OmplMamoPorts(
        kinematics=default_arm(),
        collision=immovable,
        contact=movable,
        tails=None,  # type: ignore[arg-type]  # steering never plans tails
        motion_simulator=simulator,
        plan_simulator=simulator,
    )
    return MamoSteering(scene, ports, OmplMamoOptions(), Deadline(60.0), SearchCounters())


def test_steering_truncates_before_the_first_immovable_contact(level1_scene: Scene) -> None:
    simulator = _RecordingSimulator(level1_scene.movables[0].id)
    wall = HOME[0] + 0.3
    steering = toy_steering(level1_scene, _ToyWorld(0, wall), _ToyWorld(1, 10.0), simulator)
    target = HOME.copy()
    target[0] += 1.0
    target[2] += 0.5
    row = steering.steer(0, target)
    assert row is not None
    reached = steering.rows[row].q
    assert wall - STEP <= reached[0] <= wall
    # the kept part lies on the straight segment home → target
    fraction = (reached[0] - HOME[0]) / 1.0
    assert reached[2] == pytest.approx(HOME[2] + 0.5 * fraction)
    edge = steering.rows[row].edge
    assert np.all(edge[:, 0] <= wall)
    assert np.max(np.abs(np.diff(np.vstack([HOME, edge]), axis=0))) <= STEP + 1e-12
    assert simulator.calls == []
    assert steering.rows[row].pose_set == 0


def test_steering_rejects_a_motion_blocked_at_its_first_waypoint(level1_scene: Scene) -> None:
    simulator = _RecordingSimulator(level1_scene.movables[0].id)
    wall = HOME[0] + 0.5 * STEP
    steering = toy_steering(level1_scene, _ToyWorld(0, wall), _ToyWorld(1, 10.0), simulator)
    target = HOME.copy()
    target[0] += 0.5
    assert steering.steer(0, target) is None
    assert len(steering.rows) == 1


def test_steering_simulates_a_touched_movable_and_carries_its_poses(level1_scene: Scene) -> None:
    moved = level1_scene.movables[0].id
    simulator = _RecordingSimulator(moved)
    touch = HOME[1] + 0.2
    movable = _ToyWorld(1, touch)
    steering = toy_steering(level1_scene, _ToyWorld(0, 10.0), movable, simulator)
    target = HOME.copy()
    target[1] += 0.4
    first = steering.steer(0, target)
    assert first is not None
    assert len(simulator.calls) == 1
    poses, arm_start, step = simulator.calls[0]
    assert poses == {}
    assert arm_start == pytest.approx(tuple(HOME))
    assert step.kind is StepKind.PUSH and step.object_id == moved
    assert step.trajectory.arm_positions(len(step.trajectory.points) - 1)[1] == pytest.approx(
        target[1]
    )
    pushed = steering.pose_sets[steering.rows[first].pose_set][moved]
    # a second motion from the new state starts from the simulated poses, and its touch
    # test sees the scene with the object where the simulation left it
    second = steering.steer(first, target + np.array([0.0, 0.1, 0, 0, 0, 0, 0]))
    assert second is not None
    assert simulator.calls[1][0][moved] == pushed
    assert simulator.calls[1][1] == pytest.approx(tuple(steering.rows[first].q))
    assert movable.scenes[-1][moved].pose == pushed
    assert steering.counters.simulations == 2


def test_steering_rejects_a_simulated_violation(level1_scene: Scene) -> None:
    simulator = _RecordingSimulator(level1_scene.movables[0].id, violate=True)
    steering = toy_steering(
        level1_scene, _ToyWorld(0, 10.0), _ToyWorld(1, HOME[1] + 0.1), simulator
    )
    target = HOME.copy()
    target[1] += 0.4
    assert steering.steer(0, target) is None
    assert len(simulator.calls) == 1
    assert len(steering.rows) == 1


def test_path_joins_the_edges_from_the_start(level1_scene: Scene) -> None:
    simulator = _RecordingSimulator(level1_scene.movables[0].id)
    steering = toy_steering(level1_scene, _ToyWorld(0, 10.0), _ToyWorld(1, 10.0), simulator)
    a = steering.steer(0, HOME + 0.1)
    assert a is not None
    b = steering.steer(a, HOME + np.array([0.1, 0.3, 0.1, 0.1, 0.1, 0.1, 0.1]))
    assert b is not None
    path = steering.path(b)
    assert path[0] == pytest.approx(HOME)
    assert path[-1] == pytest.approx(steering.rows[b].q)
    assert len(path) == 1 + len(steering.rows[a].edge) + len(steering.rows[b].edge)
    assert np.max(np.abs(np.diff(path, axis=0))) <= STEP + 1e-12


def test_grasp_tail_starts_at_the_pregrasp_state_within_minus_pi_pi() -> None:
    rows = [HOME + 0.01 * k for k in range(6)]
    pregrasp = rows[2].copy()
    rows = [r.copy() for r in rows]
    for r in rows:
        r[4] += 2 * math.pi  # forearm roll, continuous: unwrapped one turn up
    times = [0.0, 0.5, 1.0, 1.25, 2.0, 3.0]
    trajectory = JointTrajectory.from_arrays(times, [r.tolist() for r in rows], ARM_JOINTS)
    pose = Pose((0.6, -0.4, 0.85))
    tail = grasp_tail_from_retrieval(trajectory, 3, pregrasp, pose)
    assert isinstance(tail, GraspTail)
    assert tail.start == pytest.approx(pregrasp)
    assert len(tail.positions) == 4
    assert tail.durations == pytest.approx((0.25, 0.75, 1.0))
    assert tail.grasp_index == 1
    assert tail.pregrasp_pose == pose
    assert grasp_tail_from_retrieval(trajectory, 3, pregrasp + 0.5, pose) is None


def test_options_reject_out_of_range_values() -> None:
    with pytest.raises(ValueError, match='goal_bias'):
        OmplMamoOptions(goal_bias=1.5)
    with pytest.raises(ValueError, match='range_fraction'):
        OmplMamoOptions(range_fraction=0.0)
    with pytest.raises(ValueError, match='grasp_tails'):
        OmplMamoOptions(grasp_tails=0)
    with pytest.raises(ValueError, match='ompl_log_level'):
        OmplMamoOptions(ompl_log_level='LOUD')
    with pytest.raises(ValueError, match='name'):
        OmplAlgorithm('prm')


def test_bad_requests_are_invalid_input(level1_scene: Scene) -> None:
    unknown = plan_ompl_mamo(level1_scene, 'prm', 5.0, 0)
    assert unknown.status is OmplMamoStatus.INVALID_INPUT
    assert "'prm'" in unknown.message
    negative = plan_ompl_mamo(level1_scene, 'rrt', -1.0, 0)
    assert negative.status is OmplMamoStatus.INVALID_INPUT
    assert 'budget' in negative.message
    assert plan_ompl_mamo(level1_scene, 'rrt', 5.0, -3).status is OmplMamoStatus.INVALID_INPUT


def test_blocked_pregrasp_gives_no_grasp_quickly() -> None:
    scene = load_reference_scene(CLEAR_SCENE)
    assert scene.pregrasp is not None
    blocker = scene.obstacles[0]
    px, py, _ = scene.pregrasp.position
    blocked = scene.with_poses(
        {blocker.id: blocker.pose.with_position(px, py, blocker.pose.position[2])}
    )
    began = time.monotonic()
    result = plan_ompl_mamo(blocked, 'rrt', 30.0, 0)
    assert result.status is OmplMamoStatus.NO_GRASP
    assert time.monotonic() - began < 15.0
    assert result.plan is None and result.simulations == 0


def test_budget_is_honoured(level1_scene: Scene) -> None:
    budget = 4.0
    began = time.monotonic()
    result = plan_ompl_mamo(level1_scene, 'kpiece', budget, 0)
    elapsed = time.monotonic() - began
    assert result.status is OmplMamoStatus.TIMEOUT
    assert elapsed <= budget + 1.0
    assert result.planning_time <= budget + 1.0
    assert result.plan is None


@pytest.fixture(scope='module')
def rrt_run() -> tuple[Scene, OmplMamoResult]:
    scene = load_reference_scene(CLEAR_SCENE)
    return scene, plan_ompl_mamo(scene, 'rrt', RRT_BUDGET, 0)


def test_rrt_plan_replays_in_a_fresh_validator(rrt_run: tuple[Scene, OmplMamoResult]) -> None:
    scene, result = rrt_run
    assert result.status is OmplMamoStatus.SUCCESS, result.message
    assert result.planning_time <= RRT_BUDGET + 1.0
    assert result.goal_checks >= 1 and result.simulations >= result.goal_checks
    plan = result.plan
    assert plan is not None and plan.algorithm == 'ompl_rrt' and plan.seed == 0
    step = plan.retrieval
    assert step is not None and len(plan.steps) == 1
    assert step.trajectory.arm_positions(0) == pytest.approx(HOME_ARM_POSITIONS)
    # every segment is a whole number of physics steps (no open-loop drift in replay)
    times = np.array([p.time_from_start for p in step.trajectory.points])
    steps = np.diff(times) * STEPS_PER_SECOND
    assert np.allclose(steps, np.round(steps), atol=1e-6)
    with Validator(scene) as validator:
        report = validator.simulate_plan(plan)
    assert report.ok, report.violations
    assert report.retrieved
    assert report.final_poses[scene.ooi_id].position[0] < 0.48


def test_same_seed_gives_the_same_plan(rrt_run: tuple[Scene, OmplMamoResult]) -> None:
    scene, first = rrt_run
    again = plan_ompl_mamo(scene, 'rrt', RRT_BUDGET, 0)
    assert again.status is OmplMamoStatus.SUCCESS
    assert again.plan == first.plan
    assert again.tree_states == first.tree_states


@pytest.mark.slow
def test_kpiece_plan_replays_in_a_fresh_validator() -> None:
    scene = load_reference_scene(CLEAR_SCENE)
    result = OmplAlgorithm('kpiece').solve(scene, 60.0, 2)
    assert result.status == 'SUCCESS', result.failure_reason
    assert result.plan is not None and result.plan.algorithm == 'ompl_kpiece'
    with Validator(scene) as validator:
        report = validator.simulate_plan(result.plan)
    assert report.ok and report.retrieved
