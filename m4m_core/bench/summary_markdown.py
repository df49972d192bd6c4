"""Table I as Markdown: a benchmark `Summary` beside the paper's numbers (paper §V, Table I).

Success rates, planning and simulation times (min / median / max of the successful runs) and
pushes per solution, each as one table of levels by algorithm with the paper's value after
ours where it has one; then the paper's claim and ordering per level, and why runs failed.
Times are in seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from m4m_core.bench.algorithms import PAPER_ALGORITHMS
from m4m_core.bench.summary import (
    BASELINES,
    CLAIM_FACTOR,
    DISPLAY_NAMES,
    PAPER_SOURCE,
    PAPER_TABLE,
    CellStats,
    PaperCell,
    Spread,
    Summary,
    level_title,
)


def _seconds(value: float) -> str:
    return f'{value:.1f}' if value >= 1 else f'{value:.3g}'


def _spread_text(spread: Spread | None) -> str:
    if spread is None:
        return 'no success'
    return ' / '.join(_seconds(v) for v in spread)


CellText = Callable[[CellStats], str]
PaperText = Callable[[PaperCell], str | None]


def _table(summary: Summary, title: str, cell_text: CellText, paper_text: PaperText) -> list[str]:
    header = ' | '.join(DISPLAY_NAMES.get(a, a) for a in summary.algorithms)
    lines = [f'### {title}', '', f'| Level | {header} |', '|---' * (len(summary.algorithms) + 1)]
    lines[-1] += '|'
    for level in summary.levels:
        row = []
        for algorithm in summary.algorithms:
            cell = summary.cells.get((algorithm, level))
            ours = cell_text(cell) if cell is not None else 'not run'
            paper = PAPER_TABLE.get((algorithm, level))
            theirs = paper_text(paper) if paper is not None else None
            row.append(f'{ours}; paper {theirs}' if theirs is not None else ours)
        lines.append(f'| {level_title(level)} | {" | ".join(row)} |')
    return [*lines, '']


def render_markdown(summary: Summary) -> str:
    """The summary as Markdown: provenance, the three Table I blocks, pushes, failures."""
    failed = summary.runs - summary.successes
    lines = [
        '# Benchmark summary (paper Table I layout)',
        '',
        f'- results files: {", ".join(f"`{s}`" for s in summary.sources) or "none"}',
        f'- machines: {"; ".join(summary.machines) or "none"}',
        f'- runs started: {summary.first_started or "-"} to {summary.last_started or "-"} (UTC)',
        f'- budgets: {", ".join(f"{b:g} s" for b in summary.budgets) or "-"}; '
        f'seeds: {", ".join(map(str, summary.seeds)) or "-"}',
        f'- runs: {summary.runs} ({summary.successes} successes, {failed} failures); '
        f'unusable results lines: {len(summary.problems)}',
        '- commands:',
        *[f'  - `{command}`' for command in summary.commands],
        f'- paper numbers: {PAPER_SOURCE}',
        '',
        'Each cell: ours; paper. Times are min / median / max over successful runs only.',
        '',
    ]
    lines += _table(
        summary,
        'Success rate (%)',
        lambda c: f'{c.success_percent:.0f} ({c.successes}/{c.runs})',
        lambda p: f'{p.success_percent}',
    )
    lines += _table(
        summary,
        'Total planning time (s)',
        lambda c: _spread_text(c.planning),
        lambda p: _spread_text(p.planning_time),
    )
    lines += _table(
        summary,
        'Simulation time (s)',
        lambda c: _spread_text(c.simulation),
        lambda p: _spread_text(p.simulation_time),
    )
    lines += _table(
        summary,
        'Pushes per solution (mean)',
        lambda c: f'{c.mean_pushes:.2f}' if c.mean_pushes is not None else '-',
        lambda p: f'{p.pushes_per_solution}' if p.pushes_per_solution is not None else None,
    )
    lines += _claim_lines(summary)
    lines += _order_lines(summary)
    lines += _failure_lines(summary)
    return '\n'.join(lines) + '\n'


def _paper_claim(level: int) -> str:
    m4m = PAPER_TABLE.get(('m4m', level))
    baselines = [(a, PAPER_TABLE[(a, level)]) for a in BASELINES if (a, level) in PAPER_TABLE]
    if m4m is None or not baselines:
        return '-'
    name, best = max(baselines, key=lambda item: item[1].success_percent)
    ratio = m4m.success_percent / best.success_percent
    return (
        f'{m4m.success_percent} % against {DISPLAY_NAMES[name]} {best.success_percent} % '
        f'({ratio:.1f}x)'
    )


def _check_section(
    title: str, counted_on: str, columns: Sequence[str], rows: Sequence[Sequence[object]]
) -> list[str]:
    """A Markdown section with one table row per level (nothing without rows)."""
    if not rows:
        return []
    return [
        f'### {title}',
        '',
        f'Counted on the runs (problem, seed, budget) that {counted_on}.',
        '',
        f'| {" | ".join(columns)} |',
        '|' + '---|' * len(columns),
        *(f'| {" | ".join(map(str, row))} |' for row in rows),
        '',
    ]


def _claim_lines(summary: Summary) -> list[str]:
    return _check_section(
        f"The paper's claim: M4M solves at least {CLAIM_FACTOR}x the best baseline's count",
        'M4M and every baseline present made',
        ('Level', 'runs', 'M4M', 'best baseline', 'ratio', 'holds', 'paper'),
        [
            (
                level_title(check.level),
                check.runs,
                check.m4m_successes,
                f'{DISPLAY_NAMES.get(check.baseline, check.baseline)} {check.baseline_successes}',
                '-' if math.isnan(check.ratio) else f'{check.ratio:.2f}',
                'yes' if check.holds else 'no',
                _paper_claim(check.level),
            )
            for check in summary.claims
        ],
    )


def _paper_order(level: int) -> str:
    cells = {a: PAPER_TABLE[(a, level)] for a in PAPER_ALGORITHMS if (a, level) in PAPER_TABLE}
    baselines = [a for a in BASELINES if a in cells]
    if 'm4m' not in cells or 'm4m_hat' not in cells or not baselines:
        return '-'
    best = max(baselines, key=lambda a: cells[a].success_percent)
    return (
        f'{cells["m4m"].success_percent} > {cells["m4m_hat"].success_percent} > '
        f'{DISPLAY_NAMES[best]} {cells[best].success_percent} (%)'
    )


def _order_lines(summary: Summary) -> list[str]:
    return _check_section(
        "The paper's ordering: M4M above M4M-hat above every baseline",
        'M4M, M4M-hat and every baseline present made; a tie does not hold',
        ('Level', 'runs', 'M4M', 'M4M-hat', 'best baseline', 'holds', 'paper'),
        [
            (
                level_title(check.level),
                check.runs,
                check.m4m_successes,
                check.hat_successes,
                f'{DISPLAY_NAMES.get(check.baseline, check.baseline)} {check.baseline_successes}',
                'yes' if check.holds else 'no',
                _paper_order(check.level),
            )
            for check in summary.orderings
        ],
    )


def _failure_lines(summary: Summary) -> list[str]:
    kinds = sorted({kind for counts in summary.failures.values() for kind in counts})
    lines = ['### Failures by kind', '']
    if kinds:
        lines += [
            f'| algorithm | runs | failures | {" | ".join(kinds)} |',
            '|---' * (len(kinds) + 3) + '|',
        ]
        for algorithm in summary.algorithms:
            counts = summary.failures.get(algorithm, {})
            runs = sum(c.runs for (a, _), c in summary.cells.items() if a == algorithm)
            row = ' | '.join(str(counts.get(kind, 0)) for kind in kinds)
            lines.append(
                f'| {DISPLAY_NAMES.get(algorithm, algorithm)} | {runs} | '
                f'{sum(counts.values())} | {row} |'
            )
    else:
        lines.append('No failed run.')
    lines.append('')
    if summary.problems:
        lines += [f'### Unusable results lines ({len(summary.problems)})', '']
        lines += [f'- `{problem}`' for problem in summary.problems]
        lines.append('')
    return lines
