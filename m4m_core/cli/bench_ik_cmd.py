"""``m4m bench-ik``: success rate and speed of the arm IK on reachable targets inside the shelf.

Three target sets of N targets each, all inside the shelf's free interior (`INTERIOR_MIN` to
`INTERIOR_MAX`):

- ``grasp, any orientation``: the grasp frame's pose at random soft-limit configurations whose
  grasp frame lands inside the shelf (reachable by construction);
- ``tool, any orientation``: the same for the tool frame;
- ``grasp, horizontal side grasp``: random positions inside the shelf with roll = pitch = 0 and yaw
  in [-70°, 80°] (the retrieval planner's grasps), kept only if the wrist is within the arm's
  reach and an exhaustive solve (many more random starts, a separate generator) reaches them;
  the others are counted as unreachable.

A query succeeds if the first solution, checked by forward kinematics, is within 1 mm and 1° of the
target and within the soft limits. The report (Markdown) records the machine, date, command, N,
success rate and median / 90th-percentile time per call; the exit code is 1 if any set falls
below `SUCCESS_TARGET`.
"""

from __future__ import annotations

import argparse
import datetime
import math
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from m4m_core.geometry import Pose
from m4m_core.robot.ik import IKOptions, IKSolver, IKStatus
from m4m_core.robot.kinematics import ArmKinematics, default_arm
from m4m_core.robot.pr2 import GRASP_FRAME, TOOL_FRAME
from m4m_core.scene.shelf import INTERIOR_MAX, INTERIOR_MIN

FloatArray = NDArray[np.float64]

SUCCESS_TARGET = 0.99
"""Required fraction of solved reachable targets."""
CHECK_POSITION = 1e-3
"""Position error accepted by the benchmark, in m."""
CHECK_ANGLE = math.radians(1.0)
"""Orientation error accepted by the benchmark, in rad."""
SIDE_GRASP_YAW = (math.radians(-70.0), math.radians(80.0))
"""Yaw range of the horizontal side grasps, in rad."""
ORACLE_RESTARTS = 400
"""Random starts of the exhaustive solve that decides whether a side grasp is reachable."""
UPPER_ARM_REACH = 0.4 + 0.321
"""Distance from the upper-arm roll joint to the wrist (elbow 0.4 m + forearm 0.321 m), in m."""
SHOULDER_OFFSET = 0.1
"""Distance of the shoulder-lift joint from the shoulder-pan axis, in m."""
DEFAULT_OUT = Path('bench/results/ik.md')


@dataclass(frozen=True, slots=True)
class TargetSet:
    """Targets of one benchmark row.

    Attributes:
        name: row label.
        frame: the IK frame.
        targets: (N, 4, 4) poses in ``base_footprint``.
        unreachable: sampled candidates dropped as unreachable (side grasps only).
    """

    name: str
    frame: str
    targets: FloatArray
    unreachable: int


@dataclass(frozen=True, slots=True)
class RowResult:
    """Measured outcome of one target set.

    Attributes:
        target_set: what was solved.
        success_rate: fraction of targets solved within the benchmark tolerances.
        median_ms: median time per IK call in ms.
        p90_ms: 90th percentile of the time per call in ms.
    """

    target_set: TargetSet
    success_rate: float
    median_ms: float
    p90_ms: float


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``bench-ik`` sub-command."""
    parser = subparsers.add_parser(
        'bench-ik',
        help='IK success rate and time on reachable targets inside the shelf',
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    parser.add_argument('--n', type=int, default=1000, help='targets per set (default 1000)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument(
        '--out', type=Path, default=DEFAULT_OUT, help=f'Markdown report (default {DEFAULT_OUT})'
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark, write the report; 0 if every set reaches `SUCCESS_TARGET`."""
    if args.n < 1:
        print(f'bench-ik: --n must be at least 1, got {args.n}')
        return 2
    arm = default_arm()
    rng = np.random.default_rng(args.seed)
    oracle_rng = np.random.default_rng([args.seed, 1])
    solver = IKSolver(arm)
    sets = (
        TargetSet(
            'grasp frame, any orientation',
            GRASP_FRAME,
            fk_targets(arm, GRASP_FRAME, args.n, rng),
            0,
        ),
        TargetSet(
            'tool frame, any orientation', TOOL_FRAME, fk_targets(arm, TOOL_FRAME, args.n, rng), 0
        ),
        side_grasp_targets(arm, args.n, rng, oracle_rng),
    )
    rows = tuple(measure(solver, target_set, rng) for target_set in sets)
    command = f'm4m bench-ik --n {args.n} --seed {args.seed} --out {args.out}'
    report = render_report(rows, command, args.n, solver.options)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(report)
    print(report)
    return 0 if all(row.success_rate >= SUCCESS_TARGET for row in rows) else 1


def fk_targets(arm: ArmKinematics, frame: str, count: int, rng: np.random.Generator) -> FloatArray:
    """Poses of `frame` at random soft-limit configurations, kept if inside the shelf interior."""
    lower, upper = arm.limits('soft')
    lower = np.where(np.isfinite(lower), lower, -math.pi)
    upper = np.where(np.isfinite(upper), upper, math.pi)
    kept: list[FloatArray] = []
    total = 0
    while total < count:
        poses = arm.fk(rng.uniform(lower, upper, size=(4096, lower.size)), frame)
        inside = poses[_inside_shelf(poses[:, :3, 3])]
        kept.append(inside)
        total += inside.shape[0]
    return np.concatenate(kept)[:count]


def side_grasp_targets(
    arm: ArmKinematics, count: int, rng: np.random.Generator, oracle_rng: np.random.Generator
) -> TargetSet:
    """Horizontal grasps inside the shelf that an exhaustive solve can reach."""
    oracle = IKSolver(arm, IKOptions(restarts=ORACLE_RESTARTS, batch_size=64))
    kept: list[FloatArray] = []
    unreachable = 0
    low, high = np.array(INTERIOR_MIN), np.array(INTERIOR_MAX)
    while len(kept) < count:
        x, y, z = rng.uniform(low, high)
        yaw = rng.uniform(*SIDE_GRASP_YAW)
        target = Pose.from_xyz_rpy(x, y, z, yaw=yaw).matrix()
        if _wrist_in_reach(arm, target) and (
            oracle.solve(target, oracle_rng).status is IKStatus.SUCCESS
        ):
            kept.append(target)
        else:
            unreachable += 1
    return TargetSet(
        'grasp frame, horizontal side grasp', GRASP_FRAME, np.array(kept), unreachable
    )


def measure(solver: IKSolver, target_set: TargetSet, rng: np.random.Generator) -> RowResult:
    """Solve every target once; check each first solution independently by FK."""
    lower, upper = solver.kinematics.limits('soft')
    times = np.empty(target_set.targets.shape[0])
    solved = 0
    for i, target in enumerate(target_set.targets):
        start = time.perf_counter()
        result = solver.solve(target, rng, target_set.frame)
        times[i] = time.perf_counter() - start
        if result.best is None:
            continue
        q = np.array(result.best.positions)
        pose = solver.kinematics.fk(q, target_set.frame, torso=solver.options.torso)
        position_error = float(np.linalg.norm(pose[:3, 3] - target[:3, 3]))
        cosine = (float(np.trace(pose[:3, :3].T @ target[:3, :3])) - 1.0) / 2.0
        angle = math.acos(max(-1.0, min(1.0, cosine)))
        within = bool(np.all((q >= lower) & (q <= upper)))
        solved += position_error <= CHECK_POSITION and angle <= CHECK_ANGLE and within
    return RowResult(
        target_set,
        solved / times.size,
        float(np.median(times) * 1e3),
        float(np.percentile(times, 90) * 1e3),
    )


def render_report(rows: tuple[RowResult, ...], command: str, n: int, options: IKOptions) -> str:
    """The Markdown report."""
    uname = platform.uname()
    now = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')
    lines = [
        '# IK benchmark (`m4m bench-ik`)',
        '',
        f'- Date: {now}',
        f'- Machine: {uname.system} {uname.release} {uname.machine}, {cpu_model()}',
        f'- Python {platform.python_version()}, numpy {np.__version__}',
        f'- Command: `{command}`',
        f'- N = {n} targets per set, inside the shelf interior x {INTERIOR_MIN[0]}…'
        f'{INTERIOR_MAX[0]}, y {INTERIOR_MIN[1]}…{INTERIOR_MAX[1]}, z {INTERIOR_MIN[2]}…'
        f'{INTERIOR_MAX[2]} m',
        f'- Success: first solution within {CHECK_POSITION * 1e3:g} mm and '
        f'{math.degrees(CHECK_ANGLE):g}° (checked by FK) and within the soft limits; target '
        f'≥ {SUCCESS_TARGET:.0%}',
        f'- Solver: damped least squares, {options.restarts} random starts at most in batches of '
        f'{options.batch_size}, {options.max_iterations} iterations per start, tolerances '
        f'{options.position_tolerance * 1e3:g} mm / '
        f'{math.degrees(options.orientation_tolerance):.3g}°, {options.limits} limits, '
        f'torso {options.torso} m',
        '',
        '| target set | frame | N | success | median ms/call | p90 ms/call | dropped as '
        'unreachable |',
        '|---|---|---|---|---|---|---|',
    ]
    for row in rows:
        target_set = row.target_set
        lines.append(
            f'| {target_set.name} | `{target_set.frame}` | {target_set.targets.shape[0]} | '
            f'{row.success_rate:.1%} | {row.median_ms:.2f} | {row.p90_ms:.2f} | '
            f'{target_set.unreachable} |'
        )
    lines += [
        '',
        'Side grasps: random positions in the interior with yaw in '
        f'[{math.degrees(SIDE_GRASP_YAW[0]):g}°, {math.degrees(SIDE_GRASP_YAW[1]):g}°], '
        "roll = pitch = 0. A candidate is dropped as unreachable if its wrist is beyond the arm's "
        'reach from the shoulder (a geometric bound) or a solve with '
        f'{ORACLE_RESTARTS} random starts (separate generator) does not reach it. Times are '
        'wall-clock per `IKSolver.solve` call (one solution wanted) on a machine shared with '
        'other jobs.',
        '',
    ]
    return '\n'.join(lines)


def _wrist_in_reach(arm: ArmKinematics, grasp: FloatArray) -> bool:
    """False if the wrist of a grasp pose is certainly out of the arm's reach.

    The wrist (``r_wrist_roll_link``, 0.20 m behind the grasp frame) must lie within
    `UPPER_ARM_REACH` of the circle of radius `SHOULDER_OFFSET` about the shoulder-pan axis on
    which the shoulder-lift joint moves.
    """
    frames = arm.link_transforms(np.zeros(7), links=('r_shoulder_pan_link', 'r_wrist_roll_link'))
    grasp_to_wrist = np.linalg.inv(arm.fk(np.zeros(7), GRASP_FRAME)) @ frames['r_wrist_roll_link']
    wrist = (grasp @ grasp_to_wrist)[:3, 3]
    offset = wrist - frames['r_shoulder_pan_link'][:3, 3]
    radial = math.hypot(offset[0], offset[1])
    return math.hypot(radial - SHOULDER_OFFSET, offset[2]) <= UPPER_ARM_REACH


def _inside_shelf(points: FloatArray) -> NDArray[np.bool_]:
    """(N,) mask of points strictly inside the shelf's free interior."""
    inside: NDArray[np.bool_] = np.all(
        (points > np.array(INTERIOR_MIN)) & (points < np.array(INTERIOR_MAX)), axis=1
    )
    return inside


def cpu_model() -> str:
    """CPU model name from ``/proc/cpuinfo`` (or the platform's processor string)."""
    cpuinfo = Path('/proc/cpuinfo')
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    return platform.processor() or 'unknown CPU'
