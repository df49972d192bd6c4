"""``m4m bench-robustness``: M4M's plans replayed open loop in perturbed worlds.

    m4m bench-robustness [--levels 2 3] [--problems 20] [--robust-worlds 0 3] [--replays 10]
                         [--budget 120] [--seed 0] --results FILE.jsonl [--summary FILE.md]

For each of the first ``--problems`` reference problems of each level and each K of
``--robust-worlds``, plans with robust validation in K worlds (0: nominal) and replays the plan
in ``--replays`` perturbed worlds drawn apart from the planner's (`m4m_core.bench.robustness`).
Resumable: (problem, K) pairs already in the results file are skipped. The summary gives, per K,
level and number of pushes, the plans found, the share of replays that retrieve the object
without violation, and the median planning time.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from m4m_core.bench.robustness import read_runs, run_all, summary_markdown
from m4m_core.bench.runner import machine_description
from m4m_core.errors import M4MError


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``bench-robustness`` command."""
    parser = subparsers.add_parser(
        'bench-robustness',
        help='replay M4M plans in perturbed worlds, with and without robust validation',
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument('--levels', type=int, nargs='+', default=[2, 3], choices=(1, 2, 3))
    parser.add_argument('--problems', type=int, default=20, help='first N problems a level')
    parser.add_argument('--robust-worlds', type=int, nargs='+', default=[0, 3], metavar='K')
    parser.add_argument('--replays', type=int, default=10, help='perturbed replays per plan')
    parser.add_argument('--budget', type=float, default=120.0, help='planning budget, s')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--results', type=Path, required=True, help='JSON Lines results file')
    parser.add_argument('--summary', type=Path, help='write the Markdown summary here')
    parser.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    if not 1 <= args.problems <= 100 or args.replays < 1:
        print('m4m bench-robustness: --problems must be in 1-100, --replays >= 1', file=sys.stderr)
        return 2
    problems = [f'{level}{index:05d}' for level in args.levels for index in range(args.problems)]
    try:
        for run in run_all(
            problems, args.robust_worlds, args.replays, args.budget, args.seed, args.results
        ):
            print(
                f'{run.problem} K={run.robust_worlds}: {run.status}, {run.pushes} push(es), '
                f'{run.planning_time:.1f} s, {run.replays_ok}/{run.replays} replays ok',
                flush=True,
            )
    except (M4MError, ValueError, OSError) as err:
        print(f'm4m bench-robustness: {err}', file=sys.stderr)
        return 2
    table = summary_markdown(read_runs(args.results))
    print(table)
    if args.summary is not None:
        args.summary.write_text(f'Machine: {machine_description()}\n\n{table}', encoding='utf-8')
    return 0
