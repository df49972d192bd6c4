"""Conflict-Based Search over the MAPF abstraction (paper §IV-A, Algorithm 1 line 11).

CBS (Sharon et al., 2015) searches a constraint tree: each node holds constraints and one
cheapest path per agent satisfying them (`m4m_core.mapf.low_level`); its cost is the sum of the
path costs. The cheapest node is expanded; if its paths are conflict-free it is the solution,
otherwise the earliest conflict between two agents is split into two children, each adding a
constraint on one of the two agents (docs/reference.md §5.3-5.4); `CbsOptions.constraint_kind`
chooses the constraints (the reference's geometric ones by default, or sound ones that keep CBS
optimal, see `ConstraintKind`).

Conflicts are object-object only, checked in 3-D through the collision port:
  * at every time step t >= 1 up to the longer path's end, with an agent whose path has ended
    standing at its final location;
  * during every step t -> t + 1 (with `CbsOptions.check_swept`): the two agents' midpoint poses
    must not collide. A step moves an object by 1 cm, far less than the objects' sizes, so the
    midpoint test catches agents cutting through each other between two collision-free
    states;
  * time steps (and steps) where both agents are still at their start cells are skipped, so
    contact already present in the scene is ignored.

`CbsOptions.focal_weight` w > 1 turns the high level into a focal search (bounded-suboptimal
with sound constraints, tie-break on the number of conflicting agent pairs); w = 1 expands the
cheapest node, which is optimal CBS with `CbsOptions.optimal()`.
"""

from __future__ import annotations

import enum
import heapq
import math
import time
from dataclasses import dataclass

from m4m_core.deadline import Deadline, DeadlineExpired
from m4m_core.mapf.constraints import (
    Conflict,
    ConflictKind,
    Constraint,
    EdgeConstraint,
    PoseConstraint,
    SweptPoseConstraint,
    VertexConstraint,
)
from m4m_core.mapf.geometry_cache import GeometryCache, location_key, midpoint_key
from m4m_core.mapf.low_level import LowLevelResult, plan_path
from m4m_core.mapf.options import CbsOptions, ConstraintKind
from m4m_core.mapf.ports import CollisionModel, GoalRegion
from m4m_core.mapf.problem import GRID_RESOLUTION, AgentPath, Cell, MapfProblem


class MapfStatus(enum.Enum):
    """How a CBS call ended."""

    SUCCESS = 'success'
    """Every agent has a conflict-free path ending outside the NGR."""
    NO_SOLUTION = 'no_solution'
    """Some agent cannot reach the outside of the NGR, or no conflict-free combination exists
    within the horizon."""
    TIMEOUT = 'timeout'
    """The time limit, the expansion limit or the caller's deadline came first."""
    INVALID_INPUT = 'invalid_input'
    """The problem cannot be searched (e.g. a start outside the floor rectangle)."""


@dataclass(frozen=True, slots=True)
class MapfResult:
    """Outcome of a CBS call.

    Attributes:
        status: how the search ended.
        message: a human-readable explanation (empty on success).
        paths: one path per agent in problem order (empty unless SUCCESS).
        sum_of_costs: sum of the path costs (``inf`` unless SUCCESS).
        high_level_expansions: constraint-tree nodes expanded.
        low_level_expansions: low-level states expanded, over all searches.
        elapsed: wall time in seconds.
        failed_agent: the agent whose root search found no path (NO_SOLUTION), else None.
    """

    status: MapfStatus
    message: str = ''
    paths: tuple[AgentPath, ...] = ()
    sum_of_costs: float = math.inf
    high_level_expansions: int = 0
    low_level_expansions: int = 0
    elapsed: float = 0.0
    failed_agent: int | None = None

    def __bool__(self) -> bool:
        return self.status is MapfStatus.SUCCESS

    @property
    def moved_agents(self) -> tuple[int, ...]:
        """Agents whose first and last cells differ (those to be rearranged), in problem order."""
        return tuple(p.agent_id for p in self.paths if p.moved)

    def path(self, agent_id: int) -> AgentPath:
        """The path of one agent; `KeyError` if it has none."""
        for p in self.paths:
            if p.agent_id == agent_id:
                return p
        raise KeyError(agent_id)


@dataclass(slots=True)
class _Node:
    """A constraint-tree node (internal, mutable only while it is being built)."""

    constraints: dict[int, tuple[Constraint, ...]]
    paths: dict[int, tuple[Cell, ...]]
    costs: dict[int, float]
    conflicts: dict[tuple[int, int], Conflict]
    cost: float = 0.0

    @property
    def conflict_count(self) -> int:
        return len(self.conflicts)


class _Search:
    """One CBS run: the geometry cache, counters and the constraint tree."""

    def __init__(
        self,
        problem: MapfProblem,
        collision: CollisionModel,
        goal_region: GoalRegion,
        options: CbsOptions,
        deadline: Deadline,
    ) -> None:
        self.problem = problem
        self.options = options
        self.deadline = deadline
        self.cache = GeometryCache(problem, collision, goal_region, options)
        self.order = {a.id: k for k, a in enumerate(problem.agents)}
        self.radius = {a.id: collision.bounding_radius(a.id) for a in problem.agents}
        self.low_level_expansions = 0
        self.high_level_expansions = 0
        self.started = time.monotonic()
        self._boxes: dict[tuple[Cell, ...], tuple[float, float, float, float]] = {}

    def replan(self, agent: int, node: _Node) -> LowLevelResult:
        """The agent's cheapest path under the node's constraints.

        With `CbsOptions.goal_avoids_other_paths`, a search that finds no goal clear of the
        other paths is repeated with the plain goal test, so that the extra condition never
        turns a solvable node into a dead end.
        """
        constraints = node.constraints[agent]
        others = tuple((b, p) for b, p in node.paths.items() if b != agent)
        result = plan_path(agent, self.cache, constraints, self.options, self.deadline, others)
        self.low_level_expansions += result.expansions
        if result.cells is None and others and self.options.goal_avoids_other_paths:
            result = plan_path(agent, self.cache, constraints, self.options, self.deadline)
            self.low_level_expansions += result.expansions
        return result

    def _box(self, cells: tuple[Cell, ...]) -> tuple[float, float, float, float]:
        box = self._boxes.get(cells)
        if box is None:
            # Half a cell of slack covers the exact start pose inside the start cell.
            xs = [c[0] for c in cells]
            ys = [c[1] for c in cells]
            r = GRID_RESOLUTION
            box = (
                (min(xs) - 0.5) * r,
                (max(xs) + 0.5) * r,
                (min(ys) - 0.5) * r,
                (max(ys) + 0.5) * r,
            )
            self._boxes[cells] = box
        return box

    def first_conflict(
        self, a: int, cells_a: tuple[Cell, ...], b: int, cells_b: tuple[Cell, ...]
    ) -> Conflict | None:
        """The earliest conflict between two paths (a before b in problem order), if any."""
        ax0, ax1, ay0, ay1 = self._box(cells_a)
        bx0, bx1, by0, by1 = self._box(cells_b)
        reach = self.radius[a] + self.radius[b]
        if ax0 - reach > bx1 or bx0 - reach > ax1 or ay0 - reach > by1 or by0 - reach > ay1:
            return None
        return first_conflict_between(self.cache, self.options, a, cells_a, b, cells_b)

    def update_conflicts(self, node: _Node, agent: int | None) -> None:
        """Recompute the conflicts of `agent`'s pairs (of every pair if `agent` is None)."""
        ids = [a.id for a in self.problem.agents]
        for i, a in enumerate(ids):
            for b in ids[i + 1 :]:
                if agent is not None and agent not in (a, b):
                    continue
                self.deadline.check()  # a pair's check can take milliseconds on a level-3 shelf
                conflict = self.first_conflict(a, node.paths[a], b, node.paths[b])
                if conflict is None:
                    node.conflicts.pop((a, b), None)
                else:
                    node.conflicts[(a, b)] = conflict

    def split(self, conflict: Conflict) -> tuple[tuple[Constraint, ...], ...]:
        """The children's new constraints resolving a conflict (see `ConstraintKind`)."""
        a, b, t = conflict.agent_a, conflict.agent_b, conflict.t
        kind = self.options.constraint_kind
        if conflict.kind is ConflictKind.SWEPT:
            edge_a = EdgeConstraint(a, conflict.source_a, conflict.target_a, t)
            edge_b = EdgeConstraint(b, conflict.source_b, conflict.target_b, t)
            pose_a = self.cache.pose(a, midpoint_key(conflict.source_a, conflict.target_a))
            pose_b = self.cache.pose(b, midpoint_key(conflict.source_b, conflict.target_b))
            home = self.cache.at_start_cell
            home_a = home(a, conflict.source_a) and home(a, conflict.target_a)
            home_b = home(b, conflict.source_b) and home(b, conflict.target_b)
            avoid_b: Constraint = SweptPoseConstraint(a, b, t, pose_b, home_b)
            avoid_a: Constraint = SweptPoseConstraint(b, a, t, pose_a, home_a)
            not_a: Constraint = edge_a
            not_b: Constraint = edge_b
        else:
            pose_a = self.cache.pose(a, location_key(conflict.target_a))
            pose_b = self.cache.pose(b, location_key(conflict.target_b))
            home_a = self.cache.at_start_cell(a, conflict.target_a)
            home_b = self.cache.at_start_cell(b, conflict.target_b)
            avoid_b = PoseConstraint(a, b, t, pose_b, home_b)
            avoid_a = PoseConstraint(b, a, t, pose_a, home_a)
            not_a = VertexConstraint(a, conflict.target_a, t)
            not_b = VertexConstraint(b, conflict.target_b, t)
        if kind is ConstraintKind.VERTEX:
            return (not_a,), (not_b,)
        if kind is ConstraintKind.GEOMETRIC:
            return (avoid_b,), (avoid_a,)
        return (avoid_b,), (not_b,)

    def choose_conflict(self, node: _Node) -> Conflict:
        """The earliest conflict; ties broken by agent order."""
        return min(
            node.conflicts.values(),
            key=lambda c: (c.t, self.order[c.agent_a], self.order[c.agent_b]),
        )

    def child(self, parent: _Node, new_constraints: tuple[Constraint, ...]) -> _Node | None:
        """The parent with extra constraints and the constrained agents replanned.

        None if a constrained agent then has no path.
        """
        constraints = dict(parent.constraints)
        for constraint in new_constraints:
            constraints[constraint.agent] = (*constraints[constraint.agent], constraint)
        child = _Node(constraints, dict(parent.paths), dict(parent.costs), dict(parent.conflicts))
        for agent in dict.fromkeys(c.agent for c in new_constraints):
            planned = self.replan(agent, child)
            if planned.cells is None:
                return None
            child.paths[agent] = planned.cells
            child.costs[agent] = planned.cost
            self.update_conflicts(child, agent)
        child.cost = math.fsum(child.costs.values())
        return child

    def result(
        self,
        status: MapfStatus,
        message: str = '',
        *,
        paths: tuple[AgentPath, ...] = (),
        sum_of_costs: float = math.inf,
        failed_agent: int | None = None,
    ) -> MapfResult:
        """The search's result with its counters."""
        return MapfResult(
            status,
            message,
            paths,
            sum_of_costs,
            self.high_level_expansions,
            self.low_level_expansions,
            time.monotonic() - self.started,
            failed_agent,
        )

    def run(self) -> MapfResult:
        """Build the root, then expand constraint-tree nodes until one is conflict-free."""
        problem = self.problem
        root = _Node({a.id: () for a in problem.agents}, {}, {}, {})
        for agent in problem.agents:
            planned = self.replan(agent.id, root)
            if planned.cells is None:
                message = f'agent {agent.id} cannot reach a pose outside the NGR'
                return self.result(MapfStatus.NO_SOLUTION, message, failed_agent=agent.id)
            root.paths[agent.id] = planned.cells
            root.costs[agent.id] = planned.cost
        root.cost = math.fsum(root.costs.values())
        self.update_conflicts(root, None)
        open_list = _OpenList(self.options.focal_weight)
        open_list.push(root)
        while len(open_list):
            self.deadline.check()
            node = open_list.pop()
            if not node.conflicts:
                paths = tuple(
                    AgentPath(a.id, a.start, node.paths[a.id], node.costs[a.id])
                    for a in problem.agents
                )
                return self.result(MapfStatus.SUCCESS, paths=paths, sum_of_costs=node.cost)
            if self.high_level_expansions >= self.options.max_expansions:
                message = f'CBS reached its limit of {self.options.max_expansions} expansions'
                return self.result(MapfStatus.TIMEOUT, message)
            if self.low_level_expansions >= self.options.max_low_level_expansions:
                message = (
                    f'CBS reached its limit of {self.options.max_low_level_expansions} '
                    'low-level expansions'
                )
                return self.result(MapfStatus.TIMEOUT, message)
            self.high_level_expansions += 1
            for new_constraints in self.split(self.choose_conflict(node)):
                child = self.child(node, new_constraints)
                if child is not None:
                    open_list.push(child)
        message = 'no conflict-free set of paths exists within the time horizon'
        return self.result(MapfStatus.NO_SOLUTION, message)


def first_conflict_between(
    cache: GeometryCache,
    options: CbsOptions,
    a: int,
    cells_a: tuple[Cell, ...],
    b: int,
    cells_b: tuple[Cell, ...],
) -> Conflict | None:
    """The earliest conflict between two agents' paths (module docstring), if any.

    Args:
        cache: the problem's geometry cache.
        options: whether swept conflicts count (`CbsOptions.check_swept`).
        a: the first agent (before b in problem order).
        cells_a: a's cells from t = 0.
        b: the second agent.
        cells_b: b's cells from t = 0.
    """
    last_a, last_b = len(cells_a) - 1, len(cells_b) - 1
    check_swept = options.check_swept
    prev_a = prev_b = None
    prev_home = True
    for t in range(1, max(last_a, last_b) + 1):
        loc_a = None if last_a == 0 else cells_a[min(t, last_a)]
        loc_b = None if last_b == 0 else cells_b[min(t, last_b)]
        home = cache.at_start_cell(a, loc_a) and cache.at_start_cell(b, loc_b)
        if (
            check_swept
            and not (home and prev_home)
            and cache.collide(a, midpoint_key(prev_a, loc_a), b, midpoint_key(prev_b, loc_b))
        ):
            return Conflict(ConflictKind.SWEPT, a, b, t - 1, prev_a, loc_a, prev_b, loc_b)
        if not home and cache.collide(a, location_key(loc_a), b, location_key(loc_b)):
            return Conflict(ConflictKind.VERTEX, a, b, t, loc_a, loc_a, loc_b, loc_b)
        prev_a, prev_b, prev_home = loc_a, loc_b, home
    return None


class _OpenList:
    """The CBS open list.

    With a focal weight w > 1 it pops, among the nodes of cost at most w times the lowest, the
    one with the fewest conflicting pairs (then the cheapest, then the oldest).
    """

    def __init__(self, focal_weight: float) -> None:
        self._w = focal_weight
        self._open: list[tuple[float, int, int, _Node]] = []
        self._focal: list[tuple[int, float, int, _Node]] = []
        self._taken: set[int] = set()
        self._count = 0

    def __len__(self) -> int:
        return len(self._open) - len(self._taken)

    def push(self, node: _Node) -> None:
        self._count += 1
        heapq.heappush(self._open, (node.cost, node.conflict_count, self._count, node))
        if self._w > 1:
            heapq.heappush(self._focal, (node.conflict_count, node.cost, self._count, node))

    def pop(self) -> _Node:
        while self._open[0][2] in self._taken:
            self._taken.discard(heapq.heappop(self._open)[2])
        if self._w == 1:
            return heapq.heappop(self._open)[3]
        bound = self._open[0][0] * self._w
        skipped = []
        while True:
            entry = heapq.heappop(self._focal)
            if entry[1] <= bound:
                break
            skipped.append(entry)
        for other in skipped:
            heapq.heappush(self._focal, other)
        self._taken.add(entry[2])
        return entry[3]


def solve(
    problem: MapfProblem,
    collision: CollisionModel,
    goal_region: GoalRegion,
    options: CbsOptions | None = None,
    deadline: Deadline | None = None,
) -> MapfResult:
    """Solve the MAPF abstraction with CBS: move every agent outside the NGR (paper §IV-A).

    Args:
        problem: agents and their start poses.
        collision: 3-D collision port (static obstacles and agent-agent).
        goal_region: the NGR test.
        options: solver options (defaults: optimal CBS, reference costs, 30 s).
        deadline: the caller's budget; CBS stops at the earlier of it and
            `CbsOptions.time_limit`.

    Returns:
        The result; when it is SUCCESS its paths are conflict-free and end outside the NGR.
    """
    options = options or CbsOptions()
    budget = Deadline(math.inf) if deadline is None else deadline
    search = _Search(problem, collision, goal_region, options, budget.sub(options.time_limit))
    for agent in problem.agents:
        x, y, _ = agent.start.position
        if not problem.bounds.contains(x, y):
            bounds = problem.bounds
            message = (
                f'agent {agent.id} starts at ({x:.4f}, {y:.4f}) m, outside the floor rectangle '
                f'({bounds.x_min}, {bounds.x_max}) x ({bounds.y_min}, {bounds.y_max})'
            )
            return search.result(MapfStatus.INVALID_INPUT, message, failed_agent=agent.id)
    try:
        return search.run()
    except DeadlineExpired:
        return search.result(MapfStatus.TIMEOUT, 'CBS ran out of time')
