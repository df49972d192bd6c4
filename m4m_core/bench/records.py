"""The benchmark results file: JSON Lines, one `RunRecord` per planning run.

Each line is one JSON object with exactly the fields of `RunRecord`. Appending writes the whole
line, flushes and fsyncs it, so a crash loses at most the line being written; reading never
drops a bad line silently: every unreadable line is returned as a `ResultsProblem` naming
``file:line`` and the reason (or raised as `ResultsFileError` by `read_results_strict`).

A run is identified by its `RunKey` (problem, algorithm, seed): a resumed benchmark skips the
keys already in the file, and merged shards must not disagree on a key.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

from m4m_core.bench.errors import RecordError, ResultsFileError


class RunKey(NamedTuple):
    """What identifies one benchmark run."""

    problem: str
    algorithm: str
    seed: int


@dataclass(frozen=True, slots=True)
class RunRecord:
    """The outcome of one planning run, as stored in the results file.

    Attributes:
        problem: the 6-digit benchmark id, e.g. ``'300042'``.
        level: number of movable objects of the problem (0, 5, 10 or 15; the paper's levels
            1-3 are 5, 10, 15).
        algorithm: the registered algorithm name, e.g. ``'m4m'``.
        seed: the seed of the run (>= 0).
        budget: the planning time budget, seconds (> 0).
        status: the algorithm's status name (e.g. ``'SUCCESS'``, ``'TIMEOUT'``, ``'ERROR'``).
        success: the algorithm succeeded AND its plan replayed without violation.
        planning_time: total planning time the algorithm reported, seconds (>= 0).
        simulation_time: the part of it spent simulating, seconds (>= 0).
        pushes: pushes in the plan (>= 0).
        cbs_calls: CBS calls made (>= 0).
        failure_reason: why the run failed ('' for a success); replay failures start with
            ``'replay: '``.
        replay_ok: result of replaying the plan in a fresh validator (None: not replayed,
            because the algorithm did not report a success).
        plan_file: where the plan was saved, if it was.
        machine: host name, architecture, CPU count and Python version of the worker.
        started_at: when the run started, ISO 8601 UTC.
        command: the command line that produced the run.
    """

    problem: str
    level: int
    algorithm: str
    seed: int
    budget: float
    status: str
    success: bool
    planning_time: float
    simulation_time: float
    pushes: int
    cbs_calls: int
    failure_reason: str
    replay_ok: bool | None
    plan_file: str | None
    machine: str
    started_at: str
    command: str

    def __post_init__(self) -> None:
        problem = _problem_text(self.problem)
        if problem:
            raise RecordError(problem, 'problem')
        for name in ('seed', 'pushes', 'cbs_calls'):
            if getattr(self, name) < 0:
                msg = f'must be >= 0, got {getattr(self, name)}'
                raise RecordError(msg, name)
        if self.level not in (0, 5, 10, 15):
            msg = f'must be 0, 5, 10 or 15, got {self.level}'
            raise RecordError(msg, 'level')
        if not (self.budget > 0 and math.isfinite(self.budget)):
            msg = f'must be a finite number of seconds > 0, got {self.budget}'
            raise RecordError(msg, 'budget')
        for name in ('planning_time', 'simulation_time'):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                msg = f'must be a finite number of seconds >= 0, got {value}'
                raise RecordError(msg, name)
        if not self.algorithm:
            msg = 'must not be empty'
            raise RecordError(msg, 'algorithm')
        if not self.status:
            msg = 'must not be empty'
            raise RecordError(msg, 'status')
        if self.success and self.replay_ok is False:
            msg = 'a run whose replay failed cannot be a success'
            raise RecordError(msg, 'success')
        if self.success == bool(self.failure_reason):
            want = 'empty for a success' if self.success else 'set for a failure'
            msg = f'must be {want}, got {self.failure_reason!r}'
            raise RecordError(msg, 'failure_reason')

    @property
    def key(self) -> RunKey:
        """(problem, algorithm, seed)."""
        return RunKey(self.problem, self.algorithm, self.seed)

    def to_json(self) -> str:
        """The record as one line of JSON (no newline)."""
        return json.dumps(asdict(self), sort_keys=True, allow_nan=False)


_INT_FIELDS = ('level', 'seed', 'pushes', 'cbs_calls')
_FLOAT_FIELDS = ('budget', 'planning_time', 'simulation_time')
_STR_FIELDS = (
    'problem',
    'algorithm',
    'status',
    'failure_reason',
    'machine',
    'started_at',
    'command',
)
RECORD_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(RunRecord))
"""The field names of a results line, in declaration order."""


def record_from_dict(data: object) -> RunRecord:
    """A record from a parsed JSON line.

    Raises:
        RecordError: naming the missing, unknown or mistyped field.
    """
    if not isinstance(data, dict):
        msg = f'a line must be a JSON object, got {type(data).__name__}'
        raise RecordError(msg, '(line)')
    missing = [name for name in RECORD_FIELDS if name not in data]
    if missing:
        msg = 'missing'
        raise RecordError(msg, ', '.join(missing))
    unknown = sorted(set(data) - set(RECORD_FIELDS))
    if unknown:
        msg = 'unknown field'
        raise RecordError(msg, ', '.join(unknown))
    for name in _INT_FIELDS:
        value = data[name]
        _require(data, name, isinstance(value, int) and not isinstance(value, bool), 'an integer')
    for name in _FLOAT_FIELDS:
        value = data[name]
        _require(
            data, name, isinstance(value, int | float) and not isinstance(value, bool), 'a number'
        )
    for name in _STR_FIELDS:
        _require(data, name, isinstance(data[name], str), 'a string')
    _require(data, 'success', isinstance(data['success'], bool), 'true or false')
    replay_ok = data['replay_ok']
    _require(
        data, 'replay_ok', replay_ok is None or isinstance(replay_ok, bool), 'a boolean or null'
    )
    plan_file = data['plan_file']
    _require(
        data, 'plan_file', plan_file is None or isinstance(plan_file, str), 'a string or null'
    )
    values: dict[str, Any] = dict(data)
    for name in _FLOAT_FIELDS:
        values[name] = float(values[name])
    return RunRecord(**values)


def _require(data: dict[Any, Any], name: str, ok: bool, expected: str) -> None:
    if not ok:
        msg = f'must be {expected}, got {data[name]!r}'
        raise RecordError(msg, name)


def _problem_text(problem: str) -> str:
    if len(problem) != 6 or not problem.isdigit():
        return f'must be a 6-digit benchmark id, got {problem!r}'
    return ''


@dataclass(frozen=True, slots=True)
class ResultsProblem:
    """A results line that could not be used.

    Attributes:
        path: the results file.
        line: 1-based line number.
        reason: what is wrong with it.
    """

    path: str
    line: int
    reason: str

    def __str__(self) -> str:
        return f'{self.path}:{self.line}: {self.reason}'


@dataclass(frozen=True, slots=True)
class ResultsData:
    """What was read from one or more results files.

    Attributes:
        records: the usable records, in file order, one per key (the first one kept).
        problems: every unusable line: unreadable JSON, wrong fields, or a second record for a
            key that disagrees with the first.
        sources: the files read.
    """

    records: tuple[RunRecord, ...]
    problems: tuple[ResultsProblem, ...]
    sources: tuple[str, ...]

    def keys(self) -> frozenset[RunKey]:
        """The keys of the usable records."""
        return frozenset(r.key for r in self.records)


def read_results(paths: str | Path | Iterable[str | Path]) -> ResultsData:
    """Read results files (a missing file reads as empty).

    Identical duplicates of a record (the same run in two merged files) are kept once; a
    duplicate key with different content is a problem (the first record is kept).

    Args:
        paths: one file or several (e.g. the shards of one benchmark).
    """
    path_list = [paths] if isinstance(paths, str | Path) else list(paths)
    records: dict[RunKey, tuple[RunRecord, str]] = {}
    problems: list[ResultsProblem] = []
    for path in path_list:
        source = str(path)
        for number, text in _lines(Path(path)):
            if not text.strip():
                continue
            try:
                record = record_from_dict(json.loads(text))
            except json.JSONDecodeError as err:
                problems.append(ResultsProblem(source, number, f'not valid JSON: {err.msg}'))
                continue
            except RecordError as err:
                problems.append(ResultsProblem(source, number, str(err)))
                continue
            first = records.get(record.key)
            if first is None:
                records[record.key] = (record, f'{source}:{number}')
            elif first[0] != record:
                reason = (
                    f'run {record.key.problem}/{record.key.algorithm}/seed {record.key.seed} '
                    f'already recorded differently at {first[1]}'
                )
                problems.append(ResultsProblem(source, number, reason))
    return ResultsData(
        tuple(r for r, _ in records.values()), tuple(problems), tuple(map(str, path_list))
    )


def read_results_strict(paths: str | Path | Iterable[str | Path]) -> ResultsData:
    """`read_results`, raising if any line is unusable.

    Raises:
        ResultsFileError: listing every unusable line as ``file:line: reason``.
    """
    data = read_results(paths)
    if data.problems:
        raise ResultsFileError(data.problems)
    return data


def _lines(path: Path) -> list[tuple[int, str]]:
    if not path.exists():
        return []
    with path.open(encoding='utf-8', errors='replace', newline='\n') as stream:
        return [(number, line.rstrip('\n')) for number, line in enumerate(stream, start=1)]


class ResultsWriter:
    """Appends records to a results file, one fsynced line each.

    A file whose last line was cut off (a crash mid-write) first gets a newline, so the next
    record starts its own line and the cut line stays reported as unreadable.

    Args:
        path: the results file (created with its folder if missing).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = self.path.open('ab')
        if self._stream.tell() > 0:
            with self.path.open('rb') as existing:
                existing.seek(-1, os.SEEK_END)
                if existing.read(1) != b'\n':
                    self._write(b'\n')

    def append(self, record: RunRecord) -> None:
        """Write one record as one line, then flush and fsync."""
        self._write(record.to_json().encode('utf-8') + b'\n')

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def close(self) -> None:
        """Close the file."""
        self._stream.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_results(records: Iterable[RunRecord], path: str | Path) -> Path:
    """Write a whole results file atomically (a temporary file, fsynced, then renamed).

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f'.{path.name}.tmp')
    with temporary.open('w', encoding='utf-8') as stream:
        for record in records:
            stream.write(record.to_json() + '\n')
        stream.flush()
        os.fsync(stream.fileno())
    temporary.replace(path)
    return path


def merge_results(
    inputs: Sequence[str | Path], output: str | Path, *, drop_unusable: bool = False
) -> ResultsData:
    """Merge results files (e.g. shards) into one, one record per run key.

    Args:
        inputs: the files to merge.
        output: the merged file (written atomically; may not be one of the inputs).
        drop_unusable: write the usable records even if some lines are unusable (they are still
            returned in `ResultsData.problems`).

    Raises:
        ResultsFileError: some lines are unusable and ``drop_unusable`` is false (nothing is
            written).
        ValueError: the output is one of the inputs.
    """
    target = Path(output).resolve()
    if any(Path(path).resolve() == target for path in inputs):
        msg = f'the merged file {output} must not be one of the inputs'
        raise ValueError(msg)
    data = read_results(inputs)
    if data.problems and not drop_unusable:
        raise ResultsFileError(data.problems)
    write_results(data.records, output)
    return data
