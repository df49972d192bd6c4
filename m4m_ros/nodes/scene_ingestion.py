"""scene_ingestion: perception detections + the object database → a validated, latched Scene.

Subscribes ``detections`` (``m4m_msgs/ObjectDetectionArray``, in the planning frame). Each
detection's ``id`` is the object id, its ``class_id`` selects shape, size, mass, friction and
movability from the object database (a non-zero ``size`` overrides the database size); the
reference shelf (parts 1-5) is added, and the scene is checked with
`m4m_core.scene.validation.validate_scene`. A valid scene that differs from the last one is
published on ``~/scene`` (latched: TRANSIENT_LOCAL, RELIABLE, KEEP_LAST 1) with RViz markers on
``~/markers`` (latched, and republished every second for volatile subscribers such as RViz:
`m4m_ros.marker_topic`); ``~/get_scene`` serves the last valid scene. A rejected message (NaN,
a non-unit quaternion, an unknown class, a duplicate id, an object below the shelf, ...) is
logged with its reason, the reason is published on ``~/errors`` (``std_msgs/String``), and the last
valid scene stays in service.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from m4m_msgs.msg import ObjectDetectionArray
from m4m_msgs.msg import Scene as SceneMsg
from m4m_msgs.srv import GetScene
from rclpy.node import Node
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from m4m_core.errors import M4MError, OptionsError
from m4m_core.options import bound, check_options
from m4m_core.scene.errors import SceneError
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import FLOOR_TOP_Z
from m4m_core.scene.validation import (
    FLOOR_CONTACT_TOLERANCE,
    reference_shelf_parts,
    validate_scene,
)
from m4m_ros.conversions import (
    PLANNING_FRAME,
    MessageError,
    pose_from_msg,
    pose_to_msg,
    scene_to_msg,
)
from m4m_ros.marker_topic import MarkerTopic
from m4m_ros.nodes import run_node
from m4m_ros.object_database import (
    DEFAULT_DATABASE,
    ObjectDatabase,
    ObjectDatabaseError,
    load_object_database,
    resolve_config_path,
)
from m4m_ros.params import declare_options
from m4m_ros.qos import LATCHED, RELIABLE_STREAM

SHELVES = ('reference',)
"""Shelf models scene_ingestion can add: the benchmark shelf (docs/reference.md §1.2)."""

MARKER_NAMESPACE = 'scene'
LABEL_ID_OFFSET = 1000
"""Marker id of an object's text label: this plus the object id."""

COLOURS: dict[object, tuple[float, float, float, float]] = {
    'ooi': (1.0, 0.85, 0.0, 1.0),
    ObjectKind.IMMOVABLE: (0.85, 0.1, 0.1, 1.0),
    ObjectKind.MOVABLE: (0.1, 0.35, 0.9, 1.0),
    ObjectKind.SHELF: (0.6, 0.6, 0.6, 0.35),
}
"""Marker colours (r, g, b, a): the object of interest yellow, immovables red, movables blue."""


@dataclass(frozen=True, slots=True)
class SceneIngestionOptions:
    """Parameters of scene_ingestion (all read at start).

    Attributes:
        object_database: the object database YAML: a path, or a file name looked up in the
            shipped config folders (`m4m_ros.object_database.config_directories`).
        ooi_id: id of the object of interest; -1: the one detection of class ``ooi_class``.
        ooi_class: class id of the object of interest, used when ``ooi_id`` is -1.
        frame_id: the planning frame; detections in another frame are rejected (no tf).
        shelf: the shelf added to every scene; 'reference' = the benchmark shelf, ids 1-5.
        scene_name: the name of the published scenes (``Scene.name``).
        check_geometry: also check containment, resting on the floor and interpenetration.
    """

    object_database: str = field(default=DEFAULT_DATABASE, metadata={'read_only': True})
    ooi_id: int = field(default=-1, metadata={**bound(min=-1), 'read_only': True})
    ooi_class: str = field(default='', metadata={'read_only': True})
    frame_id: str = field(default=PLANNING_FRAME, metadata={'read_only': True})
    shelf: str = field(default='reference', metadata={**bound(choices=SHELVES), 'read_only': True})
    scene_name: str = field(default='', metadata={'read_only': True})
    check_geometry: bool = field(default=True, metadata={'read_only': True})

    def __post_init__(self) -> None:
        check_options(self)
        # relates two fields, or asks for a non-empty string: not per-field bounds
        if self.ooi_id < 0 and not self.ooi_class:
            msg = 'set ooi_id (>= 0) or ooi_class to name the object of interest'
            raise OptionsError(msg)
        if not self.frame_id:
            msg = 'SceneIngestionOptions.frame_id must not be empty'
            raise OptionsError(msg)


class IngestionError(M4MError, ValueError):
    """Why a detection message was rejected (the text names the detection and field)."""


def _detected_object(
    index: int, det: Any, database: ObjectDatabase, reserved: Sequence[int]
) -> SceneObject:
    """The scene object of one ``m4m_msgs/ObjectDetection``."""
    where = f'detection {index} (id {det.id!r}, class {det.class_id!r})'
    try:
        object_id = int(det.id)
    except ValueError:
        msg = f'{where}: field id must be an integer object id'
        raise IngestionError(msg) from None
    if object_id in reserved:
        msg = f'{where}: id {object_id} is reserved for a shelf part (ids {list(reserved)})'
        raise IngestionError(msg)
    score = float(det.score)
    if not (math.isfinite(score) and 0.0 <= score <= 1.0):
        msg = f'{where}: field score must be in [0, 1], got {score}'
        raise IngestionError(msg)
    try:
        entry = database.lookup(det.class_id)
    except ObjectDatabaseError:
        msg = f'{where}: unknown class {det.class_id!r} (not in {database.source})'
        raise IngestionError(msg) from None
    try:
        pose = pose_from_msg(det.pose, 'pose')
    except MessageError as err:
        msg = f'{where}: field {err.field}: {err.reason}'
        raise IngestionError(msg) from err
    size = det.size
    measured = (float(size.x), float(size.y), float(size.z))
    if not all(math.isfinite(v) for v in measured):
        msg = f'{where}: field size must be finite numbers, got {measured}'
        raise IngestionError(msg)
    half = entry.half_extents if measured == (0.0, 0.0, 0.0) else tuple(v / 2 for v in measured)
    try:
        obj = SceneObject(
            id=object_id,
            shape=entry.shape,
            kind=entry.kind,
            pose=pose,
            half_extents=(half[0], half[1], half[2]),
            mass=entry.mass,
            friction=entry.friction,
            name=entry.name,
        )
    except SceneError as err:
        msg = f'{where}: {err.reason}'
        raise IngestionError(msg) from err
    lowest = float(obj.world_aabb()[0][2])
    if lowest < FLOOR_TOP_Z - FLOOR_CONTACT_TOLERANCE:
        msg = (
            f'{where}: below the shelf: its lowest point is at z {lowest:.4f} m, under the '
            f'floor top at z {FLOOR_TOP_Z} m'
        )
        raise IngestionError(msg)
    return obj


def fuse_detections(
    msg: ObjectDetectionArray, database: ObjectDatabase, options: SceneIngestionOptions
) -> Scene:
    """The scene the detections describe, with the reference shelf, validated.

    Args:
        msg: the detections.
        database: class id → shape, size, mass, friction, movability.
        options: OoI, frame, shelf, scene name, whether to check geometry.

    Raises:
        IngestionError: naming the detection (index, id, class) and the reason.
    """
    frame = msg.header.frame_id
    if frame != options.frame_id:
        text = f'detections are in frame {frame!r}, expected {options.frame_id!r} (no tf lookup)'
        raise IngestionError(text)
    shelf = reference_shelf_parts()
    reserved = [p.id for p in shelf]
    objects: dict[int, SceneObject] = {}
    for index, detection in enumerate(msg.detections):
        obj = _detected_object(index, detection, database, reserved)
        if obj.id in objects:
            text = f'detection {index}: duplicate object id {obj.id} (detected twice)'
            raise IngestionError(text)
        objects[obj.id] = obj
    ooi_id = options.ooi_id
    if ooi_id >= 0 and ooi_id not in objects:
        text = f'the object of interest {ooi_id} was not detected'
        raise IngestionError(text)
    if ooi_id < 0:
        matches = [o.id for o in objects.values() if o.name == options.ooi_class]
        if len(matches) != 1:
            text = (
                f'the object of interest must be the one detection of class '
                f'{options.ooi_class!r}, found {len(matches)} (ids {matches})'
            )
            raise IngestionError(text)
        ooi_id = matches[0]
    try:
        scene = Scene(
            objects=tuple(sorted((*shelf, *objects.values()), key=lambda o: o.id)),
            ooi_id=ooi_id,
            name=options.scene_name,
        )
        validate_scene(scene, 'detections', check_geometry=options.check_geometry)
    except SceneError as err:
        raise IngestionError(str(err)) from err
    return scene


def _colour(rgba: tuple[float, float, float, float]) -> ColorRGBA:
    r, g, b, a = rgba
    return ColorRGBA(r=r, g=g, b=b, a=a)


def scene_markers(scene: Scene, frame_id: str, stamp: object = None) -> MarkerArray:
    """RViz markers of a scene in namespace 'scene': DELETEALL, then a solid and a label each.

    Colours: the OoI yellow, immovables red, movables blue, shelf parts translucent grey.
    """
    clear = Marker(ns=MARKER_NAMESPACE, id=0, action=Marker.DELETEALL)
    markers = [clear]
    for obj in scene.objects:
        solid = Marker(ns=MARKER_NAMESPACE, id=obj.id, action=Marker.ADD)
        solid.type = Marker.CYLINDER if obj.shape is Shape.CYLINDER else Marker.CUBE
        solid.pose = pose_to_msg(obj.pose)
        sx, sy, sz = (2.0 * h for h in obj.half_extents)
        solid.scale.x, solid.scale.y, solid.scale.z = sx, sy, sz
        key: object = 'ooi' if obj.id == scene.ooi_id else obj.kind
        solid.color = _colour(COLOURS[key])
        markers.append(solid)
        if obj.kind is ObjectKind.SHELF:
            continue
        label = Marker(ns=MARKER_NAMESPACE, id=LABEL_ID_OFFSET + obj.id, action=Marker.ADD)
        label.type = Marker.TEXT_VIEW_FACING
        x, y, _ = obj.pose.position
        label.pose.position.x, label.pose.position.y = x, y
        label.pose.position.z = float(obj.world_aabb()[1][2]) + 0.03
        label.scale.z = 0.03
        label.color = _colour((1.0, 1.0, 1.0, 1.0))
        label.text = f'{obj.id} {obj.name}'.strip()
        markers.append(label)
    for marker in markers:
        marker.header.frame_id = frame_id
        if stamp is not None:
            marker.header.stamp = stamp
    return MarkerArray(markers=markers)


class SceneIngestion(Node):
    """The scene_ingestion node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('scene_ingestion')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        self.options = declare_options(self, SceneIngestionOptions)
        path = resolve_config_path(self.options.object_database)
        self.database = load_object_database(path)
        self._scene: Scene | None = None
        self._last_error = ''
        self._scene_publisher = self.create_publisher(SceneMsg, '~/scene', LATCHED)
        self._marker_publisher = MarkerTopic(self, '~/markers')  # latched and republished
        self._error_publisher = self.create_publisher(String, '~/errors', RELIABLE_STREAM)
        self.create_subscription(
            ObjectDetectionArray, 'detections', self._on_detections, RELIABLE_STREAM
        )
        self.create_service(GetScene, '~/get_scene', self._on_get_scene)
        self._log.info(
            f'object database {path}: {len(self.database)} classes; waiting for detections'
        )

    def _on_detections(self, msg: ObjectDetectionArray) -> None:
        try:
            scene = fuse_detections(msg, self.database, self.options)
        except IngestionError as err:
            self._reject(str(err))
            return
        self._last_error = ''
        if scene == self._scene:
            return
        self._scene = scene
        stamp = msg.header.stamp
        self._scene_publisher.publish(scene_to_msg(scene, self.options.frame_id, stamp))
        self._marker_publisher.publish(scene_markers(scene, self.options.frame_id, stamp))
        self._log.info(
            f'published scene {scene.name!r}: {len(scene.objects)} objects, '
            f'{scene.level} movable, object of interest {scene.ooi_id}'
        )

    def _reject(self, reason: str) -> None:
        if reason != self._last_error:
            self._log.warning(f'rejected detections: {reason}')
        self._last_error = reason
        self._error_publisher.publish(String(data=reason))

    def _on_get_scene(
        self, request: GetScene.Request, response: GetScene.Response
    ) -> GetScene.Response:
        if self._scene is None:
            response.error_code = GetScene.Response.NO_SCENE
            last = f' (last rejection: {self._last_error})' if self._last_error else ''
            response.error_message = f'scene_ingestion: no valid scene received yet{last}'
            return response
        response.error_code = GetScene.Response.SUCCESS
        response.scene = scene_to_msg(self._scene, self.options.frame_id)
        return response


def main(args: Sequence[str] | None = None) -> int:
    """Run scene_ingestion until SIGINT; 1 if it cannot start (bad parameters or database)."""
    return run_node(SceneIngestion, 'scene_ingestion', args)


if __name__ == '__main__':
    sys.exit(main())
