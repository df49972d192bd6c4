"""The ports of the push planner (paper §IV-B): what PlanPush needs from the robot and the world.

`PushPorts` bundles them for `m4m_core.planning.push.plan_push`; `FclObjectCollision` is the
FCL implementation of the moved-object check used to shortcut the object's path.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.objects import ObjectCollisionChecker
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.planning.joint_planner import JointPath, JointSpace
from m4m_core.planning.ports import (
    ArmCollisionChecker,
    CollisionWorld,
    ForwardKinematics,
    InverseKinematics,
)
from m4m_core.planning.trajectory import TimingOptions
from m4m_core.scene.model import Scene

JointArray = NDArray[np.float64]
"""Joint positions in radians: shape (7,) for one configuration, (n, 7) for a path."""


class ObjectCollision(Protocol):
    """Collision checks of one object, moved, against the immovable world."""

    def object_collides(self, scene: Scene, object_id: int, pose: Pose) -> bool:
        """Would object ``object_id`` at ``pose`` touch an immovable obstacle or the shelf?

        Immovable obstacles include the object of interest; other movables are ignored.
        """
        ...


class JointPathPlanner(Protocol):
    """A collision-free joint-space path planner (`m4m_core.planning.joint_planner`)."""

    def plan(
        self,
        start: JointArray,
        goal: JointArray,
        checker: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
        max_iterations: int | None = None,
    ) -> JointPath:
        """A path from ``start`` to ``goal`` whose states ``checker`` finds free.

        The search stops after ``max_iterations`` iterations (None: the planner's default).
        """
        ...


@dataclass(frozen=True, slots=True)
class PushPorts:
    """Everything the push planner needs from the robot and the world.

    Attributes:
        kinematics: forward kinematics and Jacobians of the tool frame (push start and
            Cartesian push segments).
        ik: full-pose inverse kinematics of the tool frame (push start at the preferred
            orientations).
        collision_world: arm checkers against a chosen set of scene objects (shelf always).
        object_collision: moved-object-versus-immovable-world checks (for shortcutting).
        joint_planner: the approach planner.
        space: the joint limits the push configurations must respect.
        timing: how the joint waypoints are timed (default 10 % of the velocity limits).
        closed_world: the arm checkers with the fingers closed, as the retrieval planner models
            them (None: not checked). The push ends back at its start configuration, and the
            next step, often the retrieval, starts there and closes the fingers; so the push
            start must be clear with closed fingers too. (Level-2 problem 200003: after the
            third push the closed fingertips were within the 5 mm padding of the shelf floor,
            the final retrievals all refused their start state, and the run failed.)
    """

    kinematics: ForwardKinematics
    ik: InverseKinematics
    collision_world: CollisionWorld
    object_collision: ObjectCollision
    joint_planner: JointPathPlanner
    space: JointSpace = field(default_factory=JointSpace.pr2_right_arm)
    timing: TimingOptions = field(default_factory=TimingOptions)
    closed_world: CollisionWorld | None = None


class FclObjectCollision:
    """The `ObjectCollision` port over `m4m_core.collision.objects.ObjectCollisionChecker`.

    Static bodies are the immovables (the object of interest included) and the shelf walls,
    top and back (not the floor the objects stand on); one checker is kept per scene.
    """

    def __init__(self) -> None:
        self._scene: Scene | None = None
        self._checker: ObjectCollisionChecker | None = None

    def object_collides(self, scene: Scene, object_id: int, pose: Pose) -> bool:
        """True if object ``object_id`` at ``pose`` touches a static body of ``scene``."""
        if self._checker is None or self._scene is not scene:
            self._scene = scene
            self._checker = ObjectCollisionChecker(scene)
        return self._checker.object_against_static(scene[object_id], pose)
