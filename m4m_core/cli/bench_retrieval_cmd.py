"""``m4m bench-retrieval``: PlanRetrieval on the reference problems with the immovables only.

Runs the retrieval planner from the home state on every problem of a level (level 0 has no
movables, so π̂ is the whole answer), reports success rate, median and maximum planning time,
and writes a Markdown report with the machine, date and exact command.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import statistics
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from m4m_core.deadline import Deadline
from m4m_core.planning.retrieval import RetrievalPlannerImpl, RetrievalResult
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene, reference_scene_ids
from m4m_core.wiring import ArmCollisionWorld, NumericIK

DEFAULT_OUTPUT = Path('bench/results/retrieval_level0.md')


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``bench-retrieval`` sub-command."""
    parser = subparsers.add_parser(
        'bench-retrieval', help='benchmark PlanRetrieval on the reference problems'
    )
    parser.add_argument('--level', type=int, default=0, choices=(0, 5, 10, 15))
    parser.add_argument('--limit', type=int, default=None, help='only the first N problems')
    parser.add_argument('--seed', type=int, default=0, help='base seed (plus the problem id)')
    parser.add_argument('--budget', type=float, default=30.0, help='seconds per problem')
    parser.add_argument('--checker', choices=('exact', 'sphere'), default='exact')
    parser.add_argument(
        '--padding', type=float, default=0.005, help='arm-obstacle clearance in metres'
    )
    parser.add_argument('--output', type=Path, default=DEFAULT_OUTPUT)
    parser.set_defaults(func=run)


def bench(
    level: int, limit: int | None, seed: int, budget: float, checker: str, padding: float
) -> list[tuple[str, RetrievalResult]]:
    """(problem id, result) for the first `limit` problems of `level`."""
    world = ArmCollisionWorld(kind='exact' if checker == 'exact' else 'sphere', padding=padding)
    planner = RetrievalPlannerImpl(default_arm(), NumericIK(), world)
    out = []
    for problem in reference_scene_ids(level)[:limit]:
        scene = load_reference_scene(problem)
        obstacles = frozenset(o.id for o in scene.immovables)
        rng = np.random.default_rng(seed + int(problem))
        result = planner.plan_retrieval(
            scene, obstacles, np.asarray(HOME_ARM_POSITIONS), Deadline(budget), rng
        )
        out.append((problem, result))
    return out


def report(results: list[tuple[str, RetrievalResult]], command: str) -> str:
    """The Markdown report of a benchmark run."""
    times = [r.planning_time for _, r in results]
    successes = sum(r.succeeded for _, r in results)
    statuses = Counter(r.status.name for _, r in results)
    lines = [
        '# PlanRetrieval benchmark (immovables as obstacles)',
        '',
        f'- command: `{command}`',
        f'- date: {datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")}',
        f'- machine: {platform.node()} {platform.machine()}, {platform.processor() or "cpu"}, '
        f'Python {platform.python_version()}',
        f'- problems: {len(results)}',
        f'- success: {successes}/{len(results)} ({100.0 * successes / len(results):.1f} %)',
        f'- planning time: median {statistics.median(times):.3f} s, max {max(times):.3f} s, '
        f'mean {statistics.fmean(times):.3f} s',
        f'- statuses: {dict(statuses)}',
        '',
        '| problem | status | time (s) | grasps tried | message |',
        '|---|---|---|---|---|',
    ]
    lines += [
        f'| {p} | {r.status.name} | {r.planning_time:.3f} | {r.grasps_tried} | {r.message} |'
        for p, r in results
        if not r.succeeded
    ]
    return '\n'.join(lines) + '\n'


def run(args: argparse.Namespace) -> int:
    """Run the benchmark, print the summary and write the report; 0 on success."""
    results = bench(args.level, args.limit, args.seed, args.budget, args.checker, args.padding)
    if not results:
        print('no problems selected', file=sys.stderr)
        return 1
    command = (
        f'm4m bench-retrieval --level {args.level} --seed {args.seed} --budget {args.budget:g} '
        f'--checker {args.checker} --padding {args.padding:g}'
        + (f' --limit {args.limit}' if args.limit is not None else '')
    )
    text = report(results, command)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text, encoding='utf-8')
    print(text)
    return 0
