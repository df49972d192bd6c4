"""The negative goal region (NGR) V(π̂_R): the volume swept by the arm and the carried OoI.

The paper (§IV) defines the NGR as the workspace volume the arm occupies while executing π̂_R, the
retrieval planned with the immovables only; movable objects must end outside it. The reference
(docs/reference.md §4) voxelised the arm's collision spheres, shrunk by 1 cm, at the stored
waypoints only, without the carried object (docs/reference.md §11.3 "NGR gaps"). This
implementation follows docs/reference.md §12.10 and closes those gaps:

- the trajectory is densified so that no joint moves more than `max_joint_step` and no sphere
  centre (nor any corner of the held object's box) more than `max_sweep_step` between samples,
  and each sample's spheres are grown by the sagitta of that step, so the union of the sampled
  volumes contains the continuous sweep;
- the held OoI is voxelised at every sample from the attach point on;
- a voxel (`resolution` cube) is occupied when its centre lies within half a voxel diagonal of
  the swept volume (spheres are rasterised with a distance transform from their nearest voxels,
  which adds up to another half diagonal), and an object is *outside* when no occupied voxel
  centre lies within half a voxel diagonal of the object (exact box/cylinder distance). Any
  contact between an object and the swept volume therefore reports the object inside (the test
  is conservative) as long as the contact lies within the grid bounds, which by default cover
  the shelf with margin.

The sphere shrink of the reference is `robot_shrink` (default 0, conservative). Lengths in
metres, angles in radians.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from m4m_core.collision.arm_world import Attachment
from m4m_core.collision.primitives import box_signed_distance, cylinder_signed_distance
from m4m_core.errors import OptionsError
from m4m_core.geometry import Pose, Vector3
from m4m_core.options import bound, check_options
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import ForwardKinematics, SphereModel
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolGrid = NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class NGROptions:
    """How the NGR is built.

    Attributes:
        resolution: voxel edge in metres (> 0; reference 0.01).
        bounds_min: lower corner of the voxelised region, metres (default: the shelf
            interior with margin, x from 0.25 to cover objects overhanging the front).
        bounds_max: upper corner of the region, metres.
        robot_shrink: radius reduction of every arm sphere, metres (>= 0; the reference used
            0.01; 0 keeps the region conservative).
        max_joint_step: largest joint change between swept samples, rad (> 0).
        max_sweep_step: largest travel of any sphere centre or held-object corner between swept
            samples, metres (> 0).
    """

    resolution: float = field(default=0.01, metadata=bound(unit='m', min=0.0, min_exclusive=True))
    bounds_min: Vector3 = (0.25, -1.0, 0.70)
    bounds_max: Vector3 = (1.15, 0.0, 1.15)
    robot_shrink: float = field(default=0.0, metadata=bound(unit='m', min=0.0))
    max_joint_step: float = field(
        default=math.radians(1.0), metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    max_sweep_step: float = field(
        default=0.01, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )

    def __post_init__(self) -> None:
        check_options(self)
        # relates two fields, which per-field bounds cannot state
        if not all(lo < hi for lo, hi in zip(self.bounds_min, self.bounds_max, strict=True)):
            low, high = self.bounds_min, self.bounds_max
            msg = f'NGROptions.bounds_min {low} must be below bounds_max {high} in every axis'
            raise OptionsError(msg)


@dataclass(frozen=True, slots=True)
class VoxelGrid:
    """A transport-friendly copy of the NGR (e.g. for a ROS message or a file).

    Attributes:
        origin: centre of voxel (0, 0, 0), metres.
        resolution: voxel edge, metres.
        shape: voxel counts (nx, ny, nz).
        occupied: flat indices (C order, x slowest) of the occupied voxels, ascending.
    """

    origin: Vector3
    resolution: float
    shape: tuple[int, int, int]
    occupied: tuple[int, ...]


class NGR:
    """An occupancy grid of the swept volume; build it with `build_ngr`.

    Args:
        occupancy: (nx, ny, nz) boolean grid; True = inside the NGR.
        origin: centre of voxel (0, 0, 0), metres.
        resolution: voxel edge, metres.
    """

    def __init__(self, occupancy: BoolGrid, origin: FloatArray, resolution: float) -> None:
        self.occupancy = occupancy
        self.origin = np.asarray(origin, dtype=np.float64)
        self.resolution = float(resolution)
        self.tolerance = resolution * math.sqrt(3.0) / 2.0
        """Half a voxel diagonal, metres: the margin of both the marking and the test."""

    @property
    def shape(self) -> tuple[int, int, int]:
        """Voxel counts (nx, ny, nz)."""
        nx, ny, nz = self.occupancy.shape
        return int(nx), int(ny), int(nz)

    @property
    def volume(self) -> float:
        """Occupied volume in cubic metres."""
        return float(self.occupancy.sum()) * self.resolution**3

    def _candidates(self, lower: FloatArray, upper: FloatArray) -> IntArray:
        """(K, 3) indices of occupied voxels whose centres lie in the box [lower, upper]."""
        res = self.resolution
        start = np.maximum(np.ceil((lower - self.origin) / res - 1e-9).astype(np.int64), 0)
        stop = np.minimum(
            np.floor((upper - self.origin) / res + 1e-9).astype(np.int64) + 1, self.shape
        )
        if np.any(stop <= start):
            return np.zeros((0, 3), dtype=np.int64)
        block = self.occupancy[start[0] : stop[0], start[1] : stop[1], start[2] : stop[2]]
        return np.argwhere(block) + start

    def is_outside(self, obj: SceneObject, pose: Pose | None = None) -> bool:
        """True if the object (at `pose`, default its own) does not touch the NGR.

        Conservative: an object meeting the swept volume anywhere inside the grid bounds is
        reported inside.
        """
        placed = obj if pose is None else obj.moved_to(pose)
        lower, upper = placed.world_aabb()
        cells = self._candidates(lower - self.tolerance, upper + self.tolerance)
        if len(cells) == 0:
            return True
        centres = self.origin + cells * self.resolution
        distance = _object_distance(placed, centres)
        return not bool(np.any(distance <= self.tolerance))

    def overlapping_objects(
        self, scene: Scene, kinds: Iterable[ObjectKind] = (ObjectKind.MOVABLE,)
    ) -> frozenset[int]:
        """Ids of the scene's objects of `kinds` (OoI excluded) that are not outside."""
        wanted = frozenset(kinds)
        return frozenset(
            o.id
            for o in scene.objects
            if o.kind in wanted and o.id != scene.ooi_id and not self.is_outside(o)
        )

    def footprint_cells(self) -> IntArray:
        """(M, 2) (ix, iy) indices of the columns holding any occupied voxel (the 2-D view).

        Cell centres in metres are ``origin[:2] + index * resolution``.
        """
        return np.argwhere(self.occupancy.any(axis=2)).astype(np.int64)

    def to_voxel_grid(self) -> VoxelGrid:
        """The grid as a frozen `VoxelGrid` value."""
        flat = np.flatnonzero(self.occupancy.ravel())
        x, y, z = (float(v) for v in self.origin)
        return VoxelGrid((x, y, z), self.resolution, self.shape, tuple(int(i) for i in flat))

    @classmethod
    def from_voxel_grid(cls, grid: VoxelGrid) -> NGR:
        """The NGR holding the occupied cells of a `VoxelGrid` (inverse of `to_voxel_grid`)."""
        occupancy = np.zeros(grid.shape, dtype=bool)
        occupancy.ravel()[np.asarray(grid.occupied, dtype=np.int64)] = True
        return cls(occupancy, np.asarray(grid.origin, dtype=np.float64), grid.resolution)


def _object_distance(obj: SceneObject, points: FloatArray) -> FloatArray:
    """Exact signed distance of world points to a box or cylinder object, metres."""
    rotation = obj.pose.rotation()
    local = (points - np.asarray(obj.pose.position)) @ rotation
    half = np.asarray(obj.half_extents)
    if obj.shape is Shape.BOX:
        return box_signed_distance(local, half)
    return cylinder_signed_distance(local, np.asarray(half[0]), np.asarray(half[2]))


def _sagitta(radius: FloatArray, step: float) -> FloatArray:
    """Depth of the gap left between spheres `step` apart on the swept capsule, metres."""
    half = min(step / 2.0, 1e9)
    inner = np.sqrt(np.maximum(radius**2 - half**2, 0.0))
    return np.asarray(np.where(radius > half, radius - inner, half), dtype=np.float64)


def _densify(
    states: FloatArray,
    sphere_model: SphereModel,
    corners_of: object,
    options: NGROptions,
    space: JointSpace,
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Dense states (1° joint steps, then ≤ max_sweep_step of travel) and their segment ids."""
    dense: list[FloatArray] = [states[:1]]
    segment: list[int] = [0]
    for k in range(len(states) - 1):
        fine = space.interpolate(states[k], states[k + 1], options.max_joint_step)
        chain = np.vstack([states[k : k + 1], fine])
        centres = sphere_model.sphere_centres(chain)
        travel = np.linalg.norm(np.diff(centres, axis=0), axis=-1).max(axis=1)
        if callable(corners_of):
            corners = corners_of(chain, k)
            if corners is not None:
                extra = np.linalg.norm(np.diff(corners, axis=0), axis=-1).max(axis=1)
                travel = np.maximum(travel, extra)
        for i in range(len(fine)):
            count = max(1, math.ceil(float(travel[i]) / options.max_sweep_step - 1e-9))
            fractions = np.arange(1, count + 1, dtype=np.float64)[:, None] / count
            delta = space.difference(chain[i], chain[i + 1])
            dense.append(chain[i] + fractions * delta)
            segment.extend([k] * count)
    return np.vstack(dense), np.asarray(segment, dtype=np.int64)


def build_ngr(
    states: FloatArray,
    sphere_model: SphereModel,
    kinematics: ForwardKinematics,
    held: Attachment | None = None,
    attach_index: int = -1,
    options: NGROptions | None = None,
    space: JointSpace | None = None,
) -> NGR:
    """Voxelise the volume swept by the arm (and the held object) along a joint path.

    Args:
        states: (N, 7) waypoints in rad (e.g. the points of π̂_R's trajectory).
        sphere_model: the arm's collision spheres (without any attached object).
        kinematics: forward kinematics, for the held object's frame.
        held: the object carried from `attach_index` on, if any.
        attach_index: first waypoint at which `held` moves with the gripper.
        options: grid and sweep options.
        space: joint space for wrapping (default the PR2 right arm).
    """
    options = options if options is not None else NGROptions()
    space = space if space is not None else JointSpace.pr2_right_arm()
    states = np.atleast_2d(np.asarray(states, dtype=np.float64))
    res = options.resolution
    origin = np.asarray(options.bounds_min, dtype=np.float64) + res / 2.0
    shape = tuple(
        math.floor((hi - lo) / res + 1e-9)
        for lo, hi in zip(options.bounds_min, options.bounds_max, strict=True)
    )
    occupancy = np.zeros(shape, dtype=bool)
    ngr = NGR(occupancy, origin, res)
    frame_to_object = held.frame_to_object.matrix() if held is not None else None

    def object_poses(chain: FloatArray) -> FloatArray:
        assert held is not None and frame_to_object is not None
        return np.asarray(kinematics.fk(chain, held.frame) @ frame_to_object, dtype=np.float64)

    corner_signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])

    def corners_of(chain: FloatArray, segment: int) -> FloatArray | None:
        if held is None or attach_index < 0 or segment < attach_index:
            return None
        poses = object_poses(chain)
        local = corner_signs * np.asarray(held.object.half_extents)
        return np.asarray(
            np.einsum('nij,kj->nki', poses[:, :3, :3], local) + poses[:, None, :3, 3],
            dtype=np.float64,
        )

    dense, segment = _densify(states, sphere_model, corners_of, options, space)
    radii = np.asarray(sphere_model.radii, dtype=np.float64) - options.robot_shrink
    grow = _sagitta(np.maximum(radii, 0.0), options.max_sweep_step) + ngr.tolerance
    centres = sphere_model.sphere_centres(dense).reshape(-1, 3)
    _mark_spheres(ngr, centres, np.tile(radii + grow, len(dense)), radii > 0, len(dense))
    if held is not None and attach_index >= 0:
        carried = dense[segment >= attach_index]
        if len(carried):
            margin = ngr.tolerance + options.max_sweep_step / 2.0
            for matrix in object_poses(carried):
                _mark_object(ngr, held.object.moved_to(Pose.from_matrix(matrix)), margin)
    return ngr


def _mark_spheres(
    ngr: NGR, centres: FloatArray, reach: FloatArray, keep: NDArray[np.bool_], samples: int
) -> None:
    """Occupy (a superset of) the voxels whose centres are within `reach` of a sphere centre.

    Per distinct reach, the voxels nearest the sphere centres are seeds and a Euclidean distance
    transform marks every voxel within reach + half a voxel diagonal of a seed (a voxel within
    `reach` of a centre is within that of the centre's nearest voxel).
    """
    res = ngr.resolution
    valid = np.tile(keep, samples)
    lower = ngr.origin - res / 2.0
    upper = lower + np.asarray(ngr.shape) * res
    inside = np.all((centres + reach[:, None] >= lower) & (centres - reach[:, None] <= upper), 1)
    centres, reach = centres[valid & inside], reach[valid & inside]
    shape = np.asarray(ngr.shape)
    for value in np.unique(np.round(reach, 6)):
        seeds = np.unique(
            np.round((centres[np.isclose(reach, value, atol=1e-6)] - ngr.origin) / res).astype(
                np.int64
            ),
            axis=0,
        )
        radius = value / res + math.sqrt(3.0) / 2.0
        span = math.ceil(radius)
        low = np.maximum(seeds.min(axis=0) - span, -span)
        high = np.minimum(seeds.max(axis=0) + span + 1, shape + span)
        seeds = seeds[np.all((seeds >= low) & (seeds < high), axis=1)]
        if len(seeds) == 0:
            continue
        free = np.ones(tuple(int(v) for v in high - low), dtype=bool)
        local = seeds - low
        free[local[:, 0], local[:, 1], local[:, 2]] = False
        near = distance_transform_edt(free) <= radius
        a = np.maximum(low, 0)
        b = np.minimum(high, shape)
        if np.any(b <= a):
            continue
        ngr.occupancy[a[0] : b[0], a[1] : b[1], a[2] : b[2]] |= near[
            a[0] - low[0] : b[0] - low[0],
            a[1] - low[1] : b[1] - low[1],
            a[2] - low[2] : b[2] - low[2],
        ]


def _mark_object(ngr: NGR, obj: SceneObject, margin: float) -> None:
    """Occupy voxels whose centres are within `margin` of the object."""
    res = ngr.resolution
    lower, upper = obj.world_aabb()
    start = np.maximum(np.floor((lower - margin - ngr.origin) / res).astype(np.int64), 0)
    stop = np.minimum(np.ceil((upper + margin - ngr.origin) / res).astype(np.int64) + 1, ngr.shape)
    if np.any(stop <= start):
        return
    axes = [np.arange(a, b) for a, b in zip(start, stop, strict=True)]
    cells = np.stack(np.meshgrid(*axes, indexing='ij'), -1).reshape(-1, 3)
    near = _object_distance(obj, ngr.origin + cells * res) <= margin
    hit = cells[near]
    ngr.occupancy[hit[:, 0], hit[:, 1], hit[:, 2]] = True
