"""The m4m YAML scene format (version 1): a human-friendly, exactly round-tripping scene file.

Example (lengths in metres, angles in radians, mass in kg)::

    format: m4m-scene
    version: 1
    name: '300000'
    ooi: 7
    shelf: reference          # the five reference shelf boxes, ids 1-5 ('explicit': listed below)
    pregrasp:
      position: [0.633766, -0.285591, 0.845]
      orientation: [0.0, 0.0, 0.3689, 0.9295]   # quaternion x, y, z, w; or rpy: [r, p, y]
    objects:
    - id: 7
      kind: immovable         # shelf | immovable | movable
      shape: cylinder         # box | cylinder
      position: [0.688, -0.234, 0.845]
      orientation: [0.0, 0.0, 0.9968, 0.0797]   # or rpy: [0, 0, 2.98]; omitted = identity
      radius: 0.03            # cylinders: radius and full height
      height: 0.15
      mass: 0.452
      friction: 1.022
    - id: 12
      kind: movable
      shape: box
      position: [0.526, -0.435, 0.86]
      rpy: [0.0, 0.0, 5.39]
      half_extents: [0.0396, 0.0783, 0.09]      # boxes: half sizes along the box axes
      mass: 0.235
      friction: 1.123
      name: cereal            # optional label

The writer emits quaternions and ``repr`` floats, so ``read(write(scene)) == scene`` exactly.
Errors name the file, the line and field, and the reason.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from m4m_core.geometry import Pose, Quaternion, Vector3
from m4m_core.scene.errors import SceneError
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.validation import reference_shelf_parts, validate_scene

FORMAT_NAME = 'm4m-scene'
"""Value of the ``format`` field."""

FORMAT_VERSION = 1
"""The version this module reads and writes."""

_TOP_FIELDS = frozenset({'format', 'version', 'name', 'ooi', 'shelf', 'pregrasp', 'objects'})
_POSE_FIELDS = frozenset({'position', 'orientation', 'rpy'})
_COMMON_OBJECT_FIELDS = frozenset(
    {'id', 'kind', 'shape', 'name', 'mass', 'friction'} | _POSE_FIELDS
)
_SIZE_FIELDS = {
    Shape.BOX: frozenset({'half_extents'}),
    Shape.CYLINDER: frozenset({'radius', 'height'}),
}
_SHELF_MODES = ('reference', 'explicit')


class _Mapping(dict[str, Any]):
    """A YAML mapping that remembers the line of itself and of each key (1-based)."""

    line: int = 0
    key_lines: dict[str, int]


class _LineLoader(yaml.CSafeLoader):
    """A safe loader whose mappings are `_Mapping` values (duplicate keys are an error)."""


def _construct_mapping(loader: _LineLoader, node: yaml.MappingNode) -> _Mapping:
    mapping = _Mapping()
    mapping.line = node.start_mark.line + 1
    mapping.key_lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        if not isinstance(key, str):
            msg = f'keys must be strings, got {key!r}'
            raise SceneError(msg, location=f'line {line}')
        if key in mapping:
            msg = f'duplicate field {key!r} (first on line {mapping.key_lines[key]})'
            raise SceneError(msg, location=f'line {line}')
        mapping[key] = loader.construct_object(value_node, deep=True)
        mapping.key_lines[key] = line
    return mapping


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_yaml_scene(path: str | Path, *, check_geometry: bool = True) -> Scene:
    """Read and validate an m4m YAML scene file.

    Args:
        path: the file.
        check_geometry: also run the geometry checks of `validate_scene`.

    Raises:
        SceneError: naming the file, the line and field, and the reason.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as err:
        msg = f'cannot read the file: {err.strerror}'
        raise SceneError(msg, source=str(path)) from err
    return parse_yaml_scene(text, source=str(path), check_geometry=check_geometry)


def parse_yaml_scene(text: str, *, source: str = '', check_geometry: bool = True) -> Scene:
    """Parse the text of an m4m YAML scene.

    Args:
        text: the YAML document.
        source: file name used in error messages.
        check_geometry: also run the geometry checks of `validate_scene`.

    Raises:
        SceneError: naming the source, the line and field, and the reason.
    """
    try:
        try:
            document = yaml.load(text, Loader=_LineLoader)
        except yaml.MarkedYAMLError as err:
            mark = err.problem_mark
            where = f'line {mark.line + 1}' if mark is not None else ''
            msg = f'not valid YAML: {err.problem}'
            raise SceneError(msg, location=where) from err
        scene, locations = _scene_from_document(document)
    except SceneError as err:
        raise err.within(source=source) from err
    validate_scene(scene, source, check_geometry=check_geometry, object_locations=locations)
    return scene


def _scene_from_document(document: object) -> tuple[Scene, dict[int, str]]:
    if not isinstance(document, _Mapping):
        msg = 'the document must be a mapping of scene fields'
        raise SceneError(msg, location='line 1')
    _check_fields(document, _TOP_FIELDS, 'scene')
    for required in ('version', 'ooi', 'objects'):
        _require(document, required, 'scene')
    if 'format' in document and document['format'] != FORMAT_NAME:
        msg = f'format must be {FORMAT_NAME!r}, got {document["format"]!r}'
        raise SceneError(msg, location=_where(document, 'format'))
    if document['version'] != FORMAT_VERSION:
        msg = f'unsupported version {document["version"]!r} (this reader reads {FORMAT_VERSION})'
        raise SceneError(msg, location=_where(document, 'version'))
    shelf_mode = document.get('shelf', 'reference')
    if shelf_mode not in _SHELF_MODES:
        msg = f'shelf must be one of {_SHELF_MODES}, got {shelf_mode!r}'
        raise SceneError(msg, location=_where(document, 'shelf'))
    entries = document['objects']
    if not isinstance(entries, list):
        msg = 'objects must be a list'
        raise SceneError(msg, location=_where(document, 'objects'))
    parts = reference_shelf_parts() if shelf_mode == 'reference' else ()
    objects = list(parts)
    locations = {part.id: _where(document, 'shelf') for part in parts}
    for index, entry in enumerate(entries):
        obj = _object_from_entry(entry, index, document.key_lines['objects'])
        line = entry.line
        if obj.id in locations:
            msg = f'duplicate object id {obj.id} (first at {locations[obj.id]})'
            raise SceneError(msg, location=_where(entry, 'id'))
        if obj.kind is ObjectKind.SHELF and shelf_mode == 'reference':
            msg = "shelf parts may only be listed with 'shelf: explicit'"
            raise SceneError(msg, location=_where(entry, 'kind'))
        objects.append(obj)
        locations[obj.id] = f'line {line}'
    ooi_id = _integer(document, 'ooi')
    pregrasp = _pose(document['pregrasp'], 'pregrasp') if 'pregrasp' in document else None
    name = document.get('name', '')
    if not isinstance(name, str | int):
        msg = 'name must be a string'
        raise SceneError(msg, location=_where(document, 'name'))
    try:
        scene = Scene(tuple(sorted(objects, key=lambda o: o.id)), ooi_id, pregrasp, str(name))
    except SceneError as err:
        raise err.within(location=f'line {document.key_lines["ooi"]}') from err
    return scene, locations


def _object_from_entry(entry: object, index: int, list_line: int) -> SceneObject:
    if not isinstance(entry, _Mapping):
        msg = f'objects[{index}] must be a mapping of object fields'
        raise SceneError(msg, location=f'line {list_line}')
    context = f'objects[{index}]'
    for required in ('id', 'kind', 'shape'):
        _require(entry, required, context)
    object_id = _integer(entry, 'id')
    kind = _enum(entry, 'kind', ObjectKind)
    shape = _enum(entry, 'shape', Shape)
    _check_fields(entry, _COMMON_OBJECT_FIELDS | _SIZE_FIELDS[shape], f'{shape.value} {context}')
    for required in ('position', 'mass', 'friction'):
        _require(entry, required, context)
    if shape is Shape.BOX:
        _require(entry, 'half_extents', context)
        hx, hy, hz = _vector(entry, 'half_extents', 3)
        half_extents = (hx, hy, hz)
    else:
        _require(entry, 'radius', context)
        _require(entry, 'height', context)
        radius, height = _number(entry, 'radius'), _number(entry, 'height')
        half_extents = (radius, radius, height / 2.0)
    name = entry.get('name', '')
    if not isinstance(name, str):
        msg = 'name must be a string'
        raise SceneError(msg, location=_where(entry, 'name'))
    try:
        return SceneObject(
            id=object_id,
            shape=shape,
            kind=kind,
            pose=_pose(entry, context),
            half_extents=half_extents,
            mass=_number(entry, 'mass'),
            friction=_number(entry, 'friction'),
            name=name,
        )
    except SceneError as err:
        field_name = err.location.rpartition(' field ')[2] if ' field ' in err.location else ''
        key = {'size': 'half_extents' if shape is Shape.BOX else 'radius'}.get(
            field_name, field_name
        )
        line = entry.key_lines.get(key, entry.line)
        raise err.within(location=f'line {line}') from err


def _pose(mapping: object, context: str) -> Pose:
    if not isinstance(mapping, _Mapping):
        msg = f'{context} must be a mapping with position and orientation or rpy'
        raise SceneError(msg, location=f'field {context}')
    if context == 'pregrasp':
        _check_fields(mapping, _POSE_FIELDS, context)
        _require(mapping, 'position', context)
    if 'orientation' in mapping and 'rpy' in mapping:
        msg = 'give orientation (quaternion) or rpy, not both'
        raise SceneError(msg, location=_where(mapping, 'rpy'))
    x, y, z = _vector(mapping, 'position', 3)
    if 'rpy' in mapping:
        roll, pitch, yaw = _vector(mapping, 'rpy', 3)
        pose = Pose.from_xyz_rpy(x, y, z, roll, pitch, yaw)
    elif 'orientation' in mapping:
        qx, qy, qz, qw = _vector(mapping, 'orientation', 4)
        pose = Pose((x, y, z), (qx, qy, qz, qw))
    else:
        pose = Pose((x, y, z))
    if context == 'pregrasp':
        _check_pregrasp_numbers(mapping, pose)
    return pose


def _check_pregrasp_numbers(mapping: _Mapping, pose: Pose) -> None:
    if not all(math.isfinite(v) for v in (*pose.position, *pose.orientation)):
        msg = 'the pre-grasp must be finite numbers (got NaN or inf)'
        raise SceneError(msg, location=f'line {mapping.line} field pregrasp')
    if pose.quaternion_norm_error() > 1e-6:
        norm = math.sqrt(sum(c * c for c in pose.orientation))
        msg = f'orientation quaternion has norm {norm:.6g}, not 1'
        raise SceneError(msg, location=_where(mapping, 'orientation'))


def _where(mapping: _Mapping, key: str) -> str:
    return f'line {mapping.key_lines.get(key, mapping.line)} field {key}'


def _check_fields(mapping: _Mapping, allowed: frozenset[str], context: str) -> None:
    unknown = sorted(set(mapping) - allowed)
    if unknown:
        msg = f'unknown field {unknown[0]!r} in {context} (allowed: {", ".join(sorted(allowed))})'
        raise SceneError(msg, location=_where(mapping, unknown[0]))


def _require(mapping: _Mapping, key: str, context: str) -> None:
    if key not in mapping:
        msg = f'{context} has no {key!r} field'
        raise SceneError(msg, location=f'line {mapping.line} field {key}')


def _integer(mapping: _Mapping, key: str) -> int:
    value = mapping[key]
    if isinstance(value, bool) or not isinstance(value, int):
        msg = f'{key} must be an integer, got {value!r}'
        raise SceneError(msg, location=_where(mapping, key))
    return value


def _number(mapping: _Mapping, key: str) -> float:
    value = mapping[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        msg = f'{key} must be a number, got {value!r}'
        raise SceneError(msg, location=_where(mapping, key))
    return float(value)


def _vector(mapping: _Mapping, key: str, length: int) -> tuple[float, ...]:
    value = mapping[key]
    if (
        not isinstance(value, list)
        or len(value) != length
        or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
    ):
        msg = f'{key} must be a list of {length} numbers, got {value!r}'
        raise SceneError(msg, location=_where(mapping, key))
    return tuple(float(v) for v in value)


def _enum(mapping: _Mapping, key: str, enum_type: type[Shape] | type[ObjectKind]) -> Any:
    value = mapping[key]
    choices = [member.value for member in enum_type]
    if value not in choices:
        msg = f'unknown {key} {value!r} (one of {", ".join(choices)})'
        raise SceneError(msg, location=_where(mapping, key))
    return enum_type(value)


class _FlowList(list[float]):
    """A vector written inline: ``[x, y, z]``."""


class _SceneDumper(yaml.CSafeDumper):
    """A safe dumper that writes `_FlowList` vectors inline."""


_SceneDumper.add_representer(
    _FlowList,
    lambda dumper, data: dumper.represent_sequence('tag:yaml.org,2002:seq', data, flow_style=True),
)


def _flow(values: Vector3 | Quaternion) -> _FlowList:
    return _FlowList(float(v) for v in values)


def format_yaml_scene(scene: Scene) -> str:
    """The YAML text (format version 1) of ``scene``."""
    reference_shelf = scene.shelf_parts == reference_shelf_parts()
    document: dict[str, object] = {
        'format': FORMAT_NAME,
        'version': FORMAT_VERSION,
        'name': scene.name,
        'ooi': scene.ooi_id,
        'shelf': 'reference' if reference_shelf else 'explicit',
    }
    if scene.pregrasp is not None:
        document['pregrasp'] = {
            'position': _flow(scene.pregrasp.position),
            'orientation': _flow(scene.pregrasp.orientation),
        }
    listed = [o for o in scene.objects if not (reference_shelf and o.kind is ObjectKind.SHELF)]
    document['objects'] = [_object_entry(o) for o in listed]
    header = f'# m4m scene, format version {FORMAT_VERSION}: metres, radians, kg\n'
    body: str = yaml.dump(document, Dumper=_SceneDumper, sort_keys=False, allow_unicode=True)
    return header + body


def _object_entry(obj: SceneObject) -> Mapping[str, object]:
    entry: dict[str, object] = {
        'id': obj.id,
        'kind': obj.kind.value,
        'shape': obj.shape.value,
        'position': _flow(obj.pose.position),
        'orientation': _flow(obj.pose.orientation),
    }
    if obj.shape is Shape.BOX:
        entry['half_extents'] = _flow(obj.half_extents)
    else:
        entry['radius'] = float(obj.half_extents[0])
        entry['height'] = float(2.0 * obj.half_extents[2])
    entry['mass'] = float(obj.mass)
    entry['friction'] = float(obj.friction)
    if obj.name:
        entry['name'] = obj.name
    return entry


def write_yaml_scene(scene: Scene, path: str | Path) -> Path:
    """Write ``scene`` as an m4m YAML scene file; returns the path written."""
    path = Path(path)
    path.write_text(format_yaml_scene(scene), encoding='utf-8')
    return path
