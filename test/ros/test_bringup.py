"""m4m_bringup: node selection, launch commands, and real processes (death report, Ctrl-C)."""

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

from m4m_ros.bringup import (
    DEFAULT_SUITE,
    NodeSpec,
    SuiteError,
    module_exists,
    parse_nodes,
    plan_launches,
    select_specs,
)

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
    process, log = _bringup(tmp_path, '--suite', str(suite))
    try:
        code = process.wait(timeout=TIMEOUT)
    finally:
        process.kill()
    text = log.read_text()
    assert code == 1, text
    assert 'scene_publisher failed to start (exit code 1)' in text
    report = text.split('failed to start')[1]
    assert 'cannot start' in report and '/no/such/scene.yaml' in report
