"""Plan model and JSON files: round trip and specific errors for malformed plans."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from m4m_core.plan.errors import PlanError
from m4m_core.plan.io import plan_from_json, plan_to_dict, plan_to_json, read_plan, write_plan
from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind
from m4m_core.robot.pr2 import ARM_JOINTS, HOME_ARM_POSITIONS


def _trajectory(n: int = 3) -> JointTrajectory:
    rows = [[v + 0.01 * i + 1e-13 for v in HOME_ARM_POSITIONS] for i in range(n)]
    return JointTrajectory.from_arrays([0.1 * i / 3 for i in range(n)], rows)


def _plan() -> Plan:
    return Plan(
        scene='300000',
        steps=(
            PlanStep(StepKind.PUSH, _trajectory(), object_id=12),
            PlanStep(StepKind.RETRIEVE, _trajectory(4), grasp_index=1),
        ),
        seed=7,
        algorithm='m4m',
    )


def _document() -> dict[str, object]:
    return plan_to_dict(_plan())


def _mutated(path: list[object], value: object) -> str:
    data: object = json.loads(json.dumps(_document()))
    target = data
    for key in path[:-1]:
        target = target[key]  # type: ignore[index]  # walks parsed JSON, typed as object
    target[path[-1]] = value  # type: ignore[index]  # walks parsed JSON, typed as object
    return json.dumps(data)


def test_round_trip_through_a_file_is_exact(tmp_path: Path) -> None:
    plan = _plan()
    path = tmp_path / 'plan.json'
    write_plan(plan, path)
    assert read_plan(path) == plan
    data = json.loads(path.read_text())
    assert data['format'] == 'm4m-plan' and data['version'] == 1
    assert data['steps'][0] == {
        'kind': 'push',
        'object_id': 12,
        'trajectory': {
            'joint_names': list(ARM_JOINTS),
            'points': [
                {'time_from_start': p.time_from_start, 'positions': list(p.positions)}
                for p in plan.steps[0].trajectory.points
            ],
        },
    }
    assert data['steps'][1]['grasp_index'] == 1 and 'object_id' not in data['steps'][1]


def test_joint_order_is_free_and_positions_follow_the_names() -> None:
    names = tuple(reversed(ARM_JOINTS))
    trajectory = JointTrajectory.from_arrays([0.0], [list(range(7))], names)
    assert trajectory.arm_positions(0) == tuple(float(v) for v in reversed(range(7)))
    plan = Plan('s', (PlanStep(StepKind.PUSH, trajectory, object_id=3),))
    assert plan_from_json(plan_to_json(plan)) == plan


@pytest.mark.parametrize(
    ('path', 'value', 'where', 'reason'),
    [
        (
            ['steps', 0, 'trajectory', 'joint_names', 2],
            'r_elbow_joint',
            'step 0 trajectory field joint_names',
            "unknown joint names \\['r_elbow_joint'\\]",
        ),
        (
            ['steps', 1, 'trajectory', 'points', 2, 'positions'],
            [0.0] * 6,
            'step 1 trajectory point 2 field positions',
            'has 6 positions for 7 joint names',
        ),
        (
            ['steps', 0, 'trajectory', 'points', 1, 'time_from_start'],
            0.0,
            'step 0 trajectory point 1 field time_from_start',
            'times must strictly increase',
        ),
        (
            ['steps', 0, 'trajectory', 'points', 0, 'time_from_start'],
            -1.0,
            'step 0 trajectory point 0 field time_from_start',
            '>= 0',
        ),
        (
            ['steps', 1, 'trajectory', 'points', 0, 'positions', 3],
            'x',
            'step 1 trajectory point 0 field positions',
            'list of numbers',
        ),
        (['steps', 0, 'object_id'], None, 'step 0 field object_id', 'needs the pushed object'),
        (['steps', 1, 'grasp_index'], 3, 'step 1 field grasp_index', r'in \[0, 2\]'),
        (['steps', 0, 'kind'], 'grasp', 'step 0 field kind', 'must be one of'),
        (['version'], 2, 'field version', 'unsupported version 2'),
        (['format'], 'plan', 'field format', 'expected "m4m-plan"'),
    ],
)
def test_bad_plans_name_the_step_point_and_field(
    path: list[object], value: object, where: str, reason: str
) -> None:
    with pytest.raises(PlanError, match=reason) as info:
        plan_from_json(_mutated(path, value), source='bad.json')
    assert info.value.location == where
    assert info.value.source == 'bad.json'
    assert str(info.value).startswith(f'bad.json:{where}: ')


def test_non_finite_positions_are_rejected() -> None:
    with pytest.raises(PlanError, match='finite') as info:
        JointTrajectory.from_arrays([0.0, 1.0], [HOME_ARM_POSITIONS, [math.nan] * 7])
    assert info.value.location == 'point 1 field positions'


def test_retrieve_must_be_last() -> None:
    retrieve = PlanStep(StepKind.RETRIEVE, _trajectory(), grasp_index=0)
    push = PlanStep(StepKind.PUSH, _trajectory(), object_id=1)
    with pytest.raises(PlanError, match='must be the last step') as info:
        Plan('s', (retrieve, push))
    assert info.value.location == 'step 0 field kind'


def test_unreadable_and_non_json_files(tmp_path: Path) -> None:
    with pytest.raises(PlanError, match='cannot read the plan file'):
        read_plan(tmp_path / 'missing.json')
    path = tmp_path / 'broken.json'
    path.write_text('{"format": "m4m-plan",\n "version": 1,,}')
    with pytest.raises(PlanError, match='not valid JSON') as info:
        read_plan(path)
    assert info.value.location == 'line 2'


def test_a_span_is_retimed_to_start_at_zero() -> None:
    trajectory = JointTrajectory.from_arrays(
        [0.0, 0.5, 1.25, 2.0], [[0.1 * i] * 7 for i in range(4)]
    )
    span = trajectory.span(1, 3)
    assert span is not None
    assert [p.time_from_start for p in span.points] == [0.0, 0.75, 1.5]
    assert span.points[0].positions == trajectory.points[1].positions
    assert trajectory.span(2, 2) is None
