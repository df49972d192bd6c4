"""The MAPF solution validator catches every broken rule and names agent and time step."""

from __future__ import annotations

import pytest
from mapf_toys import DiscWorld, Rect, at, grid_bounds, problem_of

from m4m_core.mapf import AgentPath, InvalidSolutionError, MapfProblem, validate_solution

STRIP = Rect(0.4, 1.2, -0.52, -0.48)
UP = ((70, -50), (70, -49), (70, -48), (70, -47), (70, -46))
"""Agent 1's way out of the strip: 4 cells up from (0.70, -0.50)."""


def world(*obstacles: Rect, radius: float = 0.012) -> DiscWorld:
    return DiscWorld({1: radius, 2: radius}, obstacles, [STRIP])


def paths(
    problem: MapfProblem,
    cells_1: tuple[tuple[int, int], ...],
    cells_2: tuple[tuple[int, int], ...],
) -> list[AgentPath]:
    return [
        AgentPath(1, problem.agent(1).start, cells_1),
        AgentPath(2, problem.agent(2).start, cells_2),
    ]


def check(problem: MapfProblem, solution: list[AgentPath], w: DiscWorld, **kwargs: bool) -> None:
    validate_solution(problem, solution, w, w, **kwargs)


def test_a_valid_solution_passes() -> None:
    problem = problem_of({1: (0.70, -0.50), 2: (0.80, -0.60)})
    check(problem, paths(problem, UP, ((80, -60),)), world())


def test_a_teleport_is_caught() -> None:
    problem = problem_of({1: (0.70, -0.50), 2: (0.80, -0.60)})
    jump = ((70, -50), (70, -49), (70, -47), (70, -46))
    with pytest.raises(InvalidSolutionError, match='jumps') as caught:
        check(problem, paths(problem, jump, ((80, -60),)), world())
    assert (caught.value.agent_id, caught.value.time_step) == (1, 1)
    assert caught.value.other_agent_id is None


def test_a_vertex_conflict_is_caught() -> None:
    # Agent 2 waits at y = -0.44; agent 1 arrives at -0.46: 2 cm apart, 2.4 cm needed.
    problem = problem_of({1: (0.70, -0.50), 2: (0.70, -0.44)})
    with pytest.raises(InvalidSolutionError, match='collides with agent 2') as caught:
        check(problem, paths(problem, UP, ((70, -44),)), world())
    error = caught.value
    assert (error.agent_id, error.other_agent_id, error.time_step) == (1, 2, 4)
    assert 'agent 1 and agent 2 at time step 4' in str(error)


def test_a_swept_conflict_is_caught() -> None:
    # Two small discs swap cells: apart at t = 0 and t = 1, on top of each other halfway.
    problem = problem_of({1: (0.70, -0.60), 2: (0.71, -0.60)})
    w = world(radius=0.004)
    swap = paths(problem, ((70, -60), (71, -60)), ((71, -60), (70, -60)))
    with pytest.raises(InvalidSolutionError, match='sweeps through agent 2') as caught:
        check(problem, swap, w)
    error = caught.value
    assert (error.agent_id, error.other_agent_id, error.time_step) == (1, 2, 0)
    check(problem, swap, w, check_swept=False)


def test_a_goal_inside_the_ngr_is_caught() -> None:
    problem = problem_of({1: (0.70, -0.50), 2: (0.80, -0.60)})
    with pytest.raises(InvalidSolutionError, match='negative goal region') as caught:
        check(problem, paths(problem, UP[:3], ((80, -60),)), world())
    assert (caught.value.agent_id, caught.value.time_step) == (1, 2)


def test_static_contact_after_the_start_is_caught() -> None:
    problem = problem_of({1: (0.70, -0.50), 2: (0.80, -0.60)})
    wall = Rect(0.4, 1.2, -0.455, -0.3)
    with pytest.raises(InvalidSolutionError, match='static obstacle') as caught:
        check(problem, paths(problem, UP, ((80, -60),)), world(wall))
    assert (caught.value.agent_id, caught.value.time_step) == (1, 4)


def test_static_contact_at_the_start_is_allowed() -> None:
    problem = problem_of({1: (0.70, -0.50), 2: (0.80, -0.60)})
    post = Rect(0.81, 0.82, -0.61, -0.59)
    check(problem, paths(problem, UP, ((80, -60),)), world(post))


def test_leaving_the_floor_rectangle_is_caught() -> None:
    bounds = grid_bounds(68, -52, 5, 5)
    problem = problem_of({1: (0.70, -0.50), 2: (0.69, -0.52)}, bounds)
    with pytest.raises(InvalidSolutionError, match='outside the floor rectangle') as caught:
        check(problem, paths(problem, UP, ((69, -52),)), world())
    assert (caught.value.agent_id, caught.value.time_step) == (1, 3)


def test_missing_and_misplaced_paths_are_caught() -> None:
    problem = problem_of({1: (0.70, -0.50), 2: (0.80, -0.60)})
    w = world()
    with pytest.raises(InvalidSolutionError, match='has no path') as caught:
        check(problem, paths(problem, UP, ((80, -60),))[:1], w)
    assert (caught.value.agent_id, caught.value.time_step) == (2, 0)
    moved_start = [AgentPath(1, at(0.70, -0.50), UP), AgentPath(2, at(0.80, -0.61), ((80, -61),))]
    with pytest.raises(InvalidSolutionError, match='not at the agent start') as caught:
        check(problem, moved_start, w)
    assert (caught.value.agent_id, caught.value.time_step) == (2, 0)
    stranger = [*paths(problem, UP, ((80, -60),)), AgentPath(9, at(0.9, -0.6), ((90, -60),))]
    with pytest.raises(InvalidSolutionError, match='not an agent') as caught:
        check(problem, stranger, w)
    assert caught.value.agent_id == 9


def test_contact_between_agents_at_their_start_cells_is_allowed() -> None:
    # Overlapping at the start; agent 1 waits on its start cell, agent 2 never moves.
    problem = problem_of({1: (0.70, -0.60), 2: (0.71, -0.60)})
    check(problem, paths(problem, ((70, -60), (70, -60)), ((71, -60),)), world())
    # Once agent 1 leaves its start cell the overlap counts (first halfway, then at t = 1).
    leaving = paths(problem, ((70, -60), (70, -61)), ((71, -60),))
    with pytest.raises(InvalidSolutionError, match='sweeps through agent 2') as caught:
        check(problem, leaving, world())
    assert caught.value.time_step == 0
    with pytest.raises(InvalidSolutionError, match='collides with agent 2') as caught:
        check(problem, leaving, world(), check_swept=False)
    assert caught.value.time_step == 1
