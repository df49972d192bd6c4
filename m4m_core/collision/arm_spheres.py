"""The conservative sphere model of the PR2 right arm, checked in batches (`ArmSphereModel`).

Spheres generated to contain every collision primitive of the right arm and gripper
(``urdf/pr2.urdf``), so it never calls a colliding configuration free; their exact signed
distances to the scene's boxes and cylinders are computed in numpy, batched, after a per-link
bounding-sphere broadphase. The reference planner used a hand-made sphere model of the arm
against a distance field (docs/reference.md §3.1, §9.4); this one is conservative by construction
and exposes its spheres for the NGR (docs/reference.md §4). The world checked is
`m4m_core.collision.arm_world`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from m4m_core.collision.arm_world import (
    ArmBody,
    ArmCollisionOptions,
    ArmWorld,
    as_batch,
    as_single,
    chunks,
    descendants,
)
from m4m_core.collision.primitives import (
    FloatArray,
    IntArray,
    cover_box,
    cover_cylinder,
)
from m4m_core.options import bound, check_options
from m4m_core.robot.kinematics import ArmKinematics, default_arm
from m4m_core.robot.urdf_model import UrdfModel
from m4m_core.scene.model import Scene, Shape

BoolArray = NDArray[np.bool_]

_CLUSTER = 8
"""Spheres per broadphase cluster of the sphere model."""


def _aabb_squared_gap(points: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
    """Squared distance from points (..., 3) to boxes (M, 3)-(M, 3): shape (..., M)."""
    total = np.zeros((*points.shape[:-1], lower.shape[0]))
    for axis in range(3):
        p = points[..., axis, None]
        excess = lower[:, axis] - p
        np.maximum(excess, p - upper[:, axis], out=excess)
        np.maximum(excess, 0.0, out=excess)
        excess *= excess
        total += excess
    return total


def _bounding_sphere(centres: FloatArray, radii: FloatArray) -> tuple[FloatArray, float]:
    """A sphere (centre, radius) containing all the given spheres."""
    lower = (centres - radii[:, None]).min(axis=0)
    upper = (centres + radii[:, None]).max(axis=0)
    middle = (lower + upper) / 2.0
    return middle, float((np.linalg.norm(centres - middle, axis=1) + radii).max())


def _expand(starts: IntArray, counts: IntArray) -> tuple[IntArray, IntArray]:
    """For items owning ranges [start, start + count): (item of each element, element index)."""
    owner = np.repeat(np.arange(counts.size), counts)
    first = np.cumsum(counts) - counts
    return owner, starts[owner] + (np.arange(owner.size) - first[owner])


def _clusters(centres: FloatArray, index: IntArray) -> list[IntArray]:
    """Split sphere indices into spatially compact clusters of at most `_CLUSTER` (k-d split)."""
    if index.size <= _CLUSTER:
        return [index]
    points = centres[index]
    axis = int(np.argmax(points.max(axis=0) - points.min(axis=0)))
    order = index[np.argsort(points[:, axis], kind='stable')]
    half = order.size // 2
    return _clusters(centres, order[:half]) + _clusters(centres, order[half:])


@dataclass(frozen=True, slots=True)
class SphereModelOptions:
    """How finely the sphere model covers the arm's primitives.

    Attributes:
        fine_tolerance: overshoot bound in metres, in (0, 0.1], for the links from
            `fine_from` on (wrist and gripper, which work among the objects).
        coarse_tolerance: overshoot bound in metres, in (0, 0.1], for the other links.
        fine_from: first link (with its descendants) covered with `fine_tolerance`.
        max_spheres_per_primitive: cap on the spheres covering one primitive, in [1, 512].
    """

    fine_tolerance: float = field(
        default=0.012, metadata=bound(unit='m', min=0.0, max=0.1, min_exclusive=True)
    )
    coarse_tolerance: float = field(
        default=0.03, metadata=bound(unit='m', min=0.0, max=0.1, min_exclusive=True)
    )
    fine_from: str = 'r_wrist_flex_link'
    max_spheres_per_primitive: int = field(default=64, metadata=bound(min=1, max=512))

    def __post_init__(self) -> None:
        check_options(self)


@functools.lru_cache(maxsize=64)
def _cover(
    shape: Shape, half: tuple[float, float, float], tolerance: float, cap: int
) -> tuple[FloatArray, FloatArray]:
    if shape is Shape.BOX:
        cover = cover_box(half, tolerance, cap)
    else:
        cover = cover_cylinder(half[0], half[2], tolerance, cap)
    cover.centres.setflags(write=False)
    cover.radii.setflags(write=False)
    return cover.centres, cover.radii


def _contained_in_box(inner: ArmBody, inner_to_box: FloatArray, box_half: FloatArray) -> bool:
    """True if a primitive, placed by `inner_to_box` in a box's frame, lies inside the box."""
    rotation = inner_to_box[:3, :3]
    centre = inner_to_box[:3, 3]
    hx, hy, hz = inner.half_extents
    if inner.shape is Shape.BOX:
        reach = np.abs(rotation) @ np.array((hx, hy, hz))
    else:
        axis = rotation[:, 2]
        reach = np.abs(axis) * hz + hx * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))
    return bool(np.all(np.abs(centre) + reach <= box_half + 1e-12))


class ArmSphereModel:
    """Conservative sphere model of the right arm and gripper, checked in batches.

    Every box and cylinder of the moving links (and the held object, if any) is covered by
    spheres (`cover_box`, `cover_cylinder`) whose union contains it; primitives lying inside
    another box of the same rigid part are skipped. A configuration collides if any sphere's
    exact signed distance to an obstacle is below the padding. A broadphase first compares one
    bounding sphere per link with the obstacles' AABBs, so only links near an obstacle are
    looked at sphere by sphere.

    Args:
        scene: the scene.
        options: what to check against.
        spheres: how finely to cover the links.
        kinematics: the arm (default `default_arm`).

    Attributes:
        radii: (S,) sphere radii in metres, in `sphere_centres` order.
        sphere_links: (S,) link each sphere rides on (`GRASP_FRAME` for the held object).
        obstacle_ids: (M,) id of each obstacle member (robot body members are `ROBOT_BODY_ID`).
    """

    def __init__(
        self,
        scene: Scene,
        options: ArmCollisionOptions | None = None,
        spheres: SphereModelOptions | None = None,
        kinematics: ArmKinematics | None = None,
    ) -> None:
        self.options = options or ArmCollisionOptions()
        self.sphere_options = spheres or SphereModelOptions()
        self._world = ArmWorld(scene, self.options, kinematics or default_arm())
        fine = descendants(self._world.kinematics, self.sphere_options.fine_from)
        covers = self._covers(fine)
        self._links = tuple(dict.fromkeys(link for link, _, _, _ in covers))
        link_index = {link: i for i, link in enumerate(self._links)}
        body_link: list[int] = []
        body_bound: list[tuple[FloatArray, float]] = []
        cluster_start: list[int] = []
        cluster_count: list[int] = []
        cluster_body: list[int] = []
        cluster_link: list[int] = []
        cluster_bound: list[tuple[FloatArray, float]] = []
        sphere_start: list[int] = []
        sphere_count: list[int] = []
        centres: list[FloatArray] = []
        radii: list[FloatArray] = []
        links: list[str] = []
        for index, (link, local, body_radii, _) in enumerate(covers):
            body_link.append(link_index[link])
            body_bound.append(_bounding_sphere(local, body_radii))
            parts = _clusters(local, np.arange(local.shape[0]))
            cluster_start.append(len(cluster_link))
            cluster_count.append(len(parts))
            for part in parts:
                cluster_body.append(index)
                cluster_link.append(link_index[link])
                cluster_bound.append(_bounding_sphere(local[part], body_radii[part]))
                sphere_start.append(len(links))
                sphere_count.append(part.size)
                centres.append(local[part])
                radii.append(body_radii[part])
                links.extend([link] * part.size)
        self._body_link = np.array(body_link)
        self._body_centre = np.array([c for c, _ in body_bound])
        self._body_radius = np.array([r for _, r in body_bound])
        self._body_allowed = np.stack([allowed for _, _, _, allowed in covers])  # (B, M)
        self._cluster_start = np.array(cluster_start)
        self._cluster_count = np.array(cluster_count)
        self._cluster_link = np.array(cluster_link)
        self._cluster_centre = np.array([c for c, _ in cluster_bound])
        self._cluster_radius = np.array([r for _, r in cluster_bound])
        self._sphere_start = np.array(sphere_start)
        self._sphere_count = np.array(sphere_count)
        self._sphere_local = np.concatenate(centres)
        self._sphere_link = np.repeat(self._cluster_link, self._sphere_count)
        self._sphere_allowed = self._body_allowed[np.repeat(cluster_body, sphere_count)]  # (S, M)
        self._link_spheres = tuple(
            (i, np.nonzero(self._sphere_link == i)[0]) for i in range(len(self._links))
        )
        self.radii: FloatArray = np.concatenate(radii)
        self.sphere_links: tuple[str, ...] = tuple(links)
        self.obstacle_ids: IntArray = self._world.obstacles.ids

    def _covers(self, fine: frozenset[str]) -> list[tuple[str, FloatArray, FloatArray, BoolArray]]:
        """(link, sphere centres in the link frame, radii, allowed obstacles) per body."""
        world = self._world
        opts = self.sphere_options
        rest = world.kinematics.tree_transforms()
        covers = []
        for body in world.bodies:
            if self._redundant(body, rest):
                continue
            fine_body = body.link in fine or body.skip_id is not None
            tolerance = opts.fine_tolerance if fine_body else opts.coarse_tolerance
            centres, radii = _cover(
                body.shape, body.half_extents, tolerance, opts.max_spheres_per_primitive
            )
            in_link = centres @ body.origin[:3, :3].T + body.origin[:3, 3]
            covers.append((body.link, in_link, np.array(radii), world.allowed(body)))
        return covers

    def _redundant(self, body: ArmBody, rest: dict[str, FloatArray]) -> bool:
        """True if the body lies inside a box of the same rigid part, checked the same way."""
        if body.skip_id is not None:
            return False
        model = self._world.kinematics.model
        for other in self._world.bodies:
            if other is body or other.shape is not Shape.BOX or other.skip_id is not None:
                continue
            if other.self_check != body.self_check or not self._rigidly_joined(
                model, body.link, other.link
            ):
                continue
            inner_to_box = (
                np.linalg.inv(rest[other.link] @ other.origin) @ rest[body.link] @ body.origin
            )
            if _contained_in_box(body, inner_to_box, np.array(other.half_extents)):
                return True
        return False

    @staticmethod
    def _rigidly_joined(model: UrdfModel, link_a: str, link_b: str) -> bool:
        def rigid_root(link: str) -> str:
            current = link
            while True:
                joint = model.parent_joint(current)
                if joint is None or joint.moves:
                    return current
                current = joint.parent

        return rigid_root(link_a) == rigid_root(link_b)

    @property
    def sphere_count(self) -> int:
        """Number of spheres, S."""
        return int(self.radii.shape[0])

    def sphere_centres(self, q_batch: ArrayLike) -> FloatArray:
        """Sphere centres (N, S, 3) in the base frame in metres, in `radii` order.

        Args:
            q_batch: (N, 7) arm configurations in rad.
        """
        rotations, origins = self._frames(as_batch(q_batch))
        out = np.empty((rotations.shape[0], self.sphere_count, 3))
        for link, spheres in self._link_spheres:
            rotated = np.matmul(rotations[:, link], self._sphere_local[spheres].T)
            out[:, spheres] = np.swapaxes(rotated, 1, 2) + origins[:, link, None, :]
        return out

    def _frames(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotations (N, L, 3, 3) and origins (N, L, 3) of the links carrying spheres."""
        transforms = self._world.link_transforms(q)
        stacked = np.stack([transforms[link] for link in self._links], axis=1)
        return stacked[:, :, :3, :3], stacked[:, :, :3, 3]

    def _hits(self, q: FloatArray, *, any_hit: bool = False) -> tuple[IntArray, IntArray]:
        """(config index, obstacle member) of every sphere-obstacle contact.

        Three levels: body bounding spheres against obstacle AABBs, then cluster bounding
        spheres, then the spheres' exact signed distances. With `any_hit`, only whether each
        configuration collides is wanted: the colliding configurations come back once each,
        with member -1.
        """
        obstacles = self._world.obstacles
        pad = self.options.padding
        rotations, origins = self._frames(q)
        link = self._body_link
        bound = np.einsum('nbij,bj->nbi', rotations[:, link], self._body_centre)
        squared = _aabb_squared_gap(bound + origins[:, link], obstacles.lower, obstacles.upper)
        reach = (self._body_radius + pad)[:, None]
        near = (squared < reach * reach) & self._body_allowed[None, :, :]
        config, body, member = np.nonzero(near)
        # Level 2: clusters of the bodies that came near.
        owner, cluster = _expand(self._cluster_start[body], self._cluster_count[body])
        config, member = config[owner], member[owner]
        link = self._cluster_link[cluster]
        centre = np.einsum('tij,tj->ti', rotations[config, link], self._cluster_centre[cluster])
        centre += origins[config, link]
        excess = np.maximum(
            np.maximum(obstacles.lower[member] - centre, centre - obstacles.upper[member]), 0.0
        )
        reach_c = self._cluster_radius[cluster] + pad
        keep = np.einsum('ti,ti->t', excess, excess) < reach_c * reach_c
        config, member, cluster = config[keep], member[keep], cluster[keep]
        if not any_hit:
            return self._sphere_hits(rotations, origins, config, member, cluster)
        # Any-hit mode: one sphere per cluster first, then the rest only for configurations
        # still free.
        first = self._sphere_start[cluster]
        hit = self._distances(rotations, origins, config, member, first) < pad
        found = np.zeros(q.shape[0], dtype=bool)
        found[config[hit]] = True
        rest = ~found[config]
        later_config, _ = self._sphere_hits(
            rotations, origins, config[rest], member[rest], cluster[rest]
        )
        found[later_config] = True
        hit_configs = np.nonzero(found)[0]
        return hit_configs, np.full(hit_configs.size, -1, dtype=np.int64)

    def _distances(
        self,
        rotations: FloatArray,
        origins: FloatArray,
        config: IntArray,
        member: IntArray,
        sphere: IntArray,
    ) -> FloatArray:
        """Signed distance of sphere `sphere` at configuration `config` to `member`, per entry."""
        link = self._sphere_link[sphere]
        centre = np.einsum('tij,tj->ti', rotations[config, link], self._sphere_local[sphere])
        centre += origins[config, link]
        obstacles = self._world.obstacles
        return obstacles.point_distances(centre, member) - self.radii[sphere]

    def _sphere_hits(
        self,
        rotations: FloatArray,
        origins: FloatArray,
        config: IntArray,
        member: IntArray,
        cluster: IntArray,
    ) -> tuple[IntArray, IntArray]:
        """(config, member) of the contacts of every sphere of the given cluster triples."""
        owner, sphere = _expand(self._sphere_start[cluster], self._sphere_count[cluster])
        config, member = config[owner], member[owner]
        hit = self._distances(rotations, origins, config, member, sphere) < self.options.padding
        return config[hit], member[hit]

    def in_collision(self, q_batch: ArrayLike) -> BoolArray:
        """(N,) True where a configuration of the (N, 7) batch (rad) collides."""
        q = as_batch(q_batch)
        out = np.zeros(q.shape[0], dtype=bool)
        for part in chunks(q.shape[0]):
            config, _ = self._hits(q[part], any_hit=True)
            out[part][config] = True
        return out

    def colliding_objects(self, q: ArrayLike) -> frozenset[int]:
        """Ids of the obstacles any sphere hits at one configuration (7,), rad."""
        _, member = self._hits(as_single(q))
        return frozenset(int(i) for i in self.obstacle_ids[np.unique(member)])

    def clearance(self, q_batch: ArrayLike) -> FloatArray:
        """(N,) smallest signed sphere-obstacle distance per configuration, metres.

        Exact for the sphere model (all pairs, no broadphase); +inf with no obstacles.
        """
        q = as_batch(q_batch)
        out = np.full(q.shape[0], math.inf)
        if not len(self._world.obstacles):
            return out
        for part in chunks(q.shape[0]):
            d = self._world.obstacles.sphere_distances(self.sphere_centres(q[part]), self.radii)
            out[part] = np.where(self._sphere_allowed, d, math.inf).min(axis=(1, 2))
        return out
