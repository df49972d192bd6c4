"""Collision checks of the PR2 right arm against a scene, for many configurations at once.

Two checkers implement the planners' port `m4m_core.planning.ports.ArmCollisionChecker`:

- `ArmSphereModel`: spheres generated to contain every collision primitive of the right arm and
  gripper (``urdf/pr2.urdf``), so it never calls a colliding configuration free; their exact
  signed distances to the scene's boxes and cylinders are computed in numpy, batched, after a
  per-link bounding-sphere broadphase. The reference planner used a hand-made sphere model of
  the arm against a distance field (reference notes §3.1, §9.4); this one is conservative by
  construction and exposes its spheres for the NGR (reference notes §4).
- `ExactArmChecker`: python-fcl with the primitives themselves, the ground truth the sphere
  model is tested against.

Both check the same world, described by `ArmCollisionOptions`: the chosen scene objects, the
optional virtual table in front of the shelf (reference notes §1.2), an optional object held in
the gripper, and the robot's own static body (base, torso, left arm) against the arm links from
the elbow on. Lengths in metres, angles in radians.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass

import fcl
import numpy as np
from numpy.typing import ArrayLike, NDArray

from m4m_core.collision.primitives import (
    FloatArray,
    IntArray,
    PrimitiveSet,
    cover_box,
    cover_cylinder,
    fcl_geometry,
    fcl_transform_from_matrix,
)
from m4m_core.geometry import Pose
from m4m_core.robot.kinematics import ArmKinematics, LinkPrimitive, default_arm
from m4m_core.robot.pr2 import GRASP_FRAME, TORSO_JOINT, TORSO_POSITION
from m4m_core.robot.urdf_model import UrdfModel
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import SHELF_BOXES, SHELF_FRICTION

BoolArray = NDArray[np.bool_]

ROBOT_BODY_ID = -1
"""Id reported by `colliding_objects` for contact with the robot's static body."""

VIRTUAL_TABLE_ID = 999
"""Id of the virtual table, as in the reference (``Robot::createVirtualTable``)."""

_CHUNK = 1024
"""Configurations processed together (bounds the size of temporary arrays)."""

_CLUSTER = 8
"""Spheres per broadphase cluster of the sphere model."""


def virtual_table() -> SceneObject:
    """The virtual table: a copy of the shelf floor moved toward the robot (reference §1.2).

    It spans x 0.26-0.46 m with the floor's y and z, keeping the arm from dipping below shelf
    height in front of the shelf.
    """
    (_, fy, fz), (_, hy, hz) = SHELF_BOXES[0]
    return SceneObject(
        id=VIRTUAL_TABLE_ID,
        shape=Shape.BOX,
        kind=ObjectKind.SHELF,
        pose=Pose((0.36, fy, fz)),
        half_extents=(0.10, hy, hz),
        mass=0.0,
        friction=SHELF_FRICTION,
        name='virtual_table',
    )


@dataclass(frozen=True, slots=True)
class Attachment:
    """An object rigidly held by the gripper (carried during extraction).

    Attributes:
        object: the held object (its own pose is ignored: the transform below places it; its
            id is dropped from the obstacles).
        frame: the robot frame the object is fixed to (the grasp frame,
            ``r_gripper_finger_dummy_planning_link``, for the arm checkers).
        frame_to_object: the pose of the object's centre in `frame`.
    """

    object: SceneObject
    frame: str
    frame_to_object: Pose

    @classmethod
    def from_grasp(cls, obj: SceneObject, grasp_pose: Pose) -> Attachment:
        """The object where it is now, held by a gripper whose grasp frame is at `grasp_pose`."""
        relative = np.linalg.inv(grasp_pose.matrix()) @ obj.pose.matrix()
        return cls(obj, GRASP_FRAME, Pose.from_matrix(relative))


@dataclass(frozen=True, slots=True)
class ArmCollisionOptions:
    """What the arm is checked against.

    Attributes:
        object_ids: scene object ids to check against (shelf parts included if listed); None
            means every object of the scene.
        padding: clearance in metres, in [0, 0.2]: a configuration collides if any link comes
            closer than this to an obstacle (or to the robot body when `self_collision`).
        virtual_table: add the virtual table (`virtual_table`) as an obstacle.
        self_collision: check the arm from `self_collision_from` on, and the attached object,
            against the robot's static body (base, torso, left arm at rest).
        self_collision_from: first link (with its descendants) of the self-collision check;
            the links nearer the shoulder touch the torso's collision box by construction.
        attached: an object held in the gripper, checked against the obstacles and the robot
            body but not against the gripper holding it.
        torso: torso lift in metres, in [0, 0.33].
        finger_angle: opening of the gripper fingers in rad, in [0, 0.548] (0 = closed).
    """

    object_ids: frozenset[int] | None = None
    padding: float = 0.0
    virtual_table: bool = True
    self_collision: bool = True
    self_collision_from: str = 'r_elbow_flex_link'
    attached: Attachment | None = None
    torso: float = TORSO_POSITION
    finger_angle: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.padding) and 0.0 <= self.padding <= 0.2):
            msg = f'ArmCollisionOptions.padding must be in [0, 0.2] m, got {self.padding}'
            raise ValueError(msg)
        if not (math.isfinite(self.torso) and 0.0 <= self.torso <= 0.33):
            msg = f'ArmCollisionOptions.torso must be in [0, 0.33] m, got {self.torso}'
            raise ValueError(msg)
        if not (math.isfinite(self.finger_angle) and 0.0 <= self.finger_angle <= 0.548):
            msg = (
                f'ArmCollisionOptions.finger_angle must be in [0, 0.548] rad, '
                f'got {self.finger_angle}'
            )
            raise ValueError(msg)


# ------------------------------------------------------------------------------ the world


@dataclass(frozen=True, slots=True)
class _Body:
    """One moving rigid part checked for collisions (internal).

    Attributes:
        link: the link whose frame the part rides on.
        shape: primitive shape.
        origin: 4x4 pose of the primitive in the link frame.
        half_extents: half sizes as for `SceneObject`.
        self_check: checked against the robot body.
        skip_id: obstacle id this part never collides with (the held object's own id), or None.
    """

    link: str
    shape: Shape
    origin: FloatArray
    half_extents: tuple[float, float, float]
    self_check: bool
    skip_id: int | None


def primitive_shape(primitive: LinkPrimitive) -> tuple[Shape, tuple[float, float, float]]:
    """(shape, half extents in metres as for `SceneObject`) of a robot link's primitive.

    Raises:
        ValueError: a sphere primitive (the arm checkers use boxes and cylinders only).
    """
    if primitive.kind == 'box':
        x, y, z = primitive.size
        return Shape.BOX, (x / 2.0, y / 2.0, z / 2.0)
    if primitive.kind == 'cylinder':
        radius, length = primitive.size
        return Shape.CYLINDER, (radius, radius, length / 2.0)
    msg = f'{primitive.link}: sphere primitives are not supported by the arm checkers'
    raise ValueError(msg)


def _descendants(kinematics: ArmKinematics, root: str) -> frozenset[str]:
    """The link `root` and every link below it in the arm's tree."""
    model = kinematics.model
    out = set()
    for link in kinematics.links:
        current: str | None = link
        while current is not None:
            if current == root:
                out.add(link)
                break
            joint = model.parent_joint(current)
            current = None if joint is None else joint.parent
    if root not in out:
        msg = f'{root!r} is not a link that moves with the arm'
        raise ValueError(msg)
    return frozenset(out)


class _ArmWorld:
    """Obstacles and moving parts shared by both checkers (internal)."""

    def __init__(
        self, scene: Scene, options: ArmCollisionOptions, kinematics: ArmKinematics
    ) -> None:
        self.options = options
        self.kinematics = kinematics
        attached = options.attached
        ids = {o.id for o in scene.objects} if options.object_ids is None else options.object_ids
        unknown = sorted(i for i in ids if i not in scene)
        if unknown:
            msg = f'ArmCollisionOptions.object_ids {unknown} are not in scene {scene.name!r}'
            raise KeyError(msg)
        if options.virtual_table and VIRTUAL_TABLE_ID in scene:
            msg = (
                f'scene {scene.name!r} uses id {VIRTUAL_TABLE_ID}, reserved for the virtual table'
            )
            raise ValueError(msg)
        objects = [scene[i] for i in sorted(ids) if attached is None or i != attached.object.id]
        if options.virtual_table:
            objects.append(virtual_table())
        members = [(o.id, o.shape, o.pose.matrix(), o.half_extents) for o in objects]
        primitives = kinematics.collision_primitives()
        if options.self_collision:
            placed = kinematics.tree_transforms({TORSO_JOINT: options.torso})
            for p in primitives:
                if not p.moves_with_arm:
                    shape, half = primitive_shape(p)
                    members.append((ROBOT_BODY_ID, shape, placed[p.link] @ p.origin, half))
        self.obstacles = PrimitiveSet.from_primitives(members)
        self.is_robot_body = self.obstacles.ids == ROBOT_BODY_ID

        checked = (
            _descendants(kinematics, options.self_collision_from)
            if options.self_collision
            else frozenset()
        )
        bodies = []
        for p in primitives:
            if p.moves_with_arm:
                shape, half = primitive_shape(p)
                bodies.append(_Body(p.link, shape, p.origin, half, p.link in checked, None))
        if attached is not None:
            bodies.append(
                _Body(
                    attached.frame,
                    attached.object.shape,
                    attached.frame_to_object.matrix(),
                    attached.object.half_extents,
                    options.self_collision,
                    attached.object.id,
                )
            )
        self.bodies = tuple(bodies)
        self.links = tuple(dict.fromkeys(b.link for b in self.bodies))

    def allowed(self, body: _Body) -> BoolArray:
        """(M,) obstacles this body is checked against."""
        mask = np.ones(len(self.obstacles), dtype=bool)
        if not body.self_check:
            mask &= ~self.is_robot_body
        if body.skip_id is not None:
            mask &= self.obstacles.ids != body.skip_id
        return mask

    def link_transforms(self, q: FloatArray) -> dict[str, FloatArray]:
        """(N, 4, 4) base-frame transform of every link carrying a body."""
        return self.kinematics.link_transforms(
            q, self.options.torso, self.options.finger_angle, self.links
        )


def _as_batch(q_batch: ArrayLike) -> FloatArray:
    q = np.asarray(q_batch, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 7:
        msg = f'arm configurations must have shape (N, 7), got {q.shape}'
        raise ValueError(msg)
    return q


def _as_single(q: ArrayLike) -> FloatArray:
    single = np.asarray(q, dtype=np.float64)
    if single.shape != (7,):
        msg = f'an arm configuration must have shape (7,), got {single.shape}'
        raise ValueError(msg)
    return single[None, :]


def _chunks(count: int) -> Iterator[slice]:
    for start in range(0, count, _CHUNK):
        yield slice(start, min(start + _CHUNK, count))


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


# ----------------------------------------------------------------------- the sphere model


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

    fine_tolerance: float = 0.012
    coarse_tolerance: float = 0.03
    fine_from: str = 'r_wrist_flex_link'
    max_spheres_per_primitive: int = 64

    def __post_init__(self) -> None:
        for name in ('fine_tolerance', 'coarse_tolerance'):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= 0.1):
                msg = f'SphereModelOptions.{name} must be in (0, 0.1] m, got {value}'
                raise ValueError(msg)
        if not 1 <= self.max_spheres_per_primitive <= 512:
            msg = (
                'SphereModelOptions.max_spheres_per_primitive must be in [1, 512], '
                f'got {self.max_spheres_per_primitive}'
            )
            raise ValueError(msg)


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


def _contained_in_box(inner: _Body, inner_to_box: FloatArray, box_half: FloatArray) -> bool:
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
        self._world = _ArmWorld(scene, self.options, kinematics or default_arm())
        fine = _descendants(self._world.kinematics, self.sphere_options.fine_from)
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

    def _redundant(self, body: _Body, rest: dict[str, FloatArray]) -> bool:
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
        rotations, origins = self._frames(_as_batch(q_batch))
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
        q = _as_batch(q_batch)
        out = np.zeros(q.shape[0], dtype=bool)
        for part in _chunks(q.shape[0]):
            config, _ = self._hits(q[part], any_hit=True)
            out[part][config] = True
        return out

    def colliding_objects(self, q: ArrayLike) -> frozenset[int]:
        """Ids of the obstacles any sphere hits at one configuration (7,), rad."""
        _, member = self._hits(_as_single(q))
        return frozenset(int(i) for i in self.obstacle_ids[np.unique(member)])

    def clearance(self, q_batch: ArrayLike) -> FloatArray:
        """(N,) smallest signed sphere-obstacle distance per configuration, metres.

        Exact for the sphere model (all pairs, no broadphase); +inf with no obstacles.
        """
        q = _as_batch(q_batch)
        out = np.full(q.shape[0], math.inf)
        if not len(self._world.obstacles):
            return out
        for part in _chunks(q.shape[0]):
            d = self._world.obstacles.sphere_distances(self.sphere_centres(q[part]), self.radii)
            out[part] = np.where(self._sphere_allowed, d, math.inf).min(axis=(1, 2))
        return out


# ----------------------------------------------------------------------- the exact checker


def _body_half_reach(body: _Body, rotations: FloatArray) -> FloatArray:
    """(N, 3) half sizes of the world AABB of a body under (N, 3, 3) rotations."""
    hx, hy, hz = body.half_extents
    if body.shape is Shape.BOX:
        return np.asarray(np.abs(rotations) @ np.array((hx, hy, hz)), dtype=np.float64)
    axis = rotations[:, :, 2]
    return np.asarray(
        np.abs(axis) * hz + hx * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0)), dtype=np.float64
    )


class ExactArmChecker:
    """Exact collision checks of the arm's primitives with python-fcl.

    Uses every box and cylinder of the moving links as they are in ``urdf/pr2.urdf`` (and the
    held object), against the same obstacles as `ArmSphereModel`. A world-AABB test selects
    the pairs handed to FCL. With padding, a pair collides when FCL's distance is below it.

    Args:
        scene: the scene.
        options: what to check against.
        kinematics: the arm (default `default_arm`).
    """

    def __init__(
        self,
        scene: Scene,
        options: ArmCollisionOptions | None = None,
        kinematics: ArmKinematics | None = None,
    ) -> None:
        self.options = options or ArmCollisionOptions()
        self._world = _ArmWorld(scene, self.options, kinematics or default_arm())
        obstacles = self._world.obstacles
        self._obstacle_objects = [
            fcl.CollisionObject(
                fcl_geometry(Shape.CYLINDER if cyl else Shape.BOX, half),
                fcl_transform_from_matrix(_matrix(rotation, centre)),
            )
            for cyl, half, rotation, centre in zip(
                obstacles.is_cylinder,
                obstacles.half_extents,
                obstacles.rotations,
                obstacles.centres,
                strict=True,
            )
        ]
        self._body_objects = [
            fcl.CollisionObject(fcl_geometry(b.shape, b.half_extents), fcl.Transform())
            for b in self._world.bodies
        ]
        self._allowed = np.stack([self._world.allowed(b) for b in self._world.bodies])
        self.obstacle_ids: IntArray = obstacles.ids
        self._request = fcl.CollisionRequest()
        self._distance_request = fcl.DistanceRequest()
        self._frame_parts: dict[str, tuple[tuple[int, FloatArray, float], ...]] = {}
        """`_parts_rigid_with` by frame, built on first use."""

    def _parts_rigid_with(self, frame: str) -> tuple[tuple[int, FloatArray, float], ...]:
        """(body index, `frame` -> body transform, farthest reach from the frame's origin in m).

        The bodies of the arm's last link and the links below it (the wrist roll link, the
        gripper, its fingers at the checker's opening, a held object) keep their pose relative
        to a frame among those links whatever the arm configuration.

        Raises:
            ValueError: `frame` is not one of those links.
        """
        parts = self._frame_parts.get(frame)
        if parts is not None:
            return parts
        world = self._world
        kinematics = world.kinematics
        rigid = _descendants(kinematics, kinematics.wrist_link)
        if frame not in rigid:
            wrist = kinematics.wrist_link
            msg = f'{frame!r} does not move rigidly with the gripper (links below {wrist!r})'
            raise ValueError(msg)
        transforms = kinematics.link_transforms(
            np.zeros(len(kinematics.arm_joints)),
            world.options.torso,
            world.options.finger_angle,
            (*world.links, frame),
        )
        to_frame = np.linalg.inv(transforms[frame])
        found = []
        for index, body in enumerate(world.bodies):
            if body.link not in rigid:
                continue
            relative = to_frame @ transforms[body.link] @ body.origin
            reach = float(np.linalg.norm(relative[:3, 3]) + np.linalg.norm(body.half_extents))
            found.append((index, relative, reach))
        parts = self._frame_parts[frame] = tuple(found)
        return parts

    def _candidates(self, q: FloatArray) -> tuple[FloatArray, IntArray, IntArray, IntArray]:
        """Body world transforms (N, B, 4, 4) and the (config, body, member) AABB overlaps."""
        world = self._world
        transforms = world.link_transforms(q)
        placed = np.stack([transforms[b.link] @ b.origin for b in world.bodies], axis=1)
        half = np.stack(
            [_body_half_reach(b, placed[:, i, :3, :3]) for i, b in enumerate(world.bodies)],
            axis=1,
        )
        centre = placed[:, :, :3, 3]
        pad = self.options.padding
        lower = (centre - half)[:, :, None, :]
        upper = (centre + half)[:, :, None, :]
        overlap = np.all(
            (lower <= world.obstacles.upper + pad) & (upper >= world.obstacles.lower - pad),
            axis=-1,
        )
        config, body, member = np.nonzero(overlap & self._allowed[None])
        return placed, config, body, member

    def _touches(self, body: int, member: int) -> bool:
        a, b = self._body_objects[body], self._obstacle_objects[member]
        if self.options.padding == 0.0:
            return bool(fcl.collide(a, b, self._request, fcl.CollisionResult()))
        distance = fcl.distance(a, b, self._distance_request, fcl.DistanceResult())
        return bool(distance < self.options.padding)

    def in_collision(self, q_batch: ArrayLike) -> BoolArray:
        """(N,) True where a configuration of the (N, 7) batch (rad) collides."""
        q = _as_batch(q_batch)
        out = np.zeros(q.shape[0], dtype=bool)
        for part in _chunks(q.shape[0]):
            placed, config, body, member = self._candidates(q[part])
            result = out[part]
            placed_pair = (-1, -1)
            for n, b, m in zip(config.tolist(), body.tolist(), member.tolist(), strict=True):
                if result[n]:
                    continue
                if placed_pair != (n, b):
                    self._body_objects[b].setTransform(fcl_transform_from_matrix(placed[n, b]))
                    placed_pair = (n, b)
                if self._touches(b, m):
                    result[n] = True
        return out

    def frame_in_collision(
        self,
        frames: ArrayLike,
        position_tolerance: float,
        orientation_tolerance: float,
        frame: str = GRASP_FRAME,
    ) -> BoolArray:
        """(N,) True where the parts rigid with `frame` collide wherever the rest of the arm is.

        The parts are the bodies of the arm's last link and below (the wrist roll link, the
        gripper with its fingers at the checker's opening, a held object), placed by (N, 4, 4)
        poses of `frame` (one of those links) in the base frame. A pose counts as colliding
        only if a part comes closer to an obstacle than the padding less the farthest any of
        its points moves when `frame` is off the pose by up to `position_tolerance` (m) and
        `orientation_tolerance` (rad) (a point r from the frame's origin moves at most
        position + orientation * r): then every configuration placing `frame` that near the
        pose (an IK solution within those tolerances, for this checker's torso) collides in
        `in_collision`. A part whose move could reach the padding is not tested, so without
        padding nothing is True.

        Raises:
            ValueError: `frame` is not rigid with the gripper.
        """
        poses = np.asarray(frames, dtype=np.float64).reshape(-1, 4, 4)
        out = np.zeros(len(poses), dtype=bool)
        obstacles = self._world.obstacles
        for index, relative, reach in self._parts_rigid_with(frame):
            threshold = self.options.padding - position_tolerance - orientation_tolerance * reach
            if threshold <= 0.0:
                continue
            body = self._world.bodies[index]
            placed = poses @ relative
            half = _body_half_reach(body, placed[:, :3, :3])
            centre = placed[:, :3, 3]
            overlap = np.all(
                ((centre - half)[:, None, :] <= obstacles.upper + threshold)
                & ((centre + half)[:, None, :] >= obstacles.lower - threshold),
                axis=-1,
            )
            configs, members = np.nonzero(overlap & self._allowed[index][None])
            part = self._body_objects[index]
            placed_config = -1
            for n, m in zip(configs.tolist(), members.tolist(), strict=True):
                if out[n]:
                    continue
                if placed_config != n:
                    part.setTransform(fcl_transform_from_matrix(placed[n]))
                    placed_config = n
                member = self._obstacle_objects[m]
                distance = fcl.distance(part, member, self._distance_request, fcl.DistanceResult())
                out[n] = distance < threshold
        return out

    def colliding_objects(self, q: ArrayLike) -> frozenset[int]:
        """Ids of the obstacles the arm or held object touches at one configuration (7,), rad."""
        placed, _, body, member = self._candidates(_as_single(q))
        hits = set()
        for b, m in zip(body.tolist(), member.tolist(), strict=True):
            self._body_objects[b].setTransform(fcl_transform_from_matrix(placed[0, b]))
            if self._touches(b, m):
                hits.add(int(self.obstacle_ids[m]))
        return frozenset(hits)


def _matrix(rotation: FloatArray, centre: FloatArray) -> FloatArray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = centre
    return out


__all__ = [
    'ROBOT_BODY_ID',
    'VIRTUAL_TABLE_ID',
    'ArmCollisionOptions',
    'ArmSphereModel',
    'Attachment',
    'ExactArmChecker',
    'SphereModelOptions',
    'virtual_table',
]
