"""Options of the M4M loop (`m4m_core.planning.m4m.loop.plan_m4m`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from m4m_core.options import bound, check_options
from m4m_core.planning.push import PushOptions
from m4m_core.planning.push_validation import Selection
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.sim.uncertainty import UncertaintyOptions

Algorithm = Literal['m4m', 'm4m_hat']
ObjectOrder = Literal['paper', 'random']


@dataclass(frozen=True, slots=True)
class M4MOptions:
    """Options of `plan_m4m`.

    Attributes:
        budget: total planning time, seconds (> 0; paper 120, reference HEAD 300).
        seed: seed of the one random generator (any integer >= 0).
        algorithm: ``'m4m'`` (Algorithm 1) or ``'m4m_hat'`` (CBS once).
        object_order: ``'paper'`` (every moving object in order until a valid push) or
            ``'random'`` (one uniformly drawn moving object per iteration, the reference).
        candidates_per_push: push candidates planned per object and simulated as one batch
            (>= 1; 1 is the paper's one ψ per PlanPush). The plan depends on this, not on
            ``workers``.
        workers: simulator processes validating a batch in parallel (>= 1).
        selection: which valid candidate of a batch is committed: ``'first'`` in candidate
            order or ``'closest'`` to the MAPF goal (see `m4m_core.planning.push_validation`).
        simulate_final: simulate the whole plan before accepting a retrieval (the reference
            did not at HEAD); a plan then succeeds only if it replays without violation.
        retrieval_attempts: retrievals planned per final attempt while the simulation rejects
            them (>= 1).
        reuse_simple_retrieval: while no push is committed (the arm at its start), the first
            final attempt takes π̂ itself as PlanRetrieval(O_I ∪ O_M) when every movable object
            is outside its NGR, which holds the arm's conservative sphere model and the carried
            OoI along π̂, so π̂ then misses the movables too. With ``simulate_final`` the plan is
            simulated as any other, and a π̂ that fails there is replanned. Unlike a planned
            retrieval, π̂ keeps no clearance from the movables beyond the NGR's (the planner
            pads the arm by 5 mm), and the open fingers are not part of the default NGR, which
            only the simulation then checks. False: Algorithm 1's call. Our addition.
        clear_retrieval_rounds: when CBS moves no object (every movable is outside the NGR)
            but the final retrieval failed, it is tried again this many more rounds before the
            run ends with NO_RETRIEVAL_PATH (>= 0). Algorithm 1 does not cover this case (it
            would loop without replanning until the time runs out); the failure then comes
            from sampling (grasp, approach) or the simulation, so another round can succeed.
        replan_after: M4M loop iterations in a row without a valid push after which CBS
            replans with, for every object it moved, the goals in the direction the pushes
            failed forbidden (`m4m_core.planning.push_room.ForbiddenDirections`); >= 0, 0 never
            (Algorithm 1, which then retries the same goals until the budget runs out). The
            forbidden directions are dropped when a push is committed, or when CBS finds no
            solution with them. Our addition.
        forbidden_half_angle: half the opening of each forbidden cone of directions, radians,
            in (0, π] (used when ``probe_directions`` is 0).
        probe_directions: when CBS replans around failed pushes, PlanPush is first tried, for
            every object whose pushes failed, toward this many evenly spaced directions
            (>= 0; 0: only the failed direction is forbidden). The directions with no push
            are forbidden too, each with a cone of half-angle π / ``probe_directions``, so CBS
            learns which moves the arm can make (`_blocked_headings`). Our addition.
        probe_distance: length of each probe's straight move, metres (> 0).
        max_undone_pushes: when CBS finds no solution after a committed push (the push left
            the objects where CBS cannot clear the NGR), or its replanning around failed
            pushes (``replan_after``) comes back to a restriction it already answered in this
            scene (every answer CBS can give here has failed: the push left the objects where
            the arm cannot push them), the last push is undone: the scene, the arm and the
            plan return to before it, and CBS replans with that push's direction of motion
            forbidden for the pushed object. At most this many pushes are undone per run
            (>= 0; 0: the paper, whose loop has no undo, ends with the MAPF failure, or keeps
            retrying the failed answer). Our addition. (Measured on level-3 problem 300013:
            without the second case the loop spent 102 of its 120 s planning pushes (1,795
            rounds, 4 pushes committed); with it the problem was solved in 89-92 s.)
        push: PlanPush parameters.
        start_q: the arm's start configuration, radians (default the home configuration).
        robust_worlds: perturbed worlds a push and the final plan must also hold in (robust
            validation, `m4m_core.planning.robustness`; 0-16, 0 off: the paper's one nominal
            world). The worlds are drawn from ``seed`` with `uncertainty`. Our addition.
        robust_min_fraction: the share of the perturbed worlds that must hold, in (0, 1].
        uncertainty: the uncertainty model the perturbed worlds are drawn from.
    """

    budget: float = field(default=120.0, metadata=bound(unit='s', min=0.0, min_exclusive=True))
    seed: int = field(default=0, metadata=bound(min=0))
    algorithm: Algorithm = 'm4m'
    object_order: ObjectOrder = 'paper'
    candidates_per_push: int = field(default=1, metadata=bound(min=1))
    workers: int = field(default=1, metadata=bound(min=1))
    selection: Selection = 'first'
    simulate_final: bool = True
    retrieval_attempts: int = field(default=2, metadata=bound(min=1))
    reuse_simple_retrieval: bool = True
    clear_retrieval_rounds: int = field(default=2, metadata=bound(min=0))
    replan_after: int = field(default=20, metadata=bound(min=0))
    forbidden_half_angle: float = field(
        default=math.radians(45.0),
        metadata=bound(unit='rad', min=0.0, max=math.pi, min_exclusive=True),
    )
    probe_directions: int = field(default=8, metadata=bound(min=0))
    probe_distance: float = field(
        default=0.05, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    max_undone_pushes: int = field(default=8, metadata=bound(min=0))
    push: PushOptions = field(default_factory=PushOptions)
    robust_worlds: int = field(default=0, metadata=bound(min=0, max=16))
    robust_min_fraction: float = field(
        default=1.0, metadata=bound(min=0.0, min_exclusive=True, max=1.0)
    )
    uncertainty: UncertaintyOptions = field(default_factory=UncertaintyOptions)
    start_q: tuple[float, ...] = field(
        default=HOME_ARM_POSITIONS, metadata=bound(unit='rad', length=len(HOME_ARM_POSITIONS))
    )

    def __post_init__(self) -> None:
        check_options(self)
