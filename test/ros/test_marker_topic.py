"""Markers reach RViz's default subscription (reliable, volatile) as well as latched ones.

scene_ingestion runs as a separate process; its ``~/markers`` are subscribed here only after it
has published them, once volatile (as RViz's Marker display subscribes) and once transient-local.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from m4m_msgs.msg import ObjectDetectionArray  # noqa: E402
from m4m_msgs.msg import Scene as SceneMsg  # noqa: E402
from node_processes import SpinningNode, start_node, stop_node, wait_for  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from m4m_core.scene.library import load_reference_scene  # noqa: E402
from m4m_ros.marker_topic import REPUBLISH_PERIOD  # noqa: E402
from m4m_ros.nodes.scene_publisher import detections_of  # noqa: E402
from m4m_ros.object_database import load_object_database  # noqa: E402
from m4m_ros.qos import LATCHED, RELIABLE_STREAM  # noqa: E402

DOMAIN_ID = 37  # distinct per ROS test module (see test/ros/README.md)
TIMEOUT = 20.0
REPO = Path(__file__).resolve().parents[2]
PROBLEM = '100013'
"""The reference problem whose classes the shipped object database holds."""
RVIZ_DEFAULT = QoSProfile(  # type: ignore[no-untyped-call]  # rclpy's QoSProfile.__init__ has no annotations
    depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
)
"""The QoS of RViz's Marker display unless the user changes it."""


class Viewer(SpinningNode):
    """Publishes detections and, on demand, subscribes to the markers like a viewer."""

    def __init__(self) -> None:
        super().__init__('marker_viewer', DOMAIN_ID)
        self.lock = threading.Lock()
        self.received: dict[str, list[tuple[float, MarkerArray]]] = {}
        self.scenes: list[SceneMsg] = []
        self.detections = self.node.create_publisher(
            ObjectDetectionArray, 'detections', RELIABLE_STREAM
        )
        self.node.create_subscription(
            SceneMsg, '/scene_ingestion/scene', self.scenes.append, LATCHED
        )
        self.start()

    def subscribe(self, name: str, qos: QoSProfile) -> None:
        with self.lock:
            self.received[name] = []

        def keep(msg: MarkerArray) -> None:
            with self.lock:
                self.received[name].append((time.monotonic(), msg))

        self.node.create_subscription(MarkerArray, '/scene_ingestion/markers', keep, qos)

    def arrays(self, name: str) -> list[tuple[float, MarkerArray]]:
        with self.lock:
            return list(self.received[name])


@pytest.fixture(scope='module')
def viewer(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Viewer]:
    tmp = tmp_path_factory.mktemp('marker_topic')
    config = REPO / 'config' / 'scene_ingestion.yaml'
    process = start_node('scene_ingestion', tmp, DOMAIN_ID, '--params-file', str(config))
    viewer = Viewer()
    try:
        database = load_object_database(REPO / 'config' / 'object_database.yaml')
        detections = detections_of(load_reference_scene(PROBLEM), database, 'base_footprint', 1.0)
        assert wait_for(lambda: viewer.detections.get_subscription_count() > 0, TIMEOUT)
        viewer.detections.publish(detections)
        assert wait_for(lambda: bool(viewer.scenes), TIMEOUT), 'no scene'
        yield viewer
    finally:
        viewer.close()
        code = stop_node(process)
        assert code == 0, [p.read_text() for p in tmp.glob('*.log')]


@pytest.mark.parametrize(
    ('name', 'qos'), [('volatile', RVIZ_DEFAULT), ('transient_local', LATCHED)]
)
def test_a_late_subscriber_receives_the_markers_with_real_stamps(
    viewer: Viewer, name: str, qos: QoSProfile
) -> None:
    time.sleep(0.5)  # the markers were published before this subscription exists
    asked = time.monotonic()
    viewer.subscribe(name, qos)
    assert wait_for(lambda: len(viewer.arrays(name)) >= 2, TIMEOUT), f'{name}: no markers'
    arrays = viewer.arrays(name)
    first_at, first = arrays[0]
    assert first_at - asked < REPUBLISH_PERIOD + 5.0  # discovery, then at most one period
    markers = first.markers
    assert markers[0].action == Marker.DELETEALL
    assert len(markers) > 1
    assert all(m.header.frame_id == 'base_footprint' for m in markers)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in markers]
    assert min(stamps) > 0.0  # real stamps, not zero
    later = arrays[1][1].markers
    assert len(later) == len(markers)
    assert later[1].header.stamp != markers[1].header.stamp  # restamped when republished
