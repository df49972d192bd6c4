"""Ports (small typing Protocols) the planning algorithms depend on.

The planners never import a concrete kinematics, IK or collision implementation: they take these
ports, so they run in-process, behind ROS services, or against toy implementations in tests.
Arrays are numpy float64; joint vectors are in `m4m_core.robot.pr2.ARM_JOINTS` order, in rad;
lengths in metres; poses 4x4 homogeneous transforms in ``base_footprint``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.arm_world import Attachment
from m4m_core.geometry import Pose
from m4m_core.scene.model import Scene

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class ArmCollisionChecker(Protocol):
    """Collision test of arm configurations against one fixed world."""

    def in_collision(self, q_batch: FloatArray) -> BoolArray:
        """(N,) True where configuration row of the (N, 7) batch collides."""
        ...

    def colliding_objects(self, q: FloatArray) -> frozenset[int]:
        """Ids of the objects one (7,) configuration collides with (empty if free)."""
        ...


class ForwardKinematics(Protocol):
    """Forward kinematics and Jacobians of the arm (torso fixed)."""

    def fk(self, q: FloatArray, frame: str) -> FloatArray:
        """Base-frame pose of `frame`: (N, 7) -> (N, 4, 4), or (7,) -> (4, 4)."""
        ...

    def jacobian(self, q: FloatArray, frame: str) -> FloatArray:
        """Geometric Jacobian of `frame`'s origin: rows linear (m/rad) then angular (rad/rad)."""
        ...


@runtime_checkable
class WristReach(Protocol):
    """`ForwardKinematics` that bound where the arm reaches (`m4m_core.robot.kinematics`)."""

    def wrist_reach(self) -> tuple[FloatArray, float]:
        """(centre (3,), radius m) of a ball holding the wrist link's origin in every state."""
        ...

    def wrist_in(self, frame: str) -> FloatArray:
        """(3,) the wrist link's origin in `frame`, a frame rigid with it, metres."""
        ...


class SphereModel(Protocol):
    """The arm's collision spheres: their centres for a batch of configurations."""

    @property
    def radii(self) -> FloatArray:
        """(S,) sphere radii in metres."""
        ...

    def sphere_centres(self, q_batch: FloatArray) -> FloatArray:
        """(N, S, 3) base-frame sphere centres of an (N, 7) batch, in metres."""
        ...


class InverseKinematics(Protocol):
    """Inverse kinematics of one frame of the arm, returning limit-respecting solutions."""

    def solutions(
        self,
        target: Pose,
        frame: str,
        rng: np.random.Generator,
        seed_q: FloatArray | None,
        max_solutions: int,
    ) -> Sequence[FloatArray]:
        """Up to `max_solutions` (7,) configurations placing `frame` at `target`.

        Solutions closest to `seed_q` (if given) come first; an empty sequence means none found.
        """
        ...


@runtime_checkable
class BatchIKSolver(InverseKinematics, Protocol):
    """An `InverseKinematics` port that also solves several targets in one call.

    `m4m_core.planning.grasps.sample_grasps` hands it the height samples of a yaw together: the
    first alone (a grasp is often found at once), then all the others.
    `m4m_core.robot.ik.IKSolver.solve_many` takes the damped least-squares steps of all their
    starts together, with the solutions of one target at a time (measured on the seven final
    retrievals of the level-2/3 scenes 200000-200001 and 300000-300002 that found no grasp, which
    the IK dominates: 46 % of the CPU time of solving one target at a time; runs of 1, 2, 4, 8, ...
    or 1, 4, 16 samples were slower).
    """

    def solutions_many(
        self,
        targets: Sequence[Pose],
        frame: str,
        rngs: Sequence[np.random.Generator],
        max_solutions: int,
        seed_q: FloatArray | None = None,
    ) -> list[Sequence[FloatArray]]:
        """``solutions(target, frame, rng, seed_q, max_solutions)`` per target, the same values."""
        ...


@runtime_checkable
class TolerantIK(Protocol):
    """An `InverseKinematics` that says how far its solutions' frames may miss their targets."""

    @property
    def pose_tolerance(self) -> tuple[float, float]:
        """(position in m, orientation in rad)."""
        ...


@runtime_checkable
class FrameCollisionChecker(Protocol):
    """An `ArmCollisionChecker` that can test the gripper from one frame's pose alone."""

    def in_collision(self, q_batch: FloatArray) -> BoolArray:
        """As `ArmCollisionChecker.in_collision`."""
        ...

    def colliding_objects(self, q: FloatArray) -> frozenset[int]:
        """As `ArmCollisionChecker.colliding_objects`."""
        ...

    def frame_in_collision(
        self,
        frames: FloatArray,
        position_tolerance: float,
        orientation_tolerance: float,
        frame: str,
    ) -> BoolArray:
        """(N,) True where every configuration near the (N, 4, 4) poses of `frame` collides.

        Near: `frame` within `position_tolerance` (m) and `orientation_tolerance` (rad) of
        the pose; collides: as `in_collision`.
        """
        ...


class CollisionWorld(Protocol):
    """Builds collision checkers for a scene, per obstacle set and held object."""

    def checker(
        self, scene: Scene, obstacle_ids: frozenset[int], attached: Attachment | None
    ) -> ArmCollisionChecker:
        """A checker of the arm (and `attached`, if any) against shelf + `obstacle_ids`.

        The shelf parts (and any virtual table of the implementation) are always obstacles;
        `obstacle_ids` adds scene objects; the attached object is never its own obstacle.
        """
        ...
