"""The object database: what perception's class ids mean (shape, size, mass, friction, movability).

The YAML file maps class ids to entries::

    classes:
      ycb_005_tomato_soup_can:
        shape: cylinder          # box or cylinder
        size: [0.066, 0.066, 0.101]  # full size along the object's x, y, z [m];
                                 # a cylinder: diameter, diameter, height
        mass: 0.349              # [kg], > 0
        friction: 0.8            # lateral Coulomb coefficient, >= 0
        movable: true            # false: an immovable obstacle (never to be touched)

Every error names the file, the class and the field.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from m4m_core.errors import M4MError
from m4m_core.geometry import Vector3
from m4m_core.scene.model import ObjectKind, Shape

PACKAGE = 'm4m_ros'
DEFAULT_DATABASE = 'object_database.yaml'
"""File name of the shipped database in the config folder."""

_FIELDS = ('shape', 'size', 'mass', 'friction', 'movable')


class ObjectDatabaseError(M4MError, ValueError):
    """A malformed object database, or a lookup of an unknown class.

    The text reads ``<source>: class <name> field <field>: <reason>``.

    Attributes:
        source: the file.
        class_id: the class concerned ('' for file-level problems).
        field: the field concerned ('' if none).
        reason: what is wrong.
    """

    def __init__(self, reason: str, *, source: str = '', class_id: str = '', field: str = ''):
        self.source = source
        self.class_id = class_id
        self.field = field
        self.reason = reason
        where = ' '.join(
            part
            for part in (
                f'class {class_id}' if class_id else '',
                f'field {field}' if field else '',
            )
            if part
        )
        prefix = ': '.join(p for p in (source, where) if p)
        super().__init__(f'{prefix}: {reason}' if prefix else reason)


@dataclass(frozen=True, slots=True)
class ObjectClass:
    """One database entry.

    Attributes:
        name: the class id.
        shape: box or cylinder.
        size: full size along the object's x, y, z in metres (cylinder: 2r, 2r, height).
        mass: in kg, > 0.
        friction: lateral Coulomb friction coefficient, >= 0.
        movable: True for clutter that may be pushed, False for immovable obstacles.
    """

    name: str
    shape: Shape
    size: Vector3
    mass: float
    friction: float
    movable: bool

    @property
    def half_extents(self) -> Vector3:
        """Half sizes in metres, as `m4m_core.scene.model.SceneObject` wants them."""
        x, y, z = self.size
        return x / 2.0, y / 2.0, z / 2.0

    @property
    def kind(self) -> ObjectKind:
        """MOVABLE or IMMOVABLE."""
        return ObjectKind.MOVABLE if self.movable else ObjectKind.IMMOVABLE


class ObjectDatabase(Mapping[str, ObjectClass]):
    """Class id → `ObjectClass`, read-only.

    Args:
        classes: the entries.
        source: the file they came from, for error messages.
    """

    def __init__(self, classes: Mapping[str, ObjectClass], source: str = '') -> None:
        self._classes = dict(classes)
        self.source = source

    def __getitem__(self, class_id: str) -> ObjectClass:
        return self._classes[class_id]

    def __iter__(self) -> Iterator[str]:
        return iter(self._classes)

    def __len__(self) -> int:
        return len(self._classes)

    def lookup(self, class_id: str) -> ObjectClass:
        """The entry of ``class_id``.

        Raises:
            ObjectDatabaseError: for an unknown class.
        """
        try:
            return self._classes[class_id]
        except KeyError:
            msg = f'unknown class ({len(self._classes)} classes known)'
            raise ObjectDatabaseError(msg, source=self.source, class_id=class_id) from None


def _number(value: Any, source: str, class_id: str, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        msg = f'must be a finite number, got {value!r}'
        raise ObjectDatabaseError(msg, source=source, class_id=class_id, field=field)
    return float(value)


def _entry(class_id: str, entry: Any, source: str) -> ObjectClass:
    def fail(reason: str, field: str = '') -> ObjectDatabaseError:
        return ObjectDatabaseError(reason, source=source, class_id=class_id, field=field)

    if not isinstance(entry, dict):
        msg = f'must be a mapping of {list(_FIELDS)}, got {type(entry).__name__}'
        raise fail(msg)
    unknown = sorted(set(entry) - set(_FIELDS))
    if unknown:
        msg = f'unknown fields {unknown}; the fields are {list(_FIELDS)}'
        raise fail(msg)
    missing = [f for f in _FIELDS if f not in entry]
    if missing:
        msg = 'missing'
        raise fail(msg, missing[0])
    try:
        shape = Shape(entry['shape'])
    except ValueError:
        msg = f"must be 'box' or 'cylinder', got {entry['shape']!r}"
        raise fail(msg, 'shape') from None
    size = entry['size']
    if not isinstance(size, list) or len(size) != 3:
        msg = f'must be a list of 3 numbers [m], got {size!r}'
        raise fail(msg, 'size')
    x, y, z = (_number(v, source, class_id, 'size') for v in size)
    if min(x, y, z) <= 0:
        msg = f'sizes must be > 0 m, got {size}'
        raise fail(msg, 'size')
    if shape is Shape.CYLINDER and x != y:
        msg = f'a cylinder needs equal x and y sizes (its diameter), got {size}'
        raise fail(msg, 'size')
    mass = _number(entry['mass'], source, class_id, 'mass')
    if mass <= 0:
        msg = f'must be > 0 kg, got {mass}'
        raise fail(msg, 'mass')
    friction = _number(entry['friction'], source, class_id, 'friction')
    if friction < 0:
        msg = f'must be >= 0, got {friction}'
        raise fail(msg, 'friction')
    movable = entry['movable']
    if not isinstance(movable, bool):
        msg = f'must be true or false, got {movable!r}'
        raise fail(msg, 'movable')
    return ObjectClass(class_id, shape, (x, y, z), mass, friction, movable)


def load_object_database(path: str | Path) -> ObjectDatabase:
    """Read and check a database file (see the module docstring for the format).

    Raises:
        ObjectDatabaseError: naming the file, class and field of the first problem.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as err:
        msg = f'cannot read the object database: {err.strerror}'
        raise ObjectDatabaseError(msg, source=source) from err
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as err:
        msg = f'not valid YAML: {err}'
        raise ObjectDatabaseError(msg, source=source) from err
    if not isinstance(document, dict) or not isinstance(document.get('classes'), dict):
        msg = "needs a top-level 'classes:' mapping of class id to entry"
        raise ObjectDatabaseError(msg, source=source)
    classes = {}
    for class_id, entry in document['classes'].items():
        if not isinstance(class_id, str) or not class_id:
            msg = f'class ids must be non-empty strings, got {class_id!r}'
            raise ObjectDatabaseError(msg, source=source)
        classes[class_id] = _entry(class_id, entry, source)
    return ObjectDatabase(classes, source)


def config_directories() -> list[Path]:
    """Where shipped config files are looked for, in order.

    The source checkout's ``config/`` when running from one (an editable install: the
    checkout is the truth, installed copies may be stale), then ``<prefix>/share/m4m_ros/config``
    for each prefix on ``AMENT_PREFIX_PATH`` and the running environment's prefix (what
    `m4m_ros.install_layout` and colcon install).
    """
    checkout = Path(__file__).resolve().parents[1] / 'config'
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    folders = [checkout] if checkout.is_dir() else []
    return folders + [Path(p) / 'share' / PACKAGE / 'config' for p in prefixes]


def resolve_config_path(name: str | Path) -> Path:
    """An existing config file: ``name`` as given, else looked up in `config_directories`.

    Raises:
        FileNotFoundError: naming every place looked in.
    """
    path = Path(name)
    if path.is_file():
        return path
    candidates = [folder / path for folder in config_directories()]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    looked = ', '.join(str(c) for c in [path, *candidates])
    msg = f'config file {name} not found (looked in {looked})'
    raise FileNotFoundError(msg)
