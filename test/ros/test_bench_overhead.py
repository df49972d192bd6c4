"""The pure parts of the ROS overhead benchmark: overhead, plan comparison, report, scenes.

No node is started here: the benchmark itself is run by hand (bench/results/ros_overhead.md).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind, TrajectoryPoint
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.m4m.results import M4MStats
from m4m_core.robot.pr2 import ARM_JOINTS, HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_ros.bench_overhead import expected_scene, write_database
from m4m_ros.bench_overhead_report import (
    Machine,
    Measurement,
    PlanComparison,
    compare_plans,
    format_report,
    overhead,
)

MACHINE = Machine(
    uname='Linux 6.0 x86_64',
    cpu='Test CPU',
    cores=2,
    date='2026-01-01T00:00:00+00:00',
    load_before=(1.0, 1.5, 2.0),
    load_after=(1.25, 1.5, 2.0),
)


def trajectory(offset: float, points: int = 3) -> JointTrajectory:
    return JointTrajectory(
        ARM_JOINTS,
        tuple(
            TrajectoryPoint(0.5 * i, tuple(v + offset * i for v in HOME_ARM_POSITIONS))
            for i in range(points)
        ),
    )


def plan(offset: float = 0.1, grasp: int = 2, points: int = 5) -> Plan:
    steps = (
        PlanStep(StepKind.PUSH, trajectory(0.05), object_id=9),
        PlanStep(StepKind.RETRIEVE, trajectory(offset, points), grasp_index=grasp),
    )
    return Plan('000010', steps, seed=0, algorithm='m4m')


def measurement(
    problem: str,
    in_wall: float,
    nodes_wall: float,
    equal: bool = True,
    error: str = '',
    cpu: tuple[float, float] = (2.0, 2.2),
) -> Measurement:
    return Measurement(
        problem=problem,
        run=0,
        status='SUCCESS',
        pushes=0,
        in_process_wall=in_wall,
        in_process=M4MStats(planning_time=in_wall - 0.01, retrieval_time=1.0),
        nodes_wall=nodes_wall,
        nodes=M4MStats(planning_time=nodes_wall - 0.11, retrieval_time=1.1),
        comparison=PlanComparison(equal, '' if equal else 'step 1 grasp_index: 3 vs 2'),
        in_process_cpu=cpu[0],
        nodes_cpu=cpu[1],
        error=error,
    )


def test_overhead_is_relative_to_the_in_process_time() -> None:
    assert overhead(3.3, 3.0) == pytest.approx(0.1)
    assert overhead(2.7, 3.0) == pytest.approx(-0.1)
    assert overhead(3.0, 3.0) == 0.0


@pytest.mark.parametrize('bad', [0.0, -1.0, float('nan'), float('inf')])
def test_overhead_rejects_a_non_positive_or_non_finite_baseline(bad: float) -> None:
    with pytest.raises(ValueError, match='in-process time'):
        overhead(1.0, bad)


def test_equal_plans_compare_equal() -> None:
    assert compare_plans(plan(), plan()) == PlanComparison(True)


@pytest.mark.parametrize(
    ('other', 'expected'),
    [
        (plan(grasp=3), 'step 1 grasp_index: 2 through the nodes, 3 in-process'),
        (plan(points=6), 'step 1: 5 trajectory points vs 6 in-process'),
        (plan(offset=0.1 + 1e-6), 'step 1 positions differ by up to 4e-06 rad'),
        (dataclasses.replace(plan(), steps=plan().steps[:1]), '2 steps through the nodes, 1'),
    ],
)
def test_a_difference_is_named_by_step_and_field(other: Plan, expected: str) -> None:
    comparison = compare_plans(plan(), other)
    assert not comparison.equal
    assert comparison.difference.startswith(expected)


def test_times_from_start_are_compared() -> None:
    base = plan()
    retrieve = base.steps[1]
    shifted = JointTrajectory(
        ARM_JOINTS,
        tuple(
            TrajectoryPoint(p.time_from_start * 1.01, p.positions)
            for p in retrieve.trajectory.points
        ),
    )
    other = dataclasses.replace(
        base, steps=(base.steps[0], dataclasses.replace(retrieve, trajectory=shifted))
    )
    comparison = compare_plans(base, other)
    assert not comparison.equal
    assert 'times from start differ by up to 0.02 s' in comparison.difference


def test_measurement_overheads_use_wall_and_reported_planning_times() -> None:
    m = measurement('000010', 2.0, 2.5, cpu=(4.0, 4.2))
    assert m.wall_overhead == pytest.approx(0.25)
    assert m.cpu_overhead == pytest.approx(0.05)
    assert m.planning_overhead == pytest.approx((2.39 - 1.99) / 1.99)
    assert m.ok
    assert not measurement('000010', 2.0, 2.5, equal=False).ok
    assert not measurement('000010', 2.0, 2.5, error='code 7: timeout').ok


def test_report_rows_and_median_of_the_successful_runs() -> None:
    runs = [
        measurement('000010', 2.0, 2.1, cpu=(2.0, 2.3)),  # wall +5 %, CPU +15 %
        measurement('000020', 4.0, 4.8, cpu=(4.0, 4.04)),  # +20 %, +1 %
        measurement('100001', 1.0, 1.08, cpu=(1.0, 1.02)),  # +8 %, +2 %
        measurement('100005', 1.0, 9.0, equal=False),  # left out of the medians
    ]
    report = format_report(runs, MACHINE, 'python -m m4m_ros.bench_overhead --x', M4MOptions())
    rows = [line for line in report.splitlines() if re.match(r'\| \d{6} \| 0 \| SUCCESS', line)]
    assert [r.split(' | ')[0].strip('| ') for r in rows] == [
        '000010',
        '000020',
        '100001',
        '100005',
    ]
    assert '| 2.000 / 2.100 | 2.00 / 2.30 |' in rows[0]
    assert '| +5.0 % | +15.0 % | yes |' in rows[0]
    assert '| +20.0 % | +1.0 % | yes |' in rows[1]
    assert 'NO: step 1 grasp_index' in rows[3]
    assert 'Median over 3 of 4 runs' in report
    assert '- wall: **+8.0 %** (+0.100 s), within the target' in report
    assert '- CPU: **+2.0 %** (+0.040 s), within the target' in report
    for fact in ('Linux 6.0 x86_64', 'Test CPU, 2 logical CPUs', '1.00, 1.50, 2.00', '2026-01-01'):
        assert fact in report
    assert '`python -m m4m_ros.bench_overhead --x`' in report


def test_report_says_above_target_and_handles_no_successful_run() -> None:
    run = measurement('000010', 2.0, 2.5, cpu=(2.0, 2.1))
    above = format_report([run], MACHINE, 'cmd', M4MOptions())
    assert '- wall: **+25.0 %** (+0.500 s), ABOVE the target' in above
    assert '- CPU: **+5.0 %** (+0.100 s), within the target' in above
    failed = measurement('000010', 2.0, 2.5, error='no result')
    none = format_report([failed], MACHINE, 'cmd', M4MOptions())
    assert 'no overhead measured' in none
    assert 'Median' not in none


def test_expected_scene_is_the_reference_scene_as_ingested(tmp_path: Path) -> None:
    reference = load_reference_scene('000010')
    database = tmp_path / 'objects.yaml'
    write_database([reference], database)
    scene = expected_scene(reference, database)
    assert scene.name == reference.name
    assert scene.ooi_id == reference.ooi_id
    assert scene.pregrasp is None
    ours = {o.id: (o.pose, o.kind, o.shape, o.mass, o.friction) for o in scene.objects}
    theirs = {o.id: (o.pose, o.kind, o.shape, o.mass, o.friction) for o in reference.objects}
    assert ours == theirs
    for obj in scene.objects:
        assert obj.half_extents == pytest.approx(reference[obj.id].half_extents, abs=1e-12)
