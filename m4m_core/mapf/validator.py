"""Independent checker of MAPF solutions: the test oracle and the planner's safety net.

It re-derives every rule of the abstraction (paper §IV-A; docs/reference.md §5) from the paths and
the ports alone, sharing no search code with CBS:
  * one path per agent, starting at the agent's exact start pose and start cell;
  * consecutive cells equal or 4-neighbours (no teleports);
  * every state after the start has its centre strictly inside the floor rectangle and does
    not touch a static obstacle;
  * every path ends outside the NGR;
  * no two agents collide at a time step, nor (optionally) at the midpoint of a step, except
    while both are still at their start cells (pre-existing contact is allowed).
Violations raise `InvalidSolutionError` naming the agent, the time step and the rule.
"""

from __future__ import annotations

from collections.abc import Sequence

from m4m_core.geometry import Pose
from m4m_core.mapf.errors import InvalidSolutionError
from m4m_core.mapf.ports import CollisionModel, GoalRegion
from m4m_core.mapf.problem import AgentPath, MapfProblem, cell_centre, midpoint_pose


def validate_solution(
    problem: MapfProblem,
    paths: Sequence[AgentPath],
    collision: CollisionModel,
    goal_region: GoalRegion,
    *,
    check_swept: bool = True,
) -> None:
    """Check a MAPF solution; return quietly if it is valid.

    Args:
        problem: the MAPF problem the paths claim to solve.
        paths: one path per agent (any order).
        collision: the collision port the rules are checked with.
        goal_region: the NGR port.
        check_swept: also check the agents' midpoint poses between time steps.

    Raises:
        InvalidSolutionError: the first rule broken, naming agent, time step and reason.
    """
    by_agent: dict[int, AgentPath] = {}
    for path in paths:
        if path.agent_id not in problem.agent_ids:
            msg = 'is not an agent of the problem'
            raise _error(msg, path, 0)
        if path.agent_id in by_agent:
            msg = 'has two paths'
            raise _error(msg, path, 0)
        by_agent[path.agent_id] = path
    for agent in problem.agents:
        found = by_agent.get(agent.id)
        if found is None:
            msg = 'has no path'
            raise InvalidSolutionError(msg, agent_id=agent.id, time_step=0)
        path = found
        if path.start != agent.start or path.cells[0] != agent.start_cell:
            msg = f'path starts at {path.cells[0]} / {path.start}, not at the agent start'
            raise _error(msg, path, 0)
        _check_single(problem, path, collision, goal_region)
    ordered = [by_agent[a.id] for a in problem.agents]
    for i, first in enumerate(ordered):
        for second in ordered[i + 1 :]:
            _check_pair(problem, first, second, collision, check_swept=check_swept)


def _error(
    reason: str, path: AgentPath, t: int, other: AgentPath | None = None
) -> InvalidSolutionError:
    other_id = None if other is None else other.agent_id
    return InvalidSolutionError(
        reason, agent_id=path.agent_id, time_step=t, other_agent_id=other_id
    )


def _check_single(
    problem: MapfProblem, path: AgentPath, collision: CollisionModel, goal_region: GoalRegion
) -> None:
    cells = path.cells
    for t in range(1, len(cells)):
        (i0, j0), (i1, j1) = cells[t - 1], cells[t]
        if abs(i1 - i0) + abs(j1 - j0) > 1:
            msg = f'jumps from cell {cells[t - 1]} to {cells[t]} between t={t - 1} and t={t}'
            raise _error(msg, path, t - 1)
        x, y = cell_centre(cells[t])
        if not problem.bounds.contains(x, y):
            msg = f'cell {cells[t]} centre ({x:.3f}, {y:.3f}) m is outside the floor rectangle'
            raise _error(msg, path, t)
        if collision.agent_vs_static(path.agent_id, path.pose(t)):
            msg = f'touches a static obstacle at cell {cells[t]}'
            raise _error(msg, path, t)
    if not goal_region.is_outside(path.agent_id, path.final_pose):
        msg = f'ends inside the negative goal region at {path.final_pose.position}'
        raise _error(msg, path, path.duration)


def _at_start_cell(path: AgentPath, t: int) -> bool:
    location = path.location(t)
    return location is None or location == path.cells[0]


def _check_pair(
    problem: MapfProblem,
    a: AgentPath,
    b: AgentPath,
    collision: CollisionModel,
    *,
    check_swept: bool,
) -> None:
    reach = collision.bounding_radius(a.agent_id) + collision.bounding_radius(b.agent_id)

    def collide(pose_a: Pose, pose_b: Pose) -> bool:
        distance_sq = sum(
            (u - v) ** 2 for u, v in zip(pose_a.position, pose_b.position, strict=True)
        )
        if distance_sq > reach * reach:
            return False
        return bool(collision.agents_collide(a.agent_id, pose_a, b.agent_id, pose_b))

    for t in range(1, max(a.duration, b.duration) + 1):
        home_now = _at_start_cell(a, t) and _at_start_cell(b, t)
        home_before = _at_start_cell(a, t - 1) and _at_start_cell(b, t - 1)
        if check_swept and not (home_now and home_before):
            mid_a = midpoint_pose(a.pose(t - 1), a.pose(t))
            mid_b = midpoint_pose(b.pose(t - 1), b.pose(t))
            if collide(mid_a, mid_b):
                msg = f'sweeps through agent {b.agent_id} between t={t - 1} and t={t}'
                raise _error(msg, a, t - 1, b)
        if not home_now and collide(a.pose(t), b.pose(t)):
            msg = f'collides with agent {b.agent_id} at cells {a.location(t)} / {b.location(t)}'
            raise _error(msg, a, t, b)
