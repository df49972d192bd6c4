"""The statistics and report of `m4m_ros.bench_overhead`: plan equality, overheads, Markdown.

A run is one problem planned in-process and through the node suite (`Measurement`); the two
plans must be equal (`compare_plans`), and the overhead of each time is
``(nodes − in-process) / in-process`` (`overhead`). `format_report` writes the per-run
table, the stage times and the medians over the good runs against `TARGET`. Times are in
seconds, joint positions in radians.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from m4m_core.plan.model import Plan
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.m4m.results import M4MStats

TARGET = 0.10
"""The issue's target: overhead at most 10 % of the planning time."""


STAGES = ('retrieval_time', 'mapf_time', 'push_planning_time', 'simulation_time')


def overhead(nodes: float, in_process: float) -> float:
    """The relative overhead ``(nodes − in_process) / in_process`` (0.05 = 5 %).

    Args:
        nodes: time through the nodes, seconds.
        in_process: time in-process, seconds (> 0).

    Raises:
        ValueError: if ``in_process`` is not a positive finite number.
    """
    if not (np.isfinite(in_process) and in_process > 0):
        msg = f'in-process time must be a finite number of seconds > 0, got {in_process}'
        raise ValueError(msg)
    return (nodes - in_process) / in_process


@dataclass(frozen=True, slots=True)
class PlanComparison:
    """Whether two plans are the same, and the first difference if not.

    Attributes:
        equal: True if the plans have the same steps, objects, grasps and trajectory points.
        difference: the first difference ('' if equal), naming the step and field.
    """

    equal: bool
    difference: str = ''


def compare_plans(nodes: Plan, in_process: Plan, atol: float = 1e-8) -> PlanComparison:
    """Compare a plan received from the planner node with the in-process one.

    Args:
        nodes: the plan of the Retrieve result.
        in_process: the plan of `plan_m4m`.
        atol: tolerance on joint positions (rad) and times from start (s).
    """
    if len(nodes.steps) != len(in_process.steps):
        return PlanComparison(
            False,
            f'{len(nodes.steps)} steps through the nodes, {len(in_process.steps)} in-process',
        )
    for index, (ours, theirs) in enumerate(zip(nodes.steps, in_process.steps, strict=True)):
        where = f'step {index}'
        for name in ('kind', 'object_id', 'grasp_index'):
            a, b = getattr(ours, name), getattr(theirs, name)
            if a != b:
                return PlanComparison(
                    False, f'{where} {name}: {a} through the nodes, {b} in-process'
                )
        a_points, b_points = ours.trajectory.points, theirs.trajectory.points
        if len(a_points) != len(b_points):
            return PlanComparison(
                False, f'{where}: {len(a_points)} trajectory points vs {len(b_points)} in-process'
            )
        positions_a = np.array([p.positions for p in a_points])
        positions_b = np.array([p.positions for p in b_points])
        if not np.allclose(positions_a, positions_b, rtol=0.0, atol=atol):
            worst = float(np.max(np.abs(positions_a - positions_b)))
            return PlanComparison(False, f'{where} positions differ by up to {worst:.3g} rad')
        times_a = np.array([p.time_from_start for p in a_points])
        times_b = np.array([p.time_from_start for p in b_points])
        if not np.allclose(times_a, times_b, rtol=0.0, atol=atol):
            worst = float(np.max(np.abs(times_a - times_b)))
            return PlanComparison(False, f'{where} times from start differ by up to {worst:.3g} s')
    return PlanComparison(True)


@dataclass(frozen=True, slots=True)
class Measurement:
    """One run of one problem on both sides.

    Attributes:
        problem: the reference problem id.
        run: the run index (0-based).
        status: the planning status ('SUCCESS', ...) in-process; a node failure is in ``error``.
        pushes: pushes in the in-process plan.
        in_process_wall: wall time of the `plan_m4m` call, seconds.
        in_process: the in-process statistics (``planning_time`` and stage times, seconds).
        nodes_wall: wall time from sending the Retrieve goal to receiving its result, seconds.
        nodes: the statistics the planner node reported.
        in_process_cpu: CPU time (user + system) of this process during the call, seconds.
        nodes_cpu: CPU time of the suite's node processes and this process during the goal,
            seconds.
        comparison: whether the two plans are equal.
        error: why the run through the nodes failed ('' if it did not).
    """

    problem: str
    run: int
    status: str
    pushes: int
    in_process_wall: float
    in_process: M4MStats
    nodes_wall: float
    nodes: M4MStats
    comparison: PlanComparison
    in_process_cpu: float = 0.0
    nodes_cpu: float = 0.0
    error: str = ''

    @property
    def ok(self) -> bool:
        """True if both sides succeeded with equal plans."""
        return self.status == 'SUCCESS' and not self.error and self.comparison.equal

    @property
    def wall_overhead(self) -> float:
        """Relative overhead of the wall time through the nodes."""
        return overhead(self.nodes_wall, self.in_process_wall)

    @property
    def cpu_overhead(self) -> float:
        """Relative overhead of the CPU time through the nodes (all processes)."""
        return overhead(self.nodes_cpu, self.in_process_cpu)

    @property
    def planning_overhead(self) -> float:
        """Relative overhead of the ``planning_time`` the planner node reports."""
        return overhead(self.nodes.planning_time, self.in_process.planning_time)


@dataclass(frozen=True, slots=True)
class Machine:
    """Where and when the benchmark ran.

    Attributes:
        uname: ``uname -srvm``.
        cpu: the CPU model.
        cores: logical CPUs.
        date: ISO date and time (UTC) of the start.
        load_before: 1, 5, 15 min load averages at the start.
        load_after: the same at the end.
    """

    uname: str
    cpu: str
    cores: int
    date: str
    load_before: tuple[float, float, float]
    load_after: tuple[float, float, float]


def _percent(value: float) -> str:
    return f'{100.0 * value:+.1f} %'


def _stage_times(stats: M4MStats) -> str:
    return ' / '.join(f'{getattr(stats, name):.2f}' for name in STAGES)


def format_report(
    measurements: Sequence[Measurement], machine: Machine, command: str, options: M4MOptions
) -> str:
    """The Markdown report: setup, per-run table, stage times, medians and the verdict.

    Args:
        measurements: the runs, in the order they ran.
        machine: where and when.
        command: the exact command line.
        options: the planning options both sides used (budget, seed).
    """
    load = ', '.join(f'{v:.2f}' for v in machine.load_before)
    load_end = ', '.join(f'{v:.2f}' for v in machine.load_after)
    lines = [
        '# Planning through the ROS 2 nodes vs in-process',
        '',
        f'Command: `{command}`',
        '',
        f'- date: {machine.date}',
        f'- machine: {machine.uname}; {machine.cpu}, {machine.cores} logical CPUs',
        f'- load average (1, 5, 15 min): {load} at the start, {load_end} at the end '
        '(the machine is shared; both sides run alternately, so load changes hit both)',
        f'- planning: M4M, budget {options.budget:g} s, seed {options.seed}, '
        f'{options.candidates_per_push} push candidate(s) per batch, final plan simulated',
        '- nodes: arm_planner, mapf_planner, sim_validator ×2, planner (m4m_bringup, own '
        'ROS_DOMAIN_ID, localhost discovery); Retrieve goals with execute: false via '
        'M4MCommander, wall time from sending the goal to the result',
        '- in-process: `plan_m4m(scene, default_ports(scene, options), options)` '
        "(the node's per-call seeding) on the scene scene_ingestion publishes; planners built "
        'once, one simulator per scene, like the nodes',
        '- overhead = (nodes − in-process) / in-process; "planning" compares the planning_time '
        'each side reports, "wall" the wall times',
        '- CPU = user + system time of every process taking part (in-process: this one; nodes: '
        'the five node processes and the commander), from /proc; less sensitive to the load of '
        'other users than wall time',
        '',
        '| problem | run | status | pushes | planning s in-process / nodes '
        '| wall s in-process / nodes | CPU s in-process / nodes '
        '| overhead planning | overhead wall | overhead CPU | plans equal |',
        '|---|---|---|---|---|---|---|---|---|---|---|',
    ]
    for m in measurements:
        valid = min(m.in_process.planning_time, m.in_process_wall, m.in_process_cpu) > 0
        planning = _percent(m.planning_overhead) if valid else 'n/a'
        wall = _percent(m.wall_overhead) if valid else 'n/a'
        cpu = _percent(m.cpu_overhead) if valid else 'n/a'
        equal = 'yes' if m.comparison.equal else f'NO: {m.comparison.difference}'
        status = m.status if not m.error else f'{m.status}; nodes: {m.error}'
        lines.append(
            f'| {m.problem} | {m.run} | {status} | {m.pushes} '
            f'| {m.in_process.planning_time:.3f} / {m.nodes.planning_time:.3f} '
            f'| {m.in_process_wall:.3f} / {m.nodes_wall:.3f} '
            f'| {m.in_process_cpu:.2f} / {m.nodes_cpu:.2f} '
            f'| {planning} | {wall} | {cpu} | {equal} |'
        )
    lines += [
        '',
        'Stage times, seconds (retrieval / MAPF / push planning / simulation):',
        '',
        '| problem | run | in-process | nodes |',
        '|---|---|---|---|',
    ]
    lines += [
        f'| {m.problem} | {m.run} | {_stage_times(m.in_process)} | {_stage_times(m.nodes)} |'
        for m in measurements
    ]
    good = [m for m in measurements if m.ok]
    lines.append('')
    if not good:
        lines.append('**No run succeeded on both sides with equal plans: no overhead measured.**')
        return '\n'.join(lines) + '\n'
    median_wall = statistics.median(m.wall_overhead for m in good)
    median_planning = statistics.median(m.planning_overhead for m in good)
    median_cpu = statistics.median(m.cpu_overhead for m in good)
    absolute = statistics.median(m.nodes_wall - m.in_process_wall for m in good)
    absolute_cpu = statistics.median(m.nodes_cpu - m.in_process_cpu for m in good)

    def verdict(value: float) -> str:
        return 'within' if value <= TARGET else 'ABOVE'

    lines += [
        f'Median over {len(good)} of {len(measurements)} runs (the successful ones with equal '
        f'plans), target {100 * TARGET:.0f} %:',
        '',
        f'- wall: **{_percent(median_wall)}** ({absolute:+.3f} s), {verdict(median_wall)} '
        'the target',
        f'- CPU: **{_percent(median_cpu)}** ({absolute_cpu:+.3f} s), {verdict(median_cpu)} '
        'the target',
        f'- planning_time reported: **{_percent(median_planning)}**, '
        f'{verdict(median_planning)} the target',
    ]
    return '\n'.join(lines) + '\n'
