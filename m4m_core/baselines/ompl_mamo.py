"""The KPIECE1 and RRT baselines: OMPL sampling over the whole MAMO state space.

Paper §V ("Baselines") and docs/reference.md §8.1 / §12.15: geometric RRT or KPIECE1 from
OMPL (2.0.1, nanobind bindings) with OMPL's defaults (goal bias 0.05, range 0.2 × the space's
maximum extent; KPIECE1 projects a state on the end effector's xyz with cells OMPL infers) over
the 7 arm joints. Every state carries the poses of all objects, which are never sampled:

- An OMPL state is the 7 joint positions plus one extra real dimension holding the id of a
  row of a Python-side table (`MamoSteering.rows`), scaled by `ompl_mamo_glue.ID_SCALE` so it
  adds less than 0.02 rad to any distance. A row stores the joint state, its parent row, the
  object poses and the edge's waypoints. OMPL cannot hold object poses itself (custom state types
  cannot be defined from Python).
- Steering (the motion validator; reference ``Robot::SteerAction``) interpolates the motion
  at 1°, truncates it before the first waypoint that hits the shelf or an immovable (rejects
  it if that is the first waypoint), accepts it unchanged if no waypoint touches a movable,
  and otherwise simulates the kept motion in PyBullet from the parent's object poses,
  rejecting it on any interaction-constraint violation and giving the new state the
  simulated poses. The validator writes the truncated joint state and the new row id into
  the OMPL state it is given, which RRT and KPIECE1 then copy into their trees.
- The goal is the pre-grasp pose of a precomputed grasp within 1.5 cm per axis and 0.05 rad,
  plus a simulated grasp–lift–retreat. Grasp "tails" (pre-grasp → grasp → lift → straight
  retreat out of the shelf) come from the retrieval planner with the immovables as
  obstacles. A state that reaches a pre-grasp pose (and is within `goal_joint_snap` of the
  tail's first state) is checked by simulating the **whole candidate plan** (root → state →
  tail, one retrieve trajectory) from the scene's initial poses, exactly as a fresh
  `Validator` replays it; it is a goal only if that replay retrieves the OoI without a
  violation. The reference simulated only the grasp from the state's poses; replaying the
  whole plan makes every reported success replay identically, at the cost of one longer
  simulation per goal candidate.

Differences from the reference, all forced by the Python bindings or by replay fidelity: the
continuous forearm and wrist roll joints are bounded to [-π, π] instead of SO(2); per-edge
simulations each end with the validator's 2 s settle while the final plan runs as one
trajectory without them, so a state's poses can differ slightly from the replay's (the goal
replay decides). OMPL's random generator is process-global: `plan_ompl_mamo` reseeds it
with the run's seed before each solve (OMPL then logs that sampling may not be deterministic;
it is, as long as no other OMPL planner runs concurrently in the process), and all other
randomness (grasps, goal sampling order) comes from a numpy generator seeded with the same
seed. Runs are reproducible only up to the time budget: a run that stops on time has seen a
machine-dependent number of samples.

This module runs a baseline (`plan_ompl_mamo`) and offers it to the benchmark; the options,
ports and results are in `m4m_core.baselines.ompl_mamo_types`, the grasp tails in
`ompl_mamo_tails`, the steering and the goal test in `ompl_mamo_search`, and the OMPL classes
built over them in `ompl_mamo_glue`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from m4m_core.baselines.ompl_mamo_glue import ompl_logging, seed_ompl, solve_with_ompl
from m4m_core.baselines.ompl_mamo_search import MamoGoal, MamoSteering, SearchCounters
from m4m_core.baselines.ompl_mamo_tails import compute_tails
from m4m_core.baselines.ompl_mamo_types import (
    PLANNER_NAMES,
    OmplMamoOptions,
    OmplMamoPorts,
    OmplMamoResult,
    OmplMamoStatus,
)
from m4m_core.bench.algorithms import AlgorithmRun, baseline_run
from m4m_core.deadline import Deadline
from m4m_core.options import bound, check_options
from m4m_core.plan.model import Plan
from m4m_core.scene.model import Scene


def plan_ompl_mamo(
    scene: Scene,
    planner_name: str,
    budget: float,
    seed: int,
    *,
    options: OmplMamoOptions | None = None,
    ports: OmplMamoPorts | None = None,
) -> OmplMamoResult:
    """Plan the OoI's retrieval with OMPL RRT or KPIECE1 over the MAMO state space.

    Args:
        scene: the scene, objects at their initial poses; the arm starts at home.
        planner_name: 'rrt' or 'kpiece'.
        budget: time limit of the whole call (grasp tails, sampling, simulation), seconds.
        seed: seeds OMPL's generator and the numpy generator of everything else (>= 0).
        options: tuning (default `OmplMamoOptions()`).
        ports: what to plan with (default `m4m_core.wiring.ompl_mamo_ports`, built and closed
            here).
    """
    began = time.perf_counter()
    deadline = Deadline(budget) if budget >= 0 and math.isfinite(budget) else None
    problem = ''
    if planner_name not in PLANNER_NAMES:
        problem = f'unknown planner {planner_name!r}; expected one of {list(PLANNER_NAMES)}'
    elif deadline is None:
        problem = f'budget must be a finite number of seconds >= 0, got {budget}'
    elif seed < 0:
        problem = f'seed must be >= 0, got {seed}'
    if problem or deadline is None:
        return OmplMamoResult(OmplMamoStatus.INVALID_INPUT, problem)
    options = options if options is not None else OmplMamoOptions()
    if ports is not None:
        return _plan(scene, planner_name, deadline, seed, options, ports, began)
    from m4m_core.wiring import ompl_mamo_ports

    with ompl_mamo_ports(scene) as built:
        return _plan(scene, planner_name, deadline, seed, options, built, began)


def _plan(
    scene: Scene,
    planner_name: str,
    deadline: Deadline,
    seed: int,
    options: OmplMamoOptions,
    ports: OmplMamoPorts,
    began: float,
) -> OmplMamoResult:
    rng = np.random.default_rng(seed)
    counters = SearchCounters()
    steering = MamoSteering(scene, ports, options, deadline, counters)

    def result(status: OmplMamoStatus, message: str, plan: Plan | None = None) -> OmplMamoResult:
        return OmplMamoResult(
            status,
            message,
            plan,
            planning_time=time.perf_counter() - began,
            simulation_time=counters.simulation_time,
            simulations=counters.simulations,
            motions_checked=counters.motions,
            tree_states=len(steering.rows),
            goal_checks=counters.goal_checks,
        )

    blocked = steering.start_collides()
    if blocked:
        return result(
            OmplMamoStatus.INVALID_INPUT, f'the start state collides with {sorted(blocked)}'
        )
    tails, message = compute_tails(scene, ports, options, deadline, rng)
    if not tails:
        if deadline.expired:
            return result(OmplMamoStatus.TIMEOUT, f'no grasp tail within the budget ({message})')
        return result(OmplMamoStatus.NO_GRASP, f'no grasp with a reachable pre-grasp ({message})')
    goal = MamoGoal(steering, tails, ports, options, scene.name, rng)
    with ompl_logging(options.ompl_log_level):
        seed_ompl(seed)
        solve_with_ompl(planner_name, steering, goal, ports, options, lambda: deadline.expired)
    algorithm = f'ompl_{planner_name}'
    if goal.solution is not None:
        plan = Plan(goal.solution.scene, goal.solution.steps, seed=seed, algorithm=algorithm)
        msg = f'{algorithm}: retrieval plan after {len(steering.rows)} states'
        return result(OmplMamoStatus.SUCCESS, msg, plan)
    msg = (
        f'{algorithm}: no goal within {deadline.budget:.1f} s ({len(steering.rows)} states, '
        f'{counters.goal_checks} goal replays failed)'
    )
    return result(OmplMamoStatus.TIMEOUT, msg)


@dataclass(frozen=True, slots=True)
class OmplAlgorithm:
    """RRT or KPIECE1 as a benchmark algorithm (`m4m_core.bench.algorithms.BenchmarkAlgorithm`).

    Attributes:
        name: 'rrt' or 'kpiece' (the registered benchmark names, paper Table I).
        options: tuning of the planner.
    """

    name: str = field(default='kpiece', metadata=bound(choices=PLANNER_NAMES))
    options: OmplMamoOptions = field(default_factory=OmplMamoOptions)

    def __post_init__(self) -> None:
        check_options(self)

    def solve(self, scene: Scene, budget: float, seed: int) -> AlgorithmRun:
        """Run `plan_ompl_mamo` with the project's ports."""
        return baseline_run(plan_ompl_mamo(scene, self.name, budget, seed, options=self.options))


def kpiece_algorithm() -> OmplAlgorithm:
    """The benchmark's ``kpiece`` algorithm (picklable factory)."""
    return OmplAlgorithm('kpiece')


def rrt_algorithm() -> OmplAlgorithm:
    """The benchmark's ``rrt`` algorithm (picklable factory)."""
    return OmplAlgorithm('rrt')
