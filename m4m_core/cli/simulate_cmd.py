"""``m4m simulate SCENE PLAN``: execute a plan in PyBullet and report every violation.

Prints the JSON `SimulationReport` on stdout. Exit status: 0 when no constraint is violated
(and, for a plan ending with a retrieval, the object of interest was retrieved), 1 when the plan
violates a constraint or fails the retrieval, 2 for bad input (message on stderr).
"""

from __future__ import annotations

import argparse
import sys

from m4m_core.plan.errors import PlanError
from m4m_core.plan.io import read_plan
from m4m_core.scene.errors import SceneError
from m4m_core.scene.library import load_scene
from m4m_core.sim.validator import Validator


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``simulate`` sub-command."""
    parser = subparsers.add_parser(
        'simulate',
        help='execute a plan in PyBullet and report constraint violations (JSON)',
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument('scene', help='scene file or reference scene id (e.g. 300000)')
    parser.add_argument('plan', help='plan file (JSON, format m4m-plan)')
    parser.add_argument(
        '--stop-at-first',
        action='store_true',
        help='stop at the first violation instead of reporting all of them',
    )
    parser.add_argument(
        '--gui',
        choices=('off',),
        default='off',
        help='visualisation; only "off" (PyBullet DIRECT) is supported',
    )
    parser.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    try:
        scene = load_scene(args.scene)
        plan = read_plan(args.plan)
        if plan.scene and scene.name and plan.scene != scene.name:
            print(
                f'm4m simulate: warning: the plan is for scene {plan.scene!r}, '
                f'simulating it in {scene.name!r}',
                file=sys.stderr,
            )
        with Validator(scene) as validator:
            report = validator.simulate_plan(plan, stop_at_first=args.stop_at_first)
    except (SceneError, PlanError, OSError) as err:
        print(f'm4m simulate: {err}', file=sys.stderr)
        return 2
    print(report.to_json())
    return 0 if report.ok else 1
