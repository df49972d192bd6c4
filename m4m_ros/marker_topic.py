"""A marker topic that both latched and RViz's default (volatile) subscriptions receive.

Markers are state: a subscriber that joins late must still see the last ``MarkerArray``. A
transient-local publisher gives it to transient-local subscribers only; RViz's Marker display
subscribes reliable and volatile, and would see nothing until the next planning run. A
`MarkerTopic` therefore publishes latched (`m4m_ros.qos.LATCHED`, which matches volatile
subscribers too) and republishes the last array every `REPUBLISH_PERIOD` seconds, each time with
every marker stamped with the node's current time (docs/ros.md, "Conventions").
"""

from __future__ import annotations

import threading

from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from m4m_ros.qos import LATCHED

REPUBLISH_PERIOD = 1.0
"""Seconds between republications of the last marker array."""


class MarkerTopic:
    """The latched, periodically republished ``MarkerArray`` topic `topic` of `node`.

    Args:
        node: the publishing node.
        topic: the topic name (e.g. ``~/markers``).
        period: seconds between republications (> 0).
    """

    def __init__(self, node: Node, topic: str, period: float = REPUBLISH_PERIOD) -> None:
        self._node = node
        self._publisher = node.create_publisher(MarkerArray, topic, LATCHED)
        self._lock = threading.Lock()
        self._last: MarkerArray | None = None
        node.create_timer(period, self._republish)

    def publish(self, markers: MarkerArray) -> None:
        """Publish `markers` now (stamped now) and keep them for republication."""
        with self._lock:
            self._last = markers
            self._send(markers)

    def _republish(self) -> None:
        with self._lock:
            if self._last is not None:
                self._send(self._last)

    def _send(self, markers: MarkerArray) -> None:
        stamp = self._node.get_clock().now().to_msg()
        for marker in markers.markers:
            marker.header.stamp = stamp
        self._publisher.publish(markers)
