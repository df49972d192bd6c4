"""m4m_bringup: node selection, restart policies, launch commands, and real processes (death
report, restart with back-off, restarts running out, Ctrl-C)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

import rclpy
from m4m_msgs.action import Retrieve
from m4m_msgs.msg import Scene as SceneMsg
from rclpy.context import Context

from m4m_core.scene.library import load_reference_scene
from m4m_ros.bringup import (
    DEFAULT_SUITE,
    NodeSpec,
    PolicyOverrides,
    SuiteError,
    load_suite,
    main,
    module_exists,
    parse_nodes,
    plan_launches,
    select_specs,
)
from m4m_ros.commander import M4MCommander
from m4m_ros.conversions import scene_to_msg
from m4m_ros.qos import LATCHED
from m4m_ros.supervisor import MAX_RESTART_DELAY, RestartPolicy

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
DOMAIN = 12  # distinct per ROS test module (see test/ros/README.md)
TIMEOUT = 20.0


def test_node_lists_and_defaults() -> None:
    assert parse_nodes('scene_ingestion, sim_validator*3') == [
        NodeSpec('scene_ingestion'),
        NodeSpec('sim_validator', 3),
    ]
    with pytest.raises(SuiteError, match="instance count 'x'"):
        parse_nodes('sim_validator*x')
    with pytest.raises(SuiteError, match='count must be >= 1'):
        parse_nodes('sim_validator*0')
    defaults = select_specs(None, None)
    listed = parse_nodes(','.join(DEFAULT_SUITE))
    assert defaults == [s for s in listed if module_exists(s)]
    assert NodeSpec('scene_ingestion') in defaults


def test_instances_get_names_and_their_own_parameter_files(tmp_path: Path) -> None:
    launches = plan_launches(parse_nodes('scene_publisher*2'), REPO / 'config', tmp_path)
    assert [launch.instance for launch in launches] == ['scene_publisher_1', 'scene_publisher_2']
    command = launches[1].command
    assert command[command.index('-r') + 1] == '__node:=scene_publisher_2'
    params = yaml.safe_load(Path(command[command.index('--params-file') + 1]).read_text())
    assert params['/**']['ros__parameters']['rate'] == 5.0
    with pytest.raises(SuiteError, match=r"no node module for \['no_such_node'\]"):
        plan_launches([NodeSpec('no_such_node')], REPO / 'config', tmp_path)


def test_validators_restart_by_default_and_the_suite_file_and_command_line_decide(
    tmp_path: Path,
) -> None:
    specs = parse_nodes('planner,sim_validator*2')
    launches = plan_launches(specs, REPO / 'config', tmp_path)
    assert [(launch.instance, launch.policy.restart) for launch in launches] == [
        ('planner', False),
        ('sim_validator_1', True),
        ('sim_validator_2', True),
    ]
    assert launches[1].policy == RestartPolicy(True, 5, 1.0)
    suite = tmp_path / 'suite.yaml'
    suite.write_text(
        yaml.safe_dump(
            {
                'nodes': [
                    {'name': 'planner', 'restart': True, 'max_restarts': 2, 'restart_delay': 0.5},
                    {'name': 'sim_validator', 'count': 2, 'restart': False},
                ]
            }
        )
    )
    planner, validator = load_suite(suite)
    assert planner.policy() == RestartPolicy(True, 2, 0.5)
    assert not validator.policy().restart
    everything = PolicyOverrides(frozenset({'all'}), frozenset(), max_restarts=7, delay=0.25)
    assert validator.policy(everything) == RestartPolicy(True, 7, 0.25)
    assert not planner.policy(PolicyOverrides(restart_off=frozenset({'planner'}))).restart
    # --nodes keeps the suite file's policy of a node it names
    assert select_specs('planner', suite)[0].policy() == planner.policy()
    assert RestartPolicy(True, 9, 1.0).backoff(3) == 8.0
    assert RestartPolicy(True, 9, 1.0).backoff(8) == MAX_RESTART_DELAY


@pytest.mark.parametrize(
    ('entry', 'message'),
    [
        ({'restart': 'yes'}, 'field restart: must be true or false'),
        ({'max_restarts': 1.5}, 'field max_restarts: must be an integer'),
        ({'max_restarts': -1}, 'max_restarts must be >= 0'),
        ({'restart_delay': 'soon'}, 'field restart_delay: must be a number of seconds'),
        ({'restart_delay': -2.0}, 'restart_delay must be a number of seconds >= 0'),
    ],
)
def test_bad_restart_fields_are_named(
    tmp_path: Path, entry: dict[str, object], message: str
) -> None:
    suite = tmp_path / 'suite.yaml'
    suite.write_text(yaml.safe_dump({'nodes': [{'name': 'planner', **entry}]}))
    with pytest.raises(SuiteError, match=rf'nodes\[0\].*{message}'):
        load_suite(suite)


def test_restart_options_name_started_nodes(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['--nodes', 'planner', '--restart', 'mapf_planner', '--list']) == 2
    assert "not started: ['mapf_planner']" in capsys.readouterr().err
    assert main(['--nodes', 'planner', '--max-restarts', '-1', '--list']) == 2
    assert '--max-restarts must be >= 0' in capsys.readouterr().err
    assert main(['--nodes', 'planner,sim_validator', '--restart', 'planner', '--list']) == 0
    listed = capsys.readouterr().out
    assert 'planner (restart up to 5x, first after 1 s)' in listed
    assert 'sim_validator (restart up to 5x, first after 1 s)' in listed


def _env(tmp_path: Path) -> dict[str, str]:
    return dict(
        os.environ,
        ROS_DOMAIN_ID=str(DOMAIN),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(tmp_path / 'log'),
    )


def _bringup(tmp_path: Path, *args: str) -> tuple[subprocess.Popen[bytes], Path]:
    log = tmp_path / 'bringup.log'
    with log.open('wb') as out:
        process = subprocess.Popen(
            [str(BIN / 'm4m_bringup'), *args],
            env=_env(tmp_path),
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    return process, log


def _wait_for(condition: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def _pids(log: Path) -> dict[str, int]:
    return {m[0]: int(m[1]) for m in re.findall(r'started (\w+) \(pid (\d+)\)', log.read_text())}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _running_both(log: Path) -> bool:
    text = log.read_text()
    return (
        'waiting for detections' in text
        and re.search(r'publishing \d+ detections', text) is not None
    )


def test_a_dying_node_is_reported_and_the_rest_stopped(tmp_path: Path) -> None:
    nodes = ('--nodes', 'scene_ingestion,scene_publisher')
    process, log = _bringup(tmp_path, *nodes, '--startup-grace', '0.5')
    try:
        assert _wait_for(lambda: _running_both(log)), log.read_text()
        pids = _pids(log)
        os.kill(pids['scene_publisher'], signal.SIGKILL)
        code = process.wait(timeout=TIMEOUT)
    finally:
        process.kill()
    text = log.read_text()
    assert code == 1, text
    assert re.search(r'scene_publisher died after [\d.]+ s \(exit code -9\)', text), text
    assert 'scene_ingestion' not in text.split('died')[1].split('\n')[0]
    assert not _alive(pids['scene_ingestion'])


def test_a_node_with_restarts_is_restarted_until_they_run_out(tmp_path: Path) -> None:
    nodes = ('--nodes', 'scene_ingestion,scene_publisher', '--restart', 'scene_publisher')
    limits = ('--max-restarts', '1', '--restart-delay', '0.5', '--startup-grace', '0.5')
    process, log = _bringup(tmp_path, *nodes, *limits)
    try:
        assert _wait_for(lambda: _running_both(log)), log.read_text()
        first = _pids(log)
        os.kill(first['scene_publisher'], signal.SIGKILL)
        assert _wait_for(lambda: 'restarted scene_publisher (pid' in log.read_text())
        assert process.poll() is None
        assert _alive(first['scene_ingestion'])
        text = log.read_text()
        assert re.search(r'scene_publisher died after [\d.]+ s \(exit code -9\)', text), text
        assert 'restarting scene_publisher in 0.5 s (restart 1 of 1)' in text
        second = int(re.findall(r'restarted scene_publisher \(pid (\d+)\)', text)[0])
        assert second != first['scene_publisher']
        assert _wait_for(lambda: len(re.findall(r'publishing \d+ det', log.read_text())) >= 2)
        os.kill(second, signal.SIGKILL)
        code = process.wait(timeout=TIMEOUT)
    finally:
        process.kill()
    text = log.read_text()
    assert code == 1, text
    assert 'scene_publisher used all 1 restarts' in text
    assert not _alive(first['scene_ingestion'])


class _Goal:
    """The planning nodes under bring-up, a commander, and a level-3 goal it runs."""

    def __init__(self, tmp_path: Path) -> None:
        nodes = 'arm_planner,mapf_planner,sim_validator*2,planner'
        self.process, self.log = _bringup(tmp_path, '--nodes', nodes)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.commander = M4MCommander(context=self.context)

    def start(self) -> None:
        scenes = self.commander.node.create_publisher(SceneMsg, '/scene_ingestion/scene', LATCHED)
        scene = load_reference_scene('300000')
        assert self.commander.wait_until_ready(30.0), self.log.read_text()
        assert _wait_for(lambda: self.log.read_text().count('serving') >= 5, 60.0)
        scenes.publish(scene_to_msg(scene))
        time.sleep(1.0)
        assert self.commander.retrieve(scene.ooi_id, budget=60.0, seed=0, execute=False)
        time.sleep(3.0)
        assert not self.commander.is_task_complete()

    def close(self) -> None:
        self.commander.close()
        rclpy.try_shutdown(context=self.context)  # type: ignore[attr-defined]  # rclpy re-exports try_shutdown implicitly (no __all__)
        self.process.kill()


def test_a_teardown_during_a_goal_answers_it_with_a_code(tmp_path: Path) -> None:
    """The arm_planner (not restarted) dies while the planner plans a level-3 scene."""
    goal = _Goal(tmp_path)
    try:
        goal.start()
        os.kill(_pids(goal.log)['arm_planner'], signal.SIGKILL)
        assert _wait_for(goal.commander.is_task_complete, 15.0), goal.log.read_text()
        code = goal.process.wait(timeout=TIMEOUT)
    finally:
        goal.close()
    text = goal.log.read_text()
    assert code == 1, text
    assert re.search(r'arm_planner died after [\d.]+ s \(exit code -9\)', text), text
    error, message = goal.commander.last_error()
    assert error == Retrieve.Result.NODE_UNAVAILABLE, (error, message)
    assert 'shutting down' in message
    assert 'InvalidHandle' not in text and 'planner exited with code' not in text, text


def test_a_killed_planner_fails_its_goal_in_the_commander(tmp_path: Path) -> None:
    """No result can come: the commander gives up once DDS has dropped the action server."""
    goal = _Goal(tmp_path)
    try:
        goal.start()
        os.kill(_pids(goal.log)['planner'], signal.SIGKILL)
        assert goal.process.wait(timeout=TIMEOUT) == 1
        # Fast DDS drops a killed participant when its lease (20 s) runs out.
        assert _wait_for(goal.commander.is_task_complete, 40.0)
    finally:
        goal.close()
    error, message = goal.commander.last_error()
    assert error == Retrieve.Result.NODE_UNAVAILABLE, (error, message)
    assert 'went away' in message


def test_ctrl_c_stops_every_node_cleanly(tmp_path: Path) -> None:
    process, log = _bringup(tmp_path, '--nodes', 'scene_ingestion,scene_publisher')
    try:
        assert _wait_for(lambda: _running_both(log)), log.read_text()
        pids = _pids(log)
        process.send_signal(signal.SIGINT)
        code = process.wait(timeout=TIMEOUT)
    finally:
        process.kill()
    assert code == 0, log.read_text()
    assert 'shutting down' in log.read_text()
    assert not any(_alive(pid) for pid in pids.values())


def test_a_node_that_cannot_start_is_named_with_its_output(tmp_path: Path) -> None:
    suite = tmp_path / 'suite.yaml'
    suite.write_text(
        yaml.safe_dump(
            {
                'nodes': [
                    {'name': 'scene_ingestion'},
                    {
                        'name': 'scene_publisher',
                        'args': ['--ros-args', '-p', 'scene:=/no/such/scene.yaml'],
                    },
                ]
            }
        )
    )
    process, log = _bringup(tmp_path, '--suite', str(suite), '--startup-grace', '15')
    try:
        code = process.wait(timeout=TIMEOUT)
    finally:
        process.kill()
    text = log.read_text()
    assert code == 1, text
    assert 'scene_publisher failed to start (exit code 1)' in text
    report = text.split('failed to start')[1]
    assert 'cannot start' in report and '/no/such/scene.yaml' in report
