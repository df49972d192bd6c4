"""Tests of the Dogar baseline: NGR bookkeeping, the backward search on toy ports, real runs."""

from __future__ import annotations

import math
import pickle
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pytest

from m4m_core.baselines.dogar import (
    DogarOptions,
    DogarPorts,
    closest_outside_cell,
    merge_regions,
    objects_to_rearrange,
    plan_dogar,
    returning_push,
    with_obstacles,
)
from m4m_core.baselines.status import BaselineStatus
from m4m_core.bench.algorithms import ALGORITHMS
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.planning.m4m.ports import RetrievalAttempt
from m4m_core.planning.ngr import NGR, NGROptions
from m4m_core.planning.push import PushCandidate, PushPlanResult
from m4m_core.planning.retrieval import RetrievalResult
from m4m_core.planning.status import PlanningStatus
from m4m_core.planning.trajectory import TimingOptions, profile
from m4m_core.robot.pr2 import ARM_JOINTS, HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.scene.shelf import INTERIOR_MAX, INTERIOR_MIN
from m4m_core.sim.report import PushOutcome, PushStatus, SimulationReport
from m4m_core.sim.validator import Validator

HOME = np.asarray(HOME_ARM_POSITIONS)


def column_region(scene: Scene, object_ids: Sequence[int]) -> NGR:
    """An NGR on the default grid: every voxel column under the objects' xy AABBs."""
    options = NGROptions()
    res = options.resolution
    origin = np.asarray(options.bounds_min) + res / 2
    shape = tuple(
        math.floor((hi - lo) / res + 1e-9)
        for lo, hi in zip(options.bounds_min, options.bounds_max, strict=True)
    )
    occupancy = np.zeros(shape, dtype=bool)
    for oid in object_ids:
        lower, upper = scene[oid].world_aabb()
        lo = np.maximum(np.floor((lower[:2] - origin[:2]) / res).astype(int), 0)
        hi = np.ceil((upper[:2] - origin[:2]) / res).astype(int) + 1
        occupancy[lo[0] : hi[0], lo[1] : hi[1], :] = True
    return NGR(occupancy, origin, res)


def aabb_gap(scene: Scene, a: int, b: int) -> float:
    """Distance between two objects' xy AABBs, metres (0 if they overlap)."""
    la, ua = scene[a].world_aabb()
    lb, ub = scene[b].world_aabb()
    gaps = np.maximum(0.0, np.maximum(la[:2] - ub[:2], lb[:2] - ua[:2]))
    return float(np.linalg.norm(gaps))


class NeverCollides:
    def object_collides(self, scene: Scene, object_id: int, pose: Pose) -> bool:
        return False


@dataclass
class BlocksBelowX:
    """Toy static world: every pose whose centre is below ``x`` collides."""

    x: float

    def object_collides(self, scene: Scene, object_id: int, pose: Pose) -> bool:
        return pose.position[0] < self.x


@pytest.fixture(scope='module')
def level1() -> Scene:
    return load_reference_scene('100000')


# NGR bookkeeping ------------------------------------------------------------------------------


def test_objects_to_rearrange_are_the_movables_overlapping_the_ngr(level1: Scene) -> None:
    target = level1.movables[0].id
    region = column_region(level1, [target])
    found = objects_to_rearrange(level1, region, frozenset())
    assert target in found
    for oid in found:
        assert level1[oid].is_movable
    for obj in level1.movables:
        if aabb_gap(level1, obj.id, target) > 0.03:
            assert obj.id not in found
    assert level1.ooi_id not in found
    assert target not in objects_to_rearrange(level1, region, frozenset({target}))


def test_a_rearranged_object_becomes_an_obstacle_at_its_initial_pose(level1: Scene) -> None:
    target = level1.movables[0].id
    moved = level1.with_poses({target: level1[target].pose.with_position(0.6, -0.3, 0.9)})
    obstacles = with_obstacles(level1, frozenset({target}))
    assert obstacles[target].kind is ObjectKind.IMMOVABLE
    assert obstacles[target].pose == level1[target].pose != moved[target].pose
    assert target in {o.id for o in obstacles.immovables}
    others = [o for o in level1.objects if o.id != target]
    assert all(obstacles[o.id] == o for o in others)


def test_target_is_the_closest_grid_cell_outside_the_ngr(level1: Scene) -> None:
    target = level1.movables[0].id
    region = column_region(level1, [target])
    cell = closest_outside_cell(level1, target, region, NeverCollides(), 0.01, 0.6)
    assert cell is not None
    obj = level1[target]
    x, y, z = obj.pose.position
    assert region.is_outside(obj, obj.pose.with_position(cell[0], cell[1], z))
    for value in cell:
        assert abs(value / 0.01 - round(value / 0.01)) < 1e-6
    best = math.dist(cell, (x, y))
    # Brute force: no grid cell inside the interior strictly closer is outside the region.
    reach = math.ceil(best / 0.01) + 1
    for i in range(round(x / 0.01) - reach, round(x / 0.01) + reach + 1):
        for j in range(round(y / 0.01) - reach, round(y / 0.01) + reach + 1):
            cx, cy = i * 0.01, j * 0.01
            inside_shelf = INTERIOR_MIN[0] <= cx <= INTERIOR_MAX[0]
            inside_shelf = inside_shelf and INTERIOR_MIN[1] <= cy <= INTERIOR_MAX[1]
            if not inside_shelf or math.dist((cx, cy), (x, y)) >= best - 1e-9:
                continue
            assert not region.is_outside(obj, obj.pose.with_position(cx, cy, z))


def test_target_cell_avoids_the_static_world(level1: Scene) -> None:
    target = level1.movables[0].id
    region = column_region(level1, [target])
    free = closest_outside_cell(level1, target, region, NeverCollides(), 0.01, 0.6)
    assert free is not None
    wall = BlocksBelowX(free[0] + 0.005)
    blocked = closest_outside_cell(level1, target, region, wall, 0.01, 0.6)
    assert blocked is not None
    assert blocked[0] >= wall.x
    assert math.dist(blocked, level1[target].pose.position[:2]) >= math.dist(
        free, level1[target].pose.position[:2]
    )
    assert closest_outside_cell(level1, target, region, BlocksBelowX(10.0), 0.01, 0.6) is None


def test_merged_regions_are_the_union_and_grids_must_match(level1: Scene) -> None:
    a, b = level1.movables[0].id, level1.movables[1].id
    merged = merge_regions(column_region(level1, [a]), column_region(level1, [b]))
    expected = column_region(level1, [a, b]).occupancy
    assert np.array_equal(merged.occupancy, expected)
    other = NGR(np.zeros((3, 3, 3), dtype=bool), np.zeros(3), 0.01)
    with pytest.raises(ValueError, match='different grids'):
        merge_regions(merged, other)


def toy_candidate(object_id: int, goal: tuple[float, float]) -> PushCandidate:
    waypoints = np.vstack([HOME, HOME + 0.05, HOME + 0.1, HOME + 0.05])
    trajectory, _ = profile(waypoints)
    return PushCandidate(object_id, trajectory, waypoints, 1, 2, ((0.5, -0.5, 0.8),), goal)


def test_a_returning_push_ends_where_its_approach_started() -> None:
    states, step = returning_push(toy_candidate(7, (0.6, -0.5)), TimingOptions())
    assert np.allclose(states[0], HOME) and np.allclose(states[-1], HOME)
    assert np.allclose(step.trajectory.arm_positions(len(step.trajectory.points) - 1), HOME)
    assert step.kind is StepKind.PUSH and step.object_id == 7


@pytest.mark.parametrize(
    ('name', 'value'),
    [
        ('goal_sigma', -0.1),
        ('pushes_per_object', 0),
        ('cell_resolution', 0.0),
        ('search_radius', math.inf),
        ('retrieval_attempts', -1),
    ],
)
def test_bad_options_name_the_field(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        DogarOptions(**{name: value})  # type: ignore[arg-type]  # a deliberately invalid value, of any type


# The backward search on toy ports --------------------------------------------------------------


def toy_retrieval_trajectory() -> JointTrajectory:
    rows = [(HOME + d).tolist() for d in (0.0, 0.02, 0.04)]
    return JointTrajectory.from_arrays([0.0, 1.0, 2.0], rows, ARM_JOINTS)


@dataclass
class ToyRetrieval:
    calls: list[frozenset[int]] = field(default_factory=list)

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: np.ndarray,
        deadline: object,
        rng: np.random.Generator,
    ) -> RetrievalResult:
        self.calls.append(obstacle_ids)
        return RetrievalResult(
            PlanningStatus.SUCCESS, 'ok', trajectory=toy_retrieval_trajectory(), grasp_index=0
        )


@dataclass
class ToyRegions:
    """π̂ sweeps over ``first``; every push sweeps over ``second``."""

    scene: Scene
    first: int
    second: int

    def retrieval_region(self, scene: Scene, retrieval: RetrievalAttempt) -> NGR:
        return column_region(self.scene, [self.first])

    def trajectory_region(self, scene: Scene, states: np.ndarray) -> NGR:
        return column_region(self.scene, [self.second])


@dataclass
class ToyPushPlanner:
    calls: list[tuple[Scene, int, tuple[float, float]]] = field(default_factory=list)

    def plan_push(
        self,
        scene: Scene,
        object_id: int,
        path: Sequence[tuple[float, float]],
        q_start: np.ndarray,
        rng: np.random.Generator,
        deadline: object,
    ) -> PushPlanResult:
        goal = (float(path[-1][0]), float(path[-1][1]))
        self.calls.append((scene, object_id, goal))
        return PushPlanResult(object_id, toy_candidate(object_id, goal))


@dataclass
class ToySimulator:
    """Pushes put the object at the planner's last goal; every plan replays."""

    planner: ToyPushPlanner
    scene: Scene
    plans: list[list[PlanStep]] = field(default_factory=list)

    def simulate_push(
        self,
        scene_poses: Mapping[int, Pose],
        arm_start: Sequence[float],
        trajectory: JointTrajectory,
        pushed_object_id: int,
    ) -> PushOutcome:
        _, _, goal = self.planner.calls[-1]
        before = scene_poses[pushed_object_id]
        poses = dict(scene_poses)
        poses[pushed_object_id] = before.with_position(goal[0], goal[1], before.position[2])
        moved = math.dist(goal, before.position[:2])
        return PushOutcome(PushStatus.VALID, (), poses, moved, 1.0, 0.01)

    def run(self, steps: Sequence[PlanStep], *, stop_at_first: bool = False) -> SimulationReport:
        self.plans.append(list(steps))
        poses = {o.id: o.pose for o in self.scene.objects}
        return SimulationReport((), poses, True, True, 1.0, 0.01, 240, False)


def two_movable_scene(level1: Scene) -> tuple[Scene, int, int]:
    """The level-1 scene keeping its two movables farthest apart."""
    ids = [o.id for o in level1.movables]
    a, b = max(((p, q) for p in ids for q in ids if p < q), key=lambda pq: aabb_gap(level1, *pq))
    kept = [o for o in level1.objects if not o.is_movable or o.id in (a, b)]
    return level1.with_objects(kept), a, b


def test_backward_search_orders_pushes_and_treats_rearranged_objects_as_obstacles(
    level1: Scene,
) -> None:
    scene, first, second = two_movable_scene(level1)
    planner = ToyPushPlanner()
    simulator = ToySimulator(planner, scene)
    ports = DogarPorts(
        ToyRetrieval(), ToyRegions(scene, first, second), planner, simulator, NeverCollides()
    )
    result = plan_dogar(scene, 30.0, 0, DogarOptions(goal_sigma=0.0), ports=ports)
    assert result.status is BaselineStatus.SUCCESS, result.message
    # Search order: the object in π̂'s NGR, then the one in its push's sweep.
    assert [oid for _, oid, _ in planner.calls] == [first, second]
    first_scene, _, first_goal = planner.calls[0]
    assert first_scene[first].kind is ObjectKind.MOVABLE
    assert column_region(scene, [first]).is_outside(
        scene[first], scene[first].pose.with_position(*first_goal, scene[first].pose.position[2])
    )
    second_scene, _, second_goal = planner.calls[1]
    assert second_scene[first].kind is ObjectKind.IMMOVABLE
    assert second_scene[first].pose == scene[first].pose
    merged = merge_regions(column_region(scene, [first]), column_region(scene, [second]))
    assert merged.is_outside(
        scene[second],
        scene[second].pose.with_position(*second_goal, scene[second].pose.position[2]),
    )
    # Execution order is the reverse of the search order, then the retrieval π̂.
    steps = result.plan.steps
    assert [s.kind for s in steps] == [StepKind.PUSH, StepKind.PUSH, StepKind.RETRIEVE]
    assert [s.object_id for s in steps[:2]] == [second, first]
    assert steps[2].trajectory == toy_retrieval_trajectory()
    assert simulator.plans[-1] == list(steps)
    assert result.pushes == 2 and result.pushes_simulated == 2


def test_no_movable_in_the_ngr_gives_just_the_retrieval(level1: Scene) -> None:
    scene, _, _ = two_movable_scene(level1)
    planner = ToyPushPlanner()
    far = scene.ooi_id  # π̂'s NGR covers only the OoI: no movable overlaps it
    ports = DogarPorts(
        ToyRetrieval(),
        ToyRegions(scene, far, far),
        planner,
        ToySimulator(planner, scene),
        NeverCollides(),
    )
    result = plan_dogar(scene, 10.0, 0, ports=ports)
    assert result.status is BaselineStatus.SUCCESS
    assert [s.kind for s in result.plan.steps] == [StepKind.RETRIEVE]
    assert planner.calls == []


# Real components --------------------------------------------------------------------------------


def test_level0_succeeds_replays_and_is_reproducible() -> None:
    scene = load_reference_scene('000000')
    first = plan_dogar(scene, 30.0, 0)
    assert first.status is BaselineStatus.SUCCESS, first.message
    assert first.pushes == 0 and first.plan.retrieval is not None
    with Validator(scene) as validator:
        assert validator.simulate_plan(first.plan).ok
    again = plan_dogar(scene, 30.0, 0)
    assert again.plan == first.plan


def test_level1_small_budget_fails_within_the_budget(level1: Scene) -> None:
    budget = 3.0
    started = time.perf_counter()
    result = plan_dogar(level1, budget, 0)
    elapsed = time.perf_counter() - started
    assert result.status is not BaselineStatus.SUCCESS
    assert result.message
    assert elapsed <= budget + 1.0
    assert result.planning_time <= budget + 1.0


def test_dogar_is_registered_with_a_picklable_factory() -> None:
    factory = pickle.loads(pickle.dumps(ALGORITHMS['dogar']))
    assert factory().name == 'dogar'
