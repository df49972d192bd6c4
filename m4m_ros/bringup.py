"""m4m_bringup: start the node suite as separate processes, watch them, restart or stop them.

    m4m_bringup [--nodes scene_ingestion,sim_validator*2,...] [--suite suite.yaml]
                [--config-dir DIR] [--startup-grace S] [--shutdown-timeout S]
                [--restart NAMES] [--no-restart NAMES] [--max-restarts N] [--restart-delay S]
                [--list]

``launch`` is not on PyPI, so this is the project's own process runner. Each node instance runs
``main()`` of ``m4m_ros.nodes.<name>`` in its own process with ``--ros-args --params-file
<config-dir>/<name>.yaml`` (when that file exists). ``name*N`` starts N instances named
``name_1`` ... ``name_N`` (``-r __node:=name_i``, with the node's parameters re-keyed to that
instance). Without ``--nodes`` or ``--suite``, the full suite is started: the nodes of
`DEFAULT_SUITE` whose module exists.

A suite file lists nodes with optional instance counts, extra arguments, parameter files and
restart policies::

    nodes:
      - name: scene_ingestion
      - name: sim_validator
        count: 2
        args: [--ros-args, -p, 'time_step:=0.004']
        params_file: sim_validator.yaml   # relative to --config-dir
        restart: true                     # default: true for RESTARTED_BY_DEFAULT only
        max_restarts: 5                   # per instance, over the run
        restart_delay: 1.0                # s before the first restart, doubled at each one

A node that dies is reported; by its policy it is restarted after the back-off (the
sim_validator instances, by default: the planner fails over to the others meanwhile) or the
suite stops (every other node, by default) — see `m4m_ros.supervisor`. On the command line,
``--restart`` and ``--no-restart`` (node names, comma-separated, or ``all``) and
``--max-restarts`` / ``--restart-delay`` override the suite file. A node that fails at its first
start, within ``--startup-grace`` seconds, always stops the suite: a restart would not fix its
parameters.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import math
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from m4m_core.errors import M4MError
from m4m_ros.object_database import config_directories
from m4m_ros.supervisor import Launch, RestartPolicy, run, say

DEFAULT_SUITE = (
    'scene_ingestion',
    'arm_planner',
    'mapf_planner',
    'sim_validator*2',
    'planner',
    'executor',
    'sim_pr2',
    'robot_state',
)
"""The full suite (``--nodes`` syntax); nodes whose module does not exist yet are left out."""

RESTARTED_BY_DEFAULT = frozenset({'sim_validator'})
"""Nodes restarted when they die unless the suite file or command line says otherwise."""

POLICY_FIELDS = ('restart', 'max_restarts', 'restart_delay')
"""The suite file's restart policy fields of a node entry."""


class SuiteError(M4MError, ValueError):
    """A bad ``--nodes`` list or suite file (the text names the entry and field)."""


@dataclass(frozen=True, slots=True)
class PolicyOverrides:
    """The command line's restart options (they beat the suite file).

    Attributes:
        restart_on: nodes to restart (``'all'``: every node).
        restart_off: nodes not to restart (``'all'``: none); beats ``restart_on``.
        max_restarts: restarts per instance for every node; None: the suite's.
        delay: first back-off for every node, seconds; None: the suite's.
    """

    restart_on: frozenset[str] = frozenset()
    restart_off: frozenset[str] = frozenset()
    max_restarts: int | None = None
    delay: float | None = None


@dataclass(frozen=True, slots=True)
class NodeSpec:
    """One node of the suite.

    Attributes:
        name: the node module ``m4m_ros.nodes.<name>`` (= its executable's name).
        count: number of instances, >= 1.
        args: extra command-line arguments for every instance.
        params_file: parameter file, relative to the config folder or absolute; '' = the
            default ``<name>.yaml`` if it exists.
        restart: restart a dying instance; None: only if the node is in
            `RESTARTED_BY_DEFAULT`.
        max_restarts: restarts per instance (>= 0); None: `RestartPolicy`'s default.
        restart_delay: back-off before the first restart, seconds (>= 0); None: the default.
    """

    name: str
    count: int = 1
    args: tuple[str, ...] = ()
    params_file: str = ''
    restart: bool | None = None
    max_restarts: int | None = None
    restart_delay: float | None = None

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            msg = f'node {self.name!r}: not a node module name'
            raise SuiteError(msg)
        if self.count < 1:
            msg = f'node {self.name}: count must be >= 1, got {self.count}'
            raise SuiteError(msg)
        _check_restarts(
            self.max_restarts,
            self.restart_delay,
            f'node {self.name}: max_restarts',
            f'node {self.name}: restart_delay',
        )

    def policy(self, overrides: PolicyOverrides | None = None) -> RestartPolicy:
        """The restart policy: the command line's, else the suite file's, else the default."""
        given = overrides or PolicyOverrides()
        restart = self.name in RESTARTED_BY_DEFAULT if self.restart is None else self.restart
        if given.restart_on & {self.name, 'all'}:
            restart = True
        if given.restart_off & {self.name, 'all'}:
            restart = False
        default = RestartPolicy()
        limit = next(
            v
            for v in (given.max_restarts, self.max_restarts, default.max_restarts)
            if v is not None
        )
        delay = next(v for v in (given.delay, self.restart_delay, default.delay) if v is not None)
        return RestartPolicy(restart, limit, delay)

    @property
    def module(self) -> str:
        """The Python module holding the node's ``main()``."""
        return f'm4m_ros.nodes.{self.name}'

    def instance_names(self) -> list[str]:
        """The node names of the instances (the name itself for a single instance)."""
        if self.count == 1:
            return [self.name]
        return [f'{self.name}_{i}' for i in range(1, self.count + 1)]


def module_exists(spec: NodeSpec) -> bool:
    """True if the node's module is importable."""
    return importlib.util.find_spec(spec.module) is not None


def parse_nodes(text: str) -> list[NodeSpec]:
    """Specs from ``'a,b*2,c'``.

    Raises:
        SuiteError: for an empty name or a count that is not a positive integer.
    """
    specs = []
    for item in (part.strip() for part in text.split(',')):
        if not item:
            msg = f'empty node name in --nodes {text!r}'
            raise SuiteError(msg)
        name, _, count = item.partition('*')
        if count and not count.isdigit():
            msg = f'node {name}: instance count {count!r} is not a positive integer'
            raise SuiteError(msg)
        specs.append(NodeSpec(name.strip(), int(count) if count else 1))
    return specs


def load_suite(path: Path) -> list[NodeSpec]:
    """Specs from a suite YAML file (see the module docstring).

    Raises:
        SuiteError: naming the file, the entry and the field.
    """
    try:
        document = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as err:
        msg = f'{path}: cannot read the suite: {err}'
        raise SuiteError(msg) from err
    entries = document.get('nodes') if isinstance(document, dict) else None
    if not isinstance(entries, list):
        msg = f"{path}: needs a top-level 'nodes:' list"
        raise SuiteError(msg)
    specs = []
    for index, entry in enumerate(entries):
        where = f'{path}: nodes[{index}]'
        if not isinstance(entry, dict) or not isinstance(entry.get('name'), str):
            msg = f'{where}: needs a name'
            raise SuiteError(msg)
        unknown = sorted(set(entry) - {'name', 'count', 'args', 'params_file', *POLICY_FIELDS})
        if unknown:
            msg = f'{where}: unknown fields {unknown}'
            raise SuiteError(msg)
        args = entry.get('args', [])
        if not isinstance(args, list) or not all(isinstance(a, str) for a in args):
            msg = f'{where} field args: must be a list of strings'
            raise SuiteError(msg)
        count = entry.get('count', 1)
        if not isinstance(count, int) or isinstance(count, bool):
            msg = f'{where} field count: must be an integer, got {count!r}'
            raise SuiteError(msg)
        restart, limit, delay = _policy_fields(entry, where)
        try:
            specs.append(
                NodeSpec(
                    entry['name'],
                    count,
                    tuple(args),
                    str(entry.get('params_file', '')),
                    restart,
                    limit,
                    delay,
                )
            )
        except SuiteError as err:
            msg = f'{where}: {err}'
            raise SuiteError(msg) from err
    return specs


def _policy_fields(
    entry: dict[str, object], where: str
) -> tuple[bool | None, int | None, float | None]:
    """The restart fields of a suite entry (None where absent), type-checked."""
    restart = entry.get('restart')
    if restart is not None and not isinstance(restart, bool):
        msg = f'{where} field restart: must be true or false, got {restart!r}'
        raise SuiteError(msg)
    limit = entry.get('max_restarts')
    if limit is not None and (not isinstance(limit, int) or isinstance(limit, bool)):
        msg = f'{where} field max_restarts: must be an integer, got {limit!r}'
        raise SuiteError(msg)
    delay = entry.get('restart_delay')
    if delay is not None and (not isinstance(delay, int | float) or isinstance(delay, bool)):
        msg = f'{where} field restart_delay: must be a number of seconds, got {delay!r}'
        raise SuiteError(msg)
    return restart, limit, None if delay is None else float(delay)


def default_config_dir() -> Path:
    """The first of `config_directories` that holds the object database."""
    folders = config_directories()
    for folder in folders:
        if (folder / 'object_database.yaml').is_file():
            return folder
    return folders[0]


def _instance_params(source: Path, node: str, instance: str, folder: Path) -> Path:
    """A copy of ``node``'s parameters keyed for any node name (``/**``), for a renamed one."""
    document = yaml.safe_load(source.read_text(encoding='utf-8')) or {}
    section = document.get(node) or document.get(f'/{node}') or {}
    target = folder / f'{instance}.yaml'
    target.write_text(yaml.safe_dump({'/**': section}), encoding='utf-8')
    return target


def plan_launches(
    specs: Sequence[NodeSpec],
    config_dir: Path,
    scratch: Path,
    overrides: PolicyOverrides | None = None,
) -> list[Launch]:
    """The processes to start for ``specs``, with their restart policies.

    Raises:
        SuiteError: for a node module that does not exist or a missing parameter file.
    """
    missing = [s.name for s in specs if not module_exists(s)]
    if missing:
        msg = f'no node module for {missing} (expected m4m_ros/nodes/<name>.py with main())'
        raise SuiteError(msg)
    launches = []
    for spec in specs:
        params = config_dir / (spec.params_file or f'{spec.name}.yaml')
        if spec.params_file and not params.is_file():
            msg = f'node {spec.name}: parameter file {params} not found'
            raise SuiteError(msg)
        for instance in spec.instance_names():
            code = f'import sys; from {spec.module} import main; sys.exit(main())'
            command = [sys.executable, '-c', code, '--ros-args']
            if instance != spec.name:
                command += ['-r', f'__node:={instance}']
            if params.is_file():
                if instance != spec.name:
                    params_for = _instance_params(params, spec.name, instance, scratch)
                    command += ['--params-file', str(params_for)]
                else:
                    command += ['--params-file', str(params)]
            # The suite's own arguments come last, so that its `-p` beat the parameter file.
            command += ['--', *spec.args]
            launches.append(Launch(instance, tuple(command), spec.policy(overrides)))
    return launches


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='m4m_bringup', description=__doc__.split('\n')[0])
    parser.add_argument('--nodes', help="e.g. 'scene_ingestion,sim_validator*2'")
    parser.add_argument('--suite', type=Path, help='suite YAML file')
    parser.add_argument('--config-dir', type=Path, default=None, help='parameter file folder')
    parser.add_argument(
        '--startup-grace',
        type=float,
        default=3.0,
        help='an exit within this many seconds counts as a failure to start',
    )
    parser.add_argument(
        '--shutdown-timeout',
        type=float,
        default=10.0,
        help='seconds between SIGINT and SIGTERM on shutdown',
    )
    parser.add_argument(
        '--restart',
        default='',
        help="nodes restarted when they die (comma-separated names, or 'all')",
    )
    parser.add_argument(
        '--no-restart',
        default='',
        help="nodes whose death stops the suite (comma-separated names, or 'all')",
    )
    parser.add_argument(
        '--max-restarts', type=int, default=None, help='restarts per instance (default 5)'
    )
    parser.add_argument(
        '--restart-delay',
        type=float,
        default=None,
        help='seconds before the first restart, doubled at each one (default 1.0)',
    )
    parser.add_argument('--list', action='store_true', help='print the commands and exit')
    return parser


def overrides_from(options: argparse.Namespace) -> PolicyOverrides:
    """The command line's restart options.

    Raises:
        SuiteError: for a negative count or delay.
    """

    def names(text: str) -> frozenset[str]:
        return frozenset(n.strip() for n in text.split(',') if n.strip())

    delay = options.restart_delay
    _check_restarts(options.max_restarts, delay, '--max-restarts', '--restart-delay')
    return PolicyOverrides(
        names(options.restart), names(options.no_restart), options.max_restarts, delay
    )


def select_specs(nodes: str | None, suite: Path | None) -> list[NodeSpec]:
    """The specs to start.

    ``--nodes`` (taking args and parameter files from suite entries of the same names), else
    the suite, else the default suite's nodes whose module exists.
    """
    from_suite = {s.name: s for s in load_suite(suite)} if suite else {}
    if nodes:
        chosen = []
        for item, spec in zip(nodes.split(','), parse_nodes(nodes), strict=True):
            base = from_suite.get(spec.name)
            if base is None:
                chosen.append(spec)
            else:
                count = spec.count if '*' in item else base.count
                chosen.append(dataclasses.replace(base, count=count))
        return chosen
    if suite:
        return list(from_suite.values())
    return [s for s in parse_nodes(','.join(DEFAULT_SUITE)) if module_exists(s)]


def _check_restarts(
    max_restarts: int | None, delay: float | None, restarts_name: str, delay_name: str
) -> None:
    """Refuse a negative restart count or a delay that is not a number of seconds >= 0.

    Raises:
        SuiteError: naming the field (``restarts_name`` or ``delay_name``) and the value.
    """
    if max_restarts is not None and max_restarts < 0:
        msg = f'{restarts_name} must be >= 0, got {max_restarts}'
        raise SuiteError(msg)
    if delay is not None and not (math.isfinite(delay) and delay >= 0):
        msg = f'{delay_name} must be a number of seconds >= 0, got {delay}'
        raise SuiteError(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Command line entry point."""
    options = _parser().parse_args(args)
    try:
        specs = select_specs(options.nodes, options.suite)
        if not specs:
            say('m4m_bringup: no node to start')
            return 2
        overrides = overrides_from(options)
        unknown = sorted(
            (overrides.restart_on | overrides.restart_off) - {'all', *(s.name for s in specs)}
        )
        if unknown:
            msg = f'--restart/--no-restart name nodes that are not started: {unknown}'
            raise SuiteError(msg)
        config_dir = options.config_dir or default_config_dir()
        with tempfile.TemporaryDirectory(prefix='m4m_bringup_') as scratch:
            launches = plan_launches(specs, config_dir, Path(scratch), overrides)
            if options.list:
                for launch in launches:
                    policy = launch.policy
                    restarts = (
                        f'restart up to {policy.max_restarts}x, first after {policy.delay:g} s'
                        if policy.restart
                        else 'no restart'
                    )
                    print(f'{launch.instance} ({restarts}): {" ".join(launch.command)}')
                return 0
            return run(
                launches,
                startup_grace=options.startup_grace,
                shutdown_timeout=options.shutdown_timeout,
            )
    except SuiteError as err:
        say(f'm4m_bringup: {err}')
        return 2


if __name__ == '__main__':
    sys.exit(main())
