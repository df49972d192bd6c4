"""A commander and a latched scene publisher in one context, shared by the goal tests."""

from __future__ import annotations

import time

from m4m_msgs.msg import Scene as SceneMsg
from rclpy import init
from rclpy.context import Context
from rclpy.utilities import try_shutdown

from m4m_core.scene.library import load_reference_scene
from m4m_ros.commander import M4MCommander
from m4m_ros.conversions import scene_to_msg
from m4m_ros.qos import LATCHED


class Harness:
    """A commander and a latched scene publisher in one context of their own.

    Args:
        domain_id: the test module's ROS domain.
        settle: seconds to wait after publishing a scene, for the planner to receive it.
    """

    def __init__(self, domain_id: int, settle: float) -> None:
        self.context = Context()
        init(context=self.context, domain_id=domain_id)
        self.commander = M4MCommander(context=self.context)
        self.scenes = self.commander.node.create_publisher(
            SceneMsg, '/scene_ingestion/scene', LATCHED
        )
        self.settle = settle

    def publish(self, name: str) -> int:
        """Publish reference scene ``name``; its object of interest's id."""
        scene = load_reference_scene(name)
        self.scenes.publish(scene_to_msg(scene))
        time.sleep(self.settle)
        return scene.ooi_id

    def close(self) -> None:
        """Close the commander and shut the context down."""
        self.commander.close()
        try_shutdown(context=self.context)
