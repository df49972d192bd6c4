"""``m4m bench``: reproduce the paper's Table I (run, summarize, merge shards).

- ``m4m bench run --preset quick|paper [--algorithms a,b] [--levels 5,10,15] [--problems N|ids]
  [--budget S] [--seeds 0,1] [--workers K] [--shard i/n] --results FILE [--save-plans DIR]``
  runs the selection (the preset, ``quick`` by default, with the given flags overriding it),
  appending one JSON line per run to FILE and skipping runs already there.
- ``m4m bench summary RESULTS... --out DIR`` writes ``summary.md`` (Table I layout, next to the
  paper's numbers) and two PNG plots.
- ``m4m bench merge A B ... --out C`` merges shard results files into one.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from m4m_core.bench.algorithms import resolve_algorithms
from m4m_core.bench.errors import BenchmarkError, ResultsFileError, UnknownAlgorithmError
from m4m_core.bench.presets import PRESETS, BenchmarkPreset
from m4m_core.bench.records import merge_results, read_results
from m4m_core.bench.runner import Shard, build_jobs, run_benchmark
from m4m_core.bench.summary import summarize
from m4m_core.bench.summary_markdown import render_markdown
from m4m_core.bench.summary_plots import write_plots
from m4m_core.scene.errors import SceneError
from m4m_core.scene.library import (
    level_of_id,
    reference_scene_id,
    reference_scene_ids,
    reference_scene_path,
)


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``bench run``, ``bench summary`` and ``bench merge``."""
    parser = subparsers.add_parser('bench', help="reproduce the paper's Table I benchmark")
    commands = parser.add_subparsers(dest='bench_command', required=True, metavar='ACTION')

    run = commands.add_parser('run', help='run algorithms on benchmark problems')
    run.add_argument('--preset', choices=sorted(PRESETS), default='quick')
    run.add_argument('--algorithms', help='comma-separated names (default: the preset)')
    run.add_argument('--levels', help='comma-separated movables: 0,5,10,15 (default: preset)')
    run.add_argument('--problems', help='N (the first N ids of each level) or comma-separated ids')
    run.add_argument('--budget', type=float, help='planning seconds per run (default: preset)')
    run.add_argument('--seeds', help='comma-separated seeds (default: preset)')
    run.add_argument('--workers', type=int, default=1, help='worker processes (default 1)')
    run.add_argument('--shard', default='1/1', help='run part i of n of the job list (i/n)')
    run.add_argument('--results', type=Path, required=True, help='JSON Lines results file')
    run.add_argument('--save-plans', type=Path, help='folder to write every plan to')
    run.set_defaults(func=run_command)

    summary = commands.add_parser('summary', help='Table I (Markdown and PNG) from results')
    summary.add_argument('results', type=Path, nargs='+', help='results files (e.g. shards)')
    summary.add_argument('--out', type=Path, required=True, help='output folder')
    summary.set_defaults(func=summary_command)

    merge = commands.add_parser('merge', help='merge results files (shards) into one')
    merge.add_argument('inputs', type=Path, nargs='+', help='results files')
    merge.add_argument('--out', type=Path, required=True, help='merged results file')
    merge.add_argument(
        '--drop-unusable', action='store_true', help='merge even if some lines are unusable'
    )
    merge.set_defaults(func=merge_command)


def _words(text: str, what: str) -> list[str]:
    words = [w.strip() for w in text.split(',') if w.strip()]
    if not words:
        msg = f'--{what} needs a comma-separated list, got {text!r}'
        raise BenchmarkError(msg)
    return words


def _integers(text: str, what: str) -> list[int]:
    words = _words(text, what)
    bad = [w for w in words if not w.isdigit()]
    if bad:
        msg = f'--{what} takes non-negative integers, got {", ".join(bad)}'
        raise BenchmarkError(msg)
    return [int(w) for w in words]


def select_problems(
    spec: str | None, levels: list[int] | None, preset: BenchmarkPreset
) -> list[str]:
    """The problem ids of ``--problems`` and ``--levels`` (each defaulting to the preset's).

    ``spec`` is either N (fewer than 6 digits: the first N ids of each level) or
    comma-separated 6-digit ids (then ``levels``, if given, must contain their levels).

    Raises:
        BenchmarkError: for N < 1 or an id outside the levels.
        SceneError: for an unknown id or level.
    """
    words = _words(spec, 'problems') if spec is not None else []
    count = preset.problems_per_level
    if len(words) == 1 and words[0].isdigit() and len(words[0]) < 6:
        count = int(words[0])
        if count < 1:
            msg = f'--problems N needs N >= 1, got {count}'
            raise BenchmarkError(msg)
    elif words:
        ids = [reference_scene_id(word) for word in words]
        for problem in ids:
            reference_scene_path(problem)
            if levels is not None and level_of_id(problem) not in levels:
                movables = level_of_id(problem)
                msg = f'problem {problem} has {movables} movables, not in --levels {levels}'
                raise BenchmarkError(msg)
        return ids
    chosen = list(preset.levels) if levels is None else levels
    return [p for level in chosen for p in reference_scene_ids(level)[:count]]


def run_command(args: argparse.Namespace) -> int:
    """``bench run``: 0 when every job is done, 2 for a bad request."""
    preset = PRESETS[args.preset]
    try:
        algorithms = (
            _words(args.algorithms, 'algorithms') if args.algorithms else preset.algorithms
        )
        factories = resolve_algorithms(list(algorithms))
        levels = _integers(args.levels, 'levels') if args.levels else None
        problems = select_problems(args.problems, levels, preset)
        seeds = _integers(args.seeds, 'seeds') if args.seeds else list(preset.seeds)
        budget = preset.budget if args.budget is None else args.budget
        shard = Shard.parse(args.shard)
        jobs = shard.select(build_jobs(algorithms, problems, seeds, budget))
        report = run_benchmark(
            jobs,
            factories,
            args.results,
            workers=args.workers,
            plans_dir=args.save_plans,
            command='m4m ' + shlex.join(sys.argv[1:]),
        )
    except UnknownAlgorithmError as err:
        hint = '' if args.algorithms else f' (preset {preset.name} runs all six; use --algorithms)'
        print(f'm4m bench run: {err}{hint}', file=sys.stderr)
        return 2
    except (BenchmarkError, SceneError) as err:
        print(f'm4m bench run: {err}', file=sys.stderr)
        return 2
    counts = ', '.join(f'{a} {n}' for a, n in sorted(report.successes.items())) or 'none'
    print(
        f'{report.jobs} jobs (shard {shard.index}/{shard.count}): {report.ran} run now, '
        f'{report.skipped} already done; successes now: {counts}; {report.elapsed:.0f} s.\n'
        f'Summary: m4m bench summary {args.results} --out DIR'
    )
    return 0


def summary_command(args: argparse.Namespace) -> int:
    """``bench summary``: 0, or 1 if some results lines are unusable (they are listed)."""
    data = read_results(args.results)
    summary = summarize(data)
    args.out.mkdir(parents=True, exist_ok=True)
    text = render_markdown(summary)
    (args.out / 'summary.md').write_text(text, encoding='utf-8')
    if summary.runs:
        write_plots(summary, args.out)
    print(text)
    for problem in data.problems:
        print(f'unusable results line: {problem}', file=sys.stderr)
    return 1 if data.problems else 0


def merge_command(args: argparse.Namespace) -> int:
    """``bench merge``: 0, 1 if unusable lines stop the merge, 2 for a bad request."""
    try:
        data = merge_results(args.inputs, args.out, drop_unusable=args.drop_unusable)
    except ResultsFileError as err:
        print(
            f'm4m bench merge: {err}\n(nothing written; --drop-unusable merges the rest)',
            file=sys.stderr,
        )
        return 1
    except ValueError as err:
        print(f'm4m bench merge: {err}', file=sys.stderr)
        return 2
    for problem in data.problems:
        print(f'dropped unusable results line: {problem}', file=sys.stderr)
    print(f'{len(data.records)} runs from {len(args.inputs)} file(s) written to {args.out}')
    return 0
