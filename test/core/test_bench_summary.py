"""The Table I summary: numbers against an independent computation, the paper's numbers, plots."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
from matplotlib import image

from m4m_core.bench.records import ResultsData, ResultsProblem, RunRecord, read_results
from m4m_core.bench.summary import PAPER_TABLE, REPLAY_FAILURE, ClaimCheck, OrderCheck, summarize
from m4m_core.bench.summary_markdown import render_markdown
from m4m_core.bench.summary_plots import write_plots

ALGORITHMS = ('m4m', 'm4m_hat', 'rrt')
LEVEL_PREFIX = {5: '1', 10: '2', 15: '3'}


def _records(rng: np.random.Generator, count: int = 20) -> list[RunRecord]:
    records = []
    for algorithm in ALGORITHMS:
        for level in (5, 10, 15):
            for index in range(count):
                problem = f'{LEVEL_PREFIX[level]}{index:05d}'
                kind = rng.choice(['ok', 'timeout', 'replay'], p=[0.6, 0.3, 0.1])
                planning = float(rng.uniform(0.1, 60.0))
                records.append(
                    RunRecord(
                        problem=problem,
                        level=level,
                        algorithm=algorithm,
                        seed=0,
                        budget=60.0,
                        status='TIMEOUT' if kind == 'timeout' else 'SUCCESS',
                        success=kind == 'ok',
                        # failures are slow: they must not leak into the time statistics
                        planning_time=planning if kind == 'ok' else 1000.0 + planning,
                        simulation_time=float(rng.uniform(0.0, planning)),
                        pushes=int(rng.integers(0, 5)),
                        cbs_calls=1,
                        failure_reason={'ok': '', 'timeout': 'ran out', 'replay': 'replay: x'}[
                            str(kind)
                        ],
                        replay_ok={'ok': True, 'timeout': None, 'replay': False}[str(kind)],
                        plan_file=None,
                        machine='machine-a',
                        started_at=f'2025-01-01T00:{index:02d}:00+00:00',
                        command='m4m bench run --preset quick',
                    )
                )
    return records


def _data(records: list[RunRecord], problems: tuple[ResultsProblem, ...] = ()) -> ResultsData:
    return ResultsData(tuple(records), problems, ('r.jsonl',))


def test_the_numbers_equal_an_independent_computation() -> None:
    records = _records(np.random.default_rng(4))
    summary = summarize(_data(records))
    for algorithm in ALGORITHMS:
        for level in (5, 10, 15):
            group = [r for r in records if r.algorithm == algorithm and r.level == level]
            wins = [r for r in group if r.success]
            cell = summary.cells[(algorithm, level)]
            assert (cell.runs, cell.successes) == (len(group), len(wins))
            assert cell.success_percent == 100.0 * len(wins) / len(group)
            times = np.array([r.planning_time for r in wins])
            simulated = np.array([r.simulation_time for r in wins])
            assert cell.planning == (times.min(), np.median(times), times.max())
            assert cell.simulation == (simulated.min(), np.median(simulated), simulated.max())
            assert cell.planning is not None and cell.planning[2] < 1000.0
            assert cell.mean_pushes == np.mean([r.pushes for r in wins])
        failures = summary.failures[algorithm]
        mine = [r for r in records if r.algorithm == algorithm]
        assert failures.get('TIMEOUT', 0) == sum(r.status == 'TIMEOUT' for r in mine)
        assert failures.get(REPLAY_FAILURE, 0) == sum(r.replay_ok is False for r in mine)
    assert summary.algorithms == ALGORITHMS
    assert summary.first_started == '2025-01-01T00:00:00+00:00'
    assert summary.last_started == '2025-01-01T00:19:00+00:00'


def _cells(markdown: str, title: str) -> dict[str, list[str]]:
    """Rows of one table of the Markdown: level title -> cells."""
    block = markdown.split(f'### {title}')[1].split('###')[0]
    rows = [line for line in block.splitlines() if line.startswith('| ') and 'movable' in line]
    return {row.split('|')[1].strip(): [c.strip() for c in row.split('|')[2:-1]] for row in rows}


def test_the_markdown_shows_ours_next_to_the_paper() -> None:
    records = _records(np.random.default_rng(5), count=10)
    summary = summarize(_data(records))
    markdown = render_markdown(summary)
    success = _cells(markdown, 'Success rate (%)')
    planning = _cells(markdown, 'Total planning time (s)')
    for column, algorithm in enumerate(ALGORITHMS):
        for level in (5, 10, 15):
            title = f'{LEVEL_PREFIX[level]} ({level} movable)'
            paper = PAPER_TABLE[(algorithm, level)]
            cell = summary.cells[(algorithm, level)]
            ours = f'{cell.success_percent:.0f} ({cell.successes}/{cell.runs})'
            assert success[title][column] == f'{ours}; paper {paper.success_percent}'
            assert planning[title][column].endswith(
                'paper ' + ' / '.join(f'{v:.1f}' for v in paper.planning_time)
            )
    # the published M4M numbers (Table I and §V text)
    assert success['1 (5 movable)'][0].endswith('paper 92')
    assert success['3 (15 movable)'][1].endswith('paper 36')
    assert planning['2 (10 movable)'][0].endswith('paper 1.2 / 6.6 / 115.4')
    assert _cells(markdown, 'Pushes per solution (mean)')['3 (15 movable)'][0].endswith(
        'paper 3.1'
    )
    assert '`m4m bench run --preset quick`' in markdown
    assert 'machine-a' in markdown


def test_failures_and_unusable_lines_are_counted_in_the_markdown(tmp_path: Path) -> None:
    records = _records(np.random.default_rng(6), count=10)
    problems = (ResultsProblem('r.jsonl', 7, 'not valid JSON: Unterminated string'),)
    markdown = render_markdown(summarize(_data(records, problems)))
    assert 'unusable results lines: 1' in markdown
    assert '`r.jsonl:7: not valid JSON: Unterminated string`' in markdown
    header = next(line for line in markdown.splitlines() if line.startswith('| algorithm |'))
    kinds = [c.strip() for c in header.split('|')[4:-1]]
    row = next(line for line in markdown.splitlines() if line.startswith('| M4M-hat |'))
    counts = dict(zip(kinds, [int(c) for c in row.split('|')[4:-1]], strict=True))
    mine = [r for r in records if r.algorithm == 'm4m_hat']
    assert counts[REPLAY_FAILURE] == sum(r.replay_ok is False for r in mine)
    assert counts['TIMEOUT'] == sum(r.status == 'TIMEOUT' for r in mine)
    runs = int(row.split('|')[2])
    assert runs == len(mine)


def test_a_level_without_paper_numbers_and_an_unknown_algorithm_are_shown() -> None:
    records = _records(np.random.default_rng(7), count=2)
    extra = [r for r in records if r.algorithm == 'rrt' and r.level == 5]
    renamed = [
        dataclasses.replace(r, algorithm='mine', level=0, problem=f'0{r.problem[1:]}')
        for r in extra
    ]
    summary = summarize(_data(records + renamed))
    assert summary.algorithms == (*ALGORITHMS, 'mine')
    markdown = render_markdown(summary)
    success = _cells(markdown, 'Success rate (%)')
    assert success['- (0 movable)'][0] == 'not run'
    assert 'paper' not in success['- (0 movable)'][3]


def _outcomes(algorithm: str, level: int, solved: str, seed: int = 0) -> list[RunRecord]:
    """One run per character of ``solved`` (problem index = position; '1' solved, '0' not,
    '-' not run)."""
    template = _records(np.random.default_rng(0), count=1)[0]
    return [
        dataclasses.replace(
            template,
            problem=f'{LEVEL_PREFIX[level]}{index:05d}',
            level=level,
            algorithm=algorithm,
            seed=seed,
            status='SUCCESS' if flag == '1' else 'TIMEOUT',
            success=flag == '1',
            failure_reason='' if flag == '1' else 'ran out',
            replay_ok=True if flag == '1' else None,
        )
        for index, flag in enumerate(solved)
        if flag != '-'
    ]


def test_the_claim_is_counted_on_the_runs_every_algorithm_made() -> None:
    records = [
        *_outcomes('m4m', 15, '1101101'),
        *_outcomes('m4m_hat', 15, '1111111'),  # an ablation, not a baseline
        *_outcomes('selsim', 15, '1100000'),
        *_outcomes('rrt', 15, '0110000-'),  # problem 7 not run: M4M's 8th run is not counted
        *_outcomes('m4m', 15, '0000001-', seed=1),  # seed 1: M4M alone, not counted
        *_outcomes('m4m', 10, '1110'),
        *_outcomes('kpiece', 10, '0110'),
        *_outcomes('selsim', 5, '11'),  # no M4M at level 1: no check
    ]
    records += _outcomes('m4m', 15, '-------1')
    summary = summarize(_data(records))
    # level 3: 7 common runs; M4M 5, SelSim 2 (first on the tie with RRT's 2)
    # level 2: 4 common runs; M4M 3, KPIECE 2
    assert summary.claims == (
        ClaimCheck(level=10, runs=4, m4m_successes=3, baseline='kpiece', baseline_successes=2),
        ClaimCheck(level=15, runs=7, m4m_successes=5, baseline='selsim', baseline_successes=2),
    )
    assert [c.holds for c in summary.claims] == [False, True]
    assert summary.claims[1].ratio == 2.5
    rows = _cells(render_markdown(summary), "The paper's claim")
    assert rows['3 (15 movable)'] == [
        '7',
        '5',
        'SelSim 2',
        '2.50',
        'yes',
        '62 % against RRT 26 % (2.4x)',
    ]
    assert rows['2 (10 movable)'][3:5] == ['1.50', 'no']


def test_a_baseline_that_solves_nothing_leaves_the_claim_to_m4m() -> None:
    nothing = summarize(_data([*_outcomes('m4m', 5, '00'), *_outcomes('dogar', 5, '00')]))
    something = summarize(_data([*_outcomes('m4m', 5, '01'), *_outcomes('dogar', 5, '00')]))
    assert not nothing.claims[0].holds
    assert something.claims[0].holds and something.claims[0].ratio == float('inf')
    assert _cells(render_markdown(nothing), "The paper's claim")['1 (5 movable)'][3] == '-'
    alone = summarize(_data(_outcomes('m4m', 5, '01')))
    assert alone.claims == ()
    assert "The paper's claim" not in render_markdown(alone)


def test_the_ordering_is_counted_on_the_runs_all_made_and_a_tie_does_not_hold() -> None:
    records = [
        *_outcomes('m4m', 15, '11110'),
        *_outcomes('m4m_hat', 15, '1110-'),  # problem 4 not run by M4M-hat: not counted
        *_outcomes('dogar', 15, '10000'),
        *_outcomes('rrt', 15, '01000'),
        *_outcomes('m4m', 5, '111'),
        *_outcomes('m4m_hat', 5, '110'),
        *_outcomes('selsim', 5, '011'),  # as many as M4M-hat
        *_outcomes('m4m', 10, '11'),
        *_outcomes('kpiece', 10, '00'),  # no M4M-hat at level 2: no ordering
    ]
    summary = summarize(_data(records))
    assert summary.orderings == (
        OrderCheck(
            5, runs=3, m4m_successes=3, hat_successes=2, baseline='selsim', baseline_successes=2
        ),
        OrderCheck(
            15, runs=4, m4m_successes=4, hat_successes=3, baseline='dogar', baseline_successes=1
        ),
    )
    assert [c.holds for c in summary.orderings] == [False, True]
    assert not dataclasses.replace(summary.orderings[1], hat_successes=4).holds
    rows = _cells(render_markdown(summary), "The paper's ordering")
    assert rows['3 (15 movable)'] == ['4', '4', '3', 'Dogar 1', 'yes', '62 > 36 > RRT 26 (%)']
    assert rows['1 (5 movable)'][4:6] == ['no', '92 > 79 > RRT 55 (%)']
    assert '2 (10 movable)' not in rows
    without_hat = summarize(_data([r for r in records if r.algorithm != 'm4m_hat']))
    assert without_hat.orderings == ()
    assert "The paper's ordering" not in render_markdown(without_hat)


def test_plots_are_written_as_png_images(tmp_path: Path) -> None:
    summary = summarize(_data(_records(np.random.default_rng(8), count=5)))
    success, times = write_plots(summary, tmp_path / 'plots')
    for path in (success, times):
        pixels = image.imread(path)
        assert pixels.ndim == 3 and pixels.shape[0] > 100 and pixels.shape[1] > 100
    assert re.fullmatch(r'success_by_level\.png', success.name)


def test_an_empty_results_file_gives_an_empty_summary(tmp_path: Path) -> None:
    summary = summarize(read_results(tmp_path / 'missing.jsonl'))
    assert (summary.runs, summary.successes, summary.cells) == (0, 0, {})
    assert 'runs: 0 (0 successes, 0 failures)' in render_markdown(summary)
