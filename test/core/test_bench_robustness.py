"""The robustness benchmark: real plans replayed in perturbed worlds, resumable records."""

from __future__ import annotations

import json
from pathlib import Path

from m4m_core.bench.robustness import RobustnessRun, read_runs, run_all, summary_rows


def test_a_run_is_recorded_once_and_resumed(tmp_path: Path) -> None:
    results = tmp_path / 'robustness.jsonl'
    first = list(run_all(['000010'], [0], 2, 60.0, 0, results))
    assert len(first) == 1
    run = first[0]
    assert run.status == 'success' and run.pushes == 0 and run.replays == 2
    assert 0 <= run.replays_ok <= 2
    assert read_runs(results) == first
    assert list(run_all(['000010'], [0], 2, 60.0, 0, results)) == []  # resumed: nothing to do
    assert len(results.read_text().splitlines()) == 1
    assert json.loads(results.read_text())['problem'] == '000010'


def test_the_summary_groups_by_k_level_and_pushes() -> None:
    def run(problem: str, k: int, pushes: int, ok: int, replays: int = 10) -> RobustnessRun:
        return RobustnessRun(problem, int(problem[0]), k, 'success', pushes, 2.0, replays, ok, {})

    runs = [
        run('200000', 0, 0, 10),
        run('200001', 0, 2, 3),
        run('200002', 0, 3, 5),
        run('200003', 0, 1, 0, replays=0),  # planning failed: no replay
        run('200000', 3, 2, 9),
    ]
    rows = {(r['robust_worlds'], r['level'], r['pushes']): r for r in summary_rows(runs)}
    assert rows[0, 2, 'all']['problems'] == 4 and rows[0, 2, 'all']['planned'] == 3
    assert rows[0, 2, 'all']['replay_success'] == 18 / 30
    assert rows[0, 2, '2+']['replay_success'] == 8 / 20
    assert rows[0, 2, '0']['replay_success'] == 1.0
    assert rows[0, 2, '1']['planned'] == 0
    assert rows[3, 2, 'all']['replay_success'] == 0.9
