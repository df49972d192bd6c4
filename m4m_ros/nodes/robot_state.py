"""robot_state: ``/robot_description`` and the tf tree of the robot, the shelf and the objects.

What ``robot_state_publisher`` does for a ROS robot, from the project's own URDF model and
kinematics (`m4m_core.robot`; docs/ros.md, "Conventions"): the URDF text on
``/robot_description`` (``std_msgs/String``, latched), every fixed joint once on ``/tf_static``
and every moving joint on ``/tf`` for each message on ``/joint_states``, stamped with that
message's stamp. The scene adds its frames in the planning frame ``base_footprint``: the shelf
parts ``shelf_<id>`` on ``/tf_static`` and the objects ``object_<id>`` on ``/tf``, first from the
latched scene (``scene_topic``), then from each ``detections`` message (``sim_pr2`` publishes its
simulated poses there). A joint state or detection that does not convert is logged and skipped.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from builtin_interfaces.msg import Time
from m4m_msgs.msg import ObjectDetectionArray
from m4m_msgs.msg import Scene as SceneMsg
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from m4m_core.robot.kinematics import ArmKinematics
from m4m_core.robot.urdf_model import load_urdf, project_urdf_path
from m4m_core.scene.errors import SceneError
from m4m_ros.conversions import PLANNING_FRAME, MessageError, pose_from_msg, scene_from_msg
from m4m_ros.nodes import run_node
from m4m_ros.params import declare_options
from m4m_ros.qos import LATCHED
from m4m_ros.robot_frames import Frame, joint_frames, scene_frames, transforms_to_msgs

READ_ONLY = {'read_only': True}

TF_STATIC_QOS = QoSProfile(  # type: ignore[no-untyped-call]  # rclpy's QoSProfile.__init__ has no annotations
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""``/tf_static`` as tf2's static broadcaster offers it: the whole static set in one latched
message."""

TF_QOS = QoSProfile(  # type: ignore[no-untyped-call]  # rclpy's QoSProfile.__init__ has no annotations
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""``/tf`` as tf2's broadcaster offers it."""


@dataclass(frozen=True, slots=True)
class RobotStateOptions:
    """The robot_state node's parameters, all read at start.

    Attributes:
        urdf: file name in the project's ``urdf/`` folder, or a path to a URDF file.
        joint_states_topic: the ``sensor_msgs/JointState`` topic followed.
        scene_topic: the latched ``m4m_msgs/Scene`` topic giving shelf and initial object poses.
        detections_topic: the ``m4m_msgs/ObjectDetectionArray`` topic giving the object poses
            (ids are the scene's object ids).
        frame_id: the planning frame, parent of the shelf and object frames.
    """

    urdf: str = field(default='pr2.urdf', metadata=READ_ONLY)
    joint_states_topic: str = field(default='/joint_states', metadata=READ_ONLY)
    scene_topic: str = field(default='/scene_ingestion/scene', metadata=READ_ONLY)
    detections_topic: str = field(default='detections', metadata=READ_ONLY)
    frame_id: str = field(default=PLANNING_FRAME, metadata=READ_ONLY)


def _urdf_path(name: str) -> Path:
    return project_urdf_path(name) if '/' not in name else Path(name)


class RobotStateNode(Node):
    """The robot_state node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('robot_state')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        options = declare_options(self, RobotStateOptions)
        self._options = options
        path = _urdf_path(options.urdf)
        description = path.read_text(encoding='utf-8')
        self._kinematics = ArmKinematics(load_urdf(path))
        self._joint_names = {j.name for j in self._kinematics.model.joints if j.moves}
        self._robot_static = joint_frames(self._kinematics, None, moving=False)
        self._shelf: list[Frame] = []

        self._description_pub = self.create_publisher(String, '/robot_description', LATCHED)
        self._static_pub = self.create_publisher(TFMessage, '/tf_static', TF_STATIC_QOS)
        self._tf_pub = self.create_publisher(TFMessage, '/tf', TF_QOS)
        self.create_subscription(JointState, options.joint_states_topic, self._on_joint_state, 10)
        self.create_subscription(SceneMsg, options.scene_topic, self._on_scene, LATCHED)
        self.create_subscription(
            ObjectDetectionArray, options.detections_topic, self._on_detections, 10
        )
        self._description_pub.publish(String(data=description))
        self._publish_static()
        self._log.info(
            f'{path}: {len(self._robot_static)} fixed and {len(self._joint_names)} moving '
            f'joints; following {options.joint_states_topic}'
        )

    def _now(self) -> Time:
        return self.get_clock().now().to_msg()

    def _publish_static(self) -> None:
        frames = [*self._robot_static, *self._shelf]
        self._static_pub.publish(TFMessage(transforms=transforms_to_msgs(frames, self._now())))

    def _on_joint_state(self, msg: JointState) -> None:
        names, values = list(msg.name), [float(v) for v in msg.position]
        if len(names) != len(values):
            self._log.warning(
                f'joint state skipped: {len(names)} names but {len(values)} positions'
            )
            return
        positions = {n: v for n, v in zip(names, values, strict=True) if n in self._joint_names}
        bad = [n for n, v in positions.items() if not math.isfinite(v)]
        if bad:
            self._log.warning(f'joint state skipped: non-finite positions of {bad}')
            return
        frames = joint_frames(self._kinematics, positions, moving=True)
        self._tf_pub.publish(TFMessage(transforms=transforms_to_msgs(frames, msg.header.stamp)))

    def _on_scene(self, msg: SceneMsg) -> None:
        try:
            scene = scene_from_msg(msg)
        except (MessageError, SceneError) as err:
            self._log.error(f'scene skipped: {err}')
            return
        frame_id = self._options.frame_id
        objects = scene_frames(scene, frame_id, shelf=False)
        self._tf_pub.publish(TFMessage(transforms=transforms_to_msgs(objects, msg.header.stamp)))
        shelf = scene_frames(scene, frame_id, shelf=True)
        if shelf != self._shelf:  # the scene's updates move objects, rarely the shelf
            self._shelf = shelf
            self._publish_static()
            self._log.info(
                f'scene {scene.name!r}: {len(shelf)} shelf and {len(objects)} object frames'
            )

    def _on_detections(self, msg: ObjectDetectionArray) -> None:
        frames = []
        for index, detection in enumerate(msg.detections):
            try:
                pose = pose_from_msg(detection.pose, f'detections[{index}].pose')
            except MessageError as err:
                self._log.warning(f'detection skipped: {err}')
                continue
            child = f'object_{detection.id}' if detection.id.isdigit() else None
            if child is None:
                self._log.warning(
                    f'detections[{index}].id: {detection.id!r} is not an object id; skipped'
                )
                continue
            frames.append(Frame(msg.header.frame_id or self._options.frame_id, child, pose))
        if frames:
            stamp = msg.header.stamp
            self._tf_pub.publish(TFMessage(transforms=transforms_to_msgs(frames, stamp)))


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT; returns the process exit code."""
    return run_node(RobotStateNode, 'robot_state', args)


if __name__ == '__main__':
    sys.exit(main())
