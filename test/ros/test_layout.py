"""The ament index layout: `ros2 run`'s lookup finds m4m_ros and every node executable."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from ament_index_python.packages import get_package_prefix

from m4m_ros.install_layout import LAUNCHER_MARK, executables

REPO = Path(__file__).resolve().parents[2]
DOMAIN = 16  # distinct per ROS test module (see test/ros/README.md)
NODES = (
    'scene_ingestion',
    'scene_publisher',
    'arm_planner',
    'mapf_planner',
    'sim_validator',
    'planner',
    'executor',
    'sim_pr2',
)
TOOLS = ('m4m_bringup', 'm4m_bag_record', 'm4m_bag_play')


def _install(prefix: Path) -> None:
    done = subprocess.run(
        [sys.executable, '-m', 'm4m_ros.install_layout', '--prefix', str(prefix)],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr


def _executable_paths(prefix: Path, package: str) -> list[Path]:
    """What ros2pkg's get_executable_paths lists: executable files in <prefix>/lib/<package>."""
    folder = Path(get_package_prefix(package)) / 'lib' / package
    assert folder.parent.parent == prefix
    return sorted(p for p in folder.iterdir() if p.is_file() and os.access(p, os.X_OK))


@pytest.mark.parametrize('where', ['temporary_prefix', 'venv_prefix'])
def test_ros2_run_lookup_finds_every_node(
    where: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    prefix = tmp_path / 'install' if where == 'temporary_prefix' else Path(sys.prefix)
    _install(prefix)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert Path(get_package_prefix('m4m_ros')) == prefix
    names = {p.name for p in _executable_paths(prefix, 'm4m_ros')}
    assert set(NODES) | set(TOOLS) <= names
    assert set(executables()) == names
    for name in names:
        text = (prefix / 'lib' / 'm4m_ros' / name).read_text()
        assert text.startswith('#!/bin/sh\n') and LAUNCHER_MARK in text
    manifest = ET.parse(prefix / 'share' / 'm4m_ros' / 'package.xml').getroot()
    assert manifest.get('format') == '3'
    assert manifest.findtext('name') == 'm4m_ros'
    assert manifest.findtext('export/build_type') == 'ament_python'
    shipped = {p.name for p in (REPO / 'config').iterdir() if p.is_file()}
    assert shipped <= {p.name for p in (prefix / 'share' / 'm4m_ros' / 'config').iterdir()}
    assert (prefix / 'share' / 'm4m_ros' / 'urdf' / 'pr2.urdf').is_file()


def test_launcher_runs_the_node(tmp_path: Path) -> None:
    """A launcher really starts its node: bad parameters give the node's own fatal error."""
    prefix = tmp_path / 'install'
    _install(prefix)
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env['ROS_LOG_DIR'] = str(tmp_path / 'log')
    launcher = prefix / 'lib' / 'm4m_ros' / 'scene_publisher'
    done = subprocess.run(
        [str(launcher), '--ros-args', '-p', 'rate:=500.0'],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
        env=env,
    )
    assert done.returncode == 1
    assert 'cannot start' in done.stderr and 'rate' in done.stderr


def test_reinstall_removes_stale_launchers_only(tmp_path: Path) -> None:
    prefix = tmp_path / 'install'
    lib = prefix / 'lib' / 'm4m_ros'
    lib.mkdir(parents=True)
    (lib / 'old_node').write_text(f'#!/bin/sh\n{LAUNCHER_MARK}\nexec true\n')
    (lib / 'users_script').write_text('#!/bin/sh\nexec true\n')
    _install(prefix)
    assert not (lib / 'old_node').exists()
    assert (lib / 'users_script').exists()
