"""The node processes' Fast DDS profiles: a service waits `SERVICE_MATCH_WAIT` for its client.

Over real DDS: a client whose response reader the node's response writer can never match (it
asks for a 1 ms deadline the writer does not offer) makes the node wait the profile's
``max_blocking_time`` before it drops the response; Fast DDS's default is 100 ms.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')

from m4m_msgs.srv import GetScene  # noqa: E402
from node_processes import stop_node, wait_for  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402

from m4m_ros.dds_profiles import (  # noqa: E402
    PROFILES_VARIABLE,
    SERVICE_MATCH_WAIT,
    shipped_profiles,
    use_shipped_profiles,
)

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
DOMAIN_ID = 22  # distinct per ROS test module (see test/ros/README.md)
NAMESPACE = {'dds': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
DROPPED = 'client will not receive response'
"""What the node prints (an rclpy RuntimeWarning) when it gives up on a response."""


def test_the_shipped_file_gives_service_writers_the_documented_wait() -> None:
    root = ET.parse(shipped_profiles()).getroot()
    writer = root.find("dds:profiles/dds:data_writer[@profile_name='service']", NAMESPACE)
    assert writer is not None
    wait = writer.find('dds:qos/dds:reliability/dds:max_blocking_time', NAMESPACE)
    assert wait is not None
    seconds = int(wait.findtext('dds:sec', '', NAMESPACE))
    nanoseconds = int(wait.findtext('dds:nanosec', '', NAMESPACE))
    assert seconds + 1e-9 * nanoseconds == SERVICE_MATCH_WAIT


def test_a_profiles_file_the_user_chose_is_kept() -> None:
    unset: dict[str, str] = {}
    assert use_shipped_profiles(unset) == shipped_profiles() == unset[PROFILES_VARIABLE]
    assert Path(shipped_profiles()).is_file()
    chosen = {PROFILES_VARIABLE: '/etc/fastdds/site.xml'}
    assert use_shipped_profiles(chosen) == '/etc/fastdds/site.xml'
    assert chosen == {PROFILES_VARIABLE: '/etc/fastdds/site.xml'}


def _first_drop(log: Path, timeout: float) -> float | None:
    """Monotonic time at which ``log`` first shows a dropped response (None within timeout)."""
    seen: list[float] = []

    def dropped() -> bool:
        if DROPPED in log.read_text(errors='replace'):
            seen.append(time.monotonic())
            return True
        return False

    return seen[0] if wait_for(dropped, timeout) else None


def test_a_node_waits_for_the_response_reader_of_its_client(tmp_path: Path) -> None:
    env = {
        **os.environ,
        'ROS_DOMAIN_ID': str(DOMAIN_ID),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'ROS_LOG_DIR': str(tmp_path / 'ros_log'),
        'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
    }
    env.pop(PROFILES_VARIABLE, None)  # the node must choose the shipped file itself
    log = tmp_path / 'scene_ingestion.log'
    params = REPO / 'config' / 'scene_ingestion.yaml'
    with log.open('wb') as out:
        node_process = subprocess.Popen(
            [str(BIN / 'scene_ingestion'), '--ros-args', '--params-file', str(params)],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        node = rclpy.create_node('m4m_test_dds_profiles', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        name = '/scene_ingestion/get_scene'
        usual = node.create_client(GetScene, name)
        odd_deadline = QoSProfile(depth=10, deadline=Duration(seconds=0.001))  # type: ignore[no-untyped-call]  # rclpy's QoSProfile.__init__ has no annotations
        unmatched = node.create_client(GetScene, name, qos_profile=odd_deadline)

        def spin_until_ready() -> bool:
            executor.spin_once(timeout_sec=0.01)
            return bool(usual.service_is_ready())

        assert wait_for(spin_until_ready), log.read_text(errors='replace')
        time.sleep(1.0)  # the unmatched client's request writer is discovered alongside
        dropped_at = None
        for _attempt in range(2):  # a request sent before its writer was matched is lost
            sent_at = time.monotonic()
            unmatched.call_async(GetScene.Request())
            dropped_at = _first_drop(log, SERVICE_MATCH_WAIT + 10.0)
            if dropped_at is not None:
                break
        assert dropped_at is not None, log.read_text(errors='replace')
        waited = dropped_at - sent_at
        # Fast DDS's own default would drop it after 0.1 s.
        assert SERVICE_MATCH_WAIT - 0.5 <= waited <= SERVICE_MATCH_WAIT + 5.0
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        assert stop_node(node_process) == 0, log.read_text(errors='replace')
