"""``m4m simulate``: JSON report on stdout and the exit status (0 ok, 1 violation, 2 bad input)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
from sim_scenes import LANE_Y, box, lane_push, lane_scene, still

from m4m_core.cli import simulate_cmd
from m4m_core.plan.io import plan_to_dict, write_plan
from m4m_core.plan.model import Plan, PlanStep, StepKind
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.benchmark_format import write_benchmark_scene
from m4m_core.scene.model import ObjectKind


def _simulate(argv: list[str], capfd: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    parser = argparse.ArgumentParser(prog='m4m')
    simulate_cmd.register(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(['simulate', *argv])
    code: int = args.func(args)
    out, err = capfd.readouterr()
    return code, out, err


def test_a_plan_that_holds_still_is_ok(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    plan = Plan('300000', (PlanStep(StepKind.PUSH, still(HOME_ARM_POSITIONS, 0.2), object_id=12),))
    write_plan(plan, tmp_path / 'plan.json')
    code, out, err = _simulate(['300000', str(tmp_path / 'plan.json')], capfd)
    assert code == 0, err
    report = json.loads(out)  # stdout holds the JSON report and nothing else
    assert report['status'] == 'ok' and report['violations'] == []
    assert len(report['final_poses']) == 20  # 15 movables, 4 obstacles and the OoI
    assert report['simulated_time'] == pytest.approx(2.2)


def test_a_violating_plan_exits_1_with_every_violation(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    obstacle = box(7, ObjectKind.IMMOVABLE, 0.58, LANE_Y, (0.03, 0.03, 0.09))
    far = box(8, ObjectKind.MOVABLE, 0.9, -0.2, (0.03, 0.03, 0.09))
    scene_path = write_benchmark_scene(lane_scene(obstacle, far), tmp_path / 'lane_SCENE.txt')
    plan = Plan('lane', (PlanStep(StepKind.PUSH, lane_push(0.60, speed=0.1), object_id=8),))
    write_plan(plan, tmp_path / 'plan.json')
    code, out, _ = _simulate([str(scene_path), str(tmp_path / 'plan.json')], capfd)
    assert code == 1
    report = json.loads(out)
    assert report['status'] == 'violation'
    kinds = [(v['kind'], v['object_id']) for v in report['violations']]
    assert kinds[0] == ('immovable_contact', 7)
    code, out, _ = _simulate(
        ['--stop-at-first', str(scene_path), str(tmp_path / 'plan.json')], capfd
    )
    first = json.loads(out)
    assert code == 1 and first['stopped_early']
    assert first['violations'] == report['violations'][:1]


def test_bad_input_exits_2_with_the_reason(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    plan = Plan('300000', (PlanStep(StepKind.PUSH, still(HOME_ARM_POSITIONS, 0.2), object_id=12),))
    data = plan_to_dict(plan)
    data['steps'][0]['trajectory']['points'][0]['positions'] = [0.0] * 5
    bad = tmp_path / 'bad.json'
    bad.write_text(json.dumps(data))
    code, out, err = _simulate(['300000', str(bad)], capfd)
    assert code == 2 and out == ''
    assert 'step 0 trajectory point 0 field positions: has 5 positions for 7' in err
    good = tmp_path / 'good.json'
    write_plan(plan, good)
    code, out, err = _simulate(['999999', str(good)], capfd)
    assert code == 2 and 'not a reference scene id' in err
    immovable = Plan('300000', (PlanStep(StepKind.PUSH, plan.steps[0].trajectory, object_id=6),))
    write_plan(immovable, good)
    code, _, err = _simulate(['300000', str(good)], capfd)
    assert code == 2 and 'pushed object 6 is not movable' in err
