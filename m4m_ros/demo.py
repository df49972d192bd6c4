"""The ``make demo`` job: the whole suite on loopback, a replayed bag, a retrieval executed.

    python -m m4m_ros.demo [--bag DIR] [--out out/demo] [--budget S] [--seed N]
                           [--domain-id ID] [--real-time-factor F]

1. Starts scene_ingestion, arm_planner, mapf_planner, sim_validator ×2, planner, executor and
   sim_pr2 (which takes its scene from the ingested scene topic) with the project's bring-up
   runner (``m4m_bringup``), on its own ``ROS_DOMAIN_ID`` with discovery limited to localhost.
2. Records detections, the ingested scene, the planner's markers, the arm commands,
   ``/joint_states`` and sim_pr2's status into ``<out>/run_mcap`` (``m4m_bag_record``, MCAP).
3. Replays the shipped perception bag of reference problem 100013 (``m4m_bag_play``), in which
   M4M pushes at least two objects out of the way before the retrieval (measurements in the
   bag folder's README); a bag folder ``scene_<id>`` names the scene ``<id>``.
4. Sends a Retrieve goal with ``execute: true`` through `M4MCommander`, prints its feedback,
   and lets sim_pr2 execute the plan.
5. Stops the suite, then writes into ``<out>``: ``plan.json``; the paper's Figure 2 sequence
   (``00_initial.png``, one ``NN_push_<id>.png`` per push, ``NN_retrieval.png``), drawn on the
   scenes of a PyBullet replay of the executed plan; the Figure 4 style ``ngr_mapf.png`` from
   the planner's markers; ``execution.gif``, the replay filmed from behind the PR2, a frame
   every 0.5 simulated s; ``solution.png``, every step's grasp-frame path on the scene
   (`m4m_core.render.execution`); and ``summary.json`` (the scene, the outcome, the files).
6. Prints an outcome table: scene, seed, pushes, objects pushed, planning time, execution
   outcome, violations, files.

Exit code 0 only if sim_pr2 reports the object retrieved and no constraint was violated.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from m4m_core.plan.model import Plan, StepKind
from m4m_core.render.execution import Region, write_execution_pictures
from m4m_core.scene.model import Scene

DEFAULT_BAG = Path(__file__).resolve().parent / 'data' / 'bags' / 'scene_100013'
SUITE = (
    'scene_ingestion',
    'arm_planner',
    'mapf_planner',
    'sim_validator*2',
    'planner',
    'executor',
    'sim_pr2',
    'robot_state',
)
RECORDED = (
    '/detections',
    '/scene_ingestion/scene',
    '/planner/markers',
    '/r_arm_controller/joint_trajectory',
    '/joint_states',
    '/sim_pr2/status',
)
DEFAULT_DOMAIN_ID = 42
STARTUP = 8.0
"""Seconds for the nodes to start and discover each other."""
GOAL_MARGIN = 240.0
"""Seconds the Retrieve goal may run beyond the planning budget (execution) before it is
cancelled."""
GIF_FPS = 4.0
"""Frames a second of ``execution.gif``; a frame every 0.5 simulated s plays it at 2x."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='m4m_demo', description=__doc__.split('\n')[0])
    parser.add_argument('--bag', type=Path, default=DEFAULT_BAG, help='perception bag to replay')
    parser.add_argument('--out', type=Path, default=Path('out/demo'), help='output folder')
    parser.add_argument('--budget', type=float, default=120.0, help='planning budget, s (> 0)')
    parser.add_argument('--seed', type=int, default=0, help='planning seed (>= 0)')
    parser.add_argument('--domain-id', type=int, default=DEFAULT_DOMAIN_ID, help='ROS_DOMAIN_ID')
    parser.add_argument(
        '--real-time-factor', type=float, default=2.0, help="sim_pr2's speed-up (> 0)"
    )
    return parser


def _environment(args: argparse.Namespace, logs: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(args.domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(logs),
        PYTHONUNBUFFERED='1',
    )
    return env


def scene_id_of(bag: Path) -> str:
    """The scene a bag folder ``scene_<id>`` holds (``<id>``); '' for other names."""
    name = bag.resolve().name
    return name.removeprefix('scene_') if name.startswith('scene_') else ''


def _suite_entries(real_time_factor: float, scene_name: str) -> list[dict[str, Any]]:
    """The bring-up suite: `SUITE`, sim_pr2 at ``real_time_factor``, the scene ``scene_name``."""
    entries: list[dict[str, Any]] = []
    for item in SUITE:
        name, _, count = item.partition('*')
        entry: dict[str, Any] = {'name': name, 'count': int(count or 1)}
        if name == 'sim_pr2':
            entry['args'] = ['--ros-args', '-p', f'real_time_factor:={real_time_factor}']
        if name == 'scene_ingestion' and scene_name:
            entry['args'] = ['--ros-args', '-p', f"scene_name:='{scene_name}'"]
        entries.append(entry)
    return entries


def _stop(process: subprocess.Popen[bytes], timeout: float = 20.0) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


def _say(text: str) -> None:
    print(f'[demo] {text}', flush=True)


def _replayed(replay: dict[str, Any] | None) -> str:
    """The PyBullet replay's own outcome (its physics can part from sim_pr2's on contacts)."""
    if replay is None:
        return '-'
    outcome = 'retrieved' if replay['retrieved'] else 'not retrieved'
    return f'{outcome}, {replay["violations"]} violation(s), {replay["frames"]} frames'


def _table(summary: dict[str, Any]) -> str:
    """The outcome as a two-column text table."""
    planning = summary.get('planning_time')
    rows = [
        ('scene', summary.get('scene') or '?'),
        ('seed', str(summary.get('seed'))),
        ('pushes', str(summary.get('pushes', '-'))),
        ('objects pushed', ', '.join(str(i) for i in summary.get('objects_pushed', [])) or '-'),
        ('planning time', '-' if planning is None else f'{planning:.1f} s'),
        ('execution', summary.get('outcome') or f'failed: {summary.get("error", "?")}'),
        ('violations', str(len(summary.get('violations', [])))),
        ('replay (GIF)', _replayed(summary.get('replay'))),
        ('wall time', f'{summary.get("wall_time", 0.0):.1f} s'),
        ('files', '\n'.join(Path(f).name for f in summary.get('files', [])) or '-'),
    ]
    width = max(len(k) for k, _ in rows)
    lines = []
    for key, value in rows:
        first, *rest = value.split('\n')
        lines.append(f'  {key:<{width}}  {first}')
        lines.extend(f'  {"":<{width}}  {more}' for more in rest)
    return '\n'.join(lines)


Executed = tuple[Scene, Plan, Region | None]
"""The scene, the plan sent to the executor and the planner's NGR and MAPF paths."""


def _retrieve(args: argparse.Namespace, out: Path) -> tuple[dict[str, Any], Executed | None]:
    """Wait for the scene, run the Retrieve goal with the commander; the summary and the plan."""
    import rclpy
    from m4m_msgs.action import Retrieve
    from m4m_msgs.msg import Scene as SceneMsg
    from rclpy.context import Context
    from rclpy.utilities import try_shutdown
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from m4m_core.plan.io import write_plan
    from m4m_ros.commander import M4MCommander
    from m4m_ros.conversions import plan_from_msg, scene_from_msg
    from m4m_ros.markers import region_from_markers
    from m4m_ros.qos import LATCHED

    context = Context()
    rclpy.init(context=context, domain_id=args.domain_id)
    commander = M4MCommander(context=context)
    state: dict[str, Any] = {}
    executed: Executed | None = None
    lock = threading.Lock()

    def on_scene(msg: SceneMsg) -> None:
        # The latest scene until the goal is sent: the one the planner plans on (sim_pr2's
        # object poses come back through scene_ingestion as new scenes).
        with lock:
            if 'goal_sent' not in state:
                state['scene'] = msg

    def on_status(msg: String) -> None:
        with lock:
            state['status'] = json.loads(msg.data)

    def on_markers(msg: MarkerArray) -> None:
        with lock:
            state['markers'] = msg

    node = commander.node
    node.create_subscription(SceneMsg, '/scene_ingestion/scene', on_scene, LATCHED)
    node.create_subscription(String, '/sim_pr2/status', on_status, LATCHED)
    node.create_subscription(MarkerArray, '/planner/markers', on_markers, LATCHED)
    try:
        end = time.monotonic() + 60.0
        while 'scene' not in state and time.monotonic() < end:
            time.sleep(0.1)
        if 'scene' not in state:
            return {'ok': False, 'error': 'no scene was ingested from the bag'}, None
        if not commander.wait_until_ready(30.0):
            return {'ok': False, 'error': 'the planner did not come up'}, None
        with lock:
            state['goal_sent'] = True
            scene = scene_from_msg(state['scene'])
        _say(f'scene {scene.name}: {len(scene.movables)} movables, OoI {scene.ooi_id}')
        commander.retrieve(scene.ooi_id, budget=args.budget, seed=args.seed, execute=True)
        last = None
        deadline = time.monotonic() + args.budget + GOAL_MARGIN
        while not commander.wait(0.5):
            if time.monotonic() > deadline:
                commander.cancel()
                break
            feedback = commander.feedback()
            if feedback is not None and feedback.phase != last:
                last = feedback.phase
                _say(
                    f'{feedback.phase}: iteration {feedback.iteration}, '
                    f'{feedback.elapsed:.1f} s, {feedback.pushes_committed} push(es)'
                )
        result = commander.result()
        code, message = commander.last_error()
        if result is None:
            code = Retrieve.Result.INTERNAL_ERROR
            message = f'the Retrieve goal did not end within {args.budget + GOAL_MARGIN:.0f} s'
        time.sleep(1.0)  # the last status of sim_pr2
        with lock:
            status = dict(state.get('status', {}))
            markers = state.get('markers')
        summary: dict[str, Any] = {
            'scene': scene.name,
            'error_code': code,
            'error_message': message,
            'seed': args.seed,
            'budget': args.budget,
        }
        violations = status.get('violations', [])
        summary['retrieved'] = bool(status.get('retrieved', False))
        summary['violations'] = violations
        summary['ok'] = code == 0 and summary['retrieved'] and not violations
        failure = f'failed: {message}' if message else 'failed: not retrieved'
        summary['outcome'] = 'retrieved' if summary['ok'] else failure
        if result is not None:
            stats = result.statistics
            summary.update(
                pushes=sum(1 for s in result.plan.steps if s.kind == 0),
                planning_time=stats.planning_time,
                simulation_time=stats.simulation_time,
                retrieval_time=stats.retrieval_time,
                mapf_time=stats.mapf_time,
                push_planning_time=stats.push_planning_time,
                iterations=stats.iterations,
                pushes_simulated=stats.pushes_simulated,
            )
            if result.plan.steps:
                plan = plan_from_msg(result.plan)
                write_plan(plan, out / 'plan.json')
                summary['objects_pushed'] = [
                    s.object_id for s in plan.steps if s.kind is StepKind.PUSH
                ]
                region = None if markers is None else region_from_markers(markers)
                executed = (scene, plan, region)
        return summary, executed
    finally:
        commander.close()
        try_shutdown(context=context)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; 0 if the object was retrieved with no violation."""
    args = _parser().parse_args(argv)
    out: Path = args.out
    record_dir = out / 'run_mcap'
    logs = out / 'logs'
    logs.mkdir(parents=True, exist_ok=True)
    if record_dir.exists():
        import shutil

        shutil.rmtree(record_dir)
    env = _environment(args, logs)
    python = sys.executable
    suite_file = out / 'suite.yaml'
    entries = _suite_entries(args.real_time_factor, scene_id_of(args.bag))
    suite_file.write_text(json.dumps({'nodes': entries}, indent=1))
    _say(f'starting the suite on ROS_DOMAIN_ID={args.domain_id} (localhost only)')
    with (logs / 'suite.log').open('wb') as suite_log:
        suite = subprocess.Popen(
            [python, '-m', 'm4m_ros.bringup', '--suite', str(suite_file)],
            env=env,
            stdout=suite_log,
            stderr=subprocess.STDOUT,
        )
    processes = [suite]
    started = time.monotonic()
    try:
        time.sleep(STARTUP)
        if suite.poll() is not None:
            _say(f'the suite failed to start; see {logs / "suite.log"}')
            return 1
        with (logs / 'record.log').open('wb') as record_log:
            recorder = subprocess.Popen(
                [python, '-m', 'm4m_ros.bags.record', str(record_dir), '--topics', *RECORDED],
                env=env,
                stdout=record_log,
                stderr=subprocess.STDOUT,
            )
        processes.append(recorder)
        _say(f'replaying {args.bag}')
        replay = subprocess.run(
            [python, '-m', 'm4m_ros.bags.replay', str(args.bag), '--wait-for-subscribers', '15'],
            env=env,
            capture_output=True,
            check=False,
        )
        if replay.returncode != 0:
            _say(f'bag replay failed: {replay.stderr.decode()[-500:]}')
            return 1
        summary, executed = _retrieve(args, out)
    finally:
        for process in reversed(processes):
            _stop(process)
    if executed is not None:
        _say('replaying the plan in PyBullet for the figures and the GIF')
        began = time.monotonic()
        scene, plan, region = executed
        files, again = write_execution_pictures(scene, plan, out, region, fps=GIF_FPS)
        summary['render_time'] = time.monotonic() - began
        summary['replay'] = {
            'retrieved': again.retrieved,
            'violations': len(again.violations),
            'frames': len(again.frames),
        }
        summary['files'] = [str(out / 'plan.json'), *(str(f) for f in files)]
    summary.setdefault('scene', scene_id_of(args.bag))
    summary.setdefault('seed', args.seed)
    summary['wall_time'] = time.monotonic() - started
    summary['recording'] = str(record_dir)
    (out / 'summary.json').write_text(json.dumps(summary, indent=1))
    verdict = 'SUCCESS' if summary.get('ok') else 'FAILED'
    _say(
        f'{verdict}: code {summary.get("error_code")} {summary.get("error_message", "")}; '
        f'pushes {summary.get("pushes")}, planning {summary.get("planning_time", 0.0):.1f} s, '
        f'simulation {summary.get("simulation_time", 0.0):.1f} s, retrieved '
        f'{summary.get("retrieved")}, violations {len(summary.get("violations", []))}'
    )
    _say(f'outputs in {out}')
    print(_table(summary), flush=True)
    return 0 if summary.get('ok') else 1


if __name__ == '__main__':
    raise SystemExit(main())
