"""Do plans survive the world the robot meets? Plans replayed open loop in perturbed worlds.

For each problem and each number K of robust-validation worlds, M4M plans once (`plan_scene`,
K = 0: nominal validation, the paper), and the plan is replayed in N perturbed worlds drawn
independently of the planner's (`REPLAY_STREAM`; `m4m_core.sim.uncertainty`). A replay succeeds
when the object is retrieved and no constraint is violated. One JSON record per (problem, K)
goes to a JSON Lines file, fsynced, so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from m4m_core.plan.model import StepKind
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.scene.library import load_reference_scene
from m4m_core.sim.uncertainty import UncertaintyOptions, perturb_scene
from m4m_core.sim.validator import Validator
from m4m_core.wiring import plan_scene

REPLAY_STREAM = 0x7265706C
"""Mixed into the replay worlds' seeds: they are never the worlds the planner validated in."""


@dataclasses.dataclass(frozen=True, slots=True)
class RobustnessRun:
    """One problem planned with K robust worlds, and its open-loop replays.

    Attributes:
        problem: the reference problem id.
        level: the benchmark level (1-3: 5, 10 or 15 movables).
        robust_worlds: K of the planning run.
        status: the planner's status name.
        pushes: pushes in the plan.
        planning_time: wall seconds.
        replays: perturbed replays made (0 if planning failed).
        replays_ok: replays that retrieved the object without violation.
        violations: violation kinds seen in failed replays, with counts.
    """

    problem: str
    level: int
    robust_worlds: int
    status: str
    pushes: int
    planning_time: float
    replays: int
    replays_ok: int
    violations: dict[str, int]


def run_one(
    problem: str, robust_worlds: int, replays: int, budget: float, seed: int
) -> RobustnessRun:
    """Plan ``problem`` with ``robust_worlds`` and replay the plan in ``replays`` worlds."""
    scene = load_reference_scene(problem)
    options = M4MOptions(budget=budget, seed=seed, robust_worlds=robust_worlds)
    started = time.perf_counter()
    result = plan_scene(scene, options)
    planning_time = time.perf_counter() - started
    ok, seen = 0, dict[str, int]()
    made = replays if result.succeeded else 0
    for k in range(made):
        rng = np.random.default_rng([seed, REPLAY_STREAM, k])
        validator = Validator(perturb_scene(scene, UncertaintyOptions(), rng))
        try:
            report = validator.run(list(result.plan.steps))
        finally:
            validator.close()
        ok += report.ok
        for kind in sorted({v.kind.name.lower() for v in report.violations}):
            seen[kind] = seen.get(kind, 0) + 1
    return RobustnessRun(
        problem=problem,
        level=int(problem[0]),
        robust_worlds=robust_worlds,
        status=result.status.name.lower(),
        pushes=sum(1 for s in result.plan.steps if s.kind is StepKind.PUSH),
        planning_time=planning_time,
        replays=made,
        replays_ok=ok,
        violations=seen,
    )


def read_runs(path: Path) -> list[RobustnessRun]:
    """The runs recorded in a results file (none if it does not exist)."""
    if not path.exists():
        return []
    lines = path.read_text(encoding='utf-8').splitlines()
    return [RobustnessRun(**json.loads(line)) for line in lines if line.strip()]


def run_all(
    problems: Sequence[str],
    robust_worlds: Sequence[int],
    replays: int,
    budget: float,
    seed: int,
    results: Path,
) -> Iterator[RobustnessRun]:
    """Every (problem, K) not yet in ``results``, appended to it as it completes."""
    done = {(r.problem, r.robust_worlds) for r in read_runs(results)}
    results.parent.mkdir(parents=True, exist_ok=True)
    for problem in problems:
        for k in robust_worlds:
            if (problem, k) in done:
                continue
            run = run_one(problem, k, replays, budget, seed)
            with results.open('a', encoding='utf-8') as out:
                out.write(json.dumps(dataclasses.asdict(run)) + '\n')
                out.flush()
                os.fsync(out.fileno())
            yield run


def summary_rows(runs: Iterable[RobustnessRun]) -> list[dict[str, Any]]:
    """Per (K, level, push class): plans found, replay success, median planning time."""
    groups: dict[tuple[int, int, str], list[RobustnessRun]] = {}
    for run in runs:
        kind = '0' if run.pushes == 0 else '1' if run.pushes == 1 else '2+'
        for key in ((run.robust_worlds, run.level, 'all'), (run.robust_worlds, run.level, kind)):
            groups.setdefault(key, []).append(run)
    rows = []
    for (k, level, pushes), members in sorted(groups.items()):
        planned = [r for r in members if r.replays]
        replays = sum(r.replays for r in planned)
        rows.append(
            {
                'robust_worlds': k,
                'level': level,
                'pushes': pushes,
                'problems': len(members),
                'planned': len(planned),
                'replay_success': (sum(r.replays_ok for r in planned) / replays)
                if replays
                else float('nan'),
                'median_planning_time': statistics.median(r.planning_time for r in members),
            }
        )
    return rows


def summary_markdown(runs: Sequence[RobustnessRun]) -> str:
    """The summary table as Markdown."""
    lines = [
        '| K | level | pushes | problems | plans found | replays that succeed | median planning |',
        '|---|---|---|---|---|---|---|',
    ]
    for row in summary_rows(runs):
        rate = row['replay_success']
        shown = '-' if rate != rate else f'{100 * rate:.0f} %'
        lines.append(
            f'| {row["robust_worlds"]} | {row["level"]} | {row["pushes"]} | {row["problems"]} '
            f'| {row["planned"]} | {shown} | {row["median_planning_time"]:.1f} s |'
        )
    return '\n'.join(lines) + '\n'
