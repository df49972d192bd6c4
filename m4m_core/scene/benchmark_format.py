"""Reader and writer of the benchmark scene files ``plan_<id>_SCENE.txt``.

The format is the one of the M4M authors' scene files (docs/reference.md §1.4, docs/formats.md
"Benchmark scene format"): tagged blocks ``O`` (objects), ``R`` (robot base pose, must be
identity), ``S`` (an old joint state, read and ignored), ``G`` (pre-grasp as x, y, z and ZYX
Euler angles yaw = a, pitch = b, roll = c) and ``ooi`` (id of the object of interest). Object
rows are ``id, shape, type, x, y, z, roll, pitch, yaw, x_size, y_size, z_size, mass, mu,
movable`` with box sizes as half-extents and cylinder sizes as radius, radius, full height.

Writing then reading gives an equal scene (floats are written with ``repr`` and Euler angles
are chosen to rebuild the very same quaternion, see `exact_rpy`) for every scene whose
orientations come from angles: all benchmark files and generated scenes. The format has no
object names: shelf parts get the reference names, other names are dropped.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from m4m_core.geometry import Pose, Quaternion, Vector3, quaternion_from_rpy, rpy_from_quaternion
from m4m_core.scene.errors import SceneError
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.validation import named_shelf_part, validate_scene

OBJECT_FIELDS = (
    'id',
    'shape',
    'type',
    'x',
    'y',
    'z',
    'roll',
    'pitch',
    'yaw',
    'x_size',
    'y_size',
    'z_size',
    'mass',
    'mu',
    'movable',
)
"""Column names of an ``O`` row, in file order."""

SHAPE_CODES: dict[int, Shape] = {0: Shape.BOX, 2: Shape.CYLINDER}
"""Shape column values (1, a sphere in the reference code, is not supported)."""

TYPE_CODES: dict[int, ObjectKind] = {
    -1: ObjectKind.SHELF,
    0: ObjectKind.IMMOVABLE,
    1: ObjectKind.MOVABLE,
}
"""Type column values."""

IGNORED_TRAILING_TAGS = frozenset({'A', 'W', 'P', 'J', 'N'})
"""Tags of the generator's trajectory blocks; everything from the first of them on is ignored."""

_TAGS = frozenset({'O', 'R', 'S', 'G', 'ooi'}) | IGNORED_TRAILING_TAGS
_FLIPPED_ROLL_TOLERANCE = 1e-3
_ID_PATTERN = re.compile(r'plan_(\d+)_SCENE')


class _Lines:
    """Non-blank lines of a file with their 1-based line numbers."""

    def __init__(self, text: str) -> None:
        self._items = [
            (number, line.strip())
            for number, line in enumerate(text.splitlines(), start=1)
            if line.strip()
        ]
        self._next = 0

    def peek(self) -> tuple[int, str] | None:
        return self._items[self._next] if self._next < len(self._items) else None

    def take(self) -> tuple[int, str] | None:
        item = self.peek()
        if item is not None:
            self._next += 1
        return item

    def rows_until_tag(self) -> Iterator[tuple[int, str]]:
        """Lines up to (not including) the next tag line or the end."""
        while (item := self.peek()) is not None and item[1] not in _TAGS:
            self._next += 1
            yield item


def scene_name_from_path(path: Path) -> str:
    """The benchmark id (``'300000'``) of a ``plan_<id>_SCENE`` file, else the file stem."""
    match = _ID_PATTERN.search(path.name)
    return match.group(1) if match else path.stem


def read_benchmark_scene(path: str | Path, *, check_geometry: bool = True) -> Scene:
    """Read and validate a ``plan_<id>_SCENE.txt`` file.

    Args:
        path: the file; its ``<id>`` becomes `Scene.name`.
        check_geometry: also run the whole-scene geometry checks of `validate_scene`
            (inside the shelf, no interpenetration, resting on the floor).

    Raises:
        SceneError: naming the file, the line (and field) and the reason.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as err:
        msg = f'cannot read the file: {err.strerror}'
        raise SceneError(msg, source=str(path)) from err
    return parse_benchmark_scene(
        text, source=str(path), name=scene_name_from_path(path), check_geometry=check_geometry
    )


def parse_benchmark_scene(
    text: str, *, source: str = '', name: str = '', check_geometry: bool = True
) -> Scene:
    """Parse the text of a benchmark scene file.

    Args:
        text: the file contents.
        source: file name used in error messages.
        name: the scene name (benchmark id).
        check_geometry: also run the geometry checks of `validate_scene`.

    Raises:
        SceneError: naming the source, the line (and field) and the reason.
    """
    lines = _Lines(text)
    blocks: dict[str, int] = {}
    rows: list[tuple[int, SceneObject]] = []
    pregrasp: Pose | None = None
    ooi_id: int | None = None
    ooi_line = 0
    try:
        while (item := lines.take()) is not None:
            number, tag = item
            if tag in IGNORED_TRAILING_TAGS:
                break
            if tag not in _TAGS:
                msg = f'expected a block tag (O, R, S, G or ooi), got {tag!r}'
                raise SceneError(msg, location=f'line {number}')
            if tag in blocks:
                msg = f'second {tag!r} block (the first starts on line {blocks[tag]})'
                raise SceneError(msg, location=f'line {number}')
            blocks[tag] = number
            if tag == 'O':
                rows = _parse_objects(lines, number)
            elif tag == 'R':
                _check_robot_pose(*_single_row(lines, number, 'R', 7))
            elif tag == 'S':
                _skip_joint_state(lines, number)
            elif tag == 'G':
                pregrasp = _parse_pregrasp(*_single_row(lines, number, 'G', 6))
            else:
                row_number, fields = _single_row(lines, number, 'ooi', 1)
                ooi_id = _parse_int(fields[0], f'line {row_number}', 'object of interest id')
                ooi_line = row_number
        if 'O' not in blocks:
            msg = "the file has no 'O' block"
            raise SceneError(msg, location='file')
        if ooi_id is None:
            msg = "the file has no 'ooi' block"
            raise SceneError(msg, location='file')
        locations = _object_locations(rows)
        objects = tuple(sorted((obj for _, obj in rows), key=lambda o: o.id))
        try:
            scene = Scene(objects, ooi_id, pregrasp, name)
        except SceneError as err:
            raise err.within(location=f'line {ooi_line}') from err
    except SceneError as err:
        raise err.within(source=source) from err
    validate_scene(scene, source, check_geometry=check_geometry, object_locations=locations)
    return scene


def _object_locations(rows: list[tuple[int, SceneObject]]) -> dict[int, str]:
    locations: dict[int, str] = {}
    for number, obj in rows:
        if obj.id in locations:
            msg = f'duplicate object id {obj.id} (first on {locations[obj.id]})'
            raise SceneError(msg, location=f'line {number} field id')
        locations[obj.id] = f'line {number}'
    return locations


def _parse_objects(lines: _Lines, tag_line: int) -> list[tuple[int, SceneObject]]:
    count_item = lines.take()
    if count_item is None:
        msg = 'the O block has no object count'
        raise SceneError(msg, location=f'line {tag_line}')
    count_line, count_text = count_item
    count = _parse_int(count_text, f'line {count_line}', 'object count')
    rows = list(lines.rows_until_tag())
    if len(rows) != count:
        msg = f'O says {count} objects but {len(rows)} rows follow'
        raise SceneError(msg, location=f'line {count_line}')
    return [(number, _parse_object_row(number, row)) for number, row in rows]


def _parse_object_row(number: int, row: str) -> SceneObject:
    where = f'line {number}'
    fields = [f.strip() for f in row.split(',')]
    if len(fields) != len(OBJECT_FIELDS):
        msg = f'expected {len(OBJECT_FIELDS)} comma-separated fields, got {len(fields)}'
        raise SceneError(msg, location=where)
    values = dict(zip(OBJECT_FIELDS, fields, strict=True))
    object_id = _parse_int(values['id'], where, 'id')
    shape_code = _parse_int(values['shape'], where, 'shape')
    if shape_code not in SHAPE_CODES:
        msg = f'unknown shape {shape_code} (0 = box, 2 = cylinder)'
        raise SceneError(msg, location=f'{where} field shape')
    type_code = _parse_int(values['type'], where, 'type')
    if type_code not in TYPE_CODES:
        msg = f'unknown type {type_code} (-1 = shelf, 0 = immovable, 1 = movable)'
        raise SceneError(msg, location=f'{where} field type')
    kind = TYPE_CODES[type_code]
    movable_text = values['movable']
    if movable_text not in ('True', 'False'):
        msg = f'movable must be True or False, got {movable_text!r}'
        raise SceneError(msg, location=f'{where} field movable')
    if (movable_text == 'True') != (kind is ObjectKind.MOVABLE):
        msg = f'movable is {movable_text} but type is {type_code}'
        raise SceneError(msg, location=f'{where} field movable')
    number_fields = OBJECT_FIELDS[3:14]
    x, y, z, roll, pitch, yaw, sx, sy, sz, mass, mu = (
        _parse_float(values[f], where, f) for f in number_fields
    )
    shape = SHAPE_CODES[shape_code]
    half_extents: Vector3 = (sx, sy, sz) if shape is Shape.BOX else (sx, sy, sz / 2.0)
    try:
        obj = SceneObject(
            id=object_id,
            shape=shape,
            kind=kind,
            pose=Pose.from_xyz_rpy(x, y, z, roll, pitch, yaw),
            half_extents=half_extents,
            mass=mass,
            friction=mu,
        )
    except SceneError as err:
        raise err.within(location=where) from err
    return named_shelf_part(obj)


def _single_row(lines: _Lines, tag_line: int, tag: str, width: int) -> tuple[int, list[str]]:
    rows = list(lines.rows_until_tag())
    if len(rows) != 1:
        msg = f'the {tag} block needs exactly one line, got {len(rows)}'
        raise SceneError(msg, location=f'line {tag_line}')
    number, row = rows[0]
    fields = [f.strip() for f in row.split(',')]
    if len(fields) != width:
        msg = f'expected {width} comma-separated fields, got {len(fields)}'
        raise SceneError(msg, location=f'line {number}')
    return number, fields


def _check_robot_pose(number: int, fields: list[str]) -> None:
    names = ('x', 'y', 'z', 'qx', 'qy', 'qz', 'qw')
    values = [_parse_float(f, f'line {number}', n) for f, n in zip(fields, names, strict=True)]
    if values != [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]:
        msg = f'the robot base pose must be the identity (0,0,0,0,0,0,1), got {values}'
        raise SceneError(msg, location=f'line {number} block R')


def _skip_joint_state(lines: _Lines, tag_line: int) -> None:
    count_item = lines.take()
    if count_item is None:
        msg = 'the S block has no joint count'
        raise SceneError(msg, location=f'line {tag_line}')
    count_line, count_text = count_item
    count = _parse_int(count_text, f'line {count_line}', 'joint count')
    rows = list(lines.rows_until_tag())
    if len(rows) != count:
        msg = f'S says {count} joints but {len(rows)} rows follow'
        raise SceneError(msg, location=f'line {count_line}')


def _parse_pregrasp(number: int, fields: list[str]) -> Pose:
    where = f'line {number}'
    names = ('x', 'y', 'z', 'a (yaw)', 'b (pitch)', 'c (roll)')
    x, y, z, yaw, pitch, roll = (
        _parse_float(f, where, n) for f, n in zip(fields, names, strict=True)
    )
    if abs(abs(roll) - math.pi) < _FLIPPED_ROLL_TOLERANCE:
        # The reference parser's convention (docs/reference.md §1.4): a stored roll of ±π
        # (with pitch ±π) is the same rotation as yaw + π.
        roll, pitch, yaw = 0.0, 0.0, yaw + math.pi
    values = (x, y, z, roll, pitch, yaw)
    if not all(math.isfinite(v) for v in values):
        msg = 'the pre-grasp must be finite numbers (got NaN or inf)'
        raise SceneError(msg, location=where)
    return Pose.from_xyz_rpy(*values)


def _parse_int(text: str, where: str, field_name: str) -> int:
    try:
        return int(text)
    except ValueError:
        msg = f'{field_name} must be an integer, got {text!r}'
        raise SceneError(msg, location=f'{where} field {field_name}') from None


def _parse_float(text: str, where: str, field_name: str) -> float:
    try:
        return float(text)
    except ValueError:
        msg = f'{field_name} must be a number, got {text!r}'
        raise SceneError(msg, location=f'{where} field {field_name}') from None


def exact_rpy(q: Quaternion, *, avoid_flipped_roll: bool = False) -> Vector3:
    """Roll, pitch, yaw in radians whose `quaternion_from_rpy` is exactly ``q``.

    `rpy_from_quaternion` alone can be off by an ulp (and gives yaw in (-π, π], which flips
    the quaternion's sign for yaw > π); this searches the few neighbouring floats (and yaws
    up to two turns away) for angles that rebuild ``q`` bit for bit. Such angles exist for
    every quaternion made from angles (files read, generated scenes); for another quaternion
    the closest angles are returned (an error of about 1e-16).

    Args:
        q: unit quaternion (x, y, z, w).
        avoid_flipped_roll: never return a roll of ±π (the ``G`` block reads such a roll as
            the reference parser's flipped convention); use the equivalent
            (roll - π, π - pitch, yaw + π) instead.
    """
    roll, pitch, yaw = rpy_from_quaternion(q)
    if avoid_flipped_roll and abs(abs(roll) - math.pi) < _FLIPPED_ROLL_TOLERANCE:
        roll, pitch, yaw = roll - math.copysign(math.pi, roll), math.pi - pitch, yaw + math.pi
    target = tuple(q)
    for candidate in _angle_candidates(roll, pitch, yaw):
        if quaternion_from_rpy(*candidate) == target:
            return candidate
    return roll, pitch, yaw


def _angle_candidates(roll: float, pitch: float, yaw: float) -> Iterator[Vector3]:
    def near(value: float, steps: int) -> list[float]:
        out = [value]
        up = down = value
        for _ in range(steps):
            up, down = float(np.nextafter(up, math.inf)), float(np.nextafter(down, -math.inf))
            out += [up, down]
        return out

    bases = [yaw + turns * 2.0 * math.pi for turns in (0, 1, -1, 2, -2)]
    yaws = [y for base in bases for y in near(base, 4)]
    for r in near(roll, 2) if roll else [roll]:
        for p in near(pitch, 2) if pitch else [pitch]:
            for y in yaws:
                yield r, p, y


def format_benchmark_scene(scene: Scene) -> str:
    """The text of a benchmark scene file for ``scene`` (``S`` block empty)."""
    lines = ['O', str(len(scene.objects))]
    type_codes = {kind: code for code, kind in TYPE_CODES.items()}
    shape_codes = {shape: code for code, shape in SHAPE_CODES.items()}
    for obj in scene.objects:
        roll, pitch, yaw = exact_rpy(obj.pose.orientation)
        hx, hy, hz = obj.half_extents
        sizes = (hx, hy, hz) if obj.shape is Shape.BOX else (hx, hy, 2.0 * hz)
        numbers = (*obj.pose.position, roll, pitch, yaw, *sizes, obj.mass, obj.friction)
        fields = [str(obj.id), str(shape_codes[obj.shape]), str(type_codes[obj.kind])]
        fields += [repr(float(v)) for v in numbers]
        fields.append(str(obj.kind is ObjectKind.MOVABLE))
        lines.append(','.join(fields))
    lines += ['R', '0.0,0.0,0.0,0.0,0.0,0.0,1.0', 'S', '0']
    if scene.pregrasp is not None:
        roll, pitch, yaw = exact_rpy(scene.pregrasp.orientation, avoid_flipped_roll=True)
        goal = (*scene.pregrasp.position, yaw, pitch, roll)
        lines += ['G', ','.join(repr(float(v)) for v in goal)]
    lines += ['ooi', str(scene.ooi_id)]
    return '\n'.join(lines) + '\n'


def write_benchmark_scene(scene: Scene, path: str | Path) -> Path:
    """Write ``scene`` as a benchmark scene file; returns the path written."""
    path = Path(path)
    path.write_text(format_benchmark_scene(scene), encoding='utf-8')
    return path
