"""Whole-scene checks: the reference shelf, objects inside it, resting, not interpenetrating.

Per-object field checks (finite numbers, unit quaternions, positive sizes, masses) happen when a
`SceneObject` is built; this module checks what needs the whole scene. The rules, chosen to
accept all 400 reference scenes (docs/reference.md §1.5) and nothing physically wrong:

- The shelf parts are exactly the five boxes of the reference shelf (docs/reference.md §1.2).
- Inside the shelf: every other object's centre lies over the floor rectangle
  (x 0.48-1.08, y -0.90…-0.10), its footprint does not cross the side walls or the back wall
  and it stays below the top board (1 mm tolerance). Overhanging the open front edge is allowed,
  as in the dataset (152 objects do, down to x 0.433).
- Resting: the lowest point of every object is on the floor top z = 0.77 within 2 mm.
- No interpenetration: exact box/cylinder tests with python-fcl; two objects (or an object and
  a shelf part) are in error when they overlap by more than 1 mm.

python-fcl 0.7 releases a ``CollisionObject`` without running its C++ destructor, so every
object built and dropped loses 30-80 bytes of native memory. A node validating a scene per
message (scene_ingestion at 30 Hz) grew without bound that way; `overlapping_pairs` therefore
keeps its fcl objects, one per shape, size and slot, and only moves them.
"""

from __future__ import annotations

import functools
import math
import threading
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import replace

import fcl
import numpy as np

from m4m_core.geometry import UNIT_QUATERNION_TOLERANCE
from m4m_core.scene.errors import SceneError
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import (
    FLOOR_TOP_Z,
    INTERIOR_MAX,
    INTERIOR_MIN,
    SHELF_FRICTION,
    shelf_part_poses,
)

PENETRATION_TOLERANCE = 1e-3
"""Largest accepted overlap of two solids, in metres."""

FLOOR_CONTACT_TOLERANCE = 2e-3
"""Largest accepted gap or sink between an object's lowest point and the floor, in metres."""

WALL_TOLERANCE = 1e-3
"""Largest accepted reach of an object's footprint past a side/back wall or the top, in metres."""

_SHELF_GEOMETRY_TOLERANCE = 1e-9


@functools.cache
def reference_shelf_parts() -> tuple[SceneObject, ...]:
    """The five static shelf parts of the reference scenes, ids 1 to 5 (docs/reference.md §1.2)."""
    return tuple(
        SceneObject(
            id=part_id,
            shape=Shape.BOX,
            kind=ObjectKind.SHELF,
            pose=pose,
            half_extents=half,
            mass=0.0,
            friction=SHELF_FRICTION,
            name=name,
        )
        for part_id, name, pose, half in shelf_part_poses()
    )


def named_shelf_part(obj: SceneObject) -> SceneObject:
    """The named reference shelf part equal to ``obj`` up to its name, else ``obj`` unchanged."""
    for part in reference_shelf_parts():
        if replace(obj, name=part.name) == part:
            return part
    return obj


class _Reporter:
    """Builds errors naming the source and, for an object, where it was defined."""

    def __init__(self, source: str, object_locations: Mapping[int, str]) -> None:
        self._source = source
        self._locations = object_locations

    def error(self, reason: str, object_id: int | None = None, location: str = '') -> SceneError:
        if object_id is not None:
            parts = (self._locations.get(object_id, ''), f'object {object_id}')
            location = ' '.join(p for p in parts if p)
        return SceneError(reason, source=self._source, location=location)


def validate_scene(
    scene: Scene,
    source: str = '',
    *,
    check_geometry: bool = True,
    object_locations: Mapping[int, str] | None = None,
) -> None:
    """Check a scene as a whole; see the module docstring for the rules.

    Args:
        scene: the scene.
        source: the file it came from, for error messages.
        check_geometry: also check containment, resting and interpenetration (the shelf and
            pre-grasp checks always run).
        object_locations: where each object id was defined (e.g. ``'line 12'``), prefixed to
            the location of an error about that object.

    Raises:
        SceneError: naming the source, the object (and its line) and the reason.
    """
    report = _Reporter(source, object_locations or {})
    _check_pregrasp(scene, report)
    _check_shelf(scene, report)
    if not check_geometry:
        return
    for obj in scene.objects:
        if obj.kind is not ObjectKind.SHELF:
            reason = containment_problem(obj)
            if reason:
                raise report.error(reason, obj.id)
    for a, b in overlapping_pairs(scene.objects, margin=-PENETRATION_TOLERANCE):
        if a.kind is ObjectKind.SHELF:
            a, b = b, a
        other = f'shelf part {b.id} ({b.name})' if b.kind is ObjectKind.SHELF else f'object {b.id}'
        reason = f'interpenetrates {other} by more than {PENETRATION_TOLERANCE * 1000:g} mm'
        raise report.error(reason, a.id)


def _check_pregrasp(scene: Scene, report: _Reporter) -> None:
    pose = scene.pregrasp
    if pose is None:
        return
    if not all(math.isfinite(v) for v in (*pose.position, *pose.orientation)):
        msg = 'the pre-grasp must be finite numbers (got NaN or inf)'
        raise report.error(msg, location='pregrasp')
    if pose.quaternion_norm_error() > UNIT_QUATERNION_TOLERANCE:
        norm = math.sqrt(sum(c * c for c in pose.orientation))
        msg = f'quaternion has norm {norm:.6g}, not 1'
        raise report.error(msg, location='pregrasp orientation')


def _check_shelf(scene: Scene, report: _Reporter) -> None:
    parts = scene.shelf_parts
    reference = reference_shelf_parts()
    if len(parts) != len(reference):
        msg = f'a scene needs the {len(reference)} reference shelf parts, it has {len(parts)}'
        raise report.error(msg, location='shelf')
    for part, ref in zip(parts, reference, strict=True):
        same = (
            part.id == ref.id
            and part.shape is ref.shape
            and np.allclose(part.pose.position, ref.pose.position, atol=_SHELF_GEOMETRY_TOLERANCE)
            and np.allclose(part.pose.rotation(), ref.pose.rotation(), atol=1e-9)
            and np.allclose(part.half_extents, ref.half_extents, atol=_SHELF_GEOMETRY_TOLERANCE)
        )
        if not same:
            msg = (
                f'shelf part differs from the reference {ref.name} (id {ref.id}, box at '
                f'{ref.pose.position} with half-extents {ref.half_extents})'
            )
            raise report.error(msg, part.id)


def containment_problem(obj: SceneObject) -> str:
    """Why ``obj`` is not inside the shelf and resting on its floor, or '' if it is.

    See the module docstring for the rule.
    """
    x, y, _ = obj.pose.position
    (x0, y0, _), (x1, y1, z1) = INTERIOR_MIN, INTERIOR_MAX
    if not (x0 <= x <= x1 and y0 <= y <= y1):
        return (
            f'outside the shelf: centre (x {x:.4f}, y {y:.4f}) is not over the floor '
            f'(x {x0}…{x1}, y {y0}…{y1})'
        )
    lower, upper = obj.world_aabb()
    limits = (
        (lower[1] < y0 - WALL_TOLERANCE, f'crosses the right wall: y min {lower[1]:.4f} < {y0}'),
        (upper[1] > y1 + WALL_TOLERANCE, f'crosses the left wall: y max {upper[1]:.4f} > {y1}'),
        (upper[0] > x1 + WALL_TOLERANCE, f'crosses the back wall: x max {upper[0]:.4f} > {x1}'),
        (upper[2] > z1 + WALL_TOLERANCE, f'reaches into the top board: z max {upper[2]:.4f}'),
    )
    for crossed, reason in limits:
        if crossed:
            return f'outside the shelf: {reason}'
    if abs(lower[2] - FLOOR_TOP_Z) > FLOOR_CONTACT_TOLERANCE:
        return (
            f'does not rest on the floor: its lowest point is at z {lower[2]:.4f}, the floor top '
            f'at {FLOOR_TOP_Z} (tolerance {FLOOR_CONTACT_TOLERANCE * 1000:g} mm)'
        )
    return ''


def collision_object(obj: SceneObject, margin: float = 0.0) -> fcl.CollisionObject:
    """An fcl object for ``obj``, every face moved out by ``margin / 2`` (in by a negative one).

    Args:
        obj: the object.
        margin: in metres; each of two objects grown by ``margin / 2`` collide when their
            clearance is below ``margin`` (or, negative, when they overlap by more than
            ``-margin``).
    """
    grow = margin / 2.0
    hx, hy, hz = (h + grow for h in obj.half_extents)
    if min(hx, hy, hz) <= 0:
        msg = f'margin {margin} m leaves no solid of half-extents {obj.half_extents}'
        raise SceneError(msg, location=f'object {obj.id}')
    geometry = (
        fcl.Box(2 * hx, 2 * hy, 2 * hz) if obj.shape is Shape.BOX else fcl.Cylinder(hx, 2 * hz)
    )
    transform = fcl.Transform(obj.pose.rotation(), np.asarray(obj.pose.position, dtype=float))
    return fcl.CollisionObject(geometry, transform)


def objects_collide(a: SceneObject, b: SceneObject, *, margin: float = 0.0) -> bool:
    """True if ``a`` and ``b``, each grown by ``margin / 2``, intersect (exact, fcl).

    Args:
        a: first object.
        b: second object.
        margin: required clearance in metres (negative: tolerated overlap).
    """
    request, result = fcl.CollisionRequest(), fcl.CollisionResult()
    hits: int = fcl.collide(
        _POOL.placed(a, margin, 0), _POOL.placed(b, margin, 1), request, result
    )
    return hits > 0


POOL_SIZE = 1024
"""Most fcl objects `overlapping_pairs` keeps per thread (least recently used ones go first)."""

_PoolKey = tuple[Shape, tuple[float, float, float], int]


class _CollisionPool(threading.local):
    """Reusable fcl objects of one thread, keyed by shape, grown half-extents and slot."""

    def __init__(self) -> None:
        self.objects: OrderedDict[_PoolKey, fcl.CollisionObject] = OrderedDict()

    def placed(self, obj: SceneObject, margin: float, slot: int) -> fcl.CollisionObject:
        """An fcl object of ``obj``'s solid grown by ``margin / 2``, moved to its pose."""
        grow = margin / 2.0
        hx, hy, hz = (h + grow for h in obj.half_extents)
        key = (obj.shape, (hx, hy, hz), slot)
        model = self.objects.get(key)
        if model is None:
            model = collision_object(obj, margin)
            self.objects[key] = model
            if len(self.objects) > POOL_SIZE:
                self.objects.popitem(last=False)
        else:
            self.objects.move_to_end(key)
            rotation = obj.pose.rotation()
            model.setTransform(fcl.Transform(rotation, np.asarray(obj.pose.position, dtype=float)))
        return model


_POOL = _CollisionPool()


def overlapping_pairs(
    objects: tuple[SceneObject, ...], *, margin: float = 0.0
) -> list[tuple[SceneObject, SceneObject]]:
    """Pairs of objects (not both shelf parts) that collide with the given margin, exact.

    Args:
        objects: the objects.
        margin: required clearance in metres (negative: tolerated overlap).
    """
    boxes = [obj.world_aabb() for obj in objects]
    seen: dict[tuple[Shape, tuple[float, float, float]], int] = {}
    models = []
    for obj in objects:
        slot = seen.get((obj.shape, obj.half_extents), 0)
        seen[obj.shape, obj.half_extents] = slot + 1
        models.append(_POOL.placed(obj, margin, slot))
    grow = max(margin, 0.0) / 2.0
    pairs = []
    for i, a in enumerate(objects):
        lo_a, hi_a = boxes[i]
        for j in range(i + 1, len(objects)):
            b = objects[j]
            if a.kind is ObjectKind.SHELF and b.kind is ObjectKind.SHELF:
                continue
            lo_b, hi_b = boxes[j]
            if np.any(lo_a - grow > hi_b + grow) or np.any(lo_b - grow > hi_a + grow):
                continue
            request, result = fcl.CollisionRequest(), fcl.CollisionResult()
            if fcl.collide(models[i], models[j], request, result) > 0:
                pairs.append((a, b))
    return pairs
