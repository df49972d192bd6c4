"""``m4m plan SCENE``: plan the retrieval of the object of interest with M4M or M4M-hat.

Writes the plan (JSON, format ``m4m-plan``) to ``--out`` and prints a JSON summary on stdout:
status, message, seed, algorithm, timings (seconds) and counts. With ``--render DIR`` the run is
also drawn: the Figure 2 style sequence (initial scene, after each push, retrieval) and the
Figure 4 style NGR with the first MAPF solution.

Exit status: 0 when a plan retrieving the object was found, 1 when planning failed (timeout, no
grasp, no retrieval path, MAPF failure; the plan file then holds the pushes committed so far),
2 for bad input (unreadable scene, bad option values; message on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from m4m_core.plan.io import write_plan
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.status import PlanningStatus
from m4m_core.render.figures import write_ngr_figure, write_sequence
from m4m_core.scene.errors import SceneError
from m4m_core.scene.library import load_scene
from m4m_core.sim.uncertainty import UncertaintyOptions
from m4m_core.wiring import plan_scene


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``plan`` sub-command."""
    parser = subparsers.add_parser(
        'plan',
        help='plan the retrieval with M4M or M4M-hat and write the plan (JSON)',
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument('scene', help='scene file or reference scene id (e.g. 100000)')
    parser.add_argument('--algorithm', choices=('m4m', 'm4m_hat'), default='m4m')
    parser.add_argument(
        '--budget', type=float, default=120.0, help='planning time budget in seconds (> 0)'
    )
    parser.add_argument('--seed', type=int, default=0, help='random seed (>= 0)')
    parser.add_argument('--out', required=True, help='plan file to write (JSON)')
    parser.add_argument(
        '--workers', type=int, default=1, help='simulator processes validating pushes (>= 1)'
    )
    parser.add_argument(
        '--candidates',
        type=int,
        default=1,
        help='push candidates planned and simulated per attempt (>= 1; the plan depends on '
        'this, not on --workers)',
    )
    parser.add_argument(
        '--object-order',
        choices=('paper', 'random'),
        default='paper',
        help='objects tried in MAPF order (Algorithm 1) or one at random (reference code)',
    )
    parser.add_argument(
        '--robust-worlds',
        type=int,
        default=M4MOptions().robust_worlds,
        metavar='K',
        help='perturbed worlds every push and the final plan must also hold in (0-16; '
        'default 0: the nominal world alone, as the paper)',
    )
    parser.add_argument(
        '--robust-min-fraction',
        type=float,
        default=1.0,
        metavar='F',
        help='share of the perturbed worlds that must hold, in (0, 1] (default 1: all)',
    )
    parser.add_argument(
        '--position-sigma',
        type=float,
        default=UncertaintyOptions().position_sigma,
        metavar='M',
        help="perturbed worlds: standard deviation of each object's x and y, m",
    )
    parser.add_argument(
        '--yaw-sigma',
        type=float,
        default=UncertaintyOptions().yaw_sigma,
        metavar='RAD',
        help="perturbed worlds: standard deviation of each object's yaw, rad",
    )
    parser.add_argument('--render', metavar='DIR', help='write PNG figures of the run here')
    parser.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    try:
        options = M4MOptions(
            budget=args.budget,
            seed=args.seed,
            algorithm=args.algorithm,
            object_order=args.object_order,
            candidates_per_push=args.candidates,
            workers=args.workers,
            robust_worlds=args.robust_worlds,
            robust_min_fraction=args.robust_min_fraction,
            uncertainty=UncertaintyOptions(
                position_sigma=args.position_sigma, yaw_sigma=args.yaw_sigma
            ),
        )
        scene = load_scene(args.scene)
    except (SceneError, ValueError, OSError) as err:
        print(f'm4m plan: {err}', file=sys.stderr)
        return 2
    result = plan_scene(scene, options)
    try:
        write_plan(result.plan, args.out)
        figures: list[str] = []
        if args.render:
            folder = Path(args.render)
            figures = [str(p) for p in write_sequence(result, folder)]
            ngr = write_ngr_figure(result, folder / 'ngr_mapf.png')
            if ngr is not None:
                figures.append(str(ngr))
    except OSError as err:
        print(f'm4m plan: cannot write output: {err}', file=sys.stderr)
        return 2
    summary = {
        'scene': scene.name,
        'status': result.status.name.lower(),
        'message': result.message,
        'algorithm': result.algorithm,
        'seed': result.seed,
        'plan': args.out,
        'steps': len(result.plan.steps),
        **result.stats.to_dict(),
    }
    if args.render:
        summary['figures'] = figures
    print(json.dumps(summary, indent=1))
    if result.status is PlanningStatus.INVALID_INPUT:
        return 2
    return 0 if result.succeeded else 1
