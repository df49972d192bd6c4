"""Conflict-Based Search on hand-checked toy shelves, real level-3 scenes and limits."""

from __future__ import annotations

import math
import statistics

import pytest
from mapf_toys import CorridorNgr, DiscWorld, Rect, column_world, problem_of, toy_shelf

from m4m_core.deadline import Deadline
from m4m_core.errors import OptionsError
from m4m_core.geometry import Pose
from m4m_core.mapf import (
    CbsOptions,
    ConstraintKind,
    InvalidProblemError,
    MapfProblem,
    MapfStatus,
    solve,
    validate_solution,
)
from m4m_core.mapf.geometry_cache import GeometryCache
from m4m_core.mapf.scene_adapter import SceneCollisionModel
from m4m_core.scene.library import load_reference_scene, reference_scene_ids

STRIP = Rect(0.4, 1.2, -0.52, -0.48)
"""A horizontal NGR strip 4 cm wide around y = -0.50."""

NO_PROXIMITY = CbsOptions(proximity_cost=False)

TRAP = [
    Rect(0.4, 0.685, -0.9, -0.1),
    Rect(0.715, 1.2, -0.9, -0.1),
    Rect(0.4, 1.2, -1.0, -0.535),
    Rect(0.4, 1.2, -0.465, 0.0),
]
"""Walls boxing in a disc at (0.70, -0.50) on the STRIP: it cannot leave the NGR."""


def test_single_agent_leaves_the_strip_in_four_steps() -> None:
    world = DiscWorld({7: 0.012}, ngr=[STRIP])
    problem = problem_of({7: (0.70, -0.50)})
    result = solve(problem, world, world, NO_PROXIMITY)
    assert result.status is MapfStatus.SUCCESS
    (path,) = result.paths
    # 2 cm half strip + 1.2 cm radius: 4 cells of 1 cm, each costing 1000.
    assert path.duration == 4
    assert result.sum_of_costs == pytest.approx(4000.0)
    assert path.cells[0] == (70, -50)
    assert abs(path.cells[-1][1] + 50) == 4
    assert result.moved_agents == (7,)
    validate_solution(problem, result.paths, world, world)


def test_proximity_cost_steers_away_from_a_wall() -> None:
    world = DiscWorld({7: 0.012}, [Rect(0.4, 1.2, -0.44, -0.30)], [STRIP])
    problem = problem_of({7: (0.70, -0.50)})
    result = solve(problem, world, world)
    (path,) = result.paths
    assert path.cells == ((70, -50), (70, -51), (70, -52), (70, -53), (70, -54))
    # Clearance at y: (-0.44 - y) - 0.012; step cost (1 + 2^(1 - d / 0.15)) x 1000.
    expected = sum(
        1000.0 * (1.0 + 2.0 ** (1.0 - ((-0.44 - y) - 0.012) / 0.15))
        for y in (-0.51, -0.52, -0.53, -0.54)
    )
    assert result.sum_of_costs == pytest.approx(expected, rel=1e-12)
    assert path.cost == pytest.approx(expected, rel=1e-12)


def test_an_agent_outside_the_ngr_does_not_move() -> None:
    world = DiscWorld({1: 0.012, 2: 0.012}, ngr=[STRIP])
    problem = problem_of({1: (0.70, -0.50), 2: (0.803, -0.404)})
    result = solve(problem, world, world, NO_PROXIMITY)
    assert result.path(2).cells == ((80, -40),)
    assert result.path(2).cost == 0.0
    assert result.path(2).final_pose == problem.agent(2).start
    assert result.moved_agents == (1,)


@pytest.mark.parametrize(
    'options',
    [NO_PROXIMITY, CbsOptions.optimal(proximity_cost=False)],
    ids=['reference', 'optimal'],
)
def test_a_blocking_agent_makes_way(options: CbsOptions) -> None:
    world = column_world()
    problem = problem_of({1: (0.70, -0.52), 2: (0.70, -0.49)})
    result = solve(problem, world, world, options)
    assert result.status is MapfStatus.SUCCESS
    validate_solution(problem, result.paths, world, world)
    assert result.sum_of_costs == pytest.approx(6000.0)
    assert result.path(1).cells[-1] == (70, -49)
    assert result.path(2).cells[-1] == (70, -46)
    assert result.moved_agents == (1, 2)


def test_contact_present_at_the_start_is_ignored() -> None:
    world = DiscWorld({1: 0.012, 2: 0.012}, ngr=[STRIP])
    # Overlapping discs, both outside the NGR: neither has to move.
    problem = problem_of({1: (0.70, -0.60), 2: (0.71, -0.60)})
    result = solve(problem, world, world)
    assert result.status is MapfStatus.SUCCESS
    assert result.moved_agents == ()
    assert result.sum_of_costs == 0.0
    validate_solution(problem, result.paths, world, world)


def test_a_trapped_agent_is_named_in_no_solution() -> None:
    world = DiscWorld({1: 0.012, 4: 0.012}, TRAP, [STRIP])
    problem = problem_of({1: (0.90, -0.70), 4: (0.70, -0.50)})
    result = solve(problem, world, world)
    assert result.status is MapfStatus.NO_SOLUTION
    assert result.failed_agent == 4
    assert 'agent 4' in result.message
    assert not result
    assert result.paths == ()


def test_the_goal_cost_is_the_cheapest_way_out_of_the_ngr() -> None:
    world = column_world()
    problem = problem_of({1: (0.70, -0.52), 2: (0.70, -0.49)})
    cache = GeometryCache(problem, world, world, NO_PROXIMITY)
    # Agent 1 (r 1.2 cm) is clear of the NGR y in [-0.53, -0.51] from y = -0.49 up; the column
    # is closed below y = -0.53 and one disc wide, so its only way out is up, 1000 a cell.
    assert [cache.goal_cost(1, (70, j)) for j in (-53, -52, -51, -50, -49, -40)] == [
        4000.0,
        3000.0,
        2000.0,
        1000.0,
        0.0,
        0.0,
    ]
    assert cache.goal_cost(1, None) == 0.0
    assert cache.goal_cost(2, (70, -49)) == 0.0  # agent 2 starts outside the NGR


def test_no_way_out_of_the_ngr_costs_infinity() -> None:
    world = DiscWorld({4: 0.012}, TRAP, [STRIP])
    cache = GeometryCache(problem_of({4: (0.70, -0.50)}), world, world, NO_PROXIMITY)
    assert cache.goal_cost(4, (70, -50)) == math.inf
    assert cache.goal_cost(4, (70, -51)) == math.inf


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_the_goal_heuristic_keeps_the_optimum_and_expands_fewer_states(seed: int) -> None:
    problem, world = toy_shelf(seed, n_agents=6)
    plain = solve(problem, world, world, CbsOptions.optimal())
    informed = solve(
        problem, world, world, CbsOptions.optimal(goal_heuristic=True, goal_heuristic_after=0)
    )
    assert plain.status is informed.status is MapfStatus.SUCCESS
    validate_solution(problem, informed.paths, world, world)
    assert informed.sum_of_costs == pytest.approx(plain.sum_of_costs, rel=1e-12)
    assert informed.low_level_expansions < plain.low_level_expansions / 2


@pytest.mark.parametrize('after', [0, 3])
def test_the_goal_heuristic_keeps_the_optimum_through_conflicts(after: int) -> None:
    world = column_world()
    problem = problem_of({1: (0.70, -0.52), 2: (0.70, -0.49)})
    options = CbsOptions.optimal(goal_heuristic=True, goal_heuristic_after=after)
    result = solve(problem, world, world, options)
    assert result.status is MapfStatus.SUCCESS
    assert result.high_level_expansions > 0
    validate_solution(problem, result.paths, world, world)
    assert result.sum_of_costs == pytest.approx(
        solve(problem, world, world, CbsOptions.optimal()).sum_of_costs, rel=1e-12
    )


def test_a_start_off_the_floor_is_invalid_input() -> None:
    world = DiscWorld({3: 0.012}, ngr=[STRIP])
    result = solve(problem_of({3: (0.40, -0.50)}), world, world)
    assert result.status is MapfStatus.INVALID_INPUT
    assert result.failed_agent == 3
    assert 'agent 3' in result.message


def test_options_are_validated() -> None:
    with pytest.raises(OptionsError, match=r'^CbsOptions.focal_weight must be >= 1, got 0.5'):
        CbsOptions(focal_weight=0.5)
    with pytest.raises(OptionsError, match=r'^CbsOptions.proximity_scale must be > 0 m, got 0.0'):
        CbsOptions(proximity_scale=0.0)
    with pytest.raises(OptionsError, match=r'^CbsOptions.max_expansions must be >= 1, got 0'):
        CbsOptions(max_expansions=0)
    with pytest.raises(OptionsError, match=r'^CbsOptions.max_low_level_expansions must be >= 1'):
        CbsOptions(max_low_level_expansions=0)
    with pytest.raises(OptionsError, match=r'^CbsOptions.goal_heuristic_after must be >= 0'):
        CbsOptions(goal_heuristic_after=-1)
    with pytest.raises(InvalidProblemError, match='duplicate agent id 2'):
        MapfProblem.of([(2, Pose()), (2, Pose())])


def test_fifteen_toy_objects_solve_quickly() -> None:
    elapsed = []
    for seed in range(10):
        problem, world = toy_shelf(seed)
        result = solve(problem, world, world, CbsOptions(), Deadline(30.0))
        assert result.status is MapfStatus.SUCCESS, (seed, result.message)
        validate_solution(problem, result.paths, world, world)
        assert result.moved_agents
        elapsed.append(result.elapsed)
    assert statistics.median(elapsed) < 1.0


def test_the_same_input_gives_the_same_result() -> None:
    problem, world = toy_shelf(5)
    first = solve(problem, world, world)
    second = solve(problem, world, world)
    assert first.status is MapfStatus.SUCCESS
    assert first.paths == second.paths
    assert first.sum_of_costs == second.sum_of_costs
    assert first.high_level_expansions == second.high_level_expansions
    assert first.low_level_expansions == second.low_level_expansions
    assert first.high_level_expansions > 0


@pytest.mark.parametrize('budget', [0.05, 0.3])
def test_the_deadline_is_honoured(budget: float) -> None:
    # Optimal CBS needs far longer than this on a 15-object shelf (seed 0: > 30 s).
    # Alone, the search checks its deadline at least every 16 ms here and overruns by < 2 ms;
    # the slack covers a 2-core CI machine that also runs another test worker and its
    # simulation pools, where the process can wait for a core (an overrun of 0.11 s was seen).
    slack = 0.5
    problem, world = toy_shelf(0)
    result = solve(problem, world, world, CbsOptions.optimal(), Deadline(budget))
    assert result.status is MapfStatus.TIMEOUT
    assert result.elapsed <= budget + slack
    limited = solve(problem, world, world, CbsOptions.optimal(time_limit=budget))
    assert limited.status is MapfStatus.TIMEOUT
    assert limited.elapsed <= budget + slack


def test_the_expansion_limit_ends_the_search_the_same_way_every_time() -> None:
    problem, world = toy_shelf(0)
    options = CbsOptions.optimal(max_expansions=7, time_limit=1e6)
    runs = [solve(problem, world, world, options) for _ in range(2)]
    for result in runs:
        assert result.status is MapfStatus.TIMEOUT
        assert result.high_level_expansions == 7
        assert '7 expansions' in result.message
        assert not result.paths
    assert runs[0].low_level_expansions == runs[1].low_level_expansions


def test_the_low_level_limit_ends_the_search_the_same_way_every_time() -> None:
    problem, world = toy_shelf(0)
    unlimited = solve(problem, world, world, CbsOptions.optimal(time_limit=1e6))
    assert unlimited.high_level_expansions >= 2
    # Enough for the root's searches, not for every child the unlimited search needed.
    root_only = unlimited.low_level_expansions // 2
    options = CbsOptions.optimal(max_low_level_expansions=root_only, time_limit=1e6)
    runs = [solve(problem, world, world, options) for _ in range(2)]
    for result in runs:
        assert result.status is MapfStatus.TIMEOUT
        assert f'{root_only} low-level expansions' in result.message
        assert result.low_level_expansions >= root_only
        assert result.high_level_expansions < unlimited.high_level_expansions
    assert runs[0].low_level_expansions == runs[1].low_level_expansions


def test_a_focal_weight_bounds_the_cost() -> None:
    for seed in (1, 2):
        problem, world = toy_shelf(seed, n_agents=6)
        exact = solve(problem, world, world, CbsOptions.optimal())
        bounded = solve(problem, world, world, CbsOptions.optimal(focal_weight=1.5))
        assert exact.status is bounded.status is MapfStatus.SUCCESS
        validate_solution(problem, bounded.paths, world, world)
        assert exact.sum_of_costs <= bounded.sum_of_costs * (1 + 1e-12)
        assert bounded.sum_of_costs <= 1.5 * exact.sum_of_costs


def test_vertex_and_disjunctive_constraints_agree_on_the_optimum() -> None:
    world = column_world()
    problem = problem_of({1: (0.70, -0.52), 2: (0.70, -0.49)})
    costs = {
        kind: solve(problem, world, world, CbsOptions.optimal(constraint_kind=kind)).sum_of_costs
        for kind in (ConstraintKind.VERTEX, ConstraintKind.DISJUNCTIVE)
    }
    assert costs[ConstraintKind.VERTEX] == pytest.approx(costs[ConstraintKind.DISJUNCTIVE])
    assert math.isfinite(costs[ConstraintKind.VERTEX])


def test_level_3_reference_scenes_solve_quickly_with_fcl() -> None:
    elapsed = []
    moved = 0
    for scene_id in reference_scene_ids(15)[:12]:
        scene = load_reference_scene(scene_id)
        model = SceneCollisionModel(scene)
        ngr = CorridorNgr(scene, 0.10)
        problem = MapfProblem.from_scene(scene)
        result = solve(problem, model, ngr, CbsOptions(), Deadline(30.0))
        assert result.status is MapfStatus.SUCCESS, (scene_id, result.message)
        validate_solution(problem, result.paths, model, ngr)
        for agent in problem.agents:
            if not ngr.is_outside(agent.id, agent.start):
                assert agent.id in result.moved_agents
        moved += len(result.moved_agents)
        elapsed.append(result.elapsed)
    assert moved > 0
    assert statistics.median(elapsed) < 1.0
