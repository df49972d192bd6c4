"""Memoised geometry queries of one MAPF problem, shared by every CBS node.

Static validity, step cost and the NGR test are cached per (agent, cell); agent-agent collisions
per pair of agents and relative grid offset (the port promises that a collision depends only on
the relative pose), after a bounding-sphere broad phase. The costs to go of the low-level
search's heuristic are built once per agent, on demand (`GeometryCache.goal_cost`).

Internally a pose is named by a key ``(kind, i, j)``: kind 0 is the point (i, j) of the
half-cell lattice (a cell centre, or the midpoint of two neighbouring cells), kind 1 is the
midpoint of the exact start pose and cell (i, j), kind 2 is the exact start pose.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from typing import Final

from m4m_core.geometry import Pose
from m4m_core.mapf.options import CbsOptions
from m4m_core.mapf.ports import CollisionModel, GoalRegion
from m4m_core.mapf.problem import GRID_RESOLUTION, MOVES, Cell, Location, MapfProblem

PoseKey = tuple[int, int, int]

_START_KEY: Final[PoseKey] = (2, 0, 0)
_HALF: Final = GRID_RESOLUTION / 2


def location_key(location: Location) -> PoseKey:
    """The pose key of a location."""
    if location is None:
        return _START_KEY
    return 0, 2 * location[0], 2 * location[1]


def midpoint_key(source: Location, target: Location) -> PoseKey:
    """The pose key halfway along the step from `source` (at t) to `target` (at t + 1)."""
    if source is None:
        return _START_KEY if target is None else (1, target[0], target[1])
    if target is None:
        msg = 'a path cannot return to the exact start pose'
        raise ValueError(msg)
    return 0, source[0] + target[0], source[1] + target[1]


class GeometryCache:
    """Cached geometry of one problem's agents (see the module docstring).

    Args:
        problem: the MAPF problem.
        collision: the collision port.
        goal_region: the NGR port.
        options: solver options (step cost).
    """

    def __init__(
        self,
        problem: MapfProblem,
        collision: CollisionModel,
        goal_region: GoalRegion,
        options: CbsOptions,
    ) -> None:
        self._problem = problem
        self._collision = collision
        self._goal_region = goal_region
        self._options = options
        self.start_cell: dict[int, Cell] = {a.id: a.start_cell for a in problem.agents}
        self._start: dict[int, Pose] = {a.id: a.start for a in problem.agents}
        self._radius = {a.id: float(collision.bounding_radius(a.id)) for a in problem.agents}
        self._valid: dict[int, dict[Cell, bool]] = {a.id: {} for a in problem.agents}
        self._cost: dict[int, dict[Cell, float]] = {a.id: {} for a in problem.agents}
        self._outside: dict[int, dict[Location, bool]] = {a.id: {} for a in problem.agents}
        self._pairs: dict[object, bool] = {}
        self._goal_cost: dict[int, dict[Cell, float]] = {}
        self.expansions: dict[int, int] = {a.id: 0 for a in problem.agents}
        """Low-level states expanded per agent so far (`CbsOptions.goal_heuristic_after`)."""
        self.narrow_phase_queries = 0
        """Number of calls to `CollisionModel.agents_collide` so far."""

    def pose(self, agent: int, key: PoseKey) -> Pose:
        """The agent's SE(3) pose for a pose key."""
        start = self._start[agent]
        x, y = self._xy(agent, key)
        return start.with_position(x, y, start.position[2])

    def location_pose(self, agent: int, location: Location) -> Pose:
        """The agent's SE(3) pose at a location."""
        return self.pose(agent, location_key(location))

    def _xy(self, agent: int, key: PoseKey) -> tuple[float, float]:
        kind, i, j = key
        if kind == 0:
            return i * _HALF, j * _HALF
        sx, sy, _ = self._start[agent].position
        if kind == 1:
            return (sx + i * GRID_RESOLUTION) / 2, (sy + j * GRID_RESOLUTION) / 2
        return sx, sy

    def at_start_cell(self, agent: int, location: Location) -> bool:
        """True if the location is the exact start or the start cell."""
        return location is None or location == self.start_cell[agent]

    def cell_valid(self, agent: int, cell: Cell) -> bool:
        """Centre strictly inside the floor bounds and no collision with static obstacles."""
        cache = self._valid[agent]
        valid = cache.get(cell)
        if valid is None:
            valid = self._problem.bounds.contains_cell(cell) and not (
                self._collision.agent_vs_static(agent, self.location_pose(agent, cell))
            )
            cache[cell] = valid
        return valid

    def step_cost(self, agent: int, cell: Cell) -> float:
        """Cost of an action (move or wait) that ends at `cell` (docs/reference.md §5.2)."""
        cache = self._cost[agent]
        cost = cache.get(cell)
        if cost is None:
            clearance = 0.0
            if self._options.proximity_cost:
                pose = self.location_pose(agent, cell)
                clearance = float(self._collision.static_clearance(agent, pose))
            cost = self._options.step_cost(clearance)
            cache[cell] = cost
        return cost

    def outside(self, agent: int, location: Location) -> bool:
        """True if the agent at the location is outside the NGR."""
        cache = self._outside[agent]
        outside = cache.get(location)
        if outside is None:
            pose = self.location_pose(agent, location)
            outside = bool(self._goal_region.is_outside(agent, pose))
            cache[location] = outside
        return outside

    def collide(self, a: int, key_a: PoseKey, b: int, key_b: PoseKey) -> bool:
        """True if agent a at pose key `key_a` collides with agent b at `key_b`."""
        xa, ya = self._xy(a, key_a)
        xb, yb = self._xy(b, key_b)
        za = self._start[a].position[2]
        zb = self._start[b].position[2]
        reach = self._radius[a] + self._radius[b]
        if (xa - xb) ** 2 + (ya - yb) ** 2 + (za - zb) ** 2 > reach * reach:
            return False
        if a > b:
            a, key_a, b, key_b = b, key_b, a, key_a
        cache_key: object
        if key_a[0] == 0 and key_b[0] == 0:
            cache_key = (a, b, key_a[1] - key_b[1], key_a[2] - key_b[2])
        else:
            cache_key = (a, key_a, b, key_b)
        hit = self._pairs.get(cache_key)
        if hit is None:
            self.narrow_phase_queries += 1
            hit = bool(
                self._collision.agents_collide(a, self.pose(a, key_a), b, self.pose(b, key_b))
            )
            self._pairs[cache_key] = hit
        return hit

    def collide_with_pose(self, a: int, key_a: PoseKey, b: int, pose_b: Pose) -> bool:
        """True if agent a at pose key `key_a` collides with agent b at the SE(3) pose `pose_b`."""
        xa, ya = self._xy(a, key_a)
        za = self._start[a].position[2]
        xb, yb, zb = pose_b.position
        reach = self._radius[a] + self._radius[b]
        if (xa - xb) ** 2 + (ya - yb) ** 2 + (za - zb) ** 2 > reach * reach:
            return False
        cache_key = (a, key_a, b, pose_b)
        hit = self._pairs.get(cache_key)
        if hit is None:
            self.narrow_phase_queries += 1
            hit = bool(self._collision.agents_collide(a, self.pose(a, key_a), b, pose_b))
            self._pairs[cache_key] = hit
        return hit

    def goal_cost(self, agent: int, location: Location) -> float:
        """A lower bound on the cost of reaching a valid cell outside the NGR from `location`.

        The cheapest sequence of 1-cell moves (each costing `step_cost` of the cell it ends
        at) over the region the agent can reach from its start without leaving the NGR,
        ignoring time and the other agents; ``inf`` where no valid outside cell can be reached;
        0 everywhere else (the exact start pose included). Every path of the low-level search
        makes such moves, and waits cost more, so this is an admissible, consistent A*
        heuristic. Built on the first call for the agent: a flood fill from the start cell
        through the NGR (one NGR test per cell reached), then Dijkstra back from the outside
        cells it met.
        """
        table = self._goal_cost.get(agent)
        if table is None:
            table = self._goal_costs(agent)
            self._goal_cost[agent] = table
        if location is None:
            return 0.0
        return table.get(location, 0.0)

    def _goal_costs(self, agent: int) -> dict[Cell, float]:
        start = self.start_cell[agent]
        first = [(start[0] + dx, start[1] + dy) for dx, dy in MOVES]
        queue = deque(cell for cell in first if self.cell_valid(agent, cell))
        seen = set(queue)
        inside: set[Cell] = set()
        exits: list[Cell] = []
        while queue:
            cell = queue.popleft()
            if self.outside(agent, cell):
                exits.append(cell)
                continue
            inside.add(cell)
            for dx, dy in MOVES[1:]:
                near = (cell[0] + dx, cell[1] + dy)
                if near not in seen and self.cell_valid(agent, near):
                    seen.add(near)
                    queue.append(near)
        cost: dict[Cell, float] = dict.fromkeys(exits, 0.0)
        heap = [(0.0, cell) for cell in exits]
        while heap:
            to_go, cell = heapq.heappop(heap)
            if to_go > cost[cell]:
                continue  # a stale entry: the cell was reached more cheaply since
            step = to_go + self.step_cost(agent, cell)
            for dx, dy in MOVES[1:]:
                near = (cell[0] + dx, cell[1] + dy)
                if near in inside and step < cost.get(near, math.inf):
                    cost[near] = step
                    heapq.heappush(heap, (step, near))
        cost.update((cell, math.inf) for cell in inside if cell not in cost)
        return cost
