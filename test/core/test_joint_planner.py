"""RRT-Connect in toy joint spaces: paths around obstacles, resolution, determinism, budgets."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numpy.typing import NDArray

from m4m_core.deadline import Deadline
from m4m_core.planning.joint_planner import JointPlanner, JointPlannerOptions, JointSpace
from m4m_core.planning.status import PlanningStatus

FloatArray = NDArray[np.float64]


class WallChecker:
    """2-D toy world: a wall x in [-0.5, 0.5] blocking y < 1.5 (free only above it)."""

    def __init__(self) -> None:
        self.calls = 0

    def in_collision(self, q_batch: FloatArray) -> NDArray[np.bool_]:
        q = np.atleast_2d(q_batch)
        self.calls += len(q)
        return np.asarray((np.abs(q[:, 0]) <= 0.5) & (q[:, 1] < 1.5))

    def colliding_objects(self, q: FloatArray) -> frozenset[int]:
        return frozenset({1}) if bool(self.in_collision(q)[0]) else frozenset()


SPACE_2D = JointSpace(lower=(-2.0, -2.0), upper=(2.0, 2.0), continuous=(False, False))
START = np.array([-1.5, -1.5])
GOAL = np.array([1.5, -1.5])


def plan(seed: int, options: JointPlannerOptions | None = None, budget: float = 5.0):  # type: ignore[no-untyped-def]  # the return type is JointPlanner.plan's own
    planner = JointPlanner(SPACE_2D, options or JointPlannerOptions(max_extension=0.3))
    return planner.plan(START, GOAL, WallChecker(), Deadline(budget), np.random.default_rng(seed))


def test_finds_a_path_around_the_wall() -> None:
    result = plan(0)
    assert result.status is PlanningStatus.SUCCESS
    path = result.as_array()
    np.testing.assert_allclose(path[0], START)
    np.testing.assert_allclose(path[-1], GOAL)
    # The wall forces a detour above y = 1.5.
    assert path[:, 1].max() >= 1.5


def test_path_is_free_at_a_finer_resolution_than_checked() -> None:
    path = plan(1).as_array()
    checker = WallChecker()
    for a, b in itertools.pairwise(path):
        fine = SPACE_2D.interpolate(a, b, math.radians(0.1))
        assert not checker.in_collision(fine).any()
    assert SPACE_2D.within_limits(path)


def test_same_seed_same_path_and_different_seed_differs() -> None:
    first, again, other = plan(7), plan(7), plan(8)
    assert first.states == again.states
    assert first.states != other.states


def test_free_straight_segment_is_returned_directly() -> None:
    planner = JointPlanner(SPACE_2D)
    start, goal = np.array([-1.5, 1.8]), np.array([1.5, 1.8])
    result = planner.plan(start, goal, WallChecker(), Deadline(1.0), np.random.default_rng(0))
    assert result.status is PlanningStatus.SUCCESS
    assert len(result.states) == 2
    assert result.iterations == 0


def test_expired_deadline_gives_timeout() -> None:
    result = plan(0, budget=0.0)
    assert result.status is PlanningStatus.TIMEOUT
    assert result.states == ()


def test_iteration_limit_gives_no_path_when_goal_is_enclosed() -> None:
    class Enclosed(WallChecker):
        def in_collision(self, q_batch: FloatArray) -> NDArray[np.bool_]:
            q = np.atleast_2d(q_batch)
            ring = np.abs(np.linalg.norm(q - GOAL, axis=1) - 0.3) < 0.05
            return np.asarray(ring)

    planner = JointPlanner(SPACE_2D, JointPlannerOptions(max_iterations=200))
    result = planner.plan(START, GOAL, Enclosed(), Deadline(10.0), np.random.default_rng(0))
    assert result.status is PlanningStatus.NO_PATH
    assert result.iterations == 200


def test_a_per_query_iteration_limit_overrides_the_options() -> None:
    class Enclosed(WallChecker):
        def in_collision(self, q_batch: FloatArray) -> NDArray[np.bool_]:
            q = np.atleast_2d(q_batch)
            return np.asarray(np.abs(np.linalg.norm(q - GOAL, axis=1) - 0.3) < 0.05)

    planner = JointPlanner(SPACE_2D, JointPlannerOptions(max_iterations=200))
    rng = np.random.default_rng(0)
    limited = planner.plan(START, GOAL, Enclosed(), Deadline(10.0), rng, max_iterations=30)
    assert limited.status is PlanningStatus.NO_PATH and limited.iterations == 30
    bad = planner.plan(START, GOAL, Enclosed(), Deadline(10.0), rng, max_iterations=0)
    assert bad.status is PlanningStatus.INVALID_INPUT and 'max_iterations' in bad.message


@pytest.mark.parametrize(
    ('start', 'goal', 'reason'),
    [
        (np.array([0.0, 0.0]), GOAL, 'start is in collision'),
        (START, np.array([0.0, 0.0]), 'goal is in collision'),
        (np.array([-3.0, 0.0]), GOAL, 'start is out of limits'),
        (np.array([np.nan, 0.0]), GOAL, 'start must be 2 finite'),
    ],
)
def test_invalid_queries_are_rejected(start: FloatArray, goal: FloatArray, reason: str) -> None:
    planner = JointPlanner(SPACE_2D)
    result = planner.plan(start, goal, WallChecker(), Deadline(1.0), np.random.default_rng(0))
    assert result.status is PlanningStatus.INVALID_INPUT
    assert reason in result.message


def test_continuous_joint_takes_the_short_way_and_is_unwrapped() -> None:
    space = JointSpace(lower=(-1.0, -math.pi), upper=(1.0, math.pi), continuous=(False, True))

    class Free(WallChecker):
        def in_collision(self, q_batch: FloatArray) -> NDArray[np.bool_]:
            return np.zeros(len(np.atleast_2d(q_batch)), dtype=bool)

    planner = JointPlanner(space)
    start, goal = np.array([0.0, 3.0]), np.array([0.0, -3.0])
    result = planner.plan(start, goal, Free(), Deadline(1.0), np.random.default_rng(0))
    path = result.as_array()
    # Short way: +0.28 rad through π, not -6 rad; the end is the goal shifted by 2π.
    assert path[-1, 1] == pytest.approx(-3.0 + 2 * math.pi)
    assert np.abs(np.diff(path[:, 1])).max() < 0.3


def test_options_are_validated() -> None:
    with pytest.raises(ValueError, match='max_extension'):
        JointPlannerOptions(max_extension=0.0)
    with pytest.raises(ValueError, match='collision_step'):
        JointPlannerOptions(collision_step=-1.0)
    with pytest.raises(ValueError, match='same, non-zero length'):
        JointSpace(lower=(0.0,), upper=(1.0, 2.0), continuous=(False,))


class BatchRecorder(WallChecker):
    """The wall world, recording the size of every batch checked."""

    def __init__(self) -> None:
        super().__init__()
        self.batches: list[int] = []

    def in_collision(self, q_batch: FloatArray) -> NDArray[np.bool_]:
        self.batches.append(len(np.atleast_2d(q_batch)))
        return super().in_collision(q_batch)


@pytest.mark.parametrize(
    ('a', 'b'),
    [
        ((-1.5, 0.0), (1.5, 0.0)),  # hits the wall after about 57 states
        ((-0.55, 0.0), (1.5, 0.0)),  # hits it at the third state
        ((-0.5, 1.0), (1.5, 1.0)),  # starts in it
        ((-1.5, 1.6), (1.5, 1.6)),  # free above it
    ],
)
def test_an_extension_stops_at_its_first_colliding_state_checked_in_growing_batches(
    a: tuple[float, float], b: tuple[float, float]
) -> None:
    planner = JointPlanner(SPACE_2D, JointPlannerOptions(collision_step=math.radians(1.0)))
    states = SPACE_2D.interpolate(np.array(a), np.array(b), planner.options.collision_step)
    hits = np.flatnonzero(WallChecker().in_collision(states))
    recorder = BatchRecorder()
    reached_state, reached = planner._free_prefix(np.array(a), np.array(b), recorder)
    # The same answer as checking every state at once ...
    if hits.size == 0:
        assert reached
        np.testing.assert_array_equal(reached_state, states[-1])
    else:
        assert not reached
        if hits[0] == 0:
            assert reached_state is None
        else:
            assert reached_state is not None
            np.testing.assert_array_equal(reached_state, states[hits[0] - 1])
    # ... from batches of 2, 4, 8, ... states, the last one holding the first hit.
    expected = [2 * 2**k for k in range(len(recorder.batches))]
    expected[-1] = recorder.batches[-1]
    assert recorder.batches == expected
    checked = sum(recorder.batches)
    assert checked == len(states) if hits.size == 0 else checked <= 2 * hits[0] + 2
