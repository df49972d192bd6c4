"""Benchmark: planning through the node suite against in-process, same problems and seeds.

    python -m m4m_ros.bench_overhead --problems 000010,000020,100001,100005 --seed 0
        --budget 60 --runs 1 --out bench/results/ros_overhead.md
        [--warmup 1] [--domain-id 101] [--logs out/bench_overhead]

1. Starts arm_planner, mapf_planner, sim_validator ×2 and planner once with the project's
   bring-up runner (``m4m_bringup``), on its own ``ROS_DOMAIN_ID`` with discovery limited to
   localhost, and waits until their services are discovered.
2. For each problem: scene_publisher (the perception stand-in) and scene_ingestion bring the
   reference scene onto ``/scene_ingestion/scene`` (an object database with the scene's classes
   is written under ``--logs``); the scene the planner receives must equal the one planned
   in-process (`fuse_detections` of the same detections), so both sides plan on one scene.
3. Each run plans the problem in-process (`plan_m4m` over ``default_ports(...)``, as `m4m plan`,
   the node's per-call seeding; `InProcessPlanner` keeps the planners for the whole benchmark
   and one simulator per scene, as the nodes do) and through the nodes (a Retrieve goal with
   ``execute: false`` sent with `M4MCommander`, timed from sending the goal to receiving the
   result), alternately, so a change of machine load affects both alike. CPU time (user +
   system, from ``/proc``) is measured too: this process in-process; the node processes and
   this process through the nodes.
4. Both plans must be equal (kinds, objects, grasps, every trajectory point), else the run
   fails. The Markdown report (`m4m_ros.bench_overhead_report`) gives per run the
   ``planning_time`` each side reports, the wall times, the stage times, the overhead
   ``(nodes − in-process) / in-process`` and the medians, with the machine (uname, CPU,
   cores), date, load averages and the exact command.

``--warmup`` runs of the first problem (both sides, not reported) come first: they pay the
one-time costs (imports, first simulator and planner set-up, service discovery) on both sides.

Exit code: 0 if every run succeeded with equal plans; 1 if a run failed or the plans differ;
2 if the suite failed to start or a scene was not ingested.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import json
import os
import platform
import shlex
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from m4m_core.plan.model import StepKind
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.m4m.ports import M4MPorts
from m4m_core.planning.m4m.results import M4MResult, M4MStats
from m4m_core.planning.push_validation import PushValidation
from m4m_core.scene.model import Scene
from m4m_ros.bench_overhead_report import (
    Machine,
    Measurement,
    PlanComparison,
    compare_plans,
    format_report,
)

DEFAULT_DOMAIN_ID = 101
"""``ROS_DOMAIN_ID`` of the benchmark (the tests use 1..100, the demo 42)."""

SUITE = ('arm_planner', 'mapf_planner', 'sim_validator*2', 'planner')
"""The planning nodes, started once (``m4m_bringup`` syntax)."""

SERVICES = ('/arm_planner/plan_retrieval', '/arm_planner/plan_push', '/mapf_planner/plan_mapf')
VALIDATORS = 2

STARTUP_TIMEOUT = 60.0
"""Seconds for the suite to start and be discovered."""

SCENE_TIMEOUT = 60.0
"""Seconds for a problem's scene to be ingested."""


def cpu_model() -> str:
    """The CPU model from ``/proc/cpuinfo`` (`platform.processor` elsewhere)."""
    with contextlib.suppress(OSError):
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    return platform.processor() or 'unknown'


def process_cpu_seconds(pid: int) -> float:
    """User + system CPU time of a live process (all its threads), seconds; 0 if it is gone."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return 0.0
    fields = stat.rsplit(')', 1)[1].split()
    ticks = os.sysconf('SC_CLK_TCK')
    return (int(fields[11]) + int(fields[12])) / ticks


def child_pids(pid: int) -> list[int]:
    """The live processes whose parent is ``pid``."""
    children = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
        except OSError:
            continue
        if int(stat.rsplit(')', 1)[1].split()[1]) == pid:
            children.append(int(entry.name))
    return children


def _say(text: str) -> None:
    print(f'[bench_overhead] {text}', flush=True)


def _environment(domain_id: int, logs: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(logs),
        PYTHONUNBUFFERED='1',
    )
    return env


def _stop(process: subprocess.Popen[bytes], timeout: float = 20.0) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


def write_database(scenes: Sequence[Any], path: Path) -> None:
    """An object database with class ``ref<scene>_obj<id>`` for every object of the scenes."""
    from m4m_core.scene.object_classes import object_database_yaml

    path.write_text(object_database_yaml(scenes))


class _Bench:
    """The suite, the commander and the per-problem perception nodes."""

    def __init__(self, domain_id: int, logs: Path) -> None:
        self.domain_id = domain_id
        self.logs = logs
        self.env = _environment(domain_id, logs)
        self.processes: list[subprocess.Popen[bytes]] = []
        self.scene_msg: Any = None
        self.lock = threading.Lock()
        self._ingestion: subprocess.Popen[bytes] | None = None

    def _start(self, name: str, command: list[str]) -> subprocess.Popen[bytes]:
        with (self.logs / f'{name}.log').open('ab') as log:
            process = subprocess.Popen(command, env=self.env, stdout=log, stderr=subprocess.STDOUT)
        self.processes.append(process)
        return process

    def _node(self, node: str, *params: str) -> subprocess.Popen[bytes]:
        args = [item for p in params for item in ('-p', p)]
        command = [sys.executable, '-m', f'm4m_ros.nodes.{node}', '--ros-args', *args]
        return self._start(node, command)

    def stop(self, process: subprocess.Popen[bytes]) -> int:
        code = _stop(process)
        if process in self.processes:
            self.processes.remove(process)
        return code

    @contextlib.contextmanager
    def running(self) -> Iterator[_Bench]:
        import rclpy
        from m4m_msgs.msg import Scene as SceneMsg
        from rclpy.context import Context
        from rclpy.utilities import try_shutdown

        from m4m_ros.commander import M4MCommander
        from m4m_ros.qos import LATCHED

        suite_file = self.logs / 'suite.yaml'
        entries = []
        for item in SUITE:
            name, _, count = item.partition('*')
            entries.append({'name': name, 'count': int(count or 1)})
        suite_file.write_text(json.dumps({'nodes': entries}))
        self.suite = self._start(
            'suite', [sys.executable, '-m', 'm4m_ros.bringup', '--suite', str(suite_file)]
        )
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.commander = M4MCommander(node_name='bench_overhead', context=self.context)

        def on_scene(msg: Any) -> None:
            with self.lock:
                self.scene_msg = msg

        self.commander.node.create_subscription(
            SceneMsg, '/scene_ingestion/scene', on_scene, LATCHED
        )
        try:
            yield self
        finally:
            self.commander.close()
            try_shutdown(context=self.context)
            for process in reversed(list(self.processes)):
                self.stop(process)

    def wait_ready(self, timeout: float) -> str:
        """'' once the suite is discovered, else why not."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.suite.poll() is not None:
                return f'm4m_bringup exited with code {self.suite.returncode}'
            names = {name for name, _ in self.commander.node.get_service_names_and_types()}
            validators = [n for n in names if n.endswith('/validate')]
            if set(SERVICES) <= names and len(validators) >= VALIDATORS:
                break
            time.sleep(0.2)
        else:
            return f'the planning services were not discovered within {timeout:.0f} s'
        if not self.commander.wait_until_ready(max(end - time.monotonic(), 1.0)):
            return 'the Retrieve action server was not discovered'
        return ''

    def ingest(self, scene: Any, database: Path, timeout: float) -> Any:
        """Bring ``scene`` onto the scene topic; the ingested core scene, or None."""
        from m4m_ros.conversions import scene_from_msg

        ingestion = self._node(
            'scene_ingestion',
            f'object_database:={database}',
            f'ooi_id:={scene.ooi_id}',
            f"scene_name:='{scene.name}'",
        )
        publisher = self._node(
            'scene_publisher', f"scene:='{scene.name}'", f'object_database:={database}'
        )
        try:
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                with self.lock:
                    msg = self.scene_msg
                if msg is not None and msg.name == scene.name:
                    time.sleep(0.5)  # the planner's subscription gets it too
                    return scene_from_msg(msg)
                time.sleep(0.05)
            return None
        finally:
            self.stop(publisher)
            self._ingestion = ingestion

    def done_with_scene(self) -> None:
        """Stop the scene_ingestion of the last problem."""
        if self._ingestion is not None:
            self.stop(self._ingestion)
            self._ingestion = None

    def suite_cpu(self) -> float:
        """CPU time of the node processes so far (children of m4m_bringup), seconds."""
        return sum(process_cpu_seconds(pid) for pid in child_pids(self.suite.pid))

    def through_nodes(self, scene: Any, options: M4MOptions) -> tuple[float, float, Any, str]:
        """Wall time, CPU time, Retrieve result and error ('' on success) of one goal."""
        from m4m_msgs.action import Retrieve

        cpu = self.suite_cpu() + time.process_time()
        started = time.perf_counter()
        accepted = self.commander.retrieve(
            scene.ooi_id,
            algorithm=options.algorithm,
            budget=options.budget,
            seed=options.seed,
            execute=False,
        )
        finished = accepted and self.commander.wait(options.budget + 120.0)
        wall = time.perf_counter() - started
        cpu = self.suite_cpu() + time.process_time() - cpu
        result = self.commander.result()
        code, message = self.commander.last_error()
        if not finished or result is None:
            return wall, cpu, None, f'no result ({message or "timed out"})'
        if code != Retrieve.Result.SUCCESS:
            return wall, cpu, result, f'code {code}: {message}'
        return wall, cpu, result, ''


class InProcessPlanner:
    """`plan_m4m` with the planner node's per-call seeding, its planners kept like the nodes'.

    The retrieval, NGR, CBS and push planners are built once and reused for every problem (as
    arm_planner and mapf_planner keep theirs); the push validation (one simulator) is built per
    scene and reused for the runs of that scene (as sim_validator keeps one per scene).

    Args:
        options: the planning options.
    """

    def __init__(self, options: M4MOptions) -> None:
        self.options = options
        self._planners: M4MPorts | None = None
        self._scene: Scene | None = None
        self._ports: M4MPorts | None = None
        self._validations: list[PushValidation] = []

    def _ports_for(self, scene: Scene) -> M4MPorts:
        from m4m_core.wiring import default_ports

        if self._ports is None or scene != self._scene:
            fresh, validation = default_ports(scene, self.options)
            self._validations.append(validation)
            if self._planners is None:
                self._planners = fresh
            self._ports = dataclasses.replace(
                self._planners, push_validation=fresh.push_validation
            )
            self._scene = scene
        return self._ports

    def plan(self, scene: Scene) -> tuple[float, float, M4MResult]:
        """Wall time (s), CPU time of this process (s) and result of `plan_m4m`."""
        from m4m_core.planning.m4m.loop import plan_m4m

        ports = self._ports_for(scene)
        cpu = time.process_time()
        started = time.perf_counter()
        result = plan_m4m(scene, ports, self.options)
        wall = time.perf_counter() - started
        return wall, time.process_time() - cpu, result

    def close(self) -> None:
        """Close the simulators."""
        for validation in self._validations:
            validation.close()
        self._validations.clear()


def expected_scene(reference: Any, database_path: Path) -> Any:
    """The scene scene_ingestion makes of scene_publisher's detections of ``reference``."""
    from m4m_ros.nodes.scene_ingestion import SceneIngestionOptions, fuse_detections
    from m4m_ros.nodes.scene_publisher import ScenePublisherOptions, detections_of
    from m4m_ros.object_database import load_object_database

    database = load_object_database(database_path)
    publisher = ScenePublisherOptions(scene=reference.name)
    detections = detections_of(reference, database, publisher.frame_id, publisher.score)
    ingestion = SceneIngestionOptions(
        object_database=str(database_path), ooi_id=reference.ooi_id, scene_name=reference.name
    )
    return fuse_detections(detections, database, ingestion)


def _measure(
    bench: _Bench,
    local_planner: InProcessPlanner,
    problem: str,
    run: int,
    scene: Scene,
    options: M4MOptions,
) -> Measurement:
    from m4m_ros.conversions import plan_from_msg, statistics_from_msg

    in_wall, in_cpu, local = local_planner.plan(scene)
    nodes_wall, nodes_cpu, result, error = bench.through_nodes(scene, options)
    nodes_stats = M4MStats() if result is None else statistics_from_msg(result.statistics)
    comparison = PlanComparison(False, 'no plan through the nodes')
    if result is not None and not error:
        remote = plan_from_msg(result.plan)
        comparison = compare_plans(remote, local.plan)
        if remote.scene != scene.name:
            comparison = PlanComparison(False, f'the node planned on scene {remote.scene!r}')
    return Measurement(
        problem=problem,
        run=run,
        status=local.status.name,
        pushes=sum(1 for s in local.plan.steps if s.kind is StepKind.PUSH),
        in_process_wall=in_wall,
        in_process=local.stats,
        nodes_wall=nodes_wall,
        nodes=nodes_stats,
        comparison=comparison,
        in_process_cpu=in_cpu,
        nodes_cpu=nodes_cpu,
        error=error,
    )


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m m4m_ros.bench_overhead', description=__doc__.split('\n')[0]
    )
    parser.add_argument('--problems', required=True, help='comma-separated reference problem ids')
    parser.add_argument('--seed', type=int, default=0, help='planning seed (>= 0)')
    parser.add_argument('--budget', type=float, default=60.0, help='planning budget, s (> 0)')
    parser.add_argument('--runs', type=int, default=1, help='runs per problem (>= 1)')
    parser.add_argument('--warmup', type=int, default=1, help='untimed runs of the first problem')
    parser.add_argument('--out', type=Path, required=True, help='the Markdown report')
    parser.add_argument('--domain-id', type=int, default=DEFAULT_DOMAIN_ID, help='ROS_DOMAIN_ID')
    parser.add_argument(
        '--logs', type=Path, default=Path('out/bench_overhead'), help='node logs, suite file'
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and write the report (see the module docstring for exit codes)."""
    from m4m_core.scene.library import load_reference_scene

    arguments = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(arguments)
    if args.runs < 1 or args.warmup < 0:
        _say('--runs must be >= 1 and --warmup >= 0')
        return 2
    options = M4MOptions(budget=args.budget, seed=args.seed)
    problems = [p.strip() for p in args.problems.split(',') if p.strip()]
    references = [load_reference_scene(p) for p in problems]
    logs: Path = args.logs
    logs.mkdir(parents=True, exist_ok=True)
    database = (logs / 'objects.yaml').resolve()
    write_database(references, database)
    load_before = os.getloadavg()
    date = datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')
    measurements: list[Measurement] = []
    _say(f'starting {", ".join(SUITE)} on ROS_DOMAIN_ID={args.domain_id}; logs in {logs}')
    local_planner = InProcessPlanner(options)
    with _Bench(args.domain_id, logs).running() as bench, contextlib.closing(local_planner):
        problem = bench.wait_ready(STARTUP_TIMEOUT)
        if problem:
            _say(f'the suite failed to start: {problem}; see {logs}')
            return 2
        for index, (name, reference) in enumerate(zip(problems, references, strict=True)):
            scene = expected_scene(reference, database)
            ingested = bench.ingest(scene, database, SCENE_TIMEOUT)
            if ingested is None or ingested != scene:
                what = 'not ingested' if ingested is None else 'ingested differently'
                _say(f'problem {name}: the scene was {what}; see {logs}')
                return 2
            for _ in range(args.warmup if index == 0 else 0):
                _say(f'warm-up on {name}')
                _measure(bench, local_planner, name, -1, scene, options)
            for run in range(args.runs):
                m = _measure(bench, local_planner, name, run, scene, options)
                measurements.append(m)
                _say(
                    f'{name} run {run}: {m.status}, in-process {m.in_process_wall:.3f} s, '
                    f'nodes {m.nodes_wall:.3f} s; CPU {m.in_process_cpu:.2f} / '
                    f'{m.nodes_cpu:.2f} s; plans equal {m.comparison.equal} '
                    f'{m.comparison.difference}{m.error}'
                )
            bench.done_with_scene()
    machine = Machine(
        uname=' '.join(platform.uname()[i] for i in (0, 2, 3, 4)),
        cpu=cpu_model(),
        cores=os.cpu_count() or 0,
        date=date,
        load_before=load_before,
        load_after=os.getloadavg(),
    )
    command = shlex.join(['python', '-m', 'm4m_ros.bench_overhead', *arguments])
    report = format_report(measurements, machine, command, options)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(report)
    _say(f'report written to {args.out}')
    print(report, flush=True)
    return 0 if all(m.ok for m in measurements) else 1


if __name__ == '__main__':
    raise SystemExit(main())
