"""How far past the OoI's centre the grasp frame goes (extends docs/reference.md §3.4).

The reference puts the grasp frame (0.20 m ahead of the wrist) 2.5 cm past the OoI centre along
the approach, whatever the object's size. With the PR2's gripper that is often inside the
object: the palm's front face is 7.5 cm behind the grasp frame, and the open fingertips leave an
8.4 cm gap (the URDF's finger boxes, which are the finger meshes' bounding boxes). In
simulation a gripper that meets the OoI on its way in shoves it. On the level-0 problems the
palm or the fingertips met the OoI in 8 of 100 planned retrievals and moved it by up to 8.6 cm,
so the held object ended away from where the planner carried it, and 6 of those retrievals
left it in the shelf.

`GraspDepth.offset` places the grasp frame instead:

- If the OoI fits between the open fingertips (its half-width across the approach plus the
  clearance is at most half the tips' gap), as deep as `GraspOptions.beyond_centre` allows with
  the open gripper (palm, fingers and tips) the clearance away from the OoI. The closing
  fingers then squeeze it from the sides.
- Otherwise the fingers cannot surround it, and closing them would push it away, so the
  grasp frame stops where the *closed* gripper is the clearance away from the OoI. The validator,
  like the reference (docs/reference.md §2.3), then holds the object with a fixed constraint at its
  pose relative to the gripper, and the grasp frame is within its grasp tolerance of the object's
  surface.

- Where the gripper is clear of the immovables and the shelf at the shallowest offset, the
  grasp frame also stops before the gripper comes within the clearance of them (level-0
  problem 000087: the open fingers, 4 cm past the centre, met the OoI's neighbours at every
  yaw). Movables are not considered: the NGR of π̂ (immovables only) makes room for them.

`GraspDepth.held_finger_angle` gives the finger angle at which the closing fingers stop on the
OoI: the retrieval checks the carried states with the fingers there, not closed. (Level-1
problem 100019: the fingers stopped on a 6 cm box held a fingertip out 1-2 cm further than the
closed model, and every replayed extraction brushed the top of a neighbouring immovable.)

The gripper's shape in the grasp frame is taken once from the robot description (palm,
fingers and fingertips at the executor's opening and closed, and the fingers at
`FINGER_SAMPLES` angles in between), and the depth is found by bisection with exact primitive
distances (python-fcl), about 0.3 ms per grasp pose.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import fcl
import numpy as np
from numpy.typing import ArrayLike, NDArray

from m4m_core.collision.arm_world import primitive_shape
from m4m_core.collision.objects import object_geometry_cached
from m4m_core.collision.primitives import fcl_geometry, fcl_transform_from_matrix
from m4m_core.geometry import Pose, rotation_matrix
from m4m_core.robot.kinematics import LinkPrimitive
from m4m_core.robot.pr2 import FINGERTIP_LINKS, GRASP_FRAME, HOME_ARM_POSITIONS, PALM_LINK
from m4m_core.scene.model import SceneObject, Shape

FloatArray = NDArray[np.float64]

_BISECTION_TOLERANCE = 0.001
"""Width in metres of the depth interval at which the bisection stops (the clear end is used)."""
_DISTANCE_REQUEST = fcl.DistanceRequest()
FINGER_SAMPLES = 26
"""Finger angles, from closed to the opening, at which the fingers' primitives are posed."""


@runtime_checkable
class GripperGeometry(Protocol):
    """What `GraspDepth.from_robot` reads: the robot's link primitives and their poses."""

    @property
    def links(self) -> tuple[str, ...]:
        """Links that move with the arm, base to tip."""
        ...

    def collision_primitives(self) -> tuple[LinkPrimitive, ...]:
        """Every collision primitive, in link frames."""
        ...

    def link_transforms(
        self,
        q: ArrayLike,
        torso: float = ...,
        finger_angle: float = ...,
        links: tuple[str, ...] | None = ...,
    ) -> dict[str, FloatArray]:
        """Base-frame poses of links that move with the arm."""
        ...

    def fk(self, q: ArrayLike, frame: str = ..., torso: float = ...) -> FloatArray:
        """Base-frame pose of a frame."""
        ...


@dataclass(frozen=True, slots=True)
class _Part:
    """One collision primitive of the gripper, posed (4x4) in the grasp frame."""

    link: str
    half_extents: FloatArray
    in_grasp_frame: FloatArray
    geometry: fcl.CollisionGeometry

    @classmethod
    def of(cls, primitive: LinkPrimitive, in_grasp_frame: FloatArray) -> _Part:
        shape, half = primitive_shape(primitive)
        return cls(primitive.link, np.asarray(half), in_grasp_frame, fcl_geometry(shape, half))

    def inner_half_gap(self) -> float:
        """Smallest |y| of the primitive's bounding corners in the grasp frame, metres."""
        half = self.half_extents
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        corners = self.in_grasp_frame[:3, :3] @ (signs * half).T + self.in_grasp_frame[:3, 3:]
        return float(np.min(np.abs(corners[1])))


def support(obj: SceneObject, direction: Sequence[float]) -> float:
    """Half-extent in metres of `obj` along the unit vector `direction` (world frame)."""
    local = rotation_matrix(obj.pose.orientation).T @ np.asarray(direction, dtype=np.float64)
    half = np.asarray(obj.half_extents, dtype=np.float64)
    if obj.shape is Shape.BOX:
        return float(np.abs(local) @ half)
    axial = min(1.0, abs(float(local[2])))
    return float(half[0] * math.sqrt(1.0 - axial * axial) + half[2] * axial)


class GraspDepth:
    """Grasp-frame offsets past the OoI centre that keep the gripper off the OoI (module doc).

    Args:
        open_parts: the gripper's primitives with the fingers at the executor's opening.
        closed_parts: the same with the fingers closed.
        tip_half_gap: half the gap between the open fingertips' inner faces, metres.
        fingers: (angle in rad, the primitives that move with the fingers at that angle), in
            ascending angles from closed to the opening.
    """

    def __init__(
        self,
        open_parts: Sequence[_Part],
        closed_parts: Sequence[_Part],
        tip_half_gap: float,
        fingers: Sequence[tuple[float, Sequence[_Part]]] = (),
    ) -> None:
        self._open = tuple(open_parts)
        self._closed = tuple(closed_parts)
        self.tip_half_gap = tip_half_gap
        self._fingers = tuple((angle, tuple(parts)) for angle, parts in fingers)

    @classmethod
    def from_robot(cls, robot: GripperGeometry, finger_opening: float) -> GraspDepth:
        """The gripper of `robot`: the primitives of `PALM_LINK` and the links after it.

        Args:
            robot: kinematics with collision primitives (`m4m_core.robot.kinematics`).
            finger_opening: finger angle of the open gripper, rad.
        """
        chain = robot.links
        gripper = set(chain[chain.index(PALM_LINK) :])
        parts = [p for p in robot.collision_primitives() if p.moves_with_arm and p.link in gripper]
        links = tuple(dict.fromkeys(p.link for p in parts))
        q = np.asarray(HOME_ARM_POSITIONS)
        to_grasp = np.linalg.inv(robot.fk(q, GRASP_FRAME))

        def posed(angle: float) -> list[_Part]:
            frames = robot.link_transforms(q, finger_angle=angle, links=links)
            return [_Part.of(p, to_grasp @ frames[p.link] @ p.origin) for p in parts]

        open_parts = posed(finger_opening)
        closed_parts = posed(0.0)
        tips = [part for part in open_parts if part.link in FINGERTIP_LINKS]
        moving = {
            a.link
            for a, b in zip(open_parts, closed_parts, strict=True)
            if not np.allclose(a.in_grasp_frame, b.in_grasp_frame)
        }
        fingers = [
            (float(angle), [part for part in posed(float(angle)) if part.link in moving])
            for angle in np.linspace(0.0, finger_opening, FINGER_SAMPLES)
        ]
        return cls(open_parts, closed_parts, min(part.inner_half_gap() for part in tips), fingers)

    def held_finger_angle(self, ooi: SceneObject, grasp_pose: Pose) -> float:
        """The finger angle at which fingers closing from the opening stop on the OoI, rad.

        The largest sampled angle below the first one (from the opening down) at which a
        finger touches the OoI, so that the fingers there just clear it; 0 if they close
        without touching it.

        Args:
            ooi: the object of interest, at its pose.
            grasp_pose: the grasp frame's pose at the grasp state.
        """
        target = [_placed(ooi, ooi.pose.matrix())]
        grasp = grasp_pose.matrix()
        clear_above = self._fingers[-1][0] if self._fingers else 0.0
        for angle, parts in reversed(self._fingers):
            if not self._clear_in(parts, target, grasp, 0.0):
                return clear_above
            clear_above = angle
        return 0.0

    def offset(
        self,
        ooi: SceneObject,
        yaw: float,
        z: float,
        deepest: float,
        clearance: float,
        reach: float,
        static: Sequence[SceneObject] = (),
    ) -> float | None:
        """Grasp-frame offset past the OoI centre along `yaw`, metres, or None.

        Args:
            ooi: the object of interest.
            yaw: approach yaw, rad.
            z: grasp-frame height, metres.
            deepest: the offset wanted when nothing is in the way, metres.
            clearance: distance kept between the gripper and the OoI, metres (>= 0).
            reach: how far in front of the OoI's near side the grasp frame may stop, metres.
            static: obstacles that never move (immovables, shelf parts): where the gripper is
                `clearance` away from them at the shallowest offset, it also stops before it
                comes closer to them.

        Returns:
            The deepest offset at most `deepest` with the gripper clear (module docstring), or
            None if even `reach` in front of the near side it is not clear of the OoI.
        """
        forward = (math.cos(yaw), math.sin(yaw), 0.0)
        across = (-math.sin(yaw), math.cos(yaw), 0.0)
        encloses = support(ooi, across) + clearance <= self.tip_half_gap
        parts = self._open if encloses else self._closed
        shallowest = -(support(ooi, forward) + reach)
        cx, cy, _ = ooi.pose.position
        near = [o for o in static if _footprint_gap(o, cx, cy) < _STATIC_RANGE]
        target = [_placed(ooi, ooi.pose.matrix())]
        every = target + [_placed(o, o.pose.matrix()) for o in near]

        def clear_of(targets: Sequence[fcl.CollisionObject], offset: float) -> bool:
            return self._clear(parts, targets, ooi, yaw, z, offset, clearance)

        if not clear_of(target, shallowest):
            return None
        if len(every) > 1 and clear_of(every, shallowest):
            target = every

        def clear_at(offset: float) -> bool:
            return clear_of(target, offset)

        if clear_at(deepest):
            return deepest
        clear, blocked = shallowest, deepest
        while blocked - clear > _BISECTION_TOLERANCE:
            middle = (clear + blocked) / 2.0
            if clear_at(middle):
                clear = middle
            else:
                blocked = middle
        return clear

    def _clear(
        self,
        parts: Sequence[_Part],
        targets: Sequence[fcl.CollisionObject],
        ooi: SceneObject,
        yaw: float,
        z: float,
        offset: float,
        clearance: float,
    ) -> bool:
        """Are `parts`, the grasp frame `offset` m past the centre of `ooi`, clear of `targets`?"""
        cx, cy, _ = ooi.pose.position
        grasp = Pose.from_xyz_rpy(
            cx + offset * math.cos(yaw), cy + offset * math.sin(yaw), z, 0.0, 0.0, yaw
        ).matrix()
        return self._clear_in(parts, targets, grasp, clearance)

    @staticmethod
    def _clear_in(
        parts: Sequence[_Part],
        targets: Sequence[fcl.CollisionObject],
        grasp: FloatArray,
        clearance: float,
    ) -> bool:
        """Are `parts`, with the grasp frame at `grasp` (4x4), `clearance` m clear of `targets`?"""
        for part in parts:
            placed = fcl.CollisionObject(
                part.geometry, fcl_transform_from_matrix(grasp @ part.in_grasp_frame)
            )
            for target in targets:
                distance = fcl.distance(placed, target, _DISTANCE_REQUEST, fcl.DistanceResult())
                if distance < clearance or (clearance == 0.0 and distance <= 0.0):
                    return False
        return True


_STATIC_RANGE = 0.25
"""Static obstacles whose footprint is farther than this from the OoI centre, metres, cannot
reach the gripper at a grasp (palm to fingertips is about 17 cm) and are not tested."""


def _footprint_gap(obj: SceneObject, x: float, y: float) -> float:
    """Distance in metres from (x, y) to the xy footprint of `obj`'s bounding box."""
    lower, upper = obj.world_aabb()
    dx = max(float(lower[0]) - x, 0.0, x - float(upper[0]))
    dy = max(float(lower[1]) - y, 0.0, y - float(upper[1]))
    return math.hypot(dx, dy)


def _placed(obj: SceneObject, pose: FloatArray) -> fcl.CollisionObject:
    return fcl.CollisionObject(object_geometry_cached(obj), fcl_transform_from_matrix(pose))
