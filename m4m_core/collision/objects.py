"""Object-object collision and distance checks with FCL, for the MAPF abstraction.

The MAPF layer (docs/reference.md §5.1-5.3) moves objects in the plane but checks them with their
full SE(3) shape: an object at a candidate pose must not touch the static bodies (shelf walls,
top and back; the immovable obstacles; the object of interest; never the floor it rests on),
two agents' poses must not overlap, and the step cost uses the distance to the static bodies.
These checks run tens of thousands of times per plan, so FCL geometry and collision objects are
built once and reused, and world-AABB tests skip pairs that cannot touch.

Lengths in metres.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import fcl
import numpy as np

from m4m_core.collision.primitives import fcl_geometry, fcl_transform
from m4m_core.geometry import Pose, Vector3
from m4m_core.scene.model import Scene, SceneObject, Shape
from m4m_core.scene.shelf import FLOOR_TOP_Z

SUPPORT_TOLERANCE = 1e-3
"""A shelf part whose top lies within this many metres of `FLOOR_TOP_Z` is a support."""

_GeometryKey = tuple[Shape, Vector3]


def support_ids(scene: Scene) -> frozenset[int]:
    """Ids of the shelf parts objects rest on (the floor), found by their top face height."""
    return frozenset(
        o.id
        for o in scene.shelf_parts
        if abs(float(o.world_aabb()[1][2]) - FLOOR_TOP_Z) <= SUPPORT_TOLERANCE
    )


def default_static_ids(scene: Scene) -> frozenset[int]:
    """Static bodies of the MAPF checks: shelf parts but the floor, immovables, the OoI."""
    shelf = {o.id for o in scene.shelf_parts} - support_ids(scene)
    return frozenset(shelf | {o.id for o in scene.immovables})


def _bounding_radius(obj: SceneObject) -> float:
    """Radius of the sphere about the object's centre that contains it, metres."""
    hx, hy, hz = obj.half_extents
    if obj.shape is Shape.CYLINDER:
        return math.hypot(hx, hz)
    return math.sqrt(hx * hx + hy * hy + hz * hz)


_ALIGNMENT_TOLERANCE = 1e-9


def aligned_box_distance(
    box_a: SceneObject, pose_a: Pose, box_b: SceneObject, pose_b: Pose
) -> float | None:
    """Exact signed distance of two boxes whose axes are parallel, else None.

    FCL's box-box distance is wrong in this degenerate case (two equally oriented boxes in
    line report 0.3125 m for a 0.25 m gap), which is common with axis-aligned shelf walls.
    Overlapping boxes get minus the smallest overlap along an axis.
    """
    if box_a.shape is not Shape.BOX or box_b.shape is not Shape.BOX:
        return None
    rotation_a = pose_a.rotation()
    relative = np.abs(rotation_a.T @ pose_b.rotation())
    if np.any(np.minimum(relative, np.abs(relative - 1.0)) > _ALIGNMENT_TOLERANCE):
        return None
    offset = rotation_a.T @ (np.asarray(pose_b.position) - np.asarray(pose_a.position))
    gaps = np.abs(offset) - np.asarray(box_a.half_extents) - relative @ box_b.half_extents
    if np.all(gaps < 0.0):
        return float(gaps.max())
    return float(np.linalg.norm(np.maximum(gaps, 0.0)))


class _StaticBody:
    """A static body with its FCL object and world AABB (internal)."""

    __slots__ = ('collision_object', 'id', 'lower', 'obj', 'upper')

    def __init__(self, obj: SceneObject) -> None:
        self.id = obj.id
        self.obj = obj
        self.collision_object = fcl.CollisionObject(
            object_geometry_cached(obj), fcl_transform(obj.pose)
        )
        lower, upper = obj.world_aabb()
        self.lower = tuple(float(v) for v in lower)
        self.upper = tuple(float(v) for v in upper)

    def gap(self, centre: Vector3, radius: float) -> float:
        """Lower bound on the distance from a sphere to this body's AABB (<= 0 when they meet)."""
        total = 0.0
        for c, lo, hi in zip(centre, self.lower, self.upper, strict=True):
            d = max(lo - c, c - hi, 0.0)
            total += d * d
        return math.sqrt(total) - radius


_GEOMETRY_CACHE: dict[_GeometryKey, fcl.CollisionGeometry] = {}


def object_geometry_cached(obj: SceneObject) -> fcl.CollisionGeometry:
    """FCL geometry of an object's shape and size, shared by all objects of that shape."""
    key = (obj.shape, obj.half_extents)
    geometry = _GEOMETRY_CACHE.get(key)
    if geometry is None:
        geometry = fcl_geometry(obj.shape, obj.half_extents)
        _GEOMETRY_CACHE[key] = geometry
    return geometry


class ObjectCollisionChecker:
    """Exact FCL checks of scene objects at arbitrary SE(3) poses (docs/reference.md §5.1-5.3).

    Objects are passed as `SceneObject` values (their shape and size matter, their own pose is
    ignored in favour of the pose given). Contact counts as collision.

    Args:
        scene: the scene whose static bodies are checked against.
        static_ids: ids of the static bodies; default `default_static_ids` (shelf walls, top and
            back, immovables, the OoI; not the floor).

    Raises:
        KeyError: a static id not in the scene.
    """

    def __init__(self, scene: Scene, static_ids: Iterable[int] | None = None) -> None:
        ids = default_static_ids(scene) if static_ids is None else frozenset(static_ids)
        unknown = sorted(i for i in ids if i not in scene)
        if unknown:
            msg = f'static ids {unknown} are not objects of scene {scene.name!r}'
            raise KeyError(msg)
        self.scene = scene
        self.static_ids = ids
        self._static = tuple(_StaticBody(scene[i]) for i in sorted(ids))
        self._slots: dict[tuple[_GeometryKey, int], fcl.CollisionObject] = {}
        self._request = fcl.CollisionRequest()
        self._distance_request = fcl.DistanceRequest(enable_signed_distance=True)

    def _placed(self, obj: SceneObject, pose: Pose, slot: int) -> fcl.CollisionObject:
        """A cached FCL object with the object's geometry, moved to the pose."""
        key = ((obj.shape, obj.half_extents), slot)
        placed = self._slots.get(key)
        if placed is None:
            placed = fcl.CollisionObject(object_geometry_cached(obj), fcl.Transform())
            self._slots[key] = placed
        placed.setTransform(fcl_transform(pose))
        return placed

    def collide(self, obj_a: SceneObject, pose_a: Pose, obj_b: SceneObject, pose_b: Pose) -> bool:
        """True if object a at pose a and object b at pose b touch or overlap."""
        reach = _bounding_radius(obj_a) + _bounding_radius(obj_b)
        pa, pb = pose_a.position, pose_b.position
        dx, dy, dz = pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]
        if dx * dx + dy * dy + dz * dz > reach * reach:
            return False
        a = self._placed(obj_a, pose_a, 0)
        b = self._placed(obj_b, pose_b, 1)
        return bool(fcl.collide(a, b, self._request, fcl.CollisionResult()))

    def distance(
        self, obj_a: SceneObject, pose_a: Pose, obj_b: SceneObject, pose_b: Pose
    ) -> float:
        """Signed distance between the two placed objects in metres (negative when overlapping).

        FCL's penetration depth is approximate; separations are exact to about 1e-4 m.
        """
        aligned = aligned_box_distance(obj_a, pose_a, obj_b, pose_b)
        if aligned is not None:
            return aligned
        a = self._placed(obj_a, pose_a, 0)
        b = self._placed(obj_b, pose_b, 1)
        return float(fcl.distance(a, b, self._distance_request, fcl.DistanceResult()))

    def colliding_static(self, obj: SceneObject, pose: Pose) -> frozenset[int]:
        """Ids of the static bodies the object touches at this pose (itself excluded)."""
        radius = _bounding_radius(obj)
        placed: fcl.CollisionObject | None = None
        hits = []
        for body in self._static:
            if body.id == obj.id or body.gap(pose.position, radius) > 0.0:
                continue
            if placed is None:
                placed = self._placed(obj, pose, 0)
            if fcl.collide(placed, body.collision_object, self._request, fcl.CollisionResult()):
                hits.append(body.id)
        return frozenset(hits)

    def object_against_static(self, obj: SceneObject, pose: Pose) -> bool:
        """True if the object at this pose touches any static body (itself excluded)."""
        radius = _bounding_radius(obj)
        placed: fcl.CollisionObject | None = None
        for body in self._static:
            if body.id == obj.id or body.gap(pose.position, radius) > 0.0:
                continue
            if placed is None:
                placed = self._placed(obj, pose, 0)
            if fcl.collide(placed, body.collision_object, self._request, fcl.CollisionResult()):
                return True
        return False

    def min_distance_to_static(self, obj: SceneObject, pose: Pose) -> float:
        """Smallest signed distance in metres from the object at this pose to a static body.

        Negative when overlapping; +inf when there are no static bodies (other than itself).
        Bodies whose AABB is farther than the best distance found so far are skipped.
        """
        radius = _bounding_radius(obj)
        candidates = sorted(
            (body.gap(pose.position, radius), i)
            for i, body in enumerate(self._static)
            if body.id != obj.id
        )
        best = math.inf
        placed = self._placed(obj, pose, 0) if candidates else None
        for gap, index in candidates:
            if gap >= best:
                break
            body = self._static[index]
            aligned = aligned_box_distance(obj, pose, body.obj, body.obj.pose)
            if aligned is not None:
                best = min(best, aligned)
                continue
            d = fcl.distance(
                placed, body.collision_object, self._distance_request, fcl.DistanceResult()
            )
            best = min(best, float(d))
        return best


__all__ = [
    'SUPPORT_TOLERANCE',
    'ObjectCollisionChecker',
    'aligned_box_distance',
    'default_static_ids',
    'object_geometry_cached',
    'support_ids',
]
