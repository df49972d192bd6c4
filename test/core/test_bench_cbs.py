"""``m4m bench-cbs``: M4M's first MAPF call on reference problems, and its report."""

from __future__ import annotations

from pathlib import Path

from m4m_core.cli.bench_cbs_cmd import CbsRun, bench, report
from m4m_core.cli.main import main


def test_the_first_mapf_call_of_level_1_problems_is_solved_and_validated() -> None:
    runs = bench(level=5, limit=2, seed=0)
    assert [r.problem for r in runs] == ['100000', '100001']
    for run in runs:
        assert run.status == 'SUCCESS', run
        assert run.solved and not run.invalid
        assert 0 < run.seconds < 60
        # Every object inside the NGR has to move; others may move out of their way.
        assert run.moved >= run.in_ngr


def test_the_report_counts_only_problems_cbs_was_called_on() -> None:
    runs = [
        CbsRun('300000', 'SUCCESS', 0.5, 3, 2, ''),
        CbsRun('300001', 'SUCCESS', 2.5, 4, 4, 'agent 12 at step 3: touches agent 14'),
        CbsRun('300002', 'TIMEOUT', 1.5, 0, 6, ''),
        CbsRun('300003', 'NO_PI_HAT', 0.0, 0, 0, ''),
    ]
    text = report(runs, 'm4m bench-cbs --level 15 --seed 0')
    assert 'π̂ found (so CBS called): 3' in text
    assert 'accepted by `validate_solution`: 1/3; rejected by it: 1' in text
    assert 'median 1.500 s, max 2.500 s' in text
    assert '| 300001 | SUCCESS | 2.500 | 4 | 4 | agent 12 at step 3: touches agent 14 |' in text
    assert '| 300003 | NO_PI_HAT | 0.000 | 0 | 0 | - |' in text


def test_the_command_writes_its_report(tmp_path: Path) -> None:
    out = tmp_path / 'cbs.md'
    assert main(['bench-cbs', '--level', '5', '--limit', '1', '--output', str(out)]) == 0
    text = out.read_text(encoding='utf-8')
    assert '`m4m bench-cbs --level 5 --seed 0 --limit 1`' in text
    assert '| 100000 | SUCCESS |' in text
