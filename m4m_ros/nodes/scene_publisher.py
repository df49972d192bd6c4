"""scene_publisher: a perception stand-in that publishes a scene file as object detections.

Publishes ``detections`` (``m4m_msgs/ObjectDetectionArray``) at ``rate`` Hz: one detection per
non-shelf object of the scene, as perception would report it: ``id`` = the object id,
``class_id`` = the object's name if the object database knows it, else
``ref<scene name>_obj<id>`` (the database's classes for reference scenes), its pose, a constant
``score``, and ``size`` zero when the database knows the class (the database gives the size),
else the measured full size.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

from geometry_msgs.msg import Vector3
from m4m_msgs.msg import ObjectDetection, ObjectDetectionArray
from rclpy.node import Node

from m4m_core.options import bound, check_options
from m4m_core.scene.library import load_scene
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.scene.object_classes import detection_class
from m4m_ros.conversions import PLANNING_FRAME, pose_to_msg
from m4m_ros.nodes import run_node
from m4m_ros.object_database import (
    DEFAULT_DATABASE,
    ObjectDatabase,
    load_object_database,
    resolve_config_path,
)
from m4m_ros.params import declare_options
from m4m_ros.qos import RELIABLE_STREAM


@dataclass(frozen=True, slots=True)
class ScenePublisherOptions:
    """Parameters of scene_publisher (all read at start).

    Attributes:
        scene: a scene file (m4m YAML or benchmark format) or a reference scene id.
        rate: publishing rate in Hz, 0.1 to 100.
        frame_id: ``header.frame_id`` of the detections (the planning frame).
        object_database: the object database YAML, a path or a shipped config file name.
        score: the detection confidence reported for every object, 0 to 1.
    """

    scene: str = field(default='100013', metadata={'read_only': True})
    rate: float = field(
        default=5.0, metadata={**bound(unit='Hz', min=0.1, max=100.0), 'read_only': True}
    )
    frame_id: str = field(default=PLANNING_FRAME, metadata={'read_only': True})
    object_database: str = field(default=DEFAULT_DATABASE, metadata={'read_only': True})
    score: float = field(default=1.0, metadata={**bound(min=0.0, max=1.0), 'read_only': True})

    def __post_init__(self) -> None:
        check_options(self)


def class_of(scene: Scene, object_id: int, database: ObjectDatabase) -> str:
    """The class id perception reports for an object (see the module docstring)."""
    obj = scene[object_id]
    if obj.name and obj.name in database:
        return obj.name
    return detection_class(scene, obj)


def detections_of(
    scene: Scene, database: ObjectDatabase, frame_id: str, score: float
) -> ObjectDetectionArray:
    """The detections of every non-shelf object of ``scene`` (header stamp left zero)."""
    msg = ObjectDetectionArray()
    msg.header.frame_id = frame_id
    for obj in scene.objects:
        if obj.kind is ObjectKind.SHELF:
            continue
        class_id = class_of(scene, obj.id, database)
        known = class_id in database
        hx, hy, hz = obj.half_extents
        size = Vector3() if known else Vector3(x=2.0 * hx, y=2.0 * hy, z=2.0 * hz)
        msg.detections.append(
            ObjectDetection(
                id=str(obj.id),
                class_id=class_id,
                score=score,
                pose=pose_to_msg(obj.pose),
                size=size,
            )
        )
    return msg


class ScenePublisher(Node):
    """The scene_publisher node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('scene_publisher')
        log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        self.options = declare_options(self, ScenePublisherOptions)
        database = load_object_database(resolve_config_path(self.options.object_database))
        scene = load_scene(self.options.scene)
        self._detections = detections_of(
            scene, database, self.options.frame_id, self.options.score
        )
        self._publisher = self.create_publisher(
            ObjectDetectionArray, 'detections', RELIABLE_STREAM
        )
        self.create_timer(1.0 / self.options.rate, self._publish)
        log.info(
            f'publishing {len(self._detections.detections)} detections of scene '
            f'{scene.name!r} at {self.options.rate:g} Hz'
        )

    def _publish(self) -> None:
        self._detections.header.stamp = self.get_clock().now().to_msg()
        self._publisher.publish(self._detections)


def main(args: Sequence[str] | None = None) -> int:
    """Run scene_publisher until SIGINT; 1 if the scene or database cannot be read."""
    return run_node(ScenePublisher, 'scene_publisher', args)


if __name__ == '__main__':
    sys.exit(main())
