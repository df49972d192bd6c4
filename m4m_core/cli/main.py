"""Entry point of the ``m4m`` command: one sub-command module per concern.

Each module in `COMMAND_MODULES` exposes ``register(subparsers)``, which adds its parser(s) and
sets ``func`` (taking the parsed namespace, returning the exit code) as a default.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

COMMAND_MODULES: tuple[str, ...] = (
    'm4m_core.cli.scene_cmd',
    'm4m_core.cli.simulate_cmd',
    'm4m_core.cli.bench_ik_cmd',
    'm4m_core.cli.bench_sim_cmd',
    'm4m_core.cli.bench_retrieval_cmd',
    'm4m_core.cli.bench_cbs_cmd',
    'm4m_core.cli.plan_cmd',
    'm4m_core.cli.bench_cmd',
    'm4m_core.cli.bench_robustness_cmd',
    'm4m_core.cli.demo_cmd',
)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every sub-command registered."""
    parser = argparse.ArgumentParser(
        prog='m4m', description='M4M shelf-retrieval planning for the PR2.'
    )
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``m4m`` command; returns the process exit code."""
    args = build_parser().parse_args(argv)
    code: int = args.func(args)
    return code


if __name__ == '__main__':
    sys.exit(main())
