"""``m4m bench-sim``: simulated seconds per wall-clock second with the arm pushing.

For each level-3 scene the arm approaches the shelf from home, sweeps its tool straight into the
shelf at push height through the clutter, retreats and returns home, then the world settles
(all constraint checks on, nothing stopped at the first violation). The ratio simulated time /
wall time is reported per run and as the median per solver setting; the target is at least 10x
real time. The reference physics uses PyBullet's defaults: 50 solver iterations, no sleeping,
solver residual threshold 1e-7, objects as one-body multibodies (reduced coordinates), every
physics step simulated. ``--solver-iterations``, ``--sleeping``, ``--residual-thresholds``,
``--coordinates`` and ``--fast-forward`` time other settings as well
(every combination, alternating run by run); each run's violations and final poses are compared
with the first setting's on the same scene and run. With the fast-forward
(`ExecutionOptions.fast_forward`) quiescent steps are jumped over, not simulated one by one;
they count as simulated time, and the report says how many there were.
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import math
import os
import platform
import shlex
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from m4m_core.geometry import Vector3
from m4m_core.plan.model import PlanStep, StepKind
from m4m_core.scene.library import load_reference_scene, reference_scene_ids
from m4m_core.scene.model import Scene
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.scripted import LANE_END_X, LANE_START_X, PUSH_HEIGHT, sweep_push
from m4m_core.sim.validator import Validator
from m4m_core.sim.world import (
    DEFAULT_SOLVER_ITERATIONS,
    DEFAULT_SOLVER_RESIDUAL_THRESHOLD,
    MAX_SOLVER_ITERATIONS,
    MAX_SOLVER_RESIDUAL_THRESHOLD,
    TIME_STEP,
)


def _pushed_object(scene: Scene, lane_y: float) -> int:
    """The movable nearest to the lane's start (the benchmark plan's nominal pushed object)."""
    return min(
        scene.movables,
        key=lambda o: math.dist(o.pose.position[:2], (LANE_START_X, lane_y)),
    ).id


def _machine() -> tuple[str, str]:
    cpu = platform.processor() or 'unknown'
    cpuinfo = Path('/proc/cpuinfo')
    if cpuinfo.is_file():
        for line in cpuinfo.read_text(encoding='utf-8').splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    return ' '.join(platform.uname()), cpu


Setting = tuple[int, bool, float, bool, bool]
"""Solver iterations, sleeping, residual threshold, maximal coordinates, fast-forward."""


@dataclass(frozen=True, slots=True)
class SpeedRun:
    """One timed simulation of the benchmark workload.

    Attributes:
        scene_id: the reference scene.
        solver_iterations: PyBullet solver iterations per step used.
        simulated_time: simulated seconds.
        wall_time: wall-clock seconds.
        steps: physics steps simulated.
        violations: number of constraint violations reported.
        sleeping: whether objects could fall asleep.
        residual_threshold: the solver's residual threshold.
        fast_forward: whether quiescent stretches were jumped over.
        maximal_coordinates: whether the ground and objects were rigid bodies (maximal
            coordinates) rather than multibodies.
        jumped_steps: of ``steps``, those jumped over by the fast-forward.
        violation_kinds: the violations as ``KIND:object`` labels, in the order found.
        final_positions: every non-shelf object's final position by object id, metres.
    """

    scene_id: str
    solver_iterations: int
    simulated_time: float
    wall_time: float
    steps: int
    violations: int
    sleeping: bool = False
    residual_threshold: float = DEFAULT_SOLVER_RESIDUAL_THRESHOLD
    fast_forward: bool = False
    maximal_coordinates: bool = False
    jumped_steps: int = 0
    violation_kinds: tuple[str, ...] = ()
    final_positions: tuple[tuple[int, Vector3], ...] = ()

    @property
    def setting(self) -> Setting:
        """The physics setting of the run."""
        return (
            self.solver_iterations,
            self.sleeping,
            self.residual_threshold,
            self.maximal_coordinates,
            self.fast_forward,
        )

    def largest_position_gap(self, other: SpeedRun) -> float:
        """Largest distance between an object's final positions in two runs, metres."""
        theirs = dict(other.final_positions)
        return max(
            (math.dist(position, theirs[oid]) for oid, position in self.final_positions),
            default=0.0,
        )

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.simulated_time / self.wall_time

    @property
    def steps_per_second(self) -> float:
        """Physics steps (with all checks; jumped ones included) per wall-clock second."""
        return self.steps / self.wall_time


def run_benchmark(
    scene_ids: Sequence[str],
    *,
    seed: int,
    runs: int,
    speed: float,
    lane_y: float,
    solver_iterations: Sequence[int] = (DEFAULT_SOLVER_ITERATIONS,),
    sleeping: Sequence[bool] = (False,),
    residual_thresholds: Sequence[float] = (DEFAULT_SOLVER_RESIDUAL_THRESHOLD,),
    maximal_coordinates: Sequence[bool] = (False,),
    fast_forward: Sequence[bool] = (False,),
) -> list[SpeedRun]:
    """Time the sweep on each scene, ``runs`` times per physics setting.

    The settings (every combination of solver iterations, sleeping, residual threshold,
    coordinates and fast-forward) alternate run by run, so that a change of machine load
    affects them alike.
    """
    settings: list[Setting] = list(
        itertools.product(
            solver_iterations, sleeping, residual_thresholds, maximal_coordinates, fast_forward
        )
    )
    rng = np.random.default_rng(seed)
    trajectory = sweep_push(lane_y, speed=speed, rng=rng)
    results = []
    for scene_id in scene_ids:
        scene = load_reference_scene(scene_id)
        step = PlanStep(StepKind.PUSH, trajectory, object_id=_pushed_object(scene, lane_y))
        validators = [
            Validator(
                scene,
                execution=ExecutionOptions(
                    solver_iterations=iterations,
                    sleeping=sleeps,
                    solver_residual_threshold=threshold,
                    maximal_coordinates=maximal,
                    fast_forward=jumps,
                ),
            )
            for iterations, sleeps, threshold, maximal, jumps in settings
        ]
        try:
            for _ in range(runs):
                for (iterations, sleeps, threshold, maximal, jumps), validator in zip(
                    settings, validators, strict=True
                ):
                    report = validator.run([step])
                    results.append(
                        SpeedRun(
                            scene_id,
                            iterations,
                            report.simulated_time,
                            report.wall_time,
                            report.steps_executed,
                            len(report.violations),
                            sleeping=sleeps,
                            residual_threshold=threshold,
                            maximal_coordinates=maximal,
                            fast_forward=jumps,
                            jumped_steps=report.fast_forwarded_steps,
                            violation_kinds=tuple(
                                f'{v.kind.name}:{v.object_id}' for v in report.violations
                            ),
                            final_positions=tuple(
                                (oid, pose.position)
                                for oid, pose in sorted(report.final_poses.items())
                            ),
                        )
                    )
        finally:
            for validator in validators:
                validator.close()
    return results


def _load() -> str:
    return ', '.join(f'{v:.2f}' for v in os.getloadavg())


def format_report(
    results: Sequence[SpeedRun], *, command: str, speed: float, load_at_start: str
) -> str:
    """The Markdown report of `run_benchmark` results (a median per physics setting).

    Each run is compared with the run of the first setting on the same scene and in the same
    round: whether its violations are the same, and the largest gap between final positions.
    """
    uname, cpu = _machine()
    lines = [
        '# Simulation speed (PyBullet validator, level-3 scenes, arm pushing)',
        '',
        f'- date: {datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")}',
        f'- machine: `{uname}`',
        f'- CPU: {cpu} ({os.cpu_count()} logical cores; load average at the start '
        f'{load_at_start}, at the end {_load()}, other processes included)',
        f'- command: `{command}`',
        f'- workload: home -> tool line x {LANE_START_X}-{LANE_END_X} m at z {PUSH_HEIGHT} m, '
        f'{speed} m/s, and back -> home, then a 2 s settle; all constraint checks on, '
        'no stop at the first violation',
        f'- reference physics (PyBullet defaults): {DEFAULT_SOLVER_ITERATIONS} solver '
        f'iterations, no sleeping, residual threshold {DEFAULT_SOLVER_RESIDUAL_THRESHOLD:g}, '
        'objects as multibodies (reduced coordinates), no fast-forward; other settings change '
        'the physics',
        f'- compared with: {_setting_label(results[0].setting) if results else "-"} '
        '(same scene, same round)',
        '',
        '| scene | solver iterations | sleeping | residual threshold | coordinates '
        '| fast-forward | simulated s | jumped s | wall s | real-time factor | steps/s '
        '| violations | same violations | largest position gap m |',
        '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|',
    ]
    baseline = _baselines(results)
    for run, base in zip(results, baseline, strict=True):
        lines.append(
            f'| {run.scene_id} | {run.solver_iterations} | {"on" if run.sleeping else "off"} '
            f'| {run.residual_threshold:g} | {_coordinates(run.maximal_coordinates)} '
            f'| {"on" if run.fast_forward else "off"} '
            f'| {run.simulated_time:.2f} | {run.jumped_steps * TIME_STEP:.2f} '
            f'| {run.wall_time:.3f} | {run.real_time_factor:.1f}x '
            f'| {run.steps_per_second:.0f} | {run.violations} '
            f'| {"yes" if run.violation_kinds == base.violation_kinds else "no"} '
            f'| {run.largest_position_gap(base):.4f} |'
        )
    lines.append('')
    for setting in dict.fromkeys(run.setting for run in results):
        pairs = [(r, b) for r, b in zip(results, baseline, strict=True) if r.setting == setting]
        factor = statistics.median(r.real_time_factor for r, _ in pairs)
        rate = statistics.median(r.steps_per_second for r, _ in pairs)
        jumped = statistics.median(r.jumped_steps / r.steps for r, _ in pairs)
        same = sum(r.violation_kinds == b.violation_kinds for r, b in pairs)
        gap = max(r.largest_position_gap(b) for r, b in pairs)
        lines.append(
            f'**Median real-time factor with {_setting_label(setting)}: {factor:.1f}x** '
            f'over {len(pairs)} runs (median {rate:.0f} physics steps/s, {jumped:.0%} of them '
            'jumped over; target >= 10x); '
            f'same violations as the first setting in {same}/{len(pairs)} runs, largest final '
            f'position gap {gap:.4f} m.'
        )
        lines.append('')
    return '\n'.join(lines)


def _coordinates(maximal: bool) -> str:
    return 'maximal' if maximal else 'reduced'


def _setting_label(setting: Setting) -> str:
    iterations, sleeping, threshold, maximal, jumps = setting
    return (
        f'{iterations} solver iterations, sleeping {"on" if sleeping else "off"}, '
        f'residual threshold {threshold:g}, {_coordinates(maximal)} coordinates, '
        f'fast-forward {"on" if jumps else "off"}'
    )


def _baselines(results: Sequence[SpeedRun]) -> list[SpeedRun]:
    """Per run, the run of the first setting on the same scene in the same round."""
    first = results[0].setting if results else None
    baseline: list[SpeedRun] = []
    current: SpeedRun | None = None
    for run in results:
        if run.setting == first:
            current = run
        if current is None or current.scene_id != run.scene_id:
            msg = 'results must start each scene and round with the first setting'
            raise ValueError(msg)
        baseline.append(current)
    return baseline


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``bench-sim`` sub-command."""
    parser = subparsers.add_parser(
        'bench-sim',
        help='measure simulation speed (simulated s per wall s) on level-3 scenes',
        description=__doc__,
    )
    parser.add_argument(
        '--scenes',
        nargs='+',
        default=None,
        help='reference scene ids (default: the first 5 level-3 scenes)',
    )
    parser.add_argument('--seed', type=int, default=0, help='seed of the IK restarts')
    parser.add_argument('--runs', type=int, default=3, help='runs per scene (default 3)')
    parser.add_argument('--speed', type=float, default=0.1, help='tool speed in m/s')
    parser.add_argument('--lane-y', type=float, default=-0.5, help='y of the sweep in metres')
    parser.add_argument(
        '--solver-iterations',
        type=int,
        nargs='+',
        default=[DEFAULT_SOLVER_ITERATIONS],
        help=f'PyBullet solver iterations per step to time, one or more settings in '
        f'[1, {MAX_SOLVER_ITERATIONS}] (default {DEFAULT_SOLVER_ITERATIONS}, the reference '
        'physics; fewer change the physics)',
    )
    parser.add_argument(
        '--sleeping',
        choices=('off', 'on'),
        nargs='+',
        default=['off'],
        help='object sleeping settings to time (default off, the reference physics)',
    )
    parser.add_argument(
        '--residual-thresholds',
        type=float,
        nargs='+',
        default=[DEFAULT_SOLVER_RESIDUAL_THRESHOLD],
        help=f'solver residual thresholds to time, in (0, {MAX_SOLVER_RESIDUAL_THRESHOLD:g}] '
        f'(default {DEFAULT_SOLVER_RESIDUAL_THRESHOLD:g}, the reference physics)',
    )
    parser.add_argument(
        '--coordinates',
        choices=('reduced', 'maximal'),
        nargs='+',
        default=['reduced'],
        help='how the ground and objects are simulated: reduced (one-body multibodies, the '
        "reference physics; this command's default) or maximal (rigid bodies, the validator's "
        'default; faster, other rollouts)',
    )
    parser.add_argument(
        '--fast-forward',
        choices=('off', 'on'),
        nargs='+',
        default=['off'],
        help='fast-forward settings to time (default off: every physics step simulated, as in '
        "the reference; on: quiescent stretches jumped over, the validator's default)",
    )
    parser.add_argument('--out', type=Path, default=None, help='write the Markdown here')
    parser.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    scene_ids = args.scenes or reference_scene_ids(15)[:5]
    if args.runs < 1 or args.speed <= 0:
        print('m4m bench-sim: --runs must be >= 1 and --speed > 0', file=sys.stderr)
        return 2
    bad = [n for n in args.solver_iterations if not 1 <= n <= MAX_SOLVER_ITERATIONS]
    if bad:
        print(
            f'm4m bench-sim: --solver-iterations must be in [1, {MAX_SOLVER_ITERATIONS}], '
            f'got {bad}',
            file=sys.stderr,
        )
        return 2
    bad_thresholds = [
        t
        for t in args.residual_thresholds
        if not (math.isfinite(t) and 0.0 < t <= MAX_SOLVER_RESIDUAL_THRESHOLD)
    ]
    if bad_thresholds:
        print(
            f'm4m bench-sim: --residual-thresholds must be in '
            f'(0, {MAX_SOLVER_RESIDUAL_THRESHOLD:g}], got {bad_thresholds}',
            file=sys.stderr,
        )
        return 2
    load_at_start = _load()
    results = run_benchmark(
        scene_ids,
        seed=args.seed,
        runs=args.runs,
        speed=args.speed,
        lane_y=args.lane_y,
        solver_iterations=args.solver_iterations,
        sleeping=[value == 'on' for value in args.sleeping],
        residual_thresholds=args.residual_thresholds,
        maximal_coordinates=[value == 'maximal' for value in args.coordinates],
        fast_forward=[value == 'on' for value in args.fast_forward],
    )
    command = shlex.join(['m4m', *sys.argv[1:]]) if sys.argv[1:] else 'm4m bench-sim'
    text = format_report(results, command=command, speed=args.speed, load_at_start=load_at_start)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text, encoding='utf-8')
    print(text)
    return 0
