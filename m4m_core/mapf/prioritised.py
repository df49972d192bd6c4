"""Prioritised planning: the MAPF fallback for when CBS reaches its limits (our addition).

The paper solves the MAPF abstraction with CBS only (§IV-A). On crowded level-3 shelves (8 of 15
objects inside the NGR) CBS can spend its whole work limit splitting conflicts; then M4M has no
rearrangement to try. Prioritised planning (Erdmann and Lozano-Pérez, 1987; Silver, 2005) plans
the agents one at a time in a priority order, each avoiding every path planned before it
(`m4m_core.mapf.low_level`, reserved paths). It is neither complete nor optimal, but one order
costs one low-level search per agent, so several orders fit in the time CBS would spend on a
few splits.

Orders tried: the agents inside the NGR first, those with the costlier solo paths first (they
have the least choice), then the agents outside it, which mostly stay; then orders with the
inside agents shuffled by a generator seeded from `PrioritisedOptions.seed`. Every solution is
checked with CBS's own conflict test before it is returned.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from m4m_core.deadline import Deadline, DeadlineExpired
from m4m_core.mapf.cbs import MapfResult, MapfStatus, first_conflict_between
from m4m_core.mapf.geometry_cache import GeometryCache
from m4m_core.mapf.low_level import plan_path
from m4m_core.mapf.options import CbsOptions
from m4m_core.mapf.ports import CollisionModel, GoalRegion
from m4m_core.mapf.problem import AgentPath, Cell, MapfProblem
from m4m_core.options import bound, check_options


@dataclass(frozen=True, slots=True)
class PrioritisedOptions:
    """When and how hard prioritised planning backs up CBS.

    Attributes:
        enabled: run it when CBS ends at its expansion or time limit (not at the caller's
            deadline); False gives the paper's CBS alone.
        orders: how many priority orders to try (>= 1); the first is the heuristic one.
        seed: seed of the shuffled orders (>= 0), so that a problem always gets the same ones.
    """

    enabled: bool = True
    orders: int = field(default=8, metadata=bound(min=1))
    seed: int = field(default=0, metadata=bound(min=0))

    def __post_init__(self) -> None:
        check_options(self)


def _priority_orders(
    problem: MapfProblem,
    cache: GeometryCache,
    options: CbsOptions,
    prioritised: PrioritisedOptions,
    deadline: Deadline,
) -> tuple[list[tuple[int, ...]], int]:
    """The orders to try, and the low-level expansions spent on the solo paths."""
    inside, outside = [], []
    solo_cost: dict[int, float] = {}
    expansions = 0
    for agent in problem.agents:
        if cache.outside(agent.id, None):
            outside.append(agent.id)
            continue
        solo = plan_path(agent.id, cache, (), options, deadline)
        expansions += solo.expansions
        solo_cost[agent.id] = solo.cost
        inside.append(agent.id)
    first = sorted(inside, key=lambda a: -solo_cost[a])
    orders = [(*first, *outside)]
    rng = np.random.default_rng(prioritised.seed)
    for _ in range(prioritised.orders - 1):
        shuffled = [inside[k] for k in rng.permutation(len(inside))]
        orders.append((*shuffled, *outside))
    return orders, expansions


def solve_prioritised(
    problem: MapfProblem,
    collision: CollisionModel,
    goal_region: GoalRegion,
    options: CbsOptions,
    prioritised: PrioritisedOptions,
    deadline: Deadline,
) -> MapfResult:
    """Move every agent outside the NGR by prioritised planning (module docstring).

    Args:
        problem: agents and their start poses.
        collision: 3-D collision port.
        goal_region: the NGR test.
        options: the low-level search's options (costs, horizon, swept checks); the
            constraint-tree options are unused.
        prioritised: how many orders to try, and their seed.
        deadline: the caller's budget.

    Returns:
        SUCCESS with conflict-free paths ending outside the NGR (`high_level_expansions` counts
        the orders tried), NO_SOLUTION when no order worked, TIMEOUT when the deadline came
        first.
    """
    started = time.monotonic()
    cache = GeometryCache(problem, collision, goal_region, options)
    expansions = 0
    tried = 0

    def result(status: MapfStatus, message: str, paths: tuple[AgentPath, ...] = ()) -> MapfResult:
        cost = math.fsum(p.cost for p in paths) if paths else math.inf
        return MapfResult(
            status, message, paths, cost, tried, expansions, time.monotonic() - started
        )

    try:
        orders, expansions = _priority_orders(problem, cache, options, prioritised, deadline)
        for order in orders:
            tried += 1
            planned: dict[int, tuple[Cell, ...]] = {}
            costs: dict[int, float] = {}
            for agent in order:
                path = plan_path(
                    agent, cache, (), options, deadline, reserved=tuple(planned.items())
                )
                expansions += path.expansions
                if path.cells is None:
                    break
                planned[agent], costs[agent] = path.cells, path.cost
            else:
                paths = tuple(
                    AgentPath(a.id, a.start, planned[a.id], costs[a.id]) for a in problem.agents
                )
                if _conflict_free(problem, cache, paths, options):
                    return result(MapfStatus.SUCCESS, '', paths)
    except DeadlineExpired:
        return result(MapfStatus.TIMEOUT, 'prioritised planning ran out of time')
    message = f'prioritised planning found no solution in {tried} priority orders'
    return result(MapfStatus.NO_SOLUTION, message)


def _conflict_free(
    problem: MapfProblem,
    cache: GeometryCache,
    paths: tuple[AgentPath, ...],
    options: CbsOptions,
) -> bool:
    """True if no two paths conflict by CBS's own test."""
    for i, first in enumerate(paths):
        for second in paths[i + 1 :]:
            if first_conflict_between(
                cache, options, first.agent_id, first.cells, second.agent_id, second.cells
            ):
                return False
    return True
