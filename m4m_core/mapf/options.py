"""Options of the MAPF solver (paper §IV-A; docs/reference.md §5.2-5.4)."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

from m4m_core.options import bound, check_options


class ConstraintKind(enum.Enum):
    """How CBS splits a conflict between two agents into two child constraints."""

    VERTEX = 'vertex'
    """Classic CBS: 'agent a is not at location l at time t' (and 'does not move l -> l2 between t
    and t + 1' for swept conflicts) for each agent. Sound: CBS stays complete and optimal, but
    large agents need one split per 1 cm shift, so it is slow on shelf problems."""
    DISJUNCTIVE = 'disjunctive'
    """'a must not collide with b at b's conflicting pose' / 'b is not at that location': the two
    children cover every valid solution (sound, optimal), and the first prunes like the
    reference's constraint."""
    GEOMETRIC = 'geometric'
    """The reference's constraint (docs/reference.md §5.3), for each agent: 'a must not collide
    with b placed at b's conflicting pose at time t'. Prunes much more per split, but is not sound:
    a solution in which both agents left their conflicting poses can be cut off, so optimality
    and completeness are lost."""


@dataclass(frozen=True, slots=True)
class CbsOptions:
    """Options of Conflict-Based Search and its low-level search.

    The defaults are the reference's CBS (docs/reference.md §5): geometric constraints and the goal
    test that avoids the other agents' paths, with an optimal (w = 1) high level and a uniform-cost
    low level (`goal_heuristic` turns it to A*, which finds paths of the same cost). That
    combination is fast on shelf problems (tens of ms for 15 objects) but not guaranteed optimal or
    complete. `CbsOptions.optimal()` gives CBS that is optimal on the sum of costs (as the paper
    states), at a much higher run time on cluttered shelves.

    Attributes:
        time_limit: CBS wall-time limit in seconds (> 0; reference 30 s), on top of the
            caller's `Deadline`.
        max_expansions: largest number of high-level (constraint-tree) expansions (>= 1); the
            search then ends as TIMEOUT. Unlike the time limit it does not depend on the
            machine's speed, so a search it ends ends the same way everywhere: the default stops
            well before 30 s on the 2-core dev VM (optimal CBS: about 110-300 expansions/s).
        max_low_level_expansions: largest number of low-level states expanded over all the
            searches of one solve (>= 1); the search then ends as TIMEOUT, checked between
            constraint-tree expansions. Also machine-independent: a constraint tree whose
            children are dead ends (an agent with no reachable goal explores every cell at every
            time step) costs millions of low-level expansions for a few hundred high-level
            ones, 35,000-170,000 a second on the 2-core dev VM. Measured on level-3 problems:
            the successful solves used up to 0.8 million, the ones the 30 s time limit ended
            1.1-4.9 million.
        focal_weight: high-level suboptimality bound w (>= 1). 1 is plain optimal CBS (the
            paper); w > 1 expands, among the nodes whose cost is at most w times the lowest,
            the one with the fewest conflicting agent pairs (bounded-suboptimal, as the
            reference's ECBS intends).
        max_time_steps: largest path duration in time steps (>= 1); bounds every low-level
            search so it terminates.
        cost_scale: multiplier of every step cost (> 0; reference ``mapf/cost_mult`` 1000).
        proximity_cost: add the obstacle-proximity term to each step's cost.
        proximity_weight: weight of the proximity term (>= 0; reference 1).
        proximity_scale: distance in metres over which the proximity term halves (> 0;
            reference 0.15 m). A step to a cell at clearance d costs
            ``cost_scale * (1 + proximity_weight * 2 ** (1 - d / proximity_scale))``.
        constraint_kind: how conflicts are split (see `ConstraintKind`; VERTEX and DISJUNCTIVE
            keep CBS optimal, GEOMETRIC is the reference's choice).
        goal_avoids_other_paths: the reference's extra goal condition: an agent may only end at
            a location that does not collide with the other agents' current paths from then
            on. Far fewer conflicts, but CBS is then no longer optimal.
        check_swept: also detect conflicts during a step (agents' midpoint poses between t
            and t + 1 colliding), not only at integer time steps.
        goal_heuristic: let the low level turn to A* with the cost-to-go heuristic
            (`GeometryCache.goal_cost`; our addition). False (the default): the reference's
            uniform-cost search throughout. The heuristic is admissible and consistent, so
            every low-level path stays a cheapest one, and cells from which no cell outside the
            NGR can be reached are pruned. Off by default because its table is not yet cheap
            enough: on the first CBS calls of level-3 problems 300005, 300014, 300015 and
            300018 (7-8 of 15 objects in the NGR, CBS ending at its limits before the
            fallback) it adds 6-8 s, the tables of up to 15 agents, while M4M with it on
            solved the same problems of the paper preset (`bench/results/cbs_astar/`).
        goal_heuristic_after: low-level states one agent may expand, over the searches of one
            solve, before its searches become A* (>= 0; 0: from the first search). Building
            the heuristic tests the NGR at every cell the agent reaches from its start without
            leaving the NGR: 0.2-1.0 s for the 600-3,000 cells of level-1 and level-3 objects
            on the 2-core dev VM, where the low level expands about 60,000 states a second, so
            an agent pays for it only once its searches have taken a comparable time.
            (Measured on the 19 CBS calls of an M4M run on level-3 problem 300002: 76 s of CBS
            with uniform-cost search, 50 s with A* after 10,000 states, 49 s with A*
            throughout; the first call of level-1 problem 100017 took 0.15 s after 10,000 and
            0.94 s throughout.)
    """

    time_limit: float = field(
        default=30.0, metadata=bound(unit='s', min=0.0, min_exclusive=True, finite=False)
    )
    max_expansions: int = field(default=3000, metadata=bound(min=1))
    max_low_level_expansions: int = field(default=1_000_000, metadata=bound(min=1))
    focal_weight: float = field(default=1.0, metadata=bound(min=1.0))
    max_time_steps: int = field(default=300, metadata=bound(min=1))
    cost_scale: float = field(default=1000.0, metadata=bound(min=0.0, min_exclusive=True))
    proximity_cost: bool = True
    proximity_weight: float = field(default=1.0, metadata=bound(min=0.0))
    proximity_scale: float = field(
        default=0.15, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    constraint_kind: ConstraintKind = ConstraintKind.GEOMETRIC
    goal_avoids_other_paths: bool = True
    check_swept: bool = True
    goal_heuristic: bool = False
    goal_heuristic_after: int = field(default=10_000, metadata=bound(min=0))

    def __post_init__(self) -> None:
        check_options(self)

    @classmethod
    def optimal(cls, **overrides: Any) -> CbsOptions:
        """Options for CBS that is optimal on the sum of costs (sound constraints, plain goals).

        Args:
            **overrides: other fields to set.
        """
        fields: dict[str, Any] = {
            'constraint_kind': ConstraintKind.DISJUNCTIVE,
            'goal_avoids_other_paths': False,
        }
        fields.update(overrides)
        return cls(**fields)

    def step_cost(self, clearance: float) -> float:
        """Cost of one action (move or wait) ending at a cell with this static clearance (m)."""
        penalty = 0.0
        if self.proximity_cost:
            penalty = self.proximity_weight * 2.0 ** (1.0 - clearance / self.proximity_scale)
        return self.cost_scale * (1.0 + penalty)
