"""m4m_bringup: start the node suite as separate processes, watch them, stop them cleanly.

    m4m_bringup [--nodes scene_ingestion,sim_validator*2,...] [--suite suite.yaml]
                [--config-dir DIR] [--startup-grace S] [--shutdown-timeout S] [--list]

``launch`` is not on PyPI, so this is the project's own process runner. Each node instance runs
``main()`` of ``m4m_ros.nodes.<name>`` in its own process with ``--ros-args --params-file
<config-dir>/<name>.yaml`` (when that file exists). ``name*N`` starts N instances named
``name_1`` ... ``name_N`` (``-r __node:=name_i``, with the node's parameters re-keyed to that
instance). Without ``--nodes`` or ``--suite``, the full suite is started: the nodes of
`DEFAULT_SUITE` whose module exists.

A suite file lists nodes with optional instance counts, extra arguments and parameter files::

    nodes:
      - name: scene_ingestion
      - name: sim_validator
        count: 2
        args: [--ros-args, -p, 'time_step:=0.004']
        params_file: sim_validator.yaml   # relative to --config-dir

Every line a node prints is echoed to stderr prefixed with ``[instance]``. If a node exits, the
runner reports which one (name, exit code, its last output lines) — "failed to start" within
``--startup-grace`` seconds, else "died" — stops the others and exits 1. On SIGINT (Ctrl-C) or
SIGTERM it sends SIGINT to every node, waits ``--shutdown-timeout`` seconds, then SIGTERM, then
SIGKILL; it exits 0 if every node exited with code 0.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import importlib.util
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import IO

import yaml

from m4m_core.errors import M4MError
from m4m_ros.object_database import config_directories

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

TAIL_LINES = 20
"""Output lines kept per node for failure reports."""

KILL_TIMEOUT = 3.0
"""Seconds to wait after SIGTERM before SIGKILL."""


class SuiteError(M4MError, ValueError):
    """A bad ``--nodes`` list or suite file (the text names the entry and field)."""


@dataclass(frozen=True, slots=True)
class NodeSpec:
    """One node of the suite.

    Attributes:
        name: the node module ``m4m_ros.nodes.<name>`` (= its executable's name).
        count: number of instances, >= 1.
        args: extra command-line arguments for every instance.
        params_file: parameter file, relative to the config folder or absolute; '' = the
            default ``<name>.yaml`` if it exists.
    """

    name: str
    count: int = 1
    args: tuple[str, ...] = ()
    params_file: str = ''

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            msg = f'node {self.name!r}: not a node module name'
            raise SuiteError(msg)
        if self.count < 1:
            msg = f'node {self.name}: count must be >= 1, got {self.count}'
            raise SuiteError(msg)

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
        unknown = sorted(set(entry) - {'name', 'count', 'args', 'params_file'})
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
        try:
            specs.append(
                NodeSpec(entry['name'], count, tuple(args), str(entry.get('params_file', '')))
            )
        except SuiteError as err:
            msg = f'{where}: {err}'
            raise SuiteError(msg) from err
    return specs


def default_config_dir() -> Path:
    """The first of `config_directories` that holds the object database."""
    folders = config_directories()
    for folder in folders:
        if (folder / 'object_database.yaml').is_file():
            return folder
    return folders[0]


@dataclass(frozen=True, slots=True)
class Launch:
    """One process to start."""

    instance: str
    command: tuple[str, ...]


def _instance_params(source: Path, node: str, instance: str, folder: Path) -> Path:
    """A copy of ``node``'s parameters keyed for any node name (``/**``), for a renamed one."""
    document = yaml.safe_load(source.read_text(encoding='utf-8')) or {}
    section = document.get(node) or document.get(f'/{node}') or {}
    target = folder / f'{instance}.yaml'
    target.write_text(yaml.safe_dump({'/**': section}), encoding='utf-8')
    return target


def plan_launches(specs: Sequence[NodeSpec], config_dir: Path, scratch: Path) -> list[Launch]:
    """The processes to start for ``specs``.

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
            launches.append(Launch(instance, tuple(command)))
    return launches


class _Child:
    """A running node process and the tail of its output."""

    def __init__(self, launch: Launch) -> None:
        self.launch = launch
        self.started = time.monotonic()
        self.process = subprocess.Popen(
            launch.command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            start_new_session=True,
        )
        self.tail: collections.deque[str] = collections.deque(maxlen=TAIL_LINES)
        self._reader = threading.Thread(target=self._read, args=(self.process.stdout,))
        self._reader.daemon = True
        self._reader.start()

    def _read(self, stream: IO[str] | None) -> None:
        if stream is None:
            return
        for line in stream:
            text = line.rstrip('\n')
            self.tail.append(text)
            _say(f'[{self.launch.instance}] {text}')

    def finish_reading(self) -> None:
        """Wait (briefly) until the output is read to the end."""
        self._reader.join(timeout=2.0)


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _report_exit(child: _Child, grace: float) -> None:
    child.finish_reading()
    code = child.process.returncode
    uptime = time.monotonic() - child.started
    what = 'failed to start' if uptime < grace else f'died after {uptime:.1f} s'
    lines = '\n'.join(f'    {line}' for line in child.tail) or '    (no output)'
    _say(f'm4m_bringup: {child.launch.instance} {what} (exit code {code}); last output:\n{lines}')


def _stop_all(children: Sequence[_Child], timeout: float) -> bool:
    """SIGINT, then SIGTERM, then SIGKILL; True if every node exited with code 0."""
    steps = ((signal.SIGINT, timeout), (signal.SIGTERM, KILL_TIMEOUT), (signal.SIGKILL, 1.0))
    for signum, wait in steps:
        alive = [c for c in children if c.process.poll() is None]
        if not alive:
            break
        if signum is not signal.SIGINT:
            names = [c.launch.instance for c in alive]
            _say(f'm4m_bringup: {names} still running, sending {signum.name}')
        for child in alive:
            child.process.send_signal(signum)
        deadline = time.monotonic() + wait
        for child in alive:
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.process.wait(timeout=max(deadline - time.monotonic(), 0.01))
    clean = True
    for child in children:
        child.finish_reading()
        code = child.process.wait()
        if code != 0:
            clean = False
            _say(f'm4m_bringup: {child.launch.instance} exited with code {code}')
    return clean


def run(launches: Sequence[Launch], *, startup_grace: float, shutdown_timeout: float) -> int:
    """Start, watch and stop the processes; the exit code (see the module docstring)."""
    stop = threading.Event()

    def request_stop(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    children: list[_Child] = []
    try:
        for launch in launches:
            child = _Child(launch)
            children.append(child)
            _say(f'm4m_bringup: started {launch.instance} (pid {child.process.pid})')
        _say(f'm4m_bringup: {len(children)} nodes running; Ctrl-C stops them')
        while not stop.is_set():
            exited = [c for c in children if c.process.poll() is not None]
            if exited:
                for child in exited:
                    _report_exit(child, startup_grace)
                _stop_all([c for c in children if c not in exited], shutdown_timeout)
                return 1
            stop.wait(0.1)
        _say('m4m_bringup: shutting down')
        return 0 if _stop_all(children, shutdown_timeout) else 1
    finally:
        for child in children:
            if child.process.poll() is None:
                child.process.kill()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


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
    parser.add_argument('--list', action='store_true', help='print the commands and exit')
    return parser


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
                chosen.append(NodeSpec(spec.name, count, base.args, base.params_file))
        return chosen
    if suite:
        return list(from_suite.values())
    return [s for s in parse_nodes(','.join(DEFAULT_SUITE)) if module_exists(s)]


def main(args: Sequence[str] | None = None) -> int:
    """Command line entry point."""
    options = _parser().parse_args(args)
    try:
        specs = select_specs(options.nodes, options.suite)
        if not specs:
            _say('m4m_bringup: no node to start')
            return 2
        config_dir = options.config_dir or default_config_dir()
        with tempfile.TemporaryDirectory(prefix='m4m_bringup_') as scratch:
            launches = plan_launches(specs, config_dir, Path(scratch))
            if options.list:
                for launch in launches:
                    print(f'{launch.instance}: {" ".join(launch.command)}')
                return 0
            return run(
                launches,
                startup_grace=options.startup_grace,
                shutdown_timeout=options.shutdown_timeout,
            )
    except SuiteError as err:
        _say(f'm4m_bringup: {err}')
        return 2


if __name__ == '__main__':
    sys.exit(main())
