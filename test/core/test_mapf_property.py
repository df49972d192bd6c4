"""Property tests: CBS (w = 1) is optimal and valid on tiny random shelves.

The oracle is an exhaustive uniform-cost search over the joint state of all agents, written
here from the rules of the abstraction and sharing no code with CBS. A joint state holds, per
agent, its location (the exact start pose or a cell) and whether its path has ended; every
joint action moves or parks each agent, and is legal if no two agents collide at the new time
step or halfway through the step (unless both are at their start cells). An agent may end its
path only outside the NGR. The cost is the sum of the agents' step costs.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass
from typing import Any

from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from mapf_toys import DiscWorld, Rect, grid_bounds, problem_of

from m4m_core.geometry import Pose
from m4m_core.mapf import (
    CbsOptions,
    ConstraintKind,
    MapfProblem,
    MapfStatus,
    solve,
    validate_solution,
)

I0, J0 = 60, -55
"""Lowest cell of the test grids."""

EXHAUSTIVE_EXPANSION_CAP = 60_000
"""Joint states the oracle may expand before the instance is discarded as too big."""

Loc = tuple[int, int] | None
JointState = tuple[tuple[Loc, bool], ...]


def step_cost(clearance: float) -> float:
    """The reference step cost (1 + 2^(1 - d / 0.15)) x 1000 (docs/reference.md §5.2)."""
    return float((1.0 + 2.0 ** (1.0 - clearance / 0.15)) * 1000.0)


class OracleTooBigError(Exception):
    """The oracle's expansion cap was hit."""


def exhaustive_optimum(problem: MapfProblem, world: DiscWorld) -> float | None:
    """The optimal sum of costs by joint-state uniform-cost search, None if infeasible."""
    agents = problem.agents
    n = len(agents)

    def pose(k: int, loc: Loc) -> Pose:
        start = agents[k].start
        if loc is None:
            return start
        return start.with_position(loc[0] * 0.01, loc[1] * 0.01, start.position[2])

    def mid(k: int, a: Loc, b: Loc) -> Pose:
        pa, pb = pose(k, a).position, pose(k, b).position
        return agents[k].start.with_position((pa[0] + pb[0]) / 2, (pa[1] + pb[1]) / 2, pa[2])

    def home(k: int, loc: Loc) -> bool:
        return loc is None or loc == agents[k].start_cell

    def hit(k: int, pk: Pose, m: int, pm: Pose) -> bool:
        return world.agents_collide(agents[k].id, pk, agents[m].id, pm)

    moves_of: dict[tuple[int, Loc], list[tuple[Loc, float]]] = {}

    def moves(k: int, loc: Loc) -> list[tuple[Loc, float]]:
        key = (k, loc)
        if key not in moves_of:
            i, j = agents[k].start_cell if loc is None else loc
            out: list[tuple[Loc, float]] = []
            for di, dj in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)):
                cell = (i + di, j + dj)
                p = pose(k, cell)
                if problem.bounds.contains(p.position[0], p.position[1]) and not (
                    world.agent_vs_static(agents[k].id, p)
                ):
                    out.append((cell, step_cost(world.static_clearance(agents[k].id, p))))
            moves_of[key] = out
        return moves_of[key]

    initial: JointState = tuple((None, False) for _ in agents)
    best: dict[JointState, float] = {initial: 0.0}
    heap: list[tuple[float, int, JointState]] = [(0.0, 0, initial)]
    counter = itertools.count(1)
    expanded = 0
    while heap:
        g, _, state = heapq.heappop(heap)
        if g > best[state]:
            continue
        if all(done for _, done in state):
            return g
        expanded += 1
        if expanded > EXHAUSTIVE_EXPANSION_CAP:
            raise OracleTooBigError
        options: list[list[tuple[Loc, bool, float]]] = []
        for k, (loc, done) in enumerate(state):
            choices: list[tuple[Loc, bool, float]] = []
            if done or world.is_outside(agents[k].id, pose(k, loc)):
                choices.append((loc, True, 0.0))
            if not done:
                choices.extend((cell, False, c) for cell, c in moves(k, loc))
            options.append(choices)
        for combo in itertools.product(*options):
            legal = True
            for k, m in itertools.combinations(range(n), 2):
                old_k, old_m = state[k][0], state[m][0]
                new_k, new_m = combo[k][0], combo[m][0]
                home_now = home(k, new_k) and home(m, new_m)
                home_before = home(k, old_k) and home(m, old_m)
                if not (home_now and home_before) and hit(
                    k, mid(k, old_k, new_k), m, mid(m, old_m, new_m)
                ):
                    legal = False
                    break
                if not home_now and hit(k, pose(k, new_k), m, pose(m, new_m)):
                    legal = False
                    break
            if not legal:
                continue
            new_state: JointState = tuple((loc, done) for loc, done, _ in combo)
            new_g = g + sum(c for _, _, c in combo)
            if new_g < best.get(new_state, math.inf):
                best[new_state] = new_g
                heapq.heappush(heap, (new_g, next(counter), new_state))
    return None


@dataclass(frozen=True)
class Instance:
    problem: MapfProblem
    world: DiscWorld


@st.composite
def instances(draw: st.DrawFn) -> Instance:
    """Tiny random shelves: 2-3 disc agents, a few obstacles and an NGR strip."""
    n_agents = draw(st.sampled_from([2, 2, 3]))
    nx = draw(st.integers(4, 6))
    ny = draw(st.integers(4, 6)) if n_agents == 2 else draw(st.integers(4, 5))
    cells = [(I0 + i, J0 + j) for i in range(nx) for j in range(ny)]
    starts = draw(
        st.lists(st.sampled_from(cells), min_size=n_agents, max_size=n_agents, unique=True)
    )
    offsets = st.floats(-0.004, 0.004, allow_nan=False)
    radius = st.sampled_from([0.004, 0.0065, 0.0085, 0.0105])
    radii = {k + 1: draw(radius) for k in range(n_agents)}
    start_xy = {
        k + 1: (c[0] * 0.01 + draw(offsets), c[1] * 0.01 + draw(offsets))
        for k, c in enumerate(starts)
    }
    obstacle_cells = draw(st.lists(st.sampled_from(cells), max_size=3, unique=True))
    obstacles = [
        Rect(i * 0.01 - 0.002, i * 0.01 + 0.002, j * 0.01 - 0.002, j * 0.01 + 0.002)
        for i, j in obstacle_cells
        if (i, j) not in starts
    ]
    horizontal = draw(st.booleans())
    low = draw(st.integers(0, (ny if horizontal else nx) - 3))
    width = draw(st.integers(1, 3))
    if horizontal:
        y0, y1 = (J0 + low) * 0.01 - 0.003, (J0 + low + width - 1) * 0.01 + 0.003
        ngr = Rect(0.0, 2.0, y0, y1)
    else:
        x0, x1 = (I0 + low) * 0.01 - 0.003, (I0 + low + width - 1) * 0.01 + 0.003
        ngr = Rect(x0, x1, -2.0, 0.0)
    world = DiscWorld(radii, obstacles, [ngr])
    return Instance(problem_of(start_xy, grid_bounds(I0, J0, nx, ny)), world)


SETTINGS = settings(
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
"""Derandomized: the same examples in every run, so the suite's outcome does not vary."""

NO_CLOCK = 1e6
"""A CBS time limit, seconds, that never applies: these tests limit work (expansions) instead,
so their outcome does not depend on the machine's load."""


def optimum_or_discard(instance: Instance) -> float | None:
    """The oracle's optimum; instances too big for the oracle are discarded."""
    try:
        optimum = exhaustive_optimum(instance.problem, instance.world)
    except OracleTooBigError:
        assume(False)
        raise
    event('infeasible' if optimum is None else 'feasible')
    return optimum


HEURISTIC = st.sampled_from(
    [
        {'goal_heuristic': False},
        {'goal_heuristic': True, 'goal_heuristic_after': 0},
        {'goal_heuristic': True, 'goal_heuristic_after': 5},
    ]
)
"""`CbsOptions` low levels: uniform-cost search, A* throughout, A* after 5 states."""


@settings(SETTINGS, max_examples=70)
@given(
    instances(),
    st.sampled_from([ConstraintKind.DISJUNCTIVE, ConstraintKind.VERTEX]),
    HEURISTIC,
)
def test_optimal_cbs_matches_the_exhaustive_optimum(
    instance: Instance, kind: ConstraintKind, low_level: dict[str, Any]
) -> None:
    problem, world = instance.problem, instance.world
    optimum = optimum_or_discard(instance)
    event(f'low level {low_level}')
    if optimum is None:
        options = CbsOptions.optimal(
            constraint_kind=kind,
            time_limit=NO_CLOCK,
            max_expansions=200,
            **low_level,
        )
        result = solve(problem, world, world, options)
        assert result.status in (MapfStatus.NO_SOLUTION, MapfStatus.TIMEOUT)
        assert not result.paths
        return
    options = CbsOptions.optimal(
        constraint_kind=kind,
        time_limit=NO_CLOCK,
        max_expansions=20000,
        **low_level,
    )
    result = solve(problem, world, world, options)
    if result.status is MapfStatus.TIMEOUT:
        assume(False)  # too hard to check here, as instances too big for the oracle
    assert result.status is MapfStatus.SUCCESS, result.message
    event(f'{len(result.moved_agents)} agents moved')
    event('conflicts resolved' if result.high_level_expansions else 'conflict-free root')
    validate_solution(problem, result.paths, world, world)
    assert math.isclose(result.sum_of_costs, optimum, rel_tol=1e-9)
    assert math.isclose(math.fsum(p.cost for p in result.paths), optimum, rel_tol=1e-9)


@settings(SETTINGS, max_examples=30)
@given(instances(), HEURISTIC)
def test_reference_cbs_is_valid_and_never_beats_the_optimum(
    instance: Instance, low_level: dict[str, Any]
) -> None:
    problem, world = instance.problem, instance.world
    optimum = optimum_or_discard(instance)
    options = CbsOptions(time_limit=NO_CLOCK, max_expansions=200, **low_level)
    result = solve(problem, world, world, options)
    if optimum is None:
        assert result.status in (MapfStatus.NO_SOLUTION, MapfStatus.TIMEOUT)
        return
    if result.status is not MapfStatus.SUCCESS:
        event('reference CBS incomplete here')
        return
    validate_solution(problem, result.paths, world, world)
    assert result.sum_of_costs >= optimum * (1 - 1e-9)
    event('optimal' if math.isclose(result.sum_of_costs, optimum, rel_tol=1e-9) else 'suboptimal')
