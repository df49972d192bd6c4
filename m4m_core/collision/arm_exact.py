"""Exact collision checks of the PR2 right arm with python-fcl (`ExactArmChecker`).

The primitives themselves, against the same world as the sphere model
(`m4m_core.collision.arm_world`): the ground truth `m4m_core.collision.arm_spheres` is tested
against.
"""

from __future__ import annotations

import fcl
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
    fcl_geometry,
    fcl_transform_from_matrix,
)
from m4m_core.robot.kinematics import ArmKinematics, default_arm
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.scene.model import Scene, Shape

BoolArray = NDArray[np.bool_]


def _body_half_reach(body: ArmBody, rotations: FloatArray) -> FloatArray:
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
        self._world = ArmWorld(scene, self.options, kinematics or default_arm())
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
        rigid = descendants(kinematics, kinematics.wrist_link)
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
        q = as_batch(q_batch)
        out = np.zeros(q.shape[0], dtype=bool)
        for part in chunks(q.shape[0]):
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
        placed, _, body, member = self._candidates(as_single(q))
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
