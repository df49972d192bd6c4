"""Tests of the SelSim baseline: primitive lattice, relevant set on toy ports, real runs."""

from __future__ import annotations

import itertools
import math
import pickle
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pytest

from m4m_core.baselines.selsim import (
    LatticeOptions,
    PrimitiveLattice,
    SelSimPorts,
    plan_selsim,
    primitives,
)
from m4m_core.baselines.status import BaselineStatus
from m4m_core.bench.algorithms import ALGORITHMS
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, PlanStep
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.retrieval import RetrievalResult
from m4m_core.planning.status import PlanningStatus
from m4m_core.robot.pr2 import ARM_JOINTS, HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import Scene
from m4m_core.sim.constraints import Violation, ViolationKind
from m4m_core.sim.report import SimulationReport
from m4m_core.sim.validator import Validator

HOME = np.asarray(HOME_ARM_POSITIONS)
SPACE = JointSpace.pr2_right_arm()
MIDDLE = np.array(
    [
        0.0 if c else (lo + hi) / 2
        for lo, hi, c in zip(SPACE.lower, SPACE.upper, SPACE.continuous, strict=True)
    ]
)
"""A start state in the middle of the joint ranges (continuous joints at 0)."""


@pytest.fixture(scope='module')
def level1() -> Scene:
    return load_reference_scene('100000')


# The primitive lattice ---------------------------------------------------------------------


class Free:
    def in_collision(self, q_batch: np.ndarray) -> np.ndarray:
        return np.zeros(len(q_batch), dtype=bool)

    def colliding_objects(self, q: np.ndarray) -> frozenset[int]:
        return frozenset()


@dataclass
class Wall:
    """Joint 0 may not pass between ``low`` and ``high`` while joint 1 is below ``gate``."""

    low: float
    high: float
    gate: float

    def in_collision(self, q_batch: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(q_batch)
        return (q[:, 0] > self.low) & (q[:, 0] < self.high) & (q[:, 1] < self.gate)

    def colliding_objects(self, q: np.ndarray) -> frozenset[int]:
        return frozenset()


def test_the_reference_primitives() -> None:
    long_moves, short_moves = primitives(LatticeOptions())
    assert long_moves.shape == (8, 7) and short_moves.shape == (14, 7)
    assert np.allclose(np.abs(long_moves).max(axis=1), math.radians(7))
    assert np.all(np.count_nonzero(long_moves[:, 4:], axis=1) == 0)
    assert np.allclose(np.abs(short_moves).max(axis=1), math.radians(4))
    assert np.all(np.count_nonzero(short_moves, axis=1) == 1)


def assert_primitive_path(states: np.ndarray, goal: np.ndarray, options: LatticeOptions) -> None:
    assert np.allclose(states[-1], goal)
    steps = np.diff(states[:-1], axis=0)
    for step in steps:
        moved = np.flatnonzero(np.abs(step) > 1e-9)
        assert len(moved) == 1
        assert math.isclose(abs(step[moved[0]]), options.long_step) or math.isclose(
            abs(step[moved[0]]), options.short_step
        )
    assert np.max(np.abs(states[-1] - states[-2])) <= options.snap_radius + 1e-9


def test_lattice_paths_are_primitives_then_a_snap() -> None:
    options = LatticeOptions()
    lattice = PrimitiveLattice(SPACE, options)
    goal = MIDDLE + np.array([0.5, -0.3, 0.2, 0.3, 0.1, -0.2, 0.05])
    path = lattice.plan(MIDDLE, goal, Free(), Deadline(10), np.random.default_rng(0))
    assert path.status is PlanningStatus.SUCCESS, path.message
    assert_primitive_path(path.as_array(), goal, options)


def test_lattice_goes_around_an_obstacle() -> None:
    options = LatticeOptions()
    lattice = PrimitiveLattice(SPACE, options)
    goal = MIDDLE + np.array([0.6, 0.0, 0, 0, 0, 0, 0])
    wall = Wall(MIDDLE[0] + 0.2, MIDDLE[0] + 0.4, MIDDLE[1] + 0.1)
    path = lattice.plan(MIDDLE, goal, wall, Deadline(10), np.random.default_rng(0))
    assert path.status is PlanningStatus.SUCCESS, path.message
    states = path.as_array()
    assert_primitive_path(states, goal, options)
    dense = np.vstack(
        [lattice.space.interpolate(a, b, math.radians(1)) for a, b in itertools.pairwise(states)]
    )
    assert not np.any(wall.in_collision(dense))
    assert states[:, 1].max() >= wall.gate


# The relevant set on toy ports ----------------------------------------------------------------


def toy_trajectory() -> JointTrajectory:
    rows = [(HOME + d).tolist() for d in (0.0, 0.02, 0.0)]
    return JointTrajectory.from_arrays([0.0, 1.0, 2.0], rows, ARM_JOINTS)


@dataclass
class ToyPlanner:
    status: PlanningStatus = PlanningStatus.SUCCESS
    obstacles: list[frozenset[int]] = field(default_factory=list)

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: np.ndarray,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> RetrievalResult:
        self.obstacles.append(obstacle_ids)
        if self.status is not PlanningStatus.SUCCESS:
            return RetrievalResult(self.status, 'no grasp of the OoI')
        return RetrievalResult(self.status, 'ok', trajectory=toy_trajectory(), grasp_index=0)


@dataclass
class ScriptedTracker:
    """Tracking: ``first`` tilts, then ``second`` is shoved into an immovable, then ok."""

    scene: Scene
    first: int
    second: int
    fail_forever: bool = False
    runs: int = 0

    def run(self, steps: Sequence[PlanStep], *, stop_at_first: bool = False) -> SimulationReport:
        self.runs += 1
        poses = {o.id: o.pose for o in self.scene.objects}
        if self.runs == 1:
            tilt = Violation(ViolationKind.TILT, self.first, 1.0, 0, 'tilted')
            return SimulationReport((tilt,), poses, True, False, 1.0, 0.01, 240, True)
        if self.runs == 2 or self.fail_forever:
            immovable = self.scene.immovables[0].id
            hit = Violation(ViolationKind.IMMOVABLE_CONTACT, immovable, 1.0, 0, 'pushed')
            before = self.scene[self.second].pose
            poses[self.second] = Pose(
                (before.position[0] + 0.05, before.position[1], before.position[2]),
                before.orientation,
            )
            return SimulationReport((hit,), poses, True, False, 1.0, 0.01, 240, True)
        return SimulationReport((), poses, True, True, 1.0, 0.01, 240, False)


def test_the_relevant_set_grows_with_the_violating_object(level1: Scene) -> None:
    first, second = level1.movables[0].id, level1.movables[1].id
    planner = ToyPlanner()
    tracker = ScriptedTracker(level1, first, second)
    result = plan_selsim(level1, 10.0, 0, ports=SelSimPorts(planner, tracker))
    assert result.status is BaselineStatus.SUCCESS, result.message
    immovables = frozenset(o.id for o in level1.immovables)
    assert planner.obstacles == [
        immovables,
        immovables | {first},
        immovables | {first, second},
    ]
    assert result.relevant == (first, second)
    assert result.phases == 3
    assert len(result.plan.steps) == 1 and result.plan.retrieval is not None


def test_tracking_that_names_no_new_object_fails_naming_the_phase(level1: Scene) -> None:
    first, second = level1.movables[0].id, level1.movables[1].id
    tracker = ScriptedTracker(level1, first, second, fail_forever=True)
    result = plan_selsim(level1, 10.0, 0, ports=SelSimPorts(ToyPlanner(), tracker))
    assert result.status is BaselineStatus.FAILED
    assert 'tracking phase 3' in result.message
    assert result.relevant == (first, second)


def test_a_planning_failure_keeps_its_status_and_names_the_ooi(level1: Scene) -> None:
    tracker = ScriptedTracker(level1, 0, 0)
    planner = ToyPlanner(PlanningStatus.NO_GRASP)
    result = plan_selsim(level1, 10.0, 0, ports=SelSimPorts(planner, tracker))
    assert result.status is BaselineStatus.NO_GRASP
    assert f'object {level1.ooi_id} (OoI)' in result.message
    assert tracker.runs == 0


@pytest.mark.parametrize(
    ('name', 'value'),
    [('long_step', 0.0), ('long_joints', 8), ('epsilon', 0.5), ('max_expansions', 0)],
)
def test_bad_lattice_options_name_the_field(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        LatticeOptions(**{name: value})  # type: ignore[arg-type]  # a deliberately invalid value, of any type


# Real components --------------------------------------------------------------------------------


def test_level0_succeeds_replays_and_is_reproducible() -> None:
    scene = load_reference_scene('000000')
    first = plan_selsim(scene, 30.0, 0)
    assert first.status is BaselineStatus.SUCCESS, first.message
    assert first.relevant == () and first.phases == 1
    with Validator(scene) as validator:
        assert validator.simulate_plan(first.plan).ok
    again = plan_selsim(scene, 30.0, 0)
    assert again.plan == first.plan


def test_level1_small_budget_ends_within_the_budget(level1: Scene) -> None:
    budget = 1.0
    started = time.perf_counter()
    result = plan_selsim(level1, budget, 0)
    elapsed = time.perf_counter() - started
    assert result.status is not BaselineStatus.SUCCESS
    assert result.message
    assert elapsed <= budget + 1.0


def test_selsim_is_registered_with_a_picklable_factory() -> None:
    factory = pickle.loads(pickle.dumps(ALGORITHMS['selsim']))
    assert factory().name == 'selsim'
