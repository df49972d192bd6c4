"""Primitive geometry for collision checking: FCL shapes, batched sphere distances, coverings.

Three tools shared by the object checker and the arm checkers:

- FCL geometry and transforms of scene objects (boxes; cylinders along their own z axis).
- `PrimitiveSet`: a fixed set of boxes and cylinders as numpy arrays, with the exact signed
  distance of many spheres to every member at once. Negative distances are penetration depths.
- `cover_box` / `cover_cylinder`: spheres whose union contains a box or a cylinder, so a sphere
  model built from them is conservative by construction (docs/reference.md §9.4 describe the
  hand-made sphere model of the original planner; this one is generated from the primitives).

All lengths are in metres.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import fcl
import numpy as np
from numpy.typing import NDArray

from m4m_core.geometry import Pose
from m4m_core.scene.model import SceneObject, Shape

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def fcl_geometry(shape: Shape, half_extents: Sequence[float]) -> fcl.CollisionGeometry:
    """FCL geometry of a box or cylinder centred at its frame's origin.

    Args:
        shape: box or cylinder (the cylinder's axis is its frame's z axis).
        half_extents: half sizes (x, y, z) in metres; for a cylinder (r, r, h / 2).
    """
    hx, hy, hz = (float(v) for v in half_extents)
    if shape is Shape.BOX:
        return fcl.Box(2.0 * hx, 2.0 * hy, 2.0 * hz)
    return fcl.Cylinder(hx, 2.0 * hz)


def object_geometry(obj: SceneObject) -> fcl.CollisionGeometry:
    """FCL geometry of a scene object, in the object's own frame."""
    return fcl_geometry(obj.shape, obj.half_extents)


def fcl_transform(pose: Pose) -> fcl.Transform:
    """FCL transform of a pose (FCL takes the quaternion as w, x, y, z)."""
    x, y, z, w = pose.orientation
    return fcl.Transform(np.array((w, x, y, z)), np.asarray(pose.position, dtype=float))


def fcl_transform_from_matrix(matrix: FloatArray) -> fcl.Transform:
    """FCL transform of a 4x4 homogeneous matrix."""
    return fcl.Transform(np.ascontiguousarray(matrix[:3, :3]), np.ascontiguousarray(matrix[:3, 3]))


def box_signed_distance(local_points: FloatArray, half_extents: FloatArray) -> FloatArray:
    """Exact signed distance of points to axis-aligned boxes centred at the origin.

    Args:
        local_points: (..., 3) points in the box frame, metres.
        half_extents: (..., 3) box half sizes broadcastable against the points, metres.

    Returns:
        (...) distances in metres: positive outside, negative inside (minus the depth).
    """
    excess = np.abs(local_points) - half_extents
    outside = np.linalg.norm(np.maximum(excess, 0.0), axis=-1)
    inside = np.minimum(excess.max(axis=-1), 0.0)
    return np.asarray(outside + inside, dtype=np.float64)


def cylinder_signed_distance(
    local_points: FloatArray, radius: FloatArray, half_length: FloatArray
) -> FloatArray:
    """Exact signed distance of points to cylinders along z, centred at the origin.

    Args:
        local_points: (..., 3) points in the cylinder frame, metres.
        radius: (...) cylinder radii broadcastable against the points' leading shape, metres.
        half_length: (...) half lengths along z, metres.

    Returns:
        (...) distances in metres: positive outside, negative inside.
    """
    radial = np.hypot(local_points[..., 0], local_points[..., 1]) - radius
    axial = np.abs(local_points[..., 2]) - half_length
    outside = np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0))
    inside = np.minimum(np.maximum(radial, axial), 0.0)
    return np.asarray(outside + inside, dtype=np.float64)


def point_signed_distance(point: Sequence[float], obj: SceneObject, pose: Pose) -> float:
    """Signed distance in metres from a point to a box or cylinder at `pose` (< 0 inside)."""
    local = pose.rotation().T @ (np.asarray(point, dtype=np.float64) - np.asarray(pose.position))
    half = np.asarray(obj.half_extents, dtype=np.float64)
    if obj.shape is Shape.BOX:
        return float(box_signed_distance(local, half))
    return float(cylinder_signed_distance(local, half[0], half[2]))


def _local_points(points: FloatArray, rotations: FloatArray, centres: FloatArray) -> FloatArray:
    """Points expressed in frames: ``R^T (p - c)``, broadcasting over leading axes."""
    diff = points - centres
    return np.asarray(
        diff[..., 0:1] * rotations[..., 0, :]
        + diff[..., 1:2] * rotations[..., 1, :]
        + diff[..., 2:3] * rotations[..., 2, :],
        dtype=np.float64,
    )


@dataclass(frozen=True, eq=False)
class PrimitiveSet:
    """Boxes and cylinders at fixed poses, for batched sphere distance queries.

    Build it with `from_objects` or `from_primitives`.

    Attributes:
        ids: (M,) caller's id of each member (ids may repeat, e.g. several robot links).
        is_cylinder: (M,) True for cylinders (axis = the z column of the rotation).
        rotations: (M, 3, 3) rotation of each member's frame in the world.
        centres: (M, 3) centres, metres.
        half_extents: (M, 3) half sizes, metres; a cylinder's are (r, r, length / 2).
        lower: (M, 3) lower corners of the members' world AABBs, metres.
        upper: (M, 3) upper corners of the world AABBs, metres.
    """

    ids: IntArray
    is_cylinder: NDArray[np.bool_]
    rotations: FloatArray
    centres: FloatArray
    half_extents: FloatArray
    lower: FloatArray = field(init=False, repr=False)
    upper: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        box_half = np.einsum('mij,mj->mi', np.abs(self.rotations), self.half_extents)
        axes = self.rotations[:, :, 2]
        cylinder_half = np.abs(axes) * self.half_extents[:, 2:3] + self.half_extents[
            :, 0:1
        ] * np.sqrt(np.clip(1.0 - axes**2, 0.0, 1.0))
        half = np.where(self.is_cylinder[:, None], cylinder_half, box_half)
        object.__setattr__(self, 'lower', self.centres - half)
        object.__setattr__(self, 'upper', self.centres + half)

    @classmethod
    def from_primitives(
        cls, members: Iterable[tuple[int, Shape, FloatArray, Sequence[float]]]
    ) -> PrimitiveSet:
        """Set from (id, shape, 4x4 world transform, half extents) tuples.

        Args:
            members: one tuple per primitive; half extents as for `SceneObject` (a cylinder's
                are (r, r, length / 2), its axis the transform's z axis).
        """
        rows = list(members)
        matrices = np.array([m[2] for m in rows], dtype=float).reshape(-1, 4, 4)
        return cls(
            ids=np.array([m[0] for m in rows], dtype=np.int64),
            is_cylinder=np.array([m[1] is Shape.CYLINDER for m in rows], dtype=bool),
            rotations=np.ascontiguousarray(matrices[:, :3, :3]),
            centres=np.ascontiguousarray(matrices[:, :3, 3]),
            half_extents=np.array([m[3] for m in rows], dtype=float).reshape(-1, 3),
        )

    @classmethod
    def from_objects(cls, objects: Iterable[SceneObject]) -> PrimitiveSet:
        """Set of scene objects at their poses, ids = object ids."""
        return cls.from_primitives(
            (o.id, o.shape, o.pose.matrix(), o.half_extents) for o in objects
        )

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def subset(self, keep: NDArray[np.bool_]) -> PrimitiveSet:
        """The members where `keep` (an (M,) mask) is True."""
        return PrimitiveSet(
            self.ids[keep],
            self.is_cylinder[keep],
            self.rotations[keep],
            self.centres[keep],
            self.half_extents[keep],
        )

    def point_distances(self, points: FloatArray, members: IntArray | None = None) -> FloatArray:
        """Signed distance of points to members (negative inside).

        Args:
            points: (..., 3) world points, metres.
            members: member index per point, shape (...); if None, every point is measured
                against every member and the result gets a trailing axis of size M.

        Returns:
            (...) or (..., M) distances in metres.
        """
        if members is None:
            points = points[..., None, :]
            rotations, centres, half = self.rotations, self.centres, self.half_extents
            cylinder = self.is_cylinder
        else:
            rotations = self.rotations[members]
            centres = self.centres[members]
            half = self.half_extents[members]
            cylinder = self.is_cylinder[members]
        local = _local_points(points, rotations, centres)
        box = box_signed_distance(local, half)
        if not cylinder.any():
            return box
        round_ = cylinder_signed_distance(local, half[..., 0], half[..., 2])
        return np.asarray(np.where(cylinder, round_, box), dtype=np.float64)

    def sphere_distances(self, centres: FloatArray, radii: FloatArray) -> FloatArray:
        """Signed distance from each sphere's surface to each member.

        Args:
            centres: (..., 3) sphere centres in the world frame, metres.
            radii: (...) sphere radii broadcastable against the centres' leading shape, metres.

        Returns:
            (..., M) distances in metres, members in `ids` order; negative means overlap.
        """
        radii_column: FloatArray = np.asarray(radii, dtype=np.float64)[..., None]
        return self.point_distances(centres) - radii_column


@dataclass(frozen=True, eq=False)
class SphereCover:
    """Spheres whose union contains a primitive, in the primitive's frame.

    Attributes:
        centres: (K, 3) sphere centres, metres.
        radii: (K,) radii, metres.
        overshoot: how far, in metres, the union reaches beyond the primitive at most (a
            measure of conservativeness; for a box the cell half-diagonal minus the cell's
            smallest half size, for a cylinder see `cylinder_cover_overshoot`).
    """

    centres: FloatArray
    radii: FloatArray
    overshoot: float


def _grid_centres(half_extents: Sequence[float], counts: Sequence[int]) -> FloatArray:
    axes = [
        (np.arange(n) + 0.5) * (2.0 * h / n) - h for h, n in zip(half_extents, counts, strict=True)
    ]
    grid = np.meshgrid(*axes, indexing='ij')
    return np.stack([g.ravel() for g in grid], axis=-1)


def cover_box(
    half_extents: Sequence[float], tolerance: float, max_spheres: int = 64
) -> SphereCover:
    """Fewest equal spheres on a regular grid that contain a box, overshooting <= tolerance.

    The box is split into nx * ny * nz equal cells; each cell gets the sphere through its
    corners, so the union contains the box. Among the grids whose face overshoot
    (cell half-diagonal minus the cell's half size along an axis) is within `tolerance`, the
    one with the fewest spheres wins (ties: smaller overshoot). If none has at most
    `max_spheres` spheres, the grid of at most `max_spheres` with the smallest overshoot is used.

    Args:
        half_extents: box half sizes (x, y, z), metres, > 0.
        tolerance: wanted overshoot bound, metres, > 0.
        max_spheres: cap on the number of spheres, >= 1.
    """
    half = np.asarray(half_extents, dtype=float)
    if half.shape != (3,) or np.any(half <= 0) or tolerance <= 0 or max_spheres < 1:
        msg = f'bad box cover request: half_extents {half_extents}, tolerance {tolerance}'
        raise ValueError(msg)
    limits = [min(max_spheres, 1 + math.ceil(h / (tolerance * 0.5))) for h in half]
    n = np.stack(
        np.meshgrid(*[np.arange(1, m + 1) for m in limits], indexing='ij'), axis=-1
    ).reshape(-1, 3)
    n = n[n.prod(axis=1) <= max_spheres]
    cell = half / n
    radius = np.linalg.norm(cell, axis=1)
    overshoot = (radius[:, None] - cell).max(axis=1)
    count = n.prod(axis=1)
    feasible = overshoot <= tolerance
    if feasible.any():
        key = np.where(feasible, count, np.iinfo(np.int64).max)
        order = np.lexsort((overshoot, key))
    else:
        order = np.argsort(overshoot)
    best = int(order[0])
    counts = [int(v) for v in n[best]]
    centres = _grid_centres(tuple(float(v) for v in half), counts)
    radii = np.full(centres.shape[0], radius[best])
    return SphereCover(centres, radii, float(overshoot[best]))


def cylinder_cover_overshoot(
    centres: FloatArray, radii: FloatArray, radius: float, half_length: float
) -> float:
    """Farthest reach, in metres, of a set of spheres beyond a cylinder along z.

    The distance to a cylinder grows with a point's distance from the axis and from the
    mid-plane, so a sphere reaches farthest in its own (radial, axial) half-plane: the reach
    is the largest distance of the circle of that sphere in the half-plane to the cylinder's
    rectangular section, evaluated at 721 angles per sphere (exact to about 1e-5 * radius).
    """
    rho = np.hypot(centres[:, 0], centres[:, 1])[:, None]
    z = np.abs(centres[:, 2])[:, None]
    theta = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 721)
    points = np.stack(
        (
            rho + radii[:, None] * np.cos(theta),
            np.zeros((rho.size, theta.size)),
            z + radii[:, None] * np.sin(theta),
        ),
        axis=-1,
    )
    reach = cylinder_signed_distance(points, np.array(radius), np.array(half_length))
    return max(float(reach.max()), 0.0)


def _disc_layouts(radius: float) -> list[tuple[FloatArray, float]]:
    """Ways to cover a disc of this radius with equal circles: (x, y) centres, circle radius.

    The first is the disc itself; the others are the circumcircles of an n x n grid of
    squares over the disc's bounding square, squares missing the disc dropped.
    """
    layouts = [(np.zeros((1, 2)), radius)]
    for n in range(2, 7):
        side = 2.0 * radius / n
        grid = _grid_centres((radius, radius), (n, n))
        nearest = np.maximum(np.abs(grid) - side / 2.0, 0.0)
        keep = np.hypot(nearest[:, 0], nearest[:, 1]) < radius
        layouts.append((grid[keep], side / math.sqrt(2.0)))
    return layouts


def cover_cylinder(
    radius: float, half_length: float, tolerance: float, max_spheres: int = 64
) -> SphereCover:
    """Fewest spheres containing a cylinder along z, overshooting by at most about tolerance.

    The cylinder is cut into nz equal slabs along its axis. Each slab is covered either by one
    sphere through the rims of its two faces, or by the spheres through the corners of the
    cells of an n x n grid of square prisms over the slab (prisms missing the cylinder
    dropped), so the union contains the cylinder. The overshoot (how far the union reaches
    beyond the cylinder) is measured on sampled sphere surfaces; the layout with the fewest
    spheres within `tolerance` wins, or, if none fits in `max_spheres`, the one with the least
    overshoot.

    Args:
        radius: cylinder radius, metres, > 0.
        half_length: half length along z, metres, > 0.
        tolerance: wanted overshoot bound, metres, > 0.
        max_spheres: cap on the number of spheres, >= 1.
    """
    if radius <= 0 or half_length <= 0 or tolerance <= 0 or max_spheres < 1:
        msg = (
            f'bad cylinder cover request: radius {radius}, half_length {half_length}, '
            f'tolerance {tolerance}, max_spheres {max_spheres}'
        )
        raise ValueError(msg)
    best: SphereCover | None = None
    best_key = (math.inf, math.inf)
    for disc, circle in _disc_layouts(radius):
        for n_z in range(1, max_spheres // disc.shape[0] + 1):
            slab = half_length / n_z
            zs = (np.arange(n_z) + 0.5) * (2.0 * slab) - half_length
            centres = np.array([(x, y, z) for z in zs for x, y in disc], dtype=float)
            radii = np.full(centres.shape[0], math.hypot(circle, slab))
            overshoot = cylinder_cover_overshoot(centres, radii, radius, half_length)
            fits = overshoot <= tolerance
            key = (0.0, float(centres.shape[0])) if fits else (1.0, overshoot)
            if key < best_key:
                best, best_key = SphereCover(centres, radii, overshoot), key
            if fits:
                break
    assert best is not None  # the one-sphere layout is always a candidate
    return best
