"""Runs algorithms × problems × seeds with a budget, in worker processes, into a results file.

The job list is canonical (sorted by problem, algorithm, seed), so ``--shard i/n`` (jobs whose
index mod n is i-1) splits it the same way on every machine and the shards' results files merge
into the whole benchmark. Jobs already in the results file are skipped (resume). Every reported
success is re-checked by replaying its plan in a fresh validator (`ValidatorReplay`); a plan
that does not replay counts as a failure (paper §V: a solution must retrieve the object in
simulation without violating an interaction constraint).
"""

from __future__ import annotations

import concurrent.futures
import concurrent.futures.process
import datetime
import multiprocessing
import os
import platform
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TextIO

from m4m_core.bench.algorithms import AlgorithmFactory, AlgorithmRun
from m4m_core.bench.errors import BenchmarkError
from m4m_core.bench.records import ResultsWriter, RunKey, RunRecord, read_results
from m4m_core.plan.io import write_plan
from m4m_core.plan.model import Plan
from m4m_core.scene.library import level_of_id, load_reference_scene, reference_scene_id
from m4m_core.scene.model import Scene

SceneSource = Callable[[str], Scene]
"""Gives the scene of a benchmark id (default `load_reference_scene`)."""


@dataclass(frozen=True, slots=True)
class Job:
    """One planning run to do.

    Attributes:
        problem: the 6-digit benchmark id.
        algorithm: the registered algorithm name.
        seed: the run's seed (>= 0).
        budget: planning time budget, seconds (> 0).
    """

    problem: str
    algorithm: str
    seed: int
    budget: float

    @property
    def key(self) -> RunKey:
        """(problem, algorithm, seed)."""
        return RunKey(self.problem, self.algorithm, self.seed)

    @property
    def level(self) -> int:
        """Number of movable objects of the problem."""
        return level_of_id(self.problem)


def build_jobs(
    algorithms: Iterable[str], problems: Iterable[str], seeds: Iterable[int], budget: float
) -> list[Job]:
    """The canonical job list: every combination, sorted by (problem, algorithm, seed).

    Raises:
        BenchmarkError: for a budget <= 0, a negative seed or an empty selection.
        SceneError: for a malformed problem id.
    """
    if not budget > 0:
        msg = f'the budget must be > 0 s, got {budget}'
        raise BenchmarkError(msg)
    seed_set = set(seeds)
    if any(seed < 0 for seed in seed_set):
        msg = f'seeds must be >= 0, got {sorted(seed_set)}'
        raise BenchmarkError(msg)
    jobs = sorted(
        {
            Job(reference_scene_id(p), a, s, budget)
            for p in problems
            for a in algorithms
            for s in seed_set
        },
        key=lambda job: job.key,
    )
    if not jobs:
        msg = 'no jobs: the algorithm, problem and seed selections must all be non-empty'
        raise BenchmarkError(msg)
    return jobs


@dataclass(frozen=True, slots=True)
class Shard:
    """Part ``index`` of ``count`` of a job list (1-based).

    Attributes:
        index: which part, 1 <= index <= count.
        count: number of parts (>= 1).
    """

    index: int = 1
    count: int = 1

    def __post_init__(self) -> None:
        if not 1 <= self.index <= self.count:
            msg = f'a shard is i/n with 1 <= i <= n, got {self.index}/{self.count}'
            raise BenchmarkError(msg)

    @classmethod
    def parse(cls, text: str) -> Shard:
        """A shard from ``'i/n'``.

        Raises:
            BenchmarkError: for another form or i outside 1..n.
        """
        index, slash, count = text.strip().partition('/')
        if not slash or not index.isdigit() or not count.isdigit():
            msg = f"a shard is written i/n (e.g. '2/3'), got {text!r}"
            raise BenchmarkError(msg)
        return cls(int(index), int(count))

    def select(self, jobs: Sequence[Job]) -> list[Job]:
        """The jobs whose index in ``jobs`` (canonical order) is ``index - 1`` mod ``count``."""
        return [job for i, job in enumerate(jobs) if i % self.count == self.index - 1]


@dataclass(frozen=True, slots=True)
class ReplayVerdict:
    """Whether a plan reported as a success holds up in simulation.

    Attributes:
        ok: the plan replays without violation and retrieves the object of interest.
        reason: why not ('' if ok).
    """

    ok: bool
    reason: str = ''


class ReplayCheck(Protocol):
    """Re-checks a successful plan (must be picklable: it is sent to the workers)."""

    def __call__(self, scene: Scene, plan: Plan) -> ReplayVerdict:
        """Replay ``plan`` on ``scene`` from its initial state."""
        ...


@dataclass(frozen=True, slots=True)
class ValidatorReplay:
    """Replays the plan in a fresh `m4m_core.sim.validator.Validator` (its own PyBullet)."""

    def __call__(self, scene: Scene, plan: Plan) -> ReplayVerdict:
        """`Validator(scene).simulate_plan(plan)`; the plan must end with the retrieval."""
        from m4m_core.sim.validator import Validator  # PyBullet: only in the worker

        if plan.retrieval is None:
            return ReplayVerdict(False, 'the plan has no retrieve step')
        with Validator(scene) as validator:
            report = validator.simulate_plan(plan)
        if report.ok:
            return ReplayVerdict(True)
        found = '; '.join(
            f'{v.kind.name.lower()} of object {v.object_id} in step {v.step_index}'
            for v in report.violations[:3]
        )
        more = f' (+{len(report.violations) - 3} more)' if len(report.violations) > 3 else ''
        return ReplayVerdict(False, f'{report.status.value}: {found or "OoI not extracted"}{more}')


def machine_description() -> str:
    """Host name, architecture, CPU count and Python version of this process."""
    return (
        f'{platform.node()} ({platform.machine()}, {os.cpu_count()} CPUs, '
        f'Python {platform.python_version()})'
    )


def execute_job(
    job: Job,
    factory: AlgorithmFactory,
    replay: ReplayCheck,
    scene_source: SceneSource,
    plans_dir: Path | None,
    command: str,
) -> RunRecord:
    """Run one job and re-check its success by replay (runs in a worker process).

    An exception raised by the algorithm becomes a failed run with status ``'ERROR'``; one
    raised by the replay becomes a replay failure.
    """
    started_at = datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')
    scene = scene_source(job.problem)
    began = time.perf_counter()
    try:
        run = factory().solve(scene, job.budget, job.seed)
    except Exception as err:  # one crashing run must not end the benchmark
        elapsed = time.perf_counter() - began
        run = AlgorithmRun('ERROR', elapsed, 0.0, 0, 0, f'exception: {type(err).__name__}: {err}')
    replay_ok: bool | None = None
    failure_reason = run.failure_reason
    if run.succeeded:
        assert run.plan is not None  # guaranteed by AlgorithmRun
        try:
            verdict = replay(scene, run.plan)
        except Exception as err:  # a replay crash is a failed replay
            verdict = ReplayVerdict(False, f'exception: {type(err).__name__}: {err}')
        replay_ok = verdict.ok
        failure_reason = '' if verdict.ok else f'replay: {verdict.reason}'
    elif not failure_reason:
        failure_reason = f'{run.status} (no reason given)'
    plan_file = None
    if plans_dir is not None and run.plan is not None:
        path = plans_dir / job.algorithm / f'{job.problem}_seed{job.seed}.json'
        path.parent.mkdir(parents=True, exist_ok=True)
        write_plan(run.plan, path)
        plan_file = str(path)
    return RunRecord(
        problem=job.problem,
        level=job.level,
        algorithm=job.algorithm,
        seed=job.seed,
        budget=job.budget,
        status=run.status,
        success=run.succeeded and bool(replay_ok),
        planning_time=run.planning_time,
        simulation_time=run.simulation_time,
        pushes=run.pushes,
        cbs_calls=run.cbs_calls,
        failure_reason=failure_reason,
        replay_ok=replay_ok,
        plan_file=plan_file,
        machine=machine_description(),
        started_at=started_at,
        command=command,
    )


@dataclass(frozen=True, slots=True)
class RunnerReport:
    """What `run_benchmark` did.

    Attributes:
        jobs: jobs asked for (this shard).
        skipped: jobs already in the results file.
        ran: jobs run now.
        successes: successes among the jobs run now, by algorithm.
        elapsed: wall time, seconds.
    """

    jobs: int
    skipped: int
    ran: int
    successes: Mapping[str, int]
    elapsed: float


class _Progress:
    """One stderr line per finished job: done/total, successes per algorithm, time left."""

    def __init__(self, stream: TextIO | None, total: int, done: int, todo: int) -> None:
        self.stream = stream
        self.total = total
        self.done = done
        self.todo = todo
        self.ran = 0
        self.started = time.monotonic()
        self.successes: Counter[str] = Counter()
        self.runs: Counter[str] = Counter()

    def finished(self, record: RunRecord) -> None:
        self.done += 1
        self.ran += 1
        self.runs[record.algorithm] += 1
        self.successes[record.algorithm] += record.success
        if self.stream is None:
            return
        elapsed = time.monotonic() - self.started
        left = elapsed / self.ran * (self.todo - self.ran)
        rates = ' '.join(f'{a} {self.successes[a]}/{self.runs[a]}' for a in sorted(self.runs))
        outcome = 'ok' if record.success else record.failure_reason[:60]
        print(
            f'[{self.done}/{self.total}] {record.problem} {record.algorithm} seed {record.seed}: '
            f'{outcome} | successes {rates} | elapsed {_clock(elapsed)}, left ~{_clock(left)}',
            file=self.stream,
            flush=True,
        )


def _clock(seconds: float) -> str:
    whole = round(seconds)
    return f'{whole // 3600}:{whole // 60 % 60:02d}:{whole % 60:02d}'


def run_benchmark(
    jobs: Sequence[Job],
    factories: Mapping[str, AlgorithmFactory],
    results: str | Path,
    *,
    workers: int = 1,
    replay: ReplayCheck | None = None,
    scene_source: SceneSource = load_reference_scene,
    plans_dir: str | Path | None = None,
    command: str = '',
    progress: TextIO | None = sys.stderr,
) -> RunnerReport:
    """Run the jobs not yet in ``results``, appending one record per run.

    Args:
        jobs: the jobs (e.g. one shard of `build_jobs`).
        factories: a factory for every algorithm the jobs name.
        results: the JSON Lines results file (created if missing, else resumed).
        workers: worker processes (>= 1); 1 runs the jobs in this process. Workers are
            started with the ``spawn`` method, so each builds its own planner and PyBullet.
        replay: the success re-check (default `ValidatorReplay`).
        scene_source: gives the scene of a problem id.
        plans_dir: if set, every plan is written to ``<dir>/<algorithm>/<id>_seed<s>.json``.
        command: the command line, stored in each record.
        progress: where the progress lines go (None: nowhere).

    Raises:
        BenchmarkError: for workers < 1, a job naming an algorithm without factory, or a
            results file holding runs of these jobs with another budget.
    """
    if workers < 1:
        msg = f'workers must be >= 1, got {workers}'
        raise BenchmarkError(msg)
    missing = sorted({job.algorithm for job in jobs} - set(factories))
    if missing:
        msg = f'no factory for algorithm(s) {", ".join(missing)}'
        raise BenchmarkError(msg)
    replay = replay or ValidatorReplay()
    existing = read_results(results)
    if existing.problems and progress is not None:
        print(f'{len(existing.problems)} unusable line(s) in {results}:', file=progress)
        for problem in existing.problems:
            print(f'  {problem}', file=progress)
    by_key = {record.key: record for record in existing.records}
    budgets = {by_key[job.key].budget for job in jobs if job.key in by_key}
    budgets |= {job.budget for job in jobs}
    if len(budgets) > 1:
        msg = (
            f'{results} already holds runs of these jobs with another budget '
            f'({", ".join(f"{b:g}" for b in sorted(budgets))} s): use another results file'
        )
        raise BenchmarkError(msg)
    todo = [job for job in jobs if job.key not in by_key]
    tracker = _Progress(progress, len(jobs), len(jobs) - len(todo), len(todo))
    directory = Path(plans_dir) if plans_dir is not None else None
    started = time.monotonic()
    with ResultsWriter(results) as writer:
        for record in _records(todo, factories, replay, scene_source, directory, command, workers):
            writer.append(record)
            tracker.finished(record)
    return RunnerReport(
        jobs=len(jobs),
        skipped=len(jobs) - len(todo),
        ran=tracker.ran,
        successes=dict(tracker.successes),
        elapsed=time.monotonic() - started,
    )


def _records(
    jobs: Sequence[Job],
    factories: Mapping[str, AlgorithmFactory],
    replay: ReplayCheck,
    scene_source: SceneSource,
    plans_dir: Path | None,
    command: str,
    workers: int,
) -> Iterable[RunRecord]:
    """The jobs' records, in completion order."""
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            yield execute_job(
                job, factories[job.algorithm], replay, scene_source, plans_dir, command
            )
        return
    context = multiprocessing.get_context('spawn')
    with concurrent.futures.ProcessPoolExecutor(min(workers, len(jobs)), context) as pool:
        futures = [
            pool.submit(
                execute_job,
                job,
                factories[job.algorithm],
                replay,
                scene_source,
                plans_dir,
                command,
            )
            for job in jobs
        ]
        try:
            for future in concurrent.futures.as_completed(futures):
                yield future.result()
        except concurrent.futures.process.BrokenProcessPool as err:
            msg = (
                f'a worker process died ({err}); the runs finished so far are saved: run the '
                'same command again to resume'
            )
            raise BenchmarkError(msg) from err
        finally:
            for future in futures:
                future.cancel()
