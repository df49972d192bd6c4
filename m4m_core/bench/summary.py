"""Table I of the paper from benchmark records: success rates, times and pushes, side by side.

Per algorithm and level: success rate over all runs; min / median / max of the total planning
time and of the simulation time over the SUCCESSFUL runs only (as the paper, §V "Results");
mean pushes per solution. The paper's numbers are in `PAPER_TABLE`. Per level, the paper's
claim is checked too (`ClaimCheck`): M4M solves at least twice as many problems as the best
baseline; and so is its ordering (`OrderCheck`): M4M above M4M-hat above every baseline.
Output: Markdown (`m4m_core.bench.summary_markdown.render_markdown`) and PNG plots
(`m4m_core.bench.summary_plots.write_plots`, matplotlib's Agg backend).
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from m4m_core.bench.algorithms import PAPER_ALGORITHMS
from m4m_core.bench.records import ResultsData, ResultsProblem, RunRecord


class Spread(NamedTuple):
    """Min, median and max of some values, seconds."""

    min: float
    median: float
    max: float


@dataclass(frozen=True, slots=True)
class PaperCell:
    """One algorithm at one level in the paper's Table I.

    Attributes:
        success_percent: success rate, % of 100 problems.
        planning_time: total planning time of successful runs, seconds.
        simulation_time: simulation time of successful runs, seconds.
        pushes_per_solution: mean pushes executed per solution (given for M4M only).
    """

    success_percent: int
    planning_time: Spread
    simulation_time: Spread
    pushes_per_solution: float | None = None


def _paper(
    success: tuple[int, int, int],
    planning: tuple[Spread, Spread, Spread],
    simulation: tuple[Spread, Spread, Spread],
    pushes: tuple[float, float, float] | None = None,
) -> dict[int, PaperCell]:
    return {
        level: PaperCell(success[i], planning[i], simulation[i], pushes[i] if pushes else None)
        for i, level in enumerate((5, 10, 15))
    }


_S = Spread
_PAPER_BY_ALGORITHM: dict[str, dict[int, PaperCell]] = {
    'm4m': _paper(
        (92, 73, 62),
        (_S(1.0, 2.6, 102.5), _S(1.2, 6.6, 115.4), _S(1.3, 7.2, 116.1)),
        (_S(0, 0, 58.6), _S(0, 0.4, 75.9), _S(0, 0.4, 55.1)),
        (0.8, 1.9, 3.1),
    ),
    'm4m_hat': _paper(
        (79, 54, 36),
        (_S(1.0, 2.4, 103.8), _S(1.3, 2.6, 100.3), _S(1.6, 2.4, 72.6)),
        (_S(0, 0, 20.1), _S(0, 0, 37.0), _S(0, 0, 24.3)),
    ),
    'dogar': _paper(
        (40, 20, 6),
        (_S(0.1, 0.9, 115.3), _S(0.3, 0.5, 113.5), _S(0.2, 0.4, 55.0)),
        (_S(0, 0, 42.0), _S(0, 0, 20.9), _S(0, 0, 20.0)),
    ),
    'selsim': _paper(
        (33, 21, 16),
        (_S(0.004, 0.02, 0.03), _S(0.002, 0.008, 0.2), _S(0.004, 0.01, 0.03)),
        (_S(27.3, 35.0, 43.6), _S(36.7, 44.1, 58.3), _S(47.3, 55.7, 76.0)),
    ),
    'kpiece': _paper(
        (48, 33, 17),
        (_S(7.4, 23.4, 117.8), _S(9.3, 28.2, 112.0), _S(10.6, 32.0, 98.5)),
        (_S(0, 10.6, 99.0), _S(0, 16.1, 95.4), _S(0, 18.3, 79.3)),
    ),
    'rrt': _paper(
        (55, 40, 26),
        (_S(7.1, 15.8, 101.4), _S(8.6, 27.6, 104.9), _S(10.3, 26.7, 113.4)),
        (_S(0, 4.4, 87.2), _S(0, 16.7, 83.7), _S(0, 15.3, 101.2)),
    ),
}

PAPER_TABLE: dict[tuple[str, int], PaperCell] = {
    (algorithm, level): cell
    for algorithm, cells in _PAPER_BY_ALGORITHM.items()
    for level, cell in cells.items()
}
"""The paper's Table I by (algorithm, movables): Saxena & Likhachev, "Planning for Manipulation
among Movable Objects: Deciding Which Objects Go Where, in What Order, and How", §V Table I
(100 problems a level, 120 s budget, C++ on one 4 GHz i7-4790K core); pushes per solution from
the §V "Results" text. Levels 1-3 of the paper are 5, 10 and 15 movable objects."""

PAPER_SOURCE = (
    'Saxena & Likhachev, M4M paper, §V Table I (100 problems a level, 120 s budget, '
    'C++ on one 4 GHz i7-4790K core)'
)
"""Where `PAPER_TABLE` comes from, as printed in the summary."""

DISPLAY_NAMES: dict[str, str] = {
    'm4m': 'M4M',
    'm4m_hat': 'M4M-hat',
    'dogar': 'Dogar',
    'selsim': 'SelSim',
    'kpiece': 'KPIECE',
    'rrt': 'RRT',
}
"""Column titles of the paper's algorithms."""

PAPER_LEVEL_NUMBERS: dict[int, int] = {5: 1, 10: 2, 15: 3}
"""The paper's level number of each number of movables."""

REPLAY_FAILURE = 'REPLAY_FAILED'
"""Failure kind of a reported success whose plan did not replay."""

BASELINES: tuple[str, ...] = ('dogar', 'selsim', 'kpiece', 'rrt')
"""The paper's baselines (§V "Baselines"), in its column order; M4M-hat is an ablation."""
CLAIM_FACTOR = 2
"""The paper's claim (abstract, §V): M4M solves at least this many times as many problems as
the baselines."""


@dataclass(frozen=True, slots=True)
class CellStats:
    """One algorithm at one level.

    Attributes:
        runs: runs recorded.
        successes: successful runs (replay included).
        planning_times: planning times of the successful runs, sorted, seconds.
        simulation_times: simulation times of the successful runs, sorted, seconds.
        pushes: pushes of the successful runs, in `planning_times`' run order.
    """

    runs: int
    successes: int
    planning_times: tuple[float, ...]
    simulation_times: tuple[float, ...]
    pushes: tuple[int, ...]

    @property
    def success_percent(self) -> float:
        """Successes in % of the runs."""
        return 100.0 * self.successes / self.runs if self.runs else 0.0

    @property
    def planning(self) -> Spread | None:
        """Min/median/max planning time over successes (None without success)."""
        return _spread(self.planning_times)

    @property
    def simulation(self) -> Spread | None:
        """Min/median/max simulation time over successes (None without success)."""
        return _spread(self.simulation_times)

    @property
    def mean_pushes(self) -> float | None:
        """Mean pushes per solution (None without success)."""
        return statistics.fmean(self.pushes) if self.pushes else None


@dataclass(frozen=True, slots=True)
class ClaimCheck:
    """M4M against the best baseline at one level, on the runs that all of them made.

    Attributes:
        level: number of movables.
        runs: (problem, seed, budget) runs that M4M and every baseline present made.
        m4m_successes: M4M's successes among them.
        baseline: the baseline with the most successes among them (the first in `BASELINES`
            order on a tie).
        baseline_successes: its successes.
    """

    level: int
    runs: int
    m4m_successes: int
    baseline: str
    baseline_successes: int

    @property
    def ratio(self) -> float:
        """M4M's successes over the baseline's (``inf`` when the baseline solves none)."""
        if self.baseline_successes == 0:
            return math.inf if self.m4m_successes else math.nan
        return self.m4m_successes / self.baseline_successes

    @property
    def holds(self) -> bool:
        """M4M solves something and at least `CLAIM_FACTOR` times the baseline's count."""
        enough = self.m4m_successes >= CLAIM_FACTOR * self.baseline_successes
        return self.m4m_successes > 0 and enough


@dataclass(frozen=True, slots=True)
class OrderCheck:
    """The paper's ordering at one level, on the runs that all of its algorithms made.

    Attributes:
        level: number of movables.
        runs: (problem, seed, budget) runs that M4M, M4M-hat and every baseline present made.
        m4m_successes: M4M's successes among them.
        hat_successes: M4M-hat's successes among them.
        baseline: the baseline with the most successes among them (the first in `BASELINES`
            order on a tie).
        baseline_successes: its successes.
    """

    level: int
    runs: int
    m4m_successes: int
    hat_successes: int
    baseline: str
    baseline_successes: int

    @property
    def holds(self) -> bool:
        """M4M solves more than M4M-hat, and M4M-hat more than every baseline (ties fail)."""
        return self.m4m_successes > self.hat_successes > self.baseline_successes


_RunKey = tuple[str, int, float]
_Outcomes = dict[tuple[str, int], dict[_RunKey, bool]]


def _outcomes(groups: Mapping[tuple[str, int], Sequence[RunRecord]]) -> _Outcomes:
    """Success by (problem, seed, budget), for each (algorithm, movables)."""
    return {
        key: {(r.problem, r.seed, r.budget): r.success for r in group}
        for key, group in groups.items()
    }


def _per_level(
    outcomes: _Outcomes, leaders: Sequence[str]
) -> Iterator[tuple[int, int, dict[str, int], str]]:
    """Per level where `leaders` and a baseline ran: (movables, runs, successes, best baseline).

    Only the (problem, seed, budget) runs that the leaders and every baseline present at that
    level made are counted; a level where they share none is left out. The best baseline is
    the one with the most successes, the first in `BASELINES` order on a tie.
    """
    for level in sorted({level for _, level in outcomes}):
        baselines = [a for a in BASELINES if (a, level) in outcomes]
        algorithms = [*leaders, *baselines]
        if not baselines or any((a, level) not in outcomes for a in leaders):
            continue
        common = set.intersection(*(set(outcomes[(a, level)]) for a in algorithms))
        if not common:
            continue
        solved = {a: sum(outcomes[(a, level)][run] for run in common) for a in algorithms}
        best = max(baselines, key=lambda a: (solved[a], -baselines.index(a)))
        yield level, len(common), solved, best


def _spread(values: Sequence[float]) -> Spread | None:
    if not values:
        return None
    return Spread(min(values), statistics.median(values), max(values))


def failure_kind(record: RunRecord) -> str:
    """The status of a failed run, or `REPLAY_FAILED` for a success that did not replay."""
    return REPLAY_FAILURE if record.replay_ok is False else record.status


@dataclass(frozen=True, slots=True)
class Summary:
    """Table I numbers of a set of runs, with where they came from.

    Attributes:
        cells: statistics by (algorithm, movables).
        algorithms: algorithm order of the table (paper order first, others by name).
        levels: numbers of movables present, ascending.
        failures: failed runs by algorithm and failure kind.
        runs: number of records.
        machines: distinct machines of the runs.
        commands: distinct commands of the runs.
        budgets: distinct budgets, seconds.
        seeds: distinct seeds.
        first_started: earliest start time (ISO 8601 UTC; '' without runs).
        last_started: latest start time.
        problems: unusable results lines (each counted, none dropped silently).
        sources: the results files read.
        claims: the paper's claim checked per level where M4M and a baseline ran.
        orderings: the paper's ordering checked per level where M4M, M4M-hat and a baseline
            ran.
    """

    cells: Mapping[tuple[str, int], CellStats] = field(hash=False)
    algorithms: tuple[str, ...]
    levels: tuple[int, ...]
    failures: Mapping[str, Mapping[str, int]] = field(hash=False)
    runs: int
    machines: tuple[str, ...]
    commands: tuple[str, ...]
    budgets: tuple[float, ...]
    seeds: tuple[int, ...]
    first_started: str
    last_started: str
    problems: tuple[ResultsProblem, ...]
    sources: tuple[str, ...]
    claims: tuple[ClaimCheck, ...] = ()
    orderings: tuple[OrderCheck, ...] = ()

    @property
    def successes(self) -> int:
        """Successful runs in all cells."""
        return sum(cell.successes for cell in self.cells.values())


def summarize(data: ResultsData) -> Summary:
    """The Table I statistics of the records read from results files."""
    records = data.records
    groups: dict[tuple[str, int], list[RunRecord]] = {}
    for record in records:
        groups.setdefault((record.algorithm, record.level), []).append(record)
    cells = {}
    for key, group in groups.items():
        wins = sorted((r for r in group if r.success), key=lambda r: (r.planning_time, r.key))
        cells[key] = CellStats(
            runs=len(group),
            successes=len(wins),
            planning_times=tuple(r.planning_time for r in wins),
            simulation_times=tuple(sorted(r.simulation_time for r in wins)),
            pushes=tuple(r.pushes for r in wins),
        )
    names = {algorithm for algorithm, _ in groups}
    order = [a for a in PAPER_ALGORITHMS if a in names] + sorted(names - set(PAPER_ALGORITHMS))
    failures: dict[str, Counter[str]] = {a: Counter() for a in order}
    for record in records:
        if not record.success:
            failures[record.algorithm][failure_kind(record)] += 1
    starts = sorted(r.started_at for r in records)
    outcomes = _outcomes(groups)
    return Summary(
        cells=cells,
        algorithms=tuple(order),
        levels=tuple(sorted({level for _, level in groups})),
        failures={a: dict(c) for a, c in failures.items()},
        runs=len(records),
        machines=tuple(sorted({r.machine for r in records})),
        commands=tuple(sorted({r.command for r in records if r.command})),
        budgets=tuple(sorted({r.budget for r in records})),
        seeds=tuple(sorted({r.seed for r in records})),
        first_started=starts[0] if starts else '',
        last_started=starts[-1] if starts else '',
        problems=data.problems,
        sources=data.sources,
        claims=tuple(
            ClaimCheck(level, runs, solved['m4m'], best, solved[best])
            for level, runs, solved, best in _per_level(outcomes, ['m4m'])
        ),
        orderings=tuple(
            OrderCheck(level, runs, solved['m4m'], solved['m4m_hat'], best, solved[best])
            for level, runs, solved, best in _per_level(outcomes, ['m4m', 'm4m_hat'])
        ),
    )


def level_title(level: int) -> str:
    """A level as the tables and plots name it: the paper's number and the movable objects."""
    number = PAPER_LEVEL_NUMBERS.get(level)
    return f'{number} ({level} movable)' if number else f'- ({level} movable)'
