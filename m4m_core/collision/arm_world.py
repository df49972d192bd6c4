"""What the arm is checked against, shared by both arm checkers (`ArmWorld`).

Two checkers implement the planners' port `m4m_core.planning.ports.ArmCollisionChecker`:
`m4m_core.collision.arm_spheres.ArmSphereModel` (conservative spheres, batched in numpy) and
`m4m_core.collision.arm_exact.ExactArmChecker` (python-fcl on the primitives themselves). Both
check the same world, described by `ArmCollisionOptions`: the chosen scene objects, the
optional virtual table in front of the shelf (docs/reference.md §1.2), an optional object held in
the gripper (`Attachment`), and the robot's own static body (base, torso, left arm) against the
arm links from the elbow on. Lengths in metres, angles in radians.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from m4m_core.collision.primitives import (
    FloatArray,
    PrimitiveSet,
)
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.robot.kinematics import ArmKinematics, LinkPrimitive
from m4m_core.robot.pr2 import GRASP_FRAME, TORSO_JOINT, TORSO_POSITION
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import SHELF_BOXES, SHELF_FRICTION

BoolArray = NDArray[np.bool_]

ROBOT_BODY_ID = -1
"""Id reported by `colliding_objects` for contact with the robot's static body."""

VIRTUAL_TABLE_ID = 999
"""Id of the virtual table, as in the reference (``Robot::createVirtualTable``)."""

_CHUNK = 1024
"""Configurations processed together (bounds the size of temporary arrays)."""


def virtual_table() -> SceneObject:
    """The virtual table: the shelf floor copied toward the robot (docs/reference.md §1.2).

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
    padding: float = field(default=0.0, metadata=bound(unit='m', min=0.0, max=0.2))
    virtual_table: bool = True
    self_collision: bool = True
    self_collision_from: str = 'r_elbow_flex_link'
    attached: Attachment | None = None
    torso: float = field(default=TORSO_POSITION, metadata=bound(unit='m', min=0.0, max=0.33))
    finger_angle: float = field(default=0.0, metadata=bound(unit='rad', min=0.0, max=0.548))

    def __post_init__(self) -> None:
        check_options(self)


@dataclass(frozen=True, slots=True)
class ArmBody:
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


def descendants(kinematics: ArmKinematics, root: str) -> frozenset[str]:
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


class ArmWorld:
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
            descendants(kinematics, options.self_collision_from)
            if options.self_collision
            else frozenset()
        )
        bodies = []
        for p in primitives:
            if p.moves_with_arm:
                shape, half = primitive_shape(p)
                bodies.append(ArmBody(p.link, shape, p.origin, half, p.link in checked, None))
        if attached is not None:
            bodies.append(
                ArmBody(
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

    def allowed(self, body: ArmBody) -> BoolArray:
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


def as_batch(q_batch: ArrayLike) -> FloatArray:
    """An (N, 7) batch of arm configurations (rad) as float64, checked."""
    q = np.asarray(q_batch, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 7:
        msg = f'arm configurations must have shape (N, 7), got {q.shape}'
        raise ValueError(msg)
    return q


def as_single(q: ArrayLike) -> FloatArray:
    """One (7,) arm configuration (rad) as a (1, 7) float64 batch, checked."""
    single = np.asarray(q, dtype=np.float64)
    if single.shape != (7,):
        msg = f'an arm configuration must have shape (7,), got {single.shape}'
        raise ValueError(msg)
    return single[None, :]


def chunks(count: int) -> Iterator[slice]:
    """Slices of ``count`` configurations processed together (bounding temporary arrays)."""
    for start in range(0, count, _CHUNK):
        yield slice(start, min(start + _CHUNK, count))
