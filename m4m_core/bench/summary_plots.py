"""Table I as PNG plots: success rate by level and planning times (paper §V, Table I).

Drawn with matplotlib's Agg backend, imported only when a plot is written; the paper's values
are drawn as markers next to ours. Times are in seconds.
"""

from __future__ import annotations

from pathlib import Path

from m4m_core.bench.summary import DISPLAY_NAMES, PAPER_TABLE, Summary, level_title


def write_plots(summary: Summary, out_dir: str | Path) -> tuple[Path, Path]:
    """Success rate by level (grouped bars, paper values as markers) and planning times.

    The planning-time figure has one panel per level: a box and the individual runs per
    algorithm (successes only), the paper's median as a black diamond.

    Returns:
        The paths of ``success_by_level.png`` and ``planning_time.png``.
    """
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    algorithms, levels = summary.algorithms, summary.levels
    width = 0.8 / max(1, len(algorithms))
    figure, axes = plt.subplots(figsize=(8, 4.5))
    for i, algorithm in enumerate(algorithms):
        xs = [j + (i - (len(algorithms) - 1) / 2) * width for j in range(len(levels))]
        ours = [_cell_percent(summary, algorithm, level) for level in levels]
        bars = axes.bar(xs, ours, width, label=DISPLAY_NAMES.get(algorithm, algorithm))
        paper = [(x, PAPER_TABLE.get((algorithm, lv))) for x, lv in zip(xs, levels, strict=True)]
        marked = [(x, cell.success_percent) for x, cell in paper if cell is not None]
        if marked:
            axes.plot(
                [x for x, _ in marked],
                [y for _, y in marked],
                'D',
                color=bars.patches[0].get_facecolor(),
                markeredgecolor='black',
                label=f'{DISPLAY_NAMES.get(algorithm, algorithm)} (paper)',
            )
    axes.set_xticks(range(len(levels)), [level_title(level) for level in levels])
    axes.set_ylabel('success rate (%)')
    axes.set_ylim(0, 100)
    axes.set_title('Success rate by level (bars: ours, diamonds: paper Table I)')
    axes.legend(fontsize='small', ncols=2)
    figure.tight_layout()
    success_path = out / 'success_by_level.png'
    figure.savefig(success_path, dpi=120)
    plt.close(figure)

    figure, panels = plt.subplots(1, max(1, len(levels)), figsize=(4 * len(levels) + 1, 4))
    panel_list = list(panels) if len(levels) > 1 else [panels]
    for panel, level in zip(panel_list, levels, strict=True):
        data = [_cell_times(summary, algorithm, level) for algorithm in algorithms]
        positions = list(range(1, len(algorithms) + 1))
        filled = [(p, d) for p, d in zip(positions, data, strict=True) if d]
        if filled:
            panel.boxplot([d for _, d in filled], positions=[p for p, _ in filled], widths=0.6)
        for position, times in filled:
            offsets = [(k / max(1, len(times) - 1) - 0.5) * 0.3 for k in range(len(times))]
            panel.plot([position + o for o in offsets], times, '.', alpha=0.6)
        medians = [
            (p, cell.planning_time.median)
            for p, a in zip(positions, algorithms, strict=True)
            if (cell := PAPER_TABLE.get((a, level))) is not None
        ]
        if medians:
            panel.plot(
                [p for p, _ in medians], [m for _, m in medians], 'kD', label='paper median'
            )
            panel.legend(fontsize='small')
        panel.set_ylim(bottom=0)
        panel.set_xticks(positions, [DISPLAY_NAMES.get(a, a) for a in algorithms], rotation=45)
        panel.set_title(f'level {level_title(level)}')
        panel.set_ylabel('planning time of successes (s)')
    figure.tight_layout()
    time_path = out / 'planning_time.png'
    figure.savefig(time_path, dpi=120)
    plt.close(figure)
    return success_path, time_path


def _cell_percent(summary: Summary, algorithm: str, level: int) -> float:
    cell = summary.cells.get((algorithm, level))
    return cell.success_percent if cell is not None else 0.0


def _cell_times(summary: Summary, algorithm: str, level: int) -> list[float]:
    cell = summary.cells.get((algorithm, level))
    return list(cell.planning_times) if cell is not None else []
