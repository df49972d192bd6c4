"""The benchmark results file: round trip, atomic appends, and no silently dropped line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from m4m_core.bench.errors import RecordError, ResultsFileError
from m4m_core.bench.records import (
    RECORD_FIELDS,
    ResultsWriter,
    RunRecord,
    merge_results,
    read_results,
    read_results_strict,
)


def _record(problem: str = '100000', *, seed: int = 0, success: bool = True) -> RunRecord:
    return RunRecord(
        problem=problem,
        level=5,
        algorithm='m4m',
        seed=seed,
        budget=60.0,
        status='SUCCESS' if success else 'TIMEOUT',
        success=success,
        planning_time=2.5,
        simulation_time=0.5,
        pushes=1,
        cbs_calls=2,
        failure_reason='' if success else 'time budget of 60 s ran out',
        replay_ok=True if success else None,
        plan_file=None,
        machine='host (x86_64, 2 CPUs, Python 3.11.7)',
        started_at='2025-01-01T00:00:00+00:00',
        command='m4m bench run --preset quick',
    )


def test_appended_records_read_back_identical(tmp_path: Path) -> None:
    path = tmp_path / 'sub' / 'results.jsonl'
    written = [_record('100000'), _record('100001', success=False), _record('100000', seed=1)]
    with ResultsWriter(path) as writer:
        for record in written:
            writer.append(record)
    data = read_results(path)
    assert data.records == tuple(written)
    assert data.problems == ()
    assert len(path.read_text(encoding='utf-8').splitlines()) == 3
    assert {json.loads(line)['problem'] for line in path.read_text().splitlines()} == {
        '100000',
        '100001',
    }


def _line(**changes: object) -> str:
    data = json.loads(_record().to_json())
    data.update(changes)
    return json.dumps(data)


def test_every_corrupted_line_is_reported_with_file_line_and_reason(tmp_path: Path) -> None:
    good = _record('100003').to_json()
    missing = json.loads(_record('100004').to_json())
    del missing['seed']
    lines = [
        good,
        good[: len(good) // 2],  # truncated: a crash mid-write
        _line(problem='100005', pushes='3'),  # wrong type
        json.dumps(missing),  # missing field
        _line(problem='100006', level=True),  # a boolean is not an integer
        _line(problem='100007', success=True, replay_ok=False),  # inconsistent
        '[1, 2]',
        '',
        _line(problem='100008', extra=1),
    ]
    path = tmp_path / 'results.jsonl'
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    data = read_results(path)
    assert [r.problem for r in data.records] == ['100003']
    by_line = {p.line: p for p in data.problems}
    assert sorted(by_line) == [2, 3, 4, 5, 6, 7, 9]
    assert 'not valid JSON' in by_line[2].reason
    assert 'field pushes' in by_line[3].reason and "'3'" in by_line[3].reason
    assert 'field seed' in by_line[4].reason and 'missing' in by_line[4].reason
    assert 'field level' in by_line[5].reason
    assert 'field success' in by_line[6].reason
    assert 'JSON object' in by_line[7].reason
    assert 'field extra' in by_line[9].reason and 'unknown' in by_line[9].reason
    assert str(by_line[3]).startswith(f'{path}:3: ')
    with pytest.raises(ResultsFileError) as caught:
        read_results_strict(path)
    assert len(caught.value.problems) == 7
    assert f'{path}:4: ' in str(caught.value)


def test_appending_after_a_cut_off_line_starts_a_new_line(tmp_path: Path) -> None:
    path = tmp_path / 'results.jsonl'
    path.write_text(_record('100000').to_json()[:40], encoding='utf-8')  # no newline at the end
    with ResultsWriter(path) as writer:
        writer.append(_record('100001'))
    data = read_results(path)
    assert [r.problem for r in data.records] == ['100001']
    assert [(p.line, 'not valid JSON' in p.reason) for p in data.problems] == [(1, True)]


def test_duplicates_identical_are_kept_once_conflicting_are_reported(tmp_path: Path) -> None:
    first, second = tmp_path / 'a.jsonl', tmp_path / 'b.jsonl'
    record = _record('100000')
    changed = dataclasses.replace(record, planning_time=9.0)
    first.write_text(record.to_json() + '\n', encoding='utf-8')
    second.write_text(record.to_json() + '\n' + changed.to_json() + '\n', encoding='utf-8')
    data = read_results([first, second])
    assert data.records == (record,)
    assert len(data.problems) == 1
    problem = data.problems[0]
    assert (problem.path, problem.line) == (str(second), 2)
    assert f'{first}:1' in problem.reason


def test_merge_refuses_unusable_lines_unless_told_and_never_overwrites_an_input(
    tmp_path: Path,
) -> None:
    a, b, out = tmp_path / 'a.jsonl', tmp_path / 'b.jsonl', tmp_path / 'merged.jsonl'
    a.write_text(_record('100000').to_json() + '\n{"broken\n', encoding='utf-8')
    b.write_text(_record('100001').to_json() + '\n', encoding='utf-8')
    with pytest.raises(ResultsFileError, match=r'a\.jsonl:2'):
        merge_results([a, b], out)
    assert not out.exists()
    data = merge_results([a, b], out, drop_unusable=True)
    assert len(data.problems) == 1
    assert [r.problem for r in read_results_strict(out).records] == ['100000', '100001']
    with pytest.raises(ValueError, match='must not be one of the inputs'):
        merge_results([a, b], a)


def test_record_values_are_validated() -> None:
    with pytest.raises(RecordError, match='field failure_reason'):
        dataclasses.replace(_record(success=False), failure_reason='')
    with pytest.raises(RecordError, match='field success'):
        dataclasses.replace(_record(), replay_ok=False)
    with pytest.raises(RecordError, match='field problem'):
        dataclasses.replace(_record(), problem='42')
    with pytest.raises(RecordError, match='field planning_time'):
        dataclasses.replace(_record(), planning_time=float('nan'))
    assert set(json.loads(_record().to_json())) == set(RECORD_FIELDS)
