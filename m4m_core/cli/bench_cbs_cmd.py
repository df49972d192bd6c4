"""``m4m bench-cbs``: M4M's first MAPF call (CBS over the movables) on the reference problems.

For every problem of a level: π̂ = PlanRetrieval(O_I) from the home state (the planner M4M uses,
seeded with the base seed plus the problem id, so its grasp, and so the NGR, can differ from a
`m4m plan` run's), its NGR, then the rearrangement port of the M4M loop (`CbsRearrangement`:
CBS, then the prioritised fallback when CBS ends at its limits) on the initial scene, timed.
Every solution is checked independently by `m4m_core.mapf.validator.validate_solution` against
the same goal test. The report gives the success rate, the median and maximum time of the call,
and the machine, date and exact command (the issue's target: a median CBS time on level-3
problems of at most 1 s).
"""

from __future__ import annotations

import argparse
import datetime
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from m4m_core.bench.runner import machine_description
from m4m_core.deadline import Deadline
from m4m_core.mapf.errors import InvalidSolutionError
from m4m_core.mapf.problem import MapfProblem
from m4m_core.mapf.scene_adapter import SceneCollisionModel
from m4m_core.mapf.validator import validate_solution
from m4m_core.planning.m4m.stages import CbsRearrangement, NgrFromRetrieval
from m4m_core.planning.push_room import PushRoomGoalRegion
from m4m_core.planning.retrieval import RetrievalPlannerImpl
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene, reference_scene_ids
from m4m_core.wiring import ArmCollisionWorld, NumericIK

DEFAULT_OUTPUT = Path('bench/results/cbs_level3.md')


@dataclass(frozen=True, slots=True)
class CbsRun:
    """One problem's first MAPF call.

    Attributes:
        problem: the reference problem id.
        status: the MAPF status name, or ``NO_PI_HAT`` when π̂ was not found (no CBS call).
        seconds: wall time of the MAPF call, seconds (0 without one).
        moved: objects the solution moves.
        in_ngr: movable objects inside the NGR at the start.
        invalid: why `validate_solution` rejects the solution ('' if valid or unsolved).
    """

    problem: str
    status: str
    seconds: float
    moved: int
    in_ngr: int
    invalid: str

    @property
    def solved(self) -> bool:
        """A solution was found and the validator accepts it."""
        return self.status == 'SUCCESS' and not self.invalid


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``bench-cbs`` sub-command."""
    parser = subparsers.add_parser(
        'bench-cbs', help="benchmark M4M's first CBS call on the reference problems"
    )
    parser.add_argument('--level', type=int, default=15, choices=(5, 10, 15))
    parser.add_argument('--limit', type=int, default=None, help='only the first N problems')
    parser.add_argument('--seed', type=int, default=0, help='base seed (plus the problem id)')
    parser.add_argument('--output', type=Path, default=DEFAULT_OUTPUT)
    parser.set_defaults(func=run)


def bench(level: int, limit: int | None, seed: int) -> list[CbsRun]:
    """The first MAPF call of the first ``limit`` problems of ``level`` (all when None)."""
    kinematics = default_arm()
    retrieval = RetrievalPlannerImpl(kinematics, NumericIK(), ArmCollisionWorld())
    ngr = NgrFromRetrieval(kinematics)
    mapf = CbsRearrangement()
    runs = []
    for problem in reference_scene_ids(level)[:limit]:
        scene = load_reference_scene(problem)
        simple = retrieval.plan_retrieval(
            scene,
            frozenset(o.id for o in scene.immovables),
            np.asarray(HOME_ARM_POSITIONS),
            Deadline(60.0),
            np.random.default_rng(seed + int(problem)),
        )
        if not simple.succeeded:
            runs.append(CbsRun(problem, 'NO_PI_HAT', 0.0, 0, 0, ''))
            continue
        region = ngr.goal_region(scene, simple)
        in_ngr = sum(not region.is_outside(o.id, o.pose) for o in scene.movables)
        started = time.perf_counter()
        result = mapf.solve(scene, region, Deadline(60.0))
        seconds = time.perf_counter() - started
        invalid = ''
        if result:
            goal_test = PushRoomGoalRegion(region, scene, mapf.push_room)
            problem_model = MapfProblem.from_scene(scene)
            try:
                validate_solution(
                    problem_model, result.paths, SceneCollisionModel(scene), goal_test
                )
            except InvalidSolutionError as error:
                invalid = str(error)
        runs.append(
            CbsRun(problem, result.status.name, seconds, len(result.moved_agents), in_ngr, invalid)
        )
    return runs


def report(runs: list[CbsRun], command: str) -> str:
    """The Markdown report of a benchmark run."""
    called = [r for r in runs if r.status != 'NO_PI_HAT']
    times = [r.seconds for r in called]
    solved = sum(r.solved for r in called)
    lines = [
        "# M4M's first MAPF call (CBS, then the prioritised fallback) on the reference problems",
        '',
        f'- command: `{command}`',
        f'- date: {datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}',
        f'- machine: {machine_description()}',
        f'- problems: {len(runs)}; π̂ found (so CBS called): {len(called)}',
    ]
    if called:
        in_ngr = statistics.median(r.in_ngr for r in called)
        moved = statistics.median(r.moved for r in called if r.solved) if solved else '-'
        lines += [
            f'- solved and accepted by `validate_solution`: {solved}/{len(called)}; '
            f'rejected by it: {sum(bool(r.invalid) for r in called)}',
            f'- time of the call: median {statistics.median(times):.3f} s, '
            f'max {max(times):.3f} s (target: median <= 1 s on level 3)',
            f'- objects in the NGR at the start: median {in_ngr}; objects moved by the '
            f'solutions: median {moved}',
        ]
    lines += [
        '',
        '| problem | status | time (s) | in NGR | moved | validator |',
        '|---|---|---|---|---|---|',
    ]
    lines += [
        f'| {r.problem} | {r.status} | {r.seconds:.3f} | {r.in_ngr} | {r.moved} | '
        f'{r.invalid or ("ok" if r.status == "SUCCESS" else "-")} |'
        for r in runs
    ]
    return '\n'.join(lines) + '\n'


def run(args: argparse.Namespace) -> int:
    """Run the benchmark, print the report and write it; 0 when there was a problem to run."""
    runs = bench(args.level, args.limit, args.seed)
    if not runs:
        print('no problems selected', file=sys.stderr)
        return 1
    command = f'm4m bench-cbs --level {args.level} --seed {args.seed}' + (
        f' --limit {args.limit}' if args.limit is not None else ''
    )
    text = report(runs, command)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text, encoding='utf-8')
    print(text)
    return 0
