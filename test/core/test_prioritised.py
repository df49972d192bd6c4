"""Prioritised planning, the MAPF fallback: solutions checked by the independent validator."""

from __future__ import annotations

from typing import Any

import pytest
from mapf_toys import CorridorNgr, DiscWorld, Rect, column_world, problem_of, toy_shelf

from m4m_core.deadline import Deadline
from m4m_core.mapf import CbsOptions, MapfProblem, MapfStatus, validate_solution
from m4m_core.mapf.geometry_cache import GeometryCache
from m4m_core.mapf.low_level import plan_path
from m4m_core.mapf.prioritised import PrioritisedOptions, solve_prioritised
from m4m_core.mapf.scene_adapter import SceneCollisionModel
from m4m_core.planning.m4m.stages import CbsRearrangement
from m4m_core.planning.push_room import PushRoomOptions
from m4m_core.scene.library import load_reference_scene

NO_PROXIMITY = CbsOptions(proximity_cost=False)


def test_a_reserved_path_is_avoided_all_along() -> None:
    # Agent 1 climbs out of the column; agent 2 above it, outside the NGR, would stay put
    # but has to climb ahead of agent 1's reserved path.
    world = column_world()
    problem = problem_of({1: (0.70, -0.52), 2: (0.70, -0.49)})
    cache = GeometryCache(problem, world, world, NO_PROXIMITY)
    first = plan_path(1, cache, (), NO_PROXIMITY, Deadline(5.0))
    alone = plan_path(2, cache, (), NO_PROXIMITY, Deadline(5.0))
    assert first.cells is not None and alone.cells is not None
    assert len(alone.cells) == 1  # nothing to avoid: it stays
    second = plan_path(2, cache, (), NO_PROXIMITY, Deadline(5.0), reserved=((1, first.cells),))
    assert second.cells is not None and len(second.cells) > 1
    paths = solve_prioritised(
        problem, world, world, NO_PROXIMITY, PrioritisedOptions(), Deadline(5.0)
    ).paths
    validate_solution(problem, paths, world, world)


def test_toy_shelves_are_solved_and_every_solution_is_valid() -> None:
    solved = 0
    for seed in range(10):
        problem, world = toy_shelf(seed)
        result = solve_prioritised(
            problem, world, world, CbsOptions(), PrioritisedOptions(), Deadline(30.0)
        )
        if result.status is MapfStatus.SUCCESS:
            validate_solution(problem, result.paths, world, world)
            solved += 1
            assert 1 <= result.high_level_expansions <= PrioritisedOptions().orders
    assert solved >= 8


def test_the_same_problem_gets_the_same_solution() -> None:
    problem, world = toy_shelf(3)
    runs = [
        solve_prioritised(problem, world, world, CbsOptions(), PrioritisedOptions(), Deadline(30))
        for _ in range(2)
    ]
    assert runs[0].status is MapfStatus.SUCCESS
    assert runs[0].paths == runs[1].paths
    assert runs[0].low_level_expansions == runs[1].low_level_expansions


def test_a_trapped_agent_fails_every_order() -> None:
    walls = [Rect(0.4, 1.2, -0.9, -0.51), Rect(0.4, 1.2, -0.49, -0.1)]
    world = DiscWorld({5: 0.012}, walls, [Rect(0.4, 1.2, -0.52, -0.48)])
    result = solve_prioritised(
        problem_of({5: (0.70, -0.50)}),
        world,
        world,
        NO_PROXIMITY,
        PrioritisedOptions(orders=3),
        Deadline(10.0),
    )
    assert result.status is MapfStatus.NO_SOLUTION
    assert '3 priority orders' in result.message
    assert not result.paths


def test_the_rearrangement_port_falls_back_when_cbs_reaches_its_limit() -> None:
    scene = load_reference_scene('300014')
    region = CorridorNgr(scene, 0.12)
    tight = CbsOptions(max_expansions=1)
    no_room = PushRoomOptions(enabled=False)
    cbs_only = CbsRearrangement(tight, no_room, PrioritisedOptions(enabled=False))
    alone = cbs_only.solve(scene, region, Deadline(60.0))
    assert alone.status is MapfStatus.TIMEOUT and '1 expansions' in alone.message
    backed_up = CbsRearrangement(tight, no_room).solve(scene, region, Deadline(60.0))
    assert backed_up.status is MapfStatus.SUCCESS
    problem = MapfProblem.from_scene(scene)
    validate_solution(problem, backed_up.paths, SceneCollisionModel(scene), region)
    inside = [a.id for a in problem.agents if not region.is_outside(a.id, a.start)]
    assert inside and set(inside) <= set(backed_up.moved_agents)


@pytest.mark.parametrize(
    ('fields', 'reason'), [({'orders': 0}, 'orders must be >= 1'), ({'seed': -1}, 'seed')]
)
def test_options_are_validated(fields: dict[str, Any], reason: str) -> None:
    with pytest.raises(ValueError, match=reason):
        PrioritisedOptions(**fields)
