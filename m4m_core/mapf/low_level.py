"""Low-level search of CBS: one agent's cheapest constrained path in space-time.

Uniform-cost (Dijkstra) search over states (location, t) (docs/reference.md §5.2: focal search with
h = 0 and no conflict heuristic, i.e. uniform-cost search). The start state is the exact start
pose at t = 0; each action (wait or 1-cell move) ends on a cell at t + 1 and costs
`CbsOptions.step_cost` of that cell's static clearance.

With `CbsOptions.goal_heuristic`, once an agent has expanded `CbsOptions.goal_heuristic_after`
states in one solve, its searches are A* with h = the cheapest static cost of moves to a cell
outside the NGR (`GeometryCache.goal_cost`; our addition). The heuristic is consistent, so the
path found is still a cheapest one, and states from which no outside cell is reachable are
never queued.
(Measured on the second CBS call of level-1 problem 100017, after one push, where object 15
must travel 49 cells: uniform-cost search expanded 904,000 states over the call's 53
constraint-tree expansions, A* after 10,000 states 409,000, for the same solution cost.)

Goal test, on popping a state (loc, t):
  * the agent at loc is outside the NGR;
  * no constraint restricts loc (as a place to stay) at any time >= t;
  * with `CbsOptions.goal_avoids_other_paths`, loc does not collide with the other agents'
    current paths at any time >= t (their final poses after their paths end);
  * loc does not collide with a reserved path (below) at any time >= t.
An agent already outside the NGR and unconstrained therefore gets a one-state path.

Reserved paths (prioritised planning, `m4m_core.mapf.prioritised`) are avoided all along: no
move may end where it collides with a reserved agent at that time step, or (with
`CbsOptions.check_swept`) pass through it halfway, with the conflict rules of CBS (an agent
whose path has ended stands at its final location; contact while both agents are still at their
start cells does not count).

Termination: states are closed on (location, min(t, t_cap)), where t_cap is one more than the
last time step anything time-dependent refers to (constraints, other paths); beyond it all time
steps are alike. Durations are bounded by `CbsOptions.max_time_steps`.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.mapf.constraints import (
    Constraint,
    EdgeConstraint,
    PoseConstraint,
    VertexConstraint,
)
from m4m_core.mapf.geometry_cache import GeometryCache, location_key, midpoint_key
from m4m_core.mapf.options import CbsOptions
from m4m_core.mapf.problem import MOVES, Cell, Location

_DEADLINE_CHECK_INTERVAL = 128
"""Expansions between two deadline checks."""


@dataclass(frozen=True, slots=True)
class LowLevelResult:
    """Outcome of one low-level search.

    Attributes:
        cells: the path's cells from t = 0 (``cells[0]`` = start cell), or None if no path
            satisfies the constraints within the horizon.
        cost: the path's cost (``inf`` without a path).
        expansions: states expanded.
    """

    cells: tuple[Cell, ...] | None
    cost: float
    expansions: int

    @property
    def found(self) -> bool:
        """True if a path was found."""
        return self.cells is not None


@dataclass(frozen=True, slots=True)
class ConstraintIndex:
    """One agent's constraints, indexed by time step for the search's inner loop."""

    vertex: dict[int, frozenset[Location]]
    edge: dict[int, frozenset[tuple[Location, Location]]]
    pose: dict[int, tuple[tuple[int, Pose, bool], ...]]
    swept: dict[int, tuple[tuple[int, Pose, bool], ...]]
    last_t: int

    @classmethod
    def build(cls, agent: int, constraints: Sequence[Constraint]) -> ConstraintIndex:
        """Index the constraints of `agent` (constraints of other agents are ignored)."""
        vertex: dict[int, set[Location]] = {}
        edge: dict[int, set[tuple[Location, Location]]] = {}
        pose: dict[int, list[tuple[int, Pose, bool]]] = {}
        swept: dict[int, list[tuple[int, Pose, bool]]] = {}
        last_t = -1
        for c in constraints:
            if c.agent != agent:
                continue
            last_t = max(last_t, c.t)
            if isinstance(c, VertexConstraint):
                vertex.setdefault(c.t, set()).add(c.location)
            elif isinstance(c, EdgeConstraint):
                edge.setdefault(c.t, set()).add((c.source, c.target))
            elif isinstance(c, PoseConstraint):
                pose.setdefault(c.t, []).append((c.other_agent, c.other_pose, c.other_at_start))
            else:
                swept.setdefault(c.t, []).append((c.other_agent, c.other_pose, c.other_at_start))
        return cls(
            {t: frozenset(v) for t, v in vertex.items()},
            {t: frozenset(v) for t, v in edge.items()},
            {t: tuple(v) for t, v in pose.items()},
            {t: tuple(v) for t, v in swept.items()},
            last_t,
        )

    def forbids_staying(
        self, cache: GeometryCache, agent: int, location: Location, t: int
    ) -> bool:
        """True if a constraint at a time >= t forbids the agent staying at `location`."""
        if t > self.last_t:
            return False
        key = location_key(location)
        home = cache.at_start_cell(agent, location)
        for when, places in self.vertex.items():
            if when >= t and location in places:
                return True
        for when, steps in self.edge.items():
            if when >= t and (location, location) in steps:
                return True
        for table in (self.pose, self.swept):
            for when, others in table.items():
                if when >= t and any(
                    not (exempt and home) and cache.collide_with_pose(agent, key, b, q)
                    for b, q, exempt in others
                ):
                    return True
        return False


def _collides_with_future(
    cache: GeometryCache,
    agent: int,
    location: Location,
    t: int,
    other_paths: Sequence[tuple[int, tuple[Cell, ...]]],
) -> bool:
    """True if staying at `location` from t on collides with another agent's current path."""
    key = location_key(location)
    home = cache.at_start_cell(agent, location)
    for other, cells in other_paths:
        last = len(cells) - 1
        for when in range(max(t, 1), max(t, last) + 1):
            other_location = None if last == 0 else cells[min(when, last)]
            if home and cache.at_start_cell(other, other_location):
                continue
            if cache.collide(agent, key, other, location_key(other_location)):
                return True
    return False


def _meets_reserved(
    cache: GeometryCache,
    agent: int,
    source: Location,
    target: Cell,
    t: int,
    reserved: Sequence[tuple[int, tuple[Cell, ...]]],
    check_swept: bool,
) -> bool:
    """True if the step source (at t) -> target (at t + 1) collides with a reserved path."""
    key = location_key(target)
    home_after = cache.at_start_cell(agent, target)
    home_before = cache.at_start_cell(agent, source)
    for other, cells in reserved:
        last = len(cells) - 1
        before = None if last == 0 or t == 0 else cells[min(t, last)]
        after = None if last == 0 else cells[min(t + 1, last)]
        both_home = home_after and cache.at_start_cell(other, after)
        if not both_home and cache.collide(agent, key, other, location_key(after)):
            return True
        if (
            check_swept
            and not (both_home and home_before and cache.at_start_cell(other, before))
            and cache.collide(
                agent, midpoint_key(source, target), other, midpoint_key(before, after)
            )
        ):
            return True
    return False


def plan_path(
    agent: int,
    cache: GeometryCache,
    constraints: Sequence[Constraint],
    options: CbsOptions,
    deadline: Deadline,
    other_paths: Sequence[tuple[int, tuple[Cell, ...]]] = (),
    reserved: Sequence[tuple[int, tuple[Cell, ...]]] = (),
) -> LowLevelResult:
    """The cheapest path of one agent that satisfies its constraints.

    Args:
        agent: the agent id.
        cache: the problem's geometry cache.
        constraints: the CT node's constraints (those of other agents are ignored).
        options: solver options (horizon, goal conditions).
        deadline: checked every few expansions.
        other_paths: (agent id, cells) of the other agents' current paths; used only with
            `CbsOptions.goal_avoids_other_paths`.
        reserved: (agent id, cells) of paths to avoid all along (module docstring).

    Returns:
        The path, or a result without cells if none exists within the horizon.

    Raises:
        DeadlineExpired: the deadline passed during the search.
    """
    informed = options.goal_heuristic and cache.expansions[agent] >= options.goal_heuristic_after
    result = _search(agent, cache, constraints, options, deadline, other_paths, reserved, informed)
    cache.expansions[agent] += result.expansions
    return result


def _search(
    agent: int,
    cache: GeometryCache,
    constraints: Sequence[Constraint],
    options: CbsOptions,
    deadline: Deadline,
    other_paths: Sequence[tuple[int, tuple[Cell, ...]]],
    reserved: Sequence[tuple[int, tuple[Cell, ...]]],
    informed: bool,
) -> LowLevelResult:
    """`plan_path`'s search: A* with the cost-to-go heuristic if `informed`, else UCS."""
    index = ConstraintIndex.build(agent, constraints)
    others = other_paths if options.goal_avoids_other_paths else ()
    t_cap = max(
        1,
        index.last_t + 1,
        max((len(c) - 1 for _, c in (*others, *reserved)), default=0),
    )
    horizon = options.max_time_steps
    start_cell = cache.start_cell[agent]

    locations: list[Location] = [None]
    times: list[int] = [0]
    parents: list[int] = [-1]
    costs: list[float] = [0.0]
    heap: list[tuple[float, int]] = [(0.0, 0)]
    best: dict[tuple[Location, int], float] = {(None, 0): 0.0}
    closed: set[tuple[Location, int]] = set()
    expansions = 0
    while heap:
        _, node = heapq.heappop(heap)
        g, location, t = costs[node], locations[node], times[node]
        state = (location, t if t < t_cap else t_cap)
        if state in closed:
            continue
        closed.add(state)
        expansions += 1
        if expansions % _DEADLINE_CHECK_INTERVAL == 0:
            deadline.check()
        if (
            cache.outside(agent, location)
            and not index.forbids_staying(cache, agent, location, t)
            and not (others and _collides_with_future(cache, agent, location, t, others))
            and not (reserved and _collides_with_future(cache, agent, location, t, reserved))
        ):
            return LowLevelResult(_trace(node, locations, parents, start_cell), g, expansions)
        if t >= horizon:
            continue
        here = start_cell if location is None else location
        next_t = t + 1
        next_slot = next_t if next_t < t_cap else t_cap
        forbidden = index.vertex.get(next_t)
        edges = index.edge.get(t)
        poses = index.pose.get(next_t)
        swept = index.swept.get(t)
        for dx, dy in MOVES:
            cell = (here[0] + dx, here[1] + dy)
            next_state = (cell, next_slot)
            if next_state in closed or not cache.cell_valid(agent, cell):
                continue
            if forbidden is not None and cell in forbidden:
                continue
            if edges is not None and (location, cell) in edges:
                continue
            if poses is not None:
                key = location_key(cell)
                home = cell == start_cell
                if any(
                    not (exempt and home) and cache.collide_with_pose(agent, key, b, q)
                    for b, q, exempt in poses
                ):
                    continue
            if swept is not None:
                key = midpoint_key(location, cell)
                home = cell == start_cell and here == start_cell
                if any(
                    not (exempt and home) and cache.collide_with_pose(agent, key, b, q)
                    for b, q, exempt in swept
                ):
                    continue
            if reserved and _meets_reserved(
                cache, agent, location, cell, t, reserved, options.check_swept
            ):
                continue
            next_g = g + cache.step_cost(agent, cell)
            if next_g >= best.get(next_state, math.inf):
                continue
            priority = next_g
            if informed:
                remaining = cache.goal_cost(agent, cell)
                if remaining == math.inf:
                    continue
                priority += remaining
            best[next_state] = next_g
            locations.append(cell)
            times.append(next_t)
            parents.append(node)
            costs.append(next_g)
            heapq.heappush(heap, (priority, len(locations) - 1))
    return LowLevelResult(None, math.inf, expansions)


def _trace(
    node: int, locations: list[Location], parents: list[int], start_cell: Cell
) -> tuple[Cell, ...]:
    cells: list[Cell] = []
    while node >= 0:
        location = locations[node]
        cells.append(start_cell if location is None else location)
        node = parents[node]
    cells.reverse()
    return tuple(cells)
