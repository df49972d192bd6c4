"""The scene model: shelf parts, immovable obstacles, movable objects, the object of interest.

Every value is frozen and hashable. Per-object invariants (finite numbers, unit quaternions,
positive sizes, non-negative masses) are checked on construction and raise `SceneError` naming
the object and field; whole-scene geometry (inside the shelf, no interpenetration, resting on
the floor) is checked by `m4m_core.scene.validation`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from m4m_core.geometry import UNIT_QUATERNION_TOLERANCE, Pose, Vector3
from m4m_core.scene.errors import SceneError


class Shape(enum.Enum):
    """Primitive shape of an object."""

    BOX = 'box'
    CYLINDER = 'cylinder'


class ObjectKind(enum.Enum):
    """How the planner may treat an object."""

    SHELF = 'shelf'
    """A static part of the shelf (floor, walls, top)."""
    IMMOVABLE = 'immovable'
    """Must never be touched, by the robot or by another object (the OoI is one of these)."""
    MOVABLE = 'movable'
    """May be pushed, within the interaction constraints."""


@dataclass(frozen=True, slots=True)
class SceneObject:
    """One rigid object of a scene.

    Attributes:
        id: unique integer id (shelf parts are 1 to 5 in the reference scenes).
        shape: box or cylinder.
        kind: shelf part, immovable obstacle or movable object.
        pose: pose of the object's centre in the planning frame.
        half_extents: half sizes along the object's own x, y, z axes in metres; for a
            cylinder (radius, radius, height / 2).
        mass: in kg; 0 for shelf parts (static).
        friction: lateral (Coulomb) friction coefficient, dimensionless, >= 0.
        name: optional human-readable label (e.g. a database class).
    """

    id: int
    shape: Shape
    kind: ObjectKind
    pose: Pose
    half_extents: Vector3
    mass: float
    friction: float
    name: str = ''

    def __post_init__(self) -> None:
        where = f'object {self.id}'
        numbers = (*self.pose.position, *self.pose.orientation, *self.half_extents)
        if not all(math.isfinite(v) for v in (*numbers, self.mass, self.friction)):
            msg = 'pose, size, mass and friction must be finite numbers (got NaN or inf)'
            raise SceneError(msg, location=where)
        if self.pose.quaternion_norm_error() > UNIT_QUATERNION_TOLERANCE:
            norm = math.sqrt(sum(c * c for c in self.pose.orientation))
            msg = f'orientation quaternion has norm {norm:.6g}, not 1'
            raise SceneError(msg, location=f'{where} field orientation')
        if min(self.half_extents) <= 0:
            msg = f'sizes must be positive, got half_extents {self.half_extents}'
            raise SceneError(msg, location=f'{where} field size')
        if self.shape is Shape.CYLINDER and not math.isclose(
            self.half_extents[0], self.half_extents[1], rel_tol=1e-9, abs_tol=1e-12
        ):
            msg = f'a cylinder needs equal x and y radii, got {self.half_extents[:2]}'
            raise SceneError(msg, location=f'{where} field size')
        if self.mass < 0:
            msg_0 = f'mass must be >= 0 kg, got {self.mass}'
            raise SceneError(msg_0, location=f'{where} field mass')
        if self.kind is not ObjectKind.SHELF and self.mass == 0:
            msg = 'only shelf parts may have zero mass (a mass of 0 makes a body static)'
            raise SceneError(msg, location=f'{where} field mass')
        if self.friction < 0:
            msg = f'friction must be >= 0, got {self.friction}'
            raise SceneError(msg, location=f'{where} field friction')

    @property
    def radius(self) -> float:
        """Cylinder radius in metres (for a box, half the footprint diagonal)."""
        if self.shape is Shape.CYLINDER:
            return self.half_extents[0]
        return math.hypot(self.half_extents[0], self.half_extents[1])

    @property
    def height(self) -> float:
        """Full height along the object's z axis, in metres."""
        return 2.0 * self.half_extents[2]

    @property
    def is_movable(self) -> bool:
        """True for movable objects."""
        return self.kind is ObjectKind.MOVABLE

    def world_aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Tight axis-aligned bounding box (lower, upper corners) in the planning frame, metres."""
        rot = self.pose.rotation()
        centre = np.asarray(self.pose.position)
        if self.shape is Shape.BOX:
            half = np.abs(rot) @ np.asarray(self.half_extents)
        else:
            r, h = self.half_extents[0], self.half_extents[2]
            axis = rot[:, 2]
            # A cylinder's extent along world axis i: |axis_i| h + r sqrt(1 - axis_i^2).
            half = np.abs(axis) * h + r * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))
        return centre - half, centre + half

    def moved_to(self, pose: Pose) -> SceneObject:
        """The same object at another pose."""
        return replace(self, pose=pose)


@dataclass(frozen=True, slots=True)
class Scene:
    """A shelf retrieval problem.

    Attributes:
        objects: every object, shelf parts included, in id order.
        ooi_id: id of the object of interest; it must be an immovable object.
        pregrasp: the published pre-grasp pose of the gripper's planning frame, if known.
        name: an identifier such as the benchmark id (``'300000'``).
    """

    objects: tuple[SceneObject, ...]
    ooi_id: int
    pregrasp: Pose | None = None
    name: str = ''
    _by_id: Mapping[int, SceneObject] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        by_id: dict[int, SceneObject] = {}
        for obj in self.objects:
            if obj.id in by_id:
                msg = 'duplicate object id'
                raise SceneError(msg, location=f'object {obj.id}')
            by_id[obj.id] = obj
        object.__setattr__(self, '_by_id', by_id)
        ooi = by_id.get(self.ooi_id)
        if ooi is None:
            msg = f'object of interest {self.ooi_id} is not among the objects'
            raise SceneError(msg, location='ooi')
        if ooi.kind is not ObjectKind.IMMOVABLE:
            msg = f'object of interest {self.ooi_id} must be immovable, it is {ooi.kind.value}'
            raise SceneError(msg, location='ooi')

    def __getitem__(self, object_id: int) -> SceneObject:
        """The object with this id; `KeyError` if there is none."""
        return self._by_id[object_id]

    def __contains__(self, object_id: object) -> bool:
        return object_id in self._by_id

    @property
    def ooi(self) -> SceneObject:
        """The object of interest."""
        return self._by_id[self.ooi_id]

    def of_kind(self, kind: ObjectKind) -> tuple[SceneObject, ...]:
        """All objects of one kind, in id order."""
        return tuple(o for o in self.objects if o.kind is kind)

    @property
    def shelf_parts(self) -> tuple[SceneObject, ...]:
        """The static shelf boxes."""
        return self.of_kind(ObjectKind.SHELF)

    @property
    def immovables(self) -> tuple[SceneObject, ...]:
        """Immovable obstacles, the object of interest included."""
        return self.of_kind(ObjectKind.IMMOVABLE)

    @property
    def obstacles(self) -> tuple[SceneObject, ...]:
        """Immovable obstacles other than the object of interest."""
        return tuple(o for o in self.immovables if o.id != self.ooi_id)

    @property
    def movables(self) -> tuple[SceneObject, ...]:
        """Movable objects."""
        return self.of_kind(ObjectKind.MOVABLE)

    @property
    def level(self) -> int:
        """Number of movable objects (0, 5, 10 or 15 in the benchmark)."""
        return len(self.movables)

    def with_poses(self, poses: Mapping[int, Pose]) -> Scene:
        """The same scene with some objects moved.

        Args:
            poses: new pose per object id; ids not in the scene raise `SceneError`.
        """
        unknown = sorted(set(poses) - set(self._by_id))
        if unknown:
            msg = f'unknown object ids {unknown}'
            raise SceneError(msg, location='poses')
        moved = tuple(o.moved_to(poses[o.id]) if o.id in poses else o for o in self.objects)
        return replace(self, objects=moved)

    def with_objects(self, objects: Iterable[SceneObject]) -> Scene:
        """The same problem with another object list (same OoI id, pre-grasp and name)."""
        return replace(self, objects=tuple(sorted(objects, key=lambda o: o.id)))
