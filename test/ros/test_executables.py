"""The console scripts: ``--help`` prints usage and starts no node; parameter descriptors carry
their ranges over DescribeParameters (as ``ros2 param describe`` reads them).
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from node_processes import SpinningNode, ros_env, start_node, stop_node, wait_for  # noqa: E402
from rcl_interfaces.srv import DescribeParameters  # noqa: E402

DOMAIN_ID = 33  # distinct per ROS test module (see test/ros/README.md)
REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
SCRIPTS = sorted(tomllib.loads((REPO / 'pyproject.toml').read_text())['project']['scripts'])
WATCHER = 'm4m_executables_watcher'


class Watcher(SpinningNode):
    """Records every node name seen on the domain, polling the graph every 50 ms."""

    def __init__(self) -> None:
        super().__init__(WATCHER, DOMAIN_ID)
        self.seen: set[str] = set()
        self.lock = threading.Lock()
        self.polling = True
        self.poller = threading.Thread(target=self._poll, daemon=True)
        self.start()
        self.poller.start()

    def _poll(self) -> None:
        while self.polling:
            names = {name for name, _ in self.node.get_node_names_and_namespaces()}
            with self.lock:
                self.seen |= names - {WATCHER}
            time.sleep(0.05)

    def take(self) -> set[str]:
        with self.lock:
            seen, self.seen = self.seen, set()
        return seen

    def close(self) -> None:
        self.polling = False
        self.poller.join(timeout=2.0)
        super().close()


@pytest.fixture(scope='module')
def watcher() -> Iterator[Watcher]:
    node = Watcher()
    try:
        yield node
    finally:
        node.close()


def test_every_script_is_covered() -> None:
    assert {'scene_publisher', 'sim_pr2', 'executor', 'planner', 'm4m_bringup'} <= set(SCRIPTS)


@pytest.mark.parametrize('script', SCRIPTS)
def test_help_prints_usage_and_starts_nothing(
    script: str, watcher: Watcher, tmp_path: Path
) -> None:
    watcher.take()
    done = subprocess.run(
        [str(BIN / script), '--help'],
        env=ros_env(tmp_path, DOMAIN_ID),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert 'usage:' in done.stdout
    time.sleep(0.5)
    assert watcher.take() == set()


def test_describe_parameters_gives_descriptions_and_ranges(
    watcher: Watcher, tmp_path: Path
) -> None:
    process = start_node('executor', tmp_path, DOMAIN_ID)
    try:
        client = watcher.node.create_client(DescribeParameters, '/executor/describe_parameters')
        assert client.wait_for_service(timeout_sec=60.0)
        request = DescribeParameters.Request(
            names=['goal_tolerance', 'gripper_open_position', 'controller_name']
        )
        future = client.call_async(request)
        assert wait_for(future.done, 30.0)
        response = future.result()  # type: ignore[no-untyped-call]  # rclpy's Future.result has no annotations
        assert response is not None
    finally:
        assert stop_node(process) == 0
    tolerance, opening, controller = response.descriptors
    assert 'rad' in tolerance.description and tolerance.read_only
    assert tolerance.floating_point_range[0].from_value == 0.0
    assert (
        opening.floating_point_range[0].from_value,
        opening.floating_point_range[0].to_value,
    ) == (
        0.0,
        pytest.approx(0.548, abs=1e-3),
    )
    assert controller.description and not controller.floating_point_range
