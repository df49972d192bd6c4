"""Level joint paths for the PR2 arm: the grasp frame's tilt, checked by forward kinematics."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numpy.typing import NDArray

from m4m_core.deadline import Deadline
from m4m_core.planning.joint_planner import JointPlanner, JointSpace
from m4m_core.planning.level_planner import LevelPlanner, LevelPlannerOptions, tilt
from m4m_core.planning.status import PlanningStatus
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import GRASP_FRAME, HOME_ARM_POSITIONS

FloatArray = NDArray[np.float64]
ARM = default_arm()
SPACE = JointSpace.pr2_right_arm()
TOLERANCE = math.radians(5.0)
WALL_TOP = 1.05


class GraspFrameWall:
    """A toy world: the grasp frame may not enter the slab 0.55 < x < 0.65 m below z = 1.05 m."""

    def in_collision(self, q_batch: FloatArray) -> NDArray[np.bool_]:
        position = ARM.fk(np.atleast_2d(q_batch), GRASP_FRAME)[:, :3, 3]
        inside = (np.abs(position[:, 0] - 0.6) < 0.05) & (position[:, 2] < WALL_TOP)
        return np.asarray(inside)

    def colliding_objects(self, q: FloatArray) -> frozenset[int]:
        return frozenset({1}) if bool(self.in_collision(q)[0]) else frozenset()


def level_state(planner: LevelPlanner, x: float, seed: int) -> FloatArray:
    """A level arm state, clear of the wall, with the grasp frame within 5 cm of `x`."""
    start = np.asarray(HOME_ARM_POSITIONS)
    rng = np.random.default_rng(seed)
    for _ in range(200):
        q = start + rng.normal(0.0, 0.4, 7)
        q = np.clip(q, np.where(SPACE.continuous, -np.inf, SPACE.lower), SPACE.upper)
        projected = planner.project(q)
        if projected is None:
            continue
        x_now = ARM.fk(projected, GRASP_FRAME)[0, 3]
        if abs(x_now - x) < 0.05 and not GraspFrameWall().in_collision(projected)[0]:
            return projected
    msg = f'no level state near x = {x}'
    raise AssertionError(msg)


@pytest.fixture(scope='module')
def query() -> tuple[LevelPlanner, FloatArray, FloatArray]:
    planner = LevelPlanner(ARM, GRASP_FRAME, SPACE)
    return planner, level_state(planner, 0.42, 1), level_state(planner, 0.72, 2)


def test_projection_levels_the_grasp_frame_within_the_limits() -> None:
    planner = LevelPlanner(ARM, GRASP_FRAME, SPACE)
    rng = np.random.default_rng(0)
    projected = [planner.project(SPACE.sample(rng)) for _ in range(40)]
    found = np.array([q for q in projected if q is not None])
    assert len(found) >= 30
    assert (tilt(ARM, found, GRASP_FRAME) <= TOLERANCE / 2 + 1e-9).all()
    assert all(SPACE.within_limits(q) for q in found)


def test_the_path_crosses_the_wall_keeping_the_frame_level(query) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    planner, start, goal = query
    wall = GraspFrameWall()
    result = planner.plan(start, goal, wall, Deadline(60.0), np.random.default_rng(3), 400)
    assert result.status is PlanningStatus.SUCCESS, result.message
    path = result.as_array()
    np.testing.assert_allclose(path[0], start)
    np.testing.assert_allclose(SPACE.difference(goal, path[-1]), 0.0, atol=1e-9)
    fine = np.vstack(
        [SPACE.interpolate(a, b, math.radians(0.25)) for a, b in itertools.pairwise(path)]
    )
    assert not wall.in_collision(fine).any()
    assert tilt(ARM, fine, GRASP_FRAME).max() <= TOLERANCE
    assert SPACE.within_limits(fine)
    # The frame passed over the wall's top, not through it.
    assert ARM.fk(fine, GRASP_FRAME)[:, 2, 3].max() >= WALL_TOP


def test_an_unconstrained_path_of_the_same_query_tilts_the_frame(query) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    # So the level path's bound comes from the planner, not from the query.
    _planner, start, goal = query
    free = JointPlanner(SPACE).plan(
        start, goal, GraspFrameWall(), Deadline(60.0), np.random.default_rng(3)
    )
    assert free.status is PlanningStatus.SUCCESS
    path = free.as_array()
    fine = np.vstack(
        [SPACE.interpolate(a, b, math.radians(0.25)) for a, b in itertools.pairwise(path)]
    )
    assert tilt(ARM, fine, GRASP_FRAME).max() > TOLERANCE


def test_same_seed_same_path(query) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    planner, start, goal = query
    paths = [
        planner.plan(start, goal, GraspFrameWall(), Deadline(60.0), np.random.default_rng(7), 400)
        for _ in range(2)
    ]
    assert paths[0].status is PlanningStatus.SUCCESS
    assert paths[0].states == paths[1].states


def test_a_tilted_start_or_a_spent_budget_is_refused(query) -> None:  # type: ignore[no-untyped-def]  # the fixture argument is typed where the fixture is built
    planner, start, goal = query
    tilted = start.copy()
    tilted[4] += 0.6  # forearm roll: about 34° of tilt here
    assert tilt(ARM, tilted, GRASP_FRAME)[0] > TOLERANCE
    refused = planner.plan(
        tilted, goal, GraspFrameWall(), Deadline(5.0), np.random.default_rng(0), 10
    )
    assert refused.status is PlanningStatus.INVALID_INPUT
    assert 'start' in refused.message and 'tilts' in refused.message
    spent = planner.plan(
        start, goal, GraspFrameWall(), Deadline(0.0), np.random.default_rng(0), 10
    )
    assert spent.status is PlanningStatus.TIMEOUT


@pytest.mark.parametrize(
    ('field', 'value'),
    [
        ('tolerance', 0.0),
        ('tolerance', math.pi / 2),
        ('step', -0.1),
        ('projection_iterations', 0),
        ('damping', float('nan')),
    ],
)
def test_options_are_validated(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        LevelPlannerOptions(**{field: value})  # type: ignore[arg-type]  # a deliberately invalid value, of any type
