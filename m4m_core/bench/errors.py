"""Errors of the benchmark: bad records and results files, unknown algorithms, unrunnable runs."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from m4m_core.errors import M4MError

if TYPE_CHECKING:
    from m4m_core.bench.records import ResultsProblem


class RecordError(M4MError, ValueError):
    """A record field with a wrong value.

    Attributes:
        field: the field name.
        reason: what is wrong.
    """

    def __init__(self, reason: str, field: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f'field {field}: {reason}')


class ResultsFileError(M4MError, ValueError):
    """A results file with unusable lines (`problems` lists every one)."""

    def __init__(self, problems: Sequence[ResultsProblem]) -> None:
        self.problems = tuple(problems)
        shown = '\n'.join(f'  {p}' for p in self.problems[:20])
        more = len(self.problems) - 20
        tail = f'\n  ... and {more} more' if more > 0 else ''
        super().__init__(f'{len(self.problems)} unusable results line(s):\n{shown}{tail}')


class UnknownAlgorithmError(M4MError, ValueError):
    """An algorithm name that is not registered."""


class BenchmarkError(M4MError, ValueError):
    """A benchmark that cannot run as asked (bad shard, conflicting results file...)."""
