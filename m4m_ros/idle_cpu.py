"""Idle CPU of the node suite: every node of the default suite, no goal, CPU time from /proc.

    python -m m4m_ros.idle_cpu [--seconds 60] [--settle 20] [--domain-id 103]
        [--out bench/results/idle_cpu/]

starts ``m4m_bringup`` (the default suite `m4m_ros.bringup.DEFAULT_SUITE`, each node with
its parameter file) plus a ``scene_publisher`` at 1 Hz for the first scene (so ``sim_pr2`` has
a scene; the publisher is not counted), waits ``--settle`` seconds, then reads the user +
system CPU seconds of bringup and each of its node processes from ``/proc/<pid>/stat`` at the
start and end of ``--seconds``, and writes the per-node and total share of one core and the
measured ``/joint_states`` rate to ``README.md`` in ``--out``. With ``--execute OBJECT_ID`` it
then sends a Retrieve goal with execution for that object (through `m4m_ros.commander`) and also
reports the ``/joint_states`` rate while the plan executes (mean, and the slowest 1 s window).
Exit code 0 if the total is at most ``--bound`` percent of a core.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import re
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from m4m_ros.bench_overhead import child_pids
from m4m_ros.bringup import DEFAULT_SUITE
from m4m_ros.measure import NodeProcesses, process_cpu_seconds, setup_lines


def _node_name(pid: int) -> str:
    """The node name of a suite process: its ``__node:=`` remap, else its module."""
    try:
        argv = Path(f'/proc/{pid}/cmdline').read_bytes().decode().split('\0')
    except OSError:
        return str(pid)
    for arg in argv:
        if arg.startswith('__node:='):
            return arg.removeprefix('__node:=')
    found = re.search(r'm4m_ros\.nodes\.(\w+)', ' '.join(argv))
    return found.group(1) if found else ' '.join(argv[1:3])


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m m4m_ros.idle_cpu', description='CPU use of the idle node suite'
    )
    parser.add_argument('--seconds', type=float, default=60.0, help='measured time, s')
    parser.add_argument('--settle', type=float, default=20.0, help='seconds before measuring')
    parser.add_argument('--bound', type=float, default=10.0, help='allowed total, % of a core')
    parser.add_argument('--domain-id', type=int, default=103, help='ROS_DOMAIN_ID')
    parser.add_argument(
        '--out', type=Path, default=Path('bench/results/idle_cpu'), help='output folder'
    )
    parser.add_argument('--execute', type=int, metavar='OBJECT_ID', help='then retrieve it')
    parser.add_argument('--budget', type=float, default=120.0, help='planning budget, s')
    return parser


class _RateProbe:
    """Counts ``/joint_states`` messages in this process (its own context on the domain)."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('idle_cpu_probe', context=self.context)
        self.count = 0
        self.arrivals: list[float] = []
        self.node.create_subscription(JointState, '/joint_states', self._on_state, 50)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on_state(self, _msg: object) -> None:
        self.count += 1
        self.arrivals.append(time.monotonic())

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        with contextlib.suppress(ExternalShutdownException):
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.1)

    def close(self) -> None:
        self.context.try_shutdown()
        self.thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations


def _execute(probe: _RateProbe, args: argparse.Namespace) -> list[str]:
    """Retrieve ``args.execute`` with execution; report lines on /joint_states meanwhile."""
    from m4m_msgs.action import Retrieve

    from m4m_ros.commander import M4MCommander

    commander = M4MCommander(node_name='idle_cpu_commander', context=probe.context)
    try:
        if not commander.retrieve(args.execute, budget=args.budget, execute=True, timeout=60.0):
            return [f'Retrieve goal not accepted: {commander.last_error()}', '']
        begin: float | None = None
        deadline = time.monotonic() + args.budget + 600.0
        while not commander.is_task_complete() and time.monotonic() < deadline:
            feedback = commander.feedback()
            executing = (
                feedback is not None and feedback.phase == Retrieve.Feedback.PHASE_EXECUTION
            )
            if begin is None and executing:
                begin = time.monotonic()
            time.sleep(0.05)
        end = time.monotonic()
        code, message = commander.last_error()
    finally:
        commander.close()
    if begin is None:
        return [f'The plan was not executed: code {code}: {message}', '']
    times = [t for t in probe.arrivals if begin + 0.5 <= t <= end - 0.5]
    if len(times) < 2:
        return [f'No /joint_states during the execution (code {code}: {message})', '']
    mean = (len(times) - 1) / (times[-1] - times[0])
    windows = [
        sum(1 for t in times if w <= t < w + 1.0)
        for w in [times[0] + k for k in range(int(times[-1] - times[0]))]
    ]
    outcome = 'succeeded' if code == 0 else f'ended with code {code}: {message}'
    return [
        f'/joint_states while a plan executes (Retrieve object {args.execute} with execution, '
        f'{outcome}; {times[-1] - times[0]:.1f} s of execution): mean {mean:.1f} Hz, slowest '
        f'1 s window {min(windows, default=0)} messages (configured 50 Hz).',
        '',
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """Measure; 0 if the idle suite stayed within the bound."""
    args = _parser().parse_args(argv)
    started = datetime.datetime.now(datetime.UTC)
    argv_line = ['m4m_ros.idle_cpu', *(sys.argv[1:] if argv is None else argv)]
    setup = setup_lines(started, argv_line)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    nodes = NodeProcesses(args.domain_id, Path(tempfile.mkdtemp(prefix='m4m_idle_')))
    with (nodes.logs / 'm4m_bringup.log').open('ab') as log:
        bringup = subprocess.Popen(
            [sys.executable, '-m', 'm4m_ros.bringup'],
            env=nodes.env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    nodes.processes['m4m_bringup'] = bringup
    nodes.start('scene_publisher', 'm4m_ros.nodes.scene_publisher', ['-p', 'rate:=1.0'])
    probe = _RateProbe(args.domain_id)
    try:
        time.sleep(args.settle)
        if nodes.dead():
            print(f'nodes died: {nodes.dead()}; see {nodes.logs}', file=sys.stderr)
            return 2
        pids = {'m4m_bringup': bringup.pid}
        pids.update({_node_name(pid): pid for pid in child_pids(bringup.pid)})
        before = {name: process_cpu_seconds(pid) for name, pid in pids.items()}
        count0, t0 = probe.count, time.monotonic()
        time.sleep(args.seconds)
        after = {name: process_cpu_seconds(pid) for name, pid in pids.items()}
        count1, t1 = probe.count, time.monotonic()
        executed = _execute(probe, args) if args.execute is not None else []
        dead = nodes.dead()
    finally:
        probe.close()
        nodes.stop()
    if dead:
        print(f'nodes died: {dead}; see {nodes.logs}', file=sys.stderr)
        return 2
    wall = t1 - t0
    shares = {name: 100.0 * (after[name] - before[name]) / wall for name in pids}
    total = sum(shares.values())
    rate = (count1 - count0) / wall
    ok = total <= args.bound
    lines = [
        '# Idle CPU of the node suite',
        '',
        *setup,
        f'- Suite: {", ".join(DEFAULT_SUITE)} (parameter files of config/), no goal; a '
        f'scene_publisher at 1 Hz gives sim_pr2 its scene (not counted); {args.settle:g} s to '
        f'settle, then {wall:.1f} s measured (user + system CPU from /proc/<pid>/stat)',
        '',
        '| node | CPU, % of one core |',
        '|---|---|',
        *(f'| {name} | {share:.2f} |' for name, share in shares.items()),
        f'| **total** | **{total:.2f}** |',
        '',
        f'/joint_states while idle: {rate:.1f} Hz (configured 50 Hz).',
        '',
        *executed,
        f'Verdict: {"within" if ok else "over"} the bound of {args.bound:g} % of one core.',
        '',
    ]
    text = '\n'.join(lines)
    (out / 'README.md').write_text(text)
    print(text)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
