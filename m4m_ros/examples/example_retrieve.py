"""example_retrieve: retrieve an object with the planner through `M4MCommander`.

    example_retrieve OBJECT_ID [--budget S] [--seed N] [--algorithm m4m|m4m_hat]
                     [--plan-only] [--cancel-after S]

Needs the suite running (``m4m_bringup``) and a scene ingested. Prints the feedback as it
changes phase, then the result: error code and message, plan steps and timing. Exit code 0 on
SUCCESS, 1 otherwise, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import rclpy
from rclpy.utilities import try_shutdown

from m4m_ros.commander import M4MCommander


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='example_retrieve', description=__doc__.split('\n')[0])
    parser.add_argument('object_id', type=int, help='the object of interest (an immovable id)')
    parser.add_argument('--budget', type=float, default=120.0, help='planning budget, s')
    parser.add_argument('--seed', type=int, default=0, help='planning seed (>= 0)')
    parser.add_argument('--algorithm', choices=('m4m', 'm4m_hat'), default='m4m')
    parser.add_argument('--plan-only', action='store_true', help='plan, do not execute')
    parser.add_argument(
        '--cancel-after', type=float, default=0.0, help='cancel after this many s (0: never)'
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the example; 0 on SUCCESS."""
    args = _parser().parse_args(argv)
    if args.seed < 0:
        print('example_retrieve: --seed must be >= 0', file=sys.stderr)
        return 2
    rclpy.init()
    commander = M4MCommander()
    try:
        if not commander.wait_until_ready(30.0):
            print(
                'example_retrieve: the planner (/planner/retrieve) is not available',
                file=sys.stderr,
            )
            return 1
        commander.retrieve(
            args.object_id,
            algorithm=args.algorithm,
            budget=args.budget,
            seed=args.seed,
            execute=not args.plan_only,
        )
        started, phase = time.monotonic(), ''
        while not commander.wait(0.2):
            feedback = commander.feedback()
            if feedback is not None and feedback.phase != phase:
                phase = feedback.phase
                print(f'{feedback.elapsed:6.1f} s  {phase}  iteration {feedback.iteration}')
            if args.cancel_after and time.monotonic() - started > args.cancel_after:
                commander.cancel()
        code, message = commander.last_error()
        result = commander.result()
        print(f'error_code {code} {message}'.rstrip())
        if result is not None:
            stats = result.statistics
            print(
                f'{len(result.plan.steps)} plan steps, planning {stats.planning_time:.1f} s, '
                f'simulation {stats.simulation_time:.1f} s, {stats.pushes_committed} push(es)'
            )
        return 0 if code == 0 else 1
    finally:
        commander.close()
        try_shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
