"""The object database of a scene: one perception class per object (no ROS).

scene_ingestion turns detections into a scene through an object database (the YAML format of
`m4m_ros.object_database`: ``classes:`` mapping a class id to shape, full size, mass, friction
and movability). For a scene file, perception stand-ins report each object as class
``ref<scene name>_obj<id>`` (`detection_class`); `object_database_yaml` writes the database
with exactly those classes, every number in full (repr) precision, so that the scene ingested
from the scene's detections equals the scene (up to the objects' names, which become the class
ids).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import yaml

from m4m_core.scene.errors import SceneError
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape


def detection_class(scene: Scene, obj: SceneObject) -> str:
    """The class id perception stand-ins report for an object of a scene file."""
    return f'ref{scene.name}_obj{obj.id}'


def _entry(obj: SceneObject, where: str) -> dict[str, Any]:
    if obj.mass <= 0:
        msg = f'mass must be > 0 kg for an object database entry, got {obj.mass}'
        raise SceneError(msg, source=where, location=f'object {obj.id}')
    hx, hy, hz = obj.half_extents
    return {
        'shape': 'box' if obj.shape is Shape.BOX else 'cylinder',
        'size': [2.0 * hx, 2.0 * hy, 2.0 * hz],
        'mass': obj.mass,
        'friction': obj.friction,
        'movable': obj.kind is ObjectKind.MOVABLE,
    }


def object_database(scenes: Iterable[Scene]) -> dict[str, Any]:
    """The database (``{'classes': {class id: entry}}``) of every non-shelf object of the scenes.

    Raises:
        SceneError: an unnamed scene (its class ids would clash with other unnamed scenes'),
            an object without mass, or two scenes of one name.
    """
    classes: dict[str, dict[str, Any]] = {}
    names: set[str] = set()
    for scene in scenes:
        if not scene.name:
            msg = 'the scene has no name; class ids are ref<scene name>_obj<id>'
            raise SceneError(msg, location='name')
        if scene.name in names:
            msg = f'two scenes are named {scene.name!r}; their class ids would clash'
            raise SceneError(msg, source=scene.name, location='name')
        names.add(scene.name)
        for obj in scene.objects:
            if obj.kind is not ObjectKind.SHELF:
                classes[detection_class(scene, obj)] = _entry(obj, scene.name)
    return {'classes': classes}


def object_database_yaml(scenes: Iterable[Scene]) -> str:
    """`object_database` as the YAML text scene_ingestion reads, with a header comment."""
    scenes = list(scenes)
    listed = ', '.join(s.name for s in scenes)
    header = (
        '# m4m object database (m4m_ros/object_database.py), written by `m4m scene database`\n'
        f'# for scene(s) {listed}: class ref<scene>_obj<id> = object <id>; size: full size\n'
        "# along the object's x, y, z [m] (a cylinder: diameter, diameter, height); mass [kg].\n"
    )
    return header + yaml.safe_dump(
        object_database(scenes), sort_keys=False, default_flow_style=None
    )
