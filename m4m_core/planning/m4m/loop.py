"""The M4M loop (paper Algorithm 1) and M4M-hat (paper §V), written against small ports.

M4M (Algorithm 1):

1. π̂ = PlanRetrieval(O_I): retrieve the object of interest with only the immovables as obstacles;
   the negative goal region (NGR) is the volume the arm sweeps along π̂.
2. While time remains: if ``replan``, try PlanRetrieval(O_I ∪ O_M) from the arm's current state;
   success ends the search. Otherwise call CBS on the movables' latest poses with the NGR as
   goal condition, and clear ``replan``. Then, for each object that moves in the MAPF solution,
   PlanPush along its path and SimulatePush; the first valid push is committed to Ψ, every
   object takes its simulated pose, the arm its end state, ``replan`` is set, and the loop
   restarts.

Object order: ``'paper'`` loops over the moving objects in MAPF problem (object id) order, as
Algorithm 1; ``'random'`` makes one push attempt per iteration for a uniformly drawn moving
object, as the reference implementation does.

M4M-hat (paper §V, `m4m_core.planning.m4m.hat`): CBS is called once. Push attempts then go along
the first CBS paths — an object already pushed is pushed from where it is toward its first MAPF
goal, and skipped once it is outside the NGR — and the final retrieval is tried after every
committed push.

One `Deadline` flows through every stage; all randomness comes from one generator seeded with
`M4MOptions.seed`, and the stages are bounded by work limits (RRT iterations, grasp and push
samples), not by wall-clock sub-budgets, so the same scene, options and seed give the same plan
however loaded the machine is, as long as the overall deadline does not expire (the result is
then TIMEOUT). CBS still has its own wall-time limit (`CbsOptions.time_limit`, 30 s), which the
benchmark's problems stay far below. A final simulation that would not end before the deadline
is not started and the run ends as TIMEOUT.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from m4m_core.geometry import wrap_angle
from m4m_core.mapf.cbs import MapfResult, MapfStatus
from m4m_core.mapf.ports import GoalRegion
from m4m_core.planning.m4m.hat import m4m_hat_loop
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.m4m.ports import M4MPorts
from m4m_core.planning.m4m.results import M4MResult
from m4m_core.planning.m4m.run import (
    Run,
    agent_path_xy,
    final_retrieval,
    mapf_failure,
    moving_objects,
    retrieval_failure,
)
from m4m_core.planning.push_room import ForbiddenDirections
from m4m_core.planning.status import PlanningStatus
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.scene.pregrasp import with_pregrasp


def plan_m4m(scene: Scene, ports: M4MPorts, options: M4MOptions | None = None) -> M4MResult:
    """Plan the retrieval of ``scene.ooi`` with M4M or M4M-hat (see the module docstring).

    Args:
        scene: the problem, with the objects' initial poses.
        ports: the stages (retrieval, NGR, CBS, PlanPush, SimulatePush).
        options: budget, seed, algorithm and stage options.

    Returns:
        The result; on SUCCESS its plan is the committed pushes followed by the retrieval.
    """
    options = options or M4MOptions()
    run = Run(scene, ports, options)
    if scene.pregrasp is None:  # a perceived scene: the same derived pre-grasp in every path
        with run.clock.stage('retrieval'):
            run.scene = with_pregrasp(scene)
        run.scenes[0] = run.scene
    immovable_ids = frozenset(o.id for o in scene.immovables)
    every_id = frozenset(o.id for o in scene.objects if o.kind is not ObjectKind.SHELF)
    simple = run.retrieve(immovable_ids)
    run.simple = simple
    if simple.status is not PlanningStatus.SUCCESS or simple.trajectory is None:
        return retrieval_failure(run, simple, 'PlanRetrieval(O_I) (π̂)')
    with run.clock.stage('retrieval'):
        goal_region = ports.ngr.goal_region(run.scene, simple)
    run.goal_region = goal_region
    if options.algorithm == 'm4m':
        return _m4m_loop(run, goal_region, every_id)
    return m4m_hat_loop(run, goal_region, every_id)


def _m4m_loop(run: Run, goal_region: GoalRegion, every_id: frozenset[int]) -> M4MResult:
    replan = True
    clear_rounds = 0
    mapf: MapfResult | None = None
    forbidden: dict[int, list[float]] = {}
    answers: dict[_Restriction, MapfResult] = {}
    restrictions: set[_Restriction] = set()
    probes: dict[int, tuple[float, ...]] = {}
    failed_rounds = 0
    while not run.deadline.expired:
        run.counts['iterations'] += 1
        if replan:
            final = final_retrieval(run, every_id)
            if final is not None:
                return run.result(PlanningStatus.SUCCESS, 'retrieval found', final)
            if run.deadline.expired or run.out_of_time:
                break
        if replan or mapf is None:
            mapf = _cbs_without(run, goal_region, forbidden, answers, probes)
            asked = _restriction(forbidden)
            revisited = bool(mapf) and asked in restrictions
            restrictions.add(asked)
            if (not mapf or revisited) and _can_undo(run, mapf):
                run.undo_push()
                forbidden = {agent: list(h) for agent, h in run.undone.items()}
                answers.clear()
                probes.clear()
                restrictions.clear()
                failed_rounds = 0
                replan, mapf = False, None
                continue
            if not mapf:
                return mapf_failure(run, mapf)
            replan = False
            if not mapf.moved_agents:
                if clear_rounds < run.options.clear_retrieval_rounds:
                    clear_rounds += 1
                    replan = True
                    continue
                message = (
                    f'stage PlanRetrieval(O_I ∪ O_M), object {run.scene.ooi_id} (OoI): CBS '
                    'moves no object (all are outside the NGR) but no retrieval avoids them; '
                    f'{run.last_failure}'
                )
                return run.result(PlanningStatus.NO_RETRIEVAL_PATH, message)
        for object_id in moving_objects(run, mapf):
            if run.deadline.expired or run.out_of_time:
                break
            if run.try_push(object_id, agent_path_xy(mapf, object_id)):
                replan = True
                break
        if run.out_of_time:
            break
        if replan:
            forbidden.clear()
            answers.clear()
            probes.clear()
            restrictions.clear()
            failed_rounds = 0
            continue
        failed_rounds += 1
        if run.options.replan_after and failed_rounds >= run.options.replan_after:
            _forbid_failed_moves(run, mapf, forbidden, probes)
            failed_rounds = 0
            mapf = None
    return run.timeout('M4M loop')


def _can_undo(run: Run, mapf: MapfResult) -> bool:
    """Undo the last push after this CBS answer (`M4MOptions.max_undone_pushes`)?

    Asked when CBS failed, or answered a restriction it had already answered in this scene.
    Not when the deadline ended CBS, nor for invalid input, which no push causes.
    """
    return (
        bool(run.moves)
        and run.counts['pushes_undone'] < run.options.max_undone_pushes
        and mapf.status is not MapfStatus.INVALID_INPUT
        and not run.deadline.expired
    )


def _forbid_failed_moves(
    run: Run,
    mapf: MapfResult,
    forbidden: dict[int, list[float]],
    probes: dict[int, tuple[float, ...]],
) -> None:
    """Forbid, for every object CBS moved, the direction its pushes failed in.

    With `M4MOptions.probe_directions`, the object's directions with no push
    (`_blocked_headings`, probed once per scene: ``probes`` is emptied with every committed
    push) are forbidden as well.
    """
    for path in mapf.paths:
        if path.agent_id not in mapf.moved_agents:
            continue
        start, end = path.start.position, path.final_pose.position
        failed = [math.atan2(end[1] - start[1], end[0] - start[0])]
        if run.options.probe_directions:
            if path.agent_id not in probes:
                probes[path.agent_id] = _blocked_headings(run, path.agent_id)
            failed += probes[path.agent_id]
        headings = forbidden.setdefault(path.agent_id, [])
        headings.extend(h for h in dict.fromkeys(failed) if h not in headings)


def _probe_headings(count: int) -> tuple[float, ...]:
    """``count`` evenly spaced directions of motion, radians in [-π, π), starting at 0."""
    return tuple(wrap_angle(2.0 * math.pi * k / count) for k in range(count))


def _blocked_headings(run: Run, object_id: int) -> tuple[float, ...]:
    """The probe directions (`_probe_headings`) in which PlanPush finds no push of the object.

    Each probe asks PlanPush for one push (its usual samples) along a straight move of
    `M4MOptions.probe_distance` from the object's current position; nothing is simulated. A
    direction whose push start the arm cannot reach collision-free, or whose push line it cannot
    follow, is blocked. (Measured on level-3 problem 300016: with only the failed directions
    forbidden, 1,470 push attempts in 120 s found 3 pushes, none valid; with the probes, CBS
    chose goals the arm could push toward, and the problem was solved in 61-70 s in three runs.)
    """
    here = run.scene[object_id].pose.position
    distance = run.options.probe_distance
    blocked = []
    for heading in _probe_headings(run.options.probe_directions):
        if run.deadline.expired:
            break
        path = [
            (here[0], here[1]),
            (here[0] + distance * math.cos(heading), here[1] + distance * math.sin(heading)),
        ]
        run.counts['pushes_probed'] += 1
        with run.clock.stage('push_planning'):
            planned = run.ports.push_planner.plan_push(
                run.scene, object_id, path, run.q, run.rng, run.deadline
            )
        if planned.candidate is None:
            blocked.append(heading)
    return tuple(blocked)


_Restriction = tuple[tuple[int, tuple[float, ...]], ...]
"""Forbidden push directions in a canonical form: (agent id, headings), by agent id."""


def _restriction(forbidden: Mapping[int, Sequence[float]]) -> _Restriction:
    """``forbidden`` in its canonical form."""
    return tuple(sorted((agent, tuple(h)) for agent, h in forbidden.items()))


def _cbs_without(
    run: Run,
    goal_region: GoalRegion,
    forbidden: dict[int, list[float]],
    answers: dict[_Restriction, MapfResult],
    probes: Mapping[int, tuple[float, ...]],
) -> MapfResult:
    """CBS with the ``forbidden`` push directions, relaxed while it finds no solution.

    The restrictions tried, in order: all of ``forbidden``; without the objects every probe
    direction of which is blocked (``probes``: such an object cannot move at all, so if it is
    inside the NGR no restriction of it has a solution); none. ``forbidden`` keeps the first
    restriction with a solution.

    CBS is deterministic, so its answers for the current scene (``answers``, keyed by the
    restriction, ``()`` for none; the loop empties it when a push is committed) are reused
    rather than recomputed. (Measured on level-3 problem 300017: the same restricted CBS call,
    ending at the low-level work limit after about 7 s, was made 8 times in one 120 s run.)
    """
    half_angle = (
        math.pi / run.options.probe_directions
        if run.options.probe_directions
        else run.options.forbidden_half_angle
    )
    stuck = {
        agent for agent, blocked in probes.items() if len(blocked) == run.options.probe_directions
    }
    tiers = [dict(forbidden), {a: h for a, h in forbidden.items() if a not in stuck}, {}]
    mapf: MapfResult | None = None
    tried: set[_Restriction] = set()
    for tier in tiers:
        restriction = _restriction(tier)
        if restriction in tried:
            continue
        tried.add(restriction)
        if restriction in answers:
            mapf = answers[restriction]
        else:
            region = (
                ForbiddenDirections(goal_region, run.scene, tier, half_angle)
                if tier
                else goal_region
            )
            mapf = run.cbs(region)
            if run.deadline.expired:  # a search the deadline cut short is no answer
                return mapf
            answers[restriction] = mapf
        if mapf:
            forbidden.clear()
            forbidden.update({a: list(h) for a, h in tier.items()})
            return mapf
    assert mapf is not None
    return mapf
