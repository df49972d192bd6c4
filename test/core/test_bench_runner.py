"""The benchmark runner: shards, resume, replay re-check, errors, worker processes, the CLI.

A toy algorithm (deterministic statuses and times from the problem id) stands in for the
planners; the replay check is injected so most tests need no simulator.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from sim_scenes import lane_scene, still

from m4m_core.baselines.status import BaselineStatus
from m4m_core.bench import algorithms
from m4m_core.bench.algorithms import (
    PAPER_ALGORITHMS,
    AlgorithmRun,
    BenchmarkAlgorithm,
    ImportedFactory,
    baseline_run,
    resolve_algorithms,
)
from m4m_core.bench.errors import BenchmarkError, UnknownAlgorithmError
from m4m_core.bench.presets import PRESETS
from m4m_core.bench.records import RunRecord, merge_results, read_results, read_results_strict
from m4m_core.bench.runner import (
    Job,
    ReplayVerdict,
    Shard,
    ValidatorReplay,
    build_jobs,
    execute_job,
    run_benchmark,
)
from m4m_core.bench.summary import summarize
from m4m_core.cli import bench_cmd
from m4m_core.plan.io import read_plan
from m4m_core.plan.model import Plan, PlanStep, StepKind
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import Scene

PROBLEMS = ['100000', '100001', '100002', '100003', '200000', '200001', '300000']


def toy_outcome(problem: str, seed: int) -> str:
    """'SUCCESS', 'BAD_PLAN' (a success whose plan does not replay) or 'TIMEOUT'."""
    return ('SUCCESS', 'TIMEOUT', 'BAD_PLAN')[(int(problem) + seed) % 3]


@dataclass(frozen=True)
class ToyAlgorithm:
    """Known statuses, times and pushes from the problem id and seed."""

    name: str = 'toy'
    calls: list[tuple[str, str, int]] = field(default_factory=list, compare=False)

    def solve(self, scene: Scene, budget: float, seed: int) -> AlgorithmRun:
        self.calls.append((scene.name, self.name, seed))
        outcome = toy_outcome(scene.name, seed)
        time = int(scene.name) % 7 + 0.25 * seed + 0.5
        if outcome == 'TIMEOUT':
            return AlgorithmRun('TIMEOUT', budget, 1.0, 0, 3, 'toy ran out of time')
        plan = Plan(scene.name, (), seed, 'bad' if outcome == 'BAD_PLAN' else self.name)
        return AlgorithmRun('SUCCESS', time, time / 4, int(scene.name) % 4, 1, '', plan)


@dataclass(frozen=True)
class CountingFactory:
    """Builds toy algorithms that all record their calls in one list (in this process)."""

    name: str = 'toy'
    calls: list[tuple[str, str, int]] = field(default_factory=list, compare=False)

    def __call__(self) -> BenchmarkAlgorithm:
        return ToyAlgorithm(self.name, self.calls)


@dataclass(frozen=True)
class ToyReplay:
    """Rejects the plans the toy marked as bad."""

    def __call__(self, scene: Scene, plan: Plan) -> ReplayVerdict:
        return ReplayVerdict(plan.algorithm != 'bad', 'toy violation')


def _scene(problem: str) -> Scene:
    return dataclasses.replace(load_reference_scene(problem), name=problem)


def _run(
    jobs: list[Job],
    results: Path,
    calls: list[tuple[str, str, int]] | None = None,
    **kwargs: object,
) -> None:
    calls = [] if calls is None else calls
    options: dict[str, object] = {'progress': None, **kwargs}
    run_benchmark(
        jobs,
        {'toy': CountingFactory('toy', calls), 'toy2': CountingFactory('toy2', calls)},
        results,
        replay=ToyReplay(),
        scene_source=_scene,
        **options,  # type: ignore[arg-type]  # the test passes the keyword options through untyped
    )


def _jobs() -> list[Job]:
    return build_jobs(['toy', 'toy2'], PROBLEMS, [0, 1], 30.0)


def _comparable(record: RunRecord) -> RunRecord:
    return dataclasses.replace(record, machine='', started_at='')


def test_shards_split_the_jobs_and_merge_into_the_same_summary(tmp_path: Path) -> None:
    jobs = _jobs()
    assert jobs == sorted(jobs, key=lambda j: j.key)
    whole = tmp_path / 'whole.jsonl'
    _run(jobs, whole)
    shards = [Shard.parse(f'{i}/3') for i in (1, 2, 3)]
    parts = [shard.select(jobs) for shard in shards]
    assert sorted(j.key for part in parts for j in part) == [j.key for j in jobs]
    assert [len(part) for part in parts] == [10, 9, 9]
    for i, part in enumerate(parts):
        _run(part, tmp_path / f'shard{i}.jsonl')
    merged = tmp_path / 'merged.jsonl'
    merge_results([tmp_path / f'shard{i}.jsonl' for i in range(3)], merged)
    one, many = read_results_strict(whole), read_results_strict(merged)
    assert sorted(map(_comparable, one.records), key=lambda r: r.key) == sorted(
        map(_comparable, many.records), key=lambda r: r.key
    )
    a, b = summarize(one), summarize(many)
    assert a.cells == b.cells
    assert a.failures == b.failures
    assert a.cells[('toy', 5)].runs == 8


def test_a_resumed_run_skips_the_jobs_already_done(tmp_path: Path) -> None:
    jobs, results = _jobs(), tmp_path / 'results.jsonl'
    first: list[tuple[str, str, int]] = []
    _run(jobs[:10], results, first)
    assert first == [tuple(j.key) for j in jobs[:10]]
    second: list[tuple[str, str, int]] = []
    _run(jobs, results, second)
    assert second == [tuple(j.key) for j in jobs[10:]]
    third: list[tuple[str, str, int]] = []
    _run(jobs, results, third)
    assert third == []
    assert len(read_results_strict(results).records) == len(jobs)


def test_a_run_cut_off_mid_line_is_redone_and_the_cut_line_reported(tmp_path: Path) -> None:
    jobs, results = _jobs()[:4], tmp_path / 'results.jsonl'
    _run(jobs, results)
    text = results.read_text(encoding='utf-8')
    results.write_text(text[: len(text) - 30], encoding='utf-8')  # the last line is cut off
    calls: list[tuple[str, str, int]] = []
    progress = io.StringIO()
    _run(jobs, results, calls, progress=progress)
    assert calls == [tuple(jobs[3].key)]
    assert f'{results}:4: not valid JSON' in progress.getvalue()
    data = read_results(results)
    assert len(data.records) == 4
    assert [p.line for p in data.problems] == [4]


def test_a_success_whose_replay_fails_counts_as_a_failure(tmp_path: Path) -> None:
    results = tmp_path / 'results.jsonl'
    _run(_jobs(), results)
    for record in read_results_strict(results).records:
        outcome = toy_outcome(record.problem, record.seed)
        assert record.success == (outcome == 'SUCCESS')
        if outcome == 'BAD_PLAN':
            assert record.status == 'SUCCESS' and record.replay_ok is False
            assert record.failure_reason == 'replay: toy violation'
        if outcome == 'TIMEOUT':
            assert record.replay_ok is None and record.failure_reason == 'toy ran out of time'


def test_the_real_replay_rejects_a_plan_that_does_not_retrieve() -> None:
    scene = lane_scene()
    closing_on_nothing = PlanStep(StepKind.RETRIEVE, still(HOME_ARM_POSITIONS, 0.5), grasp_index=0)
    verdict = ValidatorReplay()(scene, Plan('lane', (closing_on_nothing,)))
    assert not verdict.ok
    assert 'grasp_failed' in verdict.reason
    no_retrieval = ValidatorReplay()(scene, Plan('lane', ()))
    assert (no_retrieval.ok, no_retrieval.reason) == (False, 'the plan has no retrieve step')


class _Crashing:
    name = 'toy'

    def solve(self, scene: Scene, budget: float, seed: int) -> AlgorithmRun:
        raise ZeroDivisionError('boom')


def test_an_algorithm_that_raises_gives_an_error_record(tmp_path: Path) -> None:
    job = Job('100000', 'toy', 0, 5.0)
    record = execute_job(job, _Crashing, ToyReplay(), _scene, tmp_path, 'cmd')
    assert (record.status, record.success, record.replay_ok) == ('ERROR', False, None)
    assert record.failure_reason == 'exception: ZeroDivisionError: boom'


def test_plans_are_saved_and_named_in_the_record(tmp_path: Path) -> None:
    job = Job('100002', 'toy', 0, 5.0)  # a toy success
    record = execute_job(job, CountingFactory(), ToyReplay(), _scene, tmp_path, 'cmd')
    assert record.plan_file == str(tmp_path / 'toy' / '100002_seed0.json')
    assert read_plan(record.plan_file) == Plan('100002', (), 0, 'toy')


def test_a_results_file_with_another_budget_is_refused(tmp_path: Path) -> None:
    results = tmp_path / 'results.jsonl'
    _run(_jobs()[:2], results)
    other = build_jobs(['toy'], PROBLEMS, [0], 60.0)
    with pytest.raises(BenchmarkError, match='another budget'):
        _run(other, results)


def test_worker_processes_give_the_same_records(tmp_path: Path) -> None:
    jobs = build_jobs(['toy'], PROBLEMS[:4], [0], 30.0)
    _run(jobs, tmp_path / 'one.jsonl')
    _run(jobs, tmp_path / 'two.jsonl', workers=2)
    one = read_results_strict(tmp_path / 'one.jsonl').records
    two = read_results_strict(tmp_path / 'two.jsonl').records
    assert sorted(map(_comparable, one), key=lambda r: r.key) == sorted(
        map(_comparable, two), key=lambda r: r.key
    )


def test_unknown_algorithms_are_named_with_the_available_ones() -> None:
    with pytest.raises(UnknownAlgorithmError) as caught:
        resolve_algorithms(['m4m', 'nope', 'astar'])
    message = str(caught.value)
    assert 'nope, astar' in message or 'astar, nope' in message
    assert 'available: ' in message
    assert all(name in message for name in PAPER_ALGORITHMS)
    every = resolve_algorithms(list(PAPER_ALGORITHMS))
    assert set(every) == set(PAPER_ALGORITHMS)


def test_a_paper_baseline_that_is_not_registered_is_named_as_such(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delitem(algorithms.ALGORITHMS, 'dogar')
    with pytest.raises(UnknownAlgorithmError, match='paper baseline') as caught:
        resolve_algorithms(['m4m', 'dogar'])
    assert 'dogar' in str(caught.value)


def test_an_imported_factory_builds_the_named_class() -> None:
    built = ImportedFactory('m4m_core.bench.algorithms:M4MAlgorithm')()
    assert built.name == 'm4m'
    with pytest.raises(ValueError, match=r'package\.module:attribute'):
        ImportedFactory('no_colon')


@pytest.mark.parametrize('text', ['0/2', '3/2', '1-2', 'a/b', '1/'])
def test_bad_shards_are_refused(text: str) -> None:
    with pytest.raises(BenchmarkError, match='i/n'):
        Shard.parse(text)


def test_the_cli_runs_summarizes_and_merges(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(algorithms.ALGORITHMS, 'toy', CountingFactory())
    parser = argparse.ArgumentParser()
    bench_cmd.register(parser.add_subparsers())
    results = tmp_path / 'r.jsonl'

    def main(*argv: str) -> int:
        args = parser.parse_args(['bench', *argv])
        code: int = args.func(args)
        return code

    base = ['run', '--algorithms', 'toy', '--levels', '5', '--budget', '2', '--results']
    assert main(*base, str(results), '--problems', '2', '--shard', '1/2') == 0
    assert main(*base, str(results), '--problems', '2') == 0
    records = read_results_strict(results).records
    assert sorted(r.problem for r in records) == ['100000', '100001']
    # the CLI replays in the real validator: the toy's empty plans are no retrieval
    assert all(
        r.failure_reason == 'replay: the plan has no retrieve step'
        for r in records
        if r.replay_ok is not None
    )
    assert main('run', '--algorithms', 'nope', '--results', str(results)) == 2
    assert 'nope' in capsys.readouterr().err
    assert (
        main(
            'run',
            '--algorithms',
            'toy',
            '--problems',
            '200000',
            '--levels',
            '5',
            '--results',
            str(results),
        )
        == 2
    )
    out = tmp_path / 'summary'
    assert main('summary', str(results), '--out', str(out)) == 0
    assert (out / 'summary.md').is_file()
    assert (out / 'success_by_level.png').read_bytes()[:4] == b'\x89PNG'
    merged = tmp_path / 'm.jsonl'
    assert main('merge', str(results), '--out', str(merged)) == 0
    assert read_results_strict(merged).records == records


def test_presets_select_the_first_problems_of_each_paper_level() -> None:
    quick, paper = PRESETS['quick'], PRESETS['paper']
    ids = quick.problem_ids()
    assert ids == tuple(f'{level}{i:05d}' for level in (1, 2, 3) for i in range(10))
    assert (quick.budget, quick.seeds, paper.budget) == (60.0, (0,), 120.0)
    assert len(paper.problem_ids()) == 300
    assert quick.algorithms == ('m4m', 'm4m_hat', 'dogar', 'selsim', 'kpiece', 'rrt')
    with pytest.raises(ValueError, match='problems_per_level'):
        dataclasses.replace(quick, problems_per_level=0)


def test_problems_are_a_count_per_level_or_ids_within_the_levels() -> None:
    quick = PRESETS['quick']
    assert bench_cmd.select_problems('2', [0, 15], quick) == [
        '000000',
        '000001',
        '300000',
        '300001',
    ]
    assert bench_cmd.select_problems('200003,7', None, quick) == ['200003', '000007']
    with pytest.raises(BenchmarkError, match='200003 has 10 movables'):
        bench_cmd.select_problems('200003', [5], quick)


@dataclass(frozen=True)
class _BaselineOutcome:
    status: BaselineStatus
    message: str
    plan: Plan | None
    planning_time: float
    simulation_time: float

    @property
    def succeeded(self) -> bool:
        return self.status is BaselineStatus.SUCCESS


def test_baseline_run_reports_a_failure_with_its_reason_and_a_success_with_its_pushes() -> None:
    failed = baseline_run(_BaselineOutcome(BaselineStatus.TIMEOUT, 'ran out', None, 3.0, 1.0))
    assert failed == AlgorithmRun('TIMEOUT', 3.0, 1.0, 0, 0, 'ran out')
    plan = Plan(scene='x', steps=())
    done = baseline_run(_BaselineOutcome(BaselineStatus.SUCCESS, 'ok', plan, 2.0, 0.5), 4)
    assert done == AlgorithmRun('SUCCESS', 2.0, 0.5, 4, 0, '', plan)
    assert done.plan is plan
