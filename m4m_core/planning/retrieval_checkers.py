"""The collision checkers the retrieval planner composes from its `CollisionWorld` ports.

A world that can open the fingers (`FingerAwareCollisionWorld`), the approach's checker that
exempts the OoI near the pre-grasp (`ApproachChecker`), and the union of two checkers for the
carried states' two finger models (`BothCheckers`). Joint states are in radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.arm_world import Attachment
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import ArmCollisionChecker, BoolArray, CollisionWorld
from m4m_core.scene.model import Scene

FloatArray = NDArray[np.float64]


@runtime_checkable
class FingerAwareCollisionWorld(Protocol):
    """A `CollisionWorld` that can model the gripper's fingers at a given opening."""

    def checker(
        self, scene: Scene, obstacle_ids: frozenset[int], attached: Attachment | None
    ) -> ArmCollisionChecker:
        """As `CollisionWorld.checker`."""
        ...

    def with_finger_angle(self, angle: float, padding: float) -> CollisionWorld:
        """This world with the fingers opened to `angle` rad (0 = closed), `padding` m clear."""
        ...


class ApproachChecker:
    """Obstacles plus the OoI, except within a joint-space radius of the pre-grasp."""

    def __init__(
        self,
        without_ooi: ArmCollisionChecker,
        with_ooi: ArmCollisionChecker,
        q_pregrasp: FloatArray,
        radius: float,
        space: JointSpace,
    ) -> None:
        self._without, self._with = without_ooi, with_ooi
        self._pregrasp, self._radius, self._space = q_pregrasp, radius, space

    def _near(self, q: FloatArray) -> BoolArray:
        return np.asarray(self._space.distance(q, self._pregrasp[None, :]) <= self._radius)

    def in_collision(self, q_batch: FloatArray) -> BoolArray:
        """Per state of `q_batch` (n, 7): the OoI counts unless the state is near the pre-grasp."""
        q = np.atleast_2d(np.asarray(q_batch, dtype=np.float64))
        near = self._near(q)
        out = np.zeros(len(q), dtype=bool)
        if near.any():
            out[near] = self._without.in_collision(q[near])
        if (~near).any():
            out[~near] = self._with.in_collision(q[~near])
        return out

    def colliding_objects(self, q: FloatArray) -> frozenset[int]:
        """The objects the arm at `q` (7,) touches, by the checker that applies there."""
        near = bool(self._near(np.atleast_2d(q))[0])
        return (self._without if near else self._with).colliding_objects(q)


@dataclass(frozen=True, slots=True)
class BothCheckers:
    """Collides where either checker does (the carried states' two finger models)."""

    first: ArmCollisionChecker
    second: ArmCollisionChecker

    def in_collision(self, q_batch: FloatArray) -> BoolArray:
        """Per state of `q_batch` (n, 7): does either checker find a collision?"""
        first: BoolArray = np.asarray(self.first.in_collision(q_batch), dtype=bool)
        second: BoolArray = np.asarray(self.second.in_collision(q_batch), dtype=bool)
        return first | second

    def colliding_objects(self, q: FloatArray) -> frozenset[int]:
        """The objects either checker finds the arm at `q` (7,) touching."""
        return self.first.colliding_objects(q) | self.second.colliding_objects(q)
