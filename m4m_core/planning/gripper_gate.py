"""The gripper gate: IK spared where the gripper alone already rules out every solution.

The wrist roll link, the gripper and its fingers (and a held object) keep their pose relative
to the grasp and tool frames whatever the arm configuration. So where they collide with the
obstacles at a target pose of one of those frames, every IK solution of that pose collides too
(the IK's tolerances allowed for,
`m4m_core.collision.arm_exact.ExactArmChecker.frame_in_collision`), and a planner that rejects
colliding solutions would drop them all. The gate drops the target before it is solved: the
planners yield the same grasps and pushes, sooner. (Measured on
level-3 problem 300004: 150 of the 152 grasp heights with IK solutions had every solution
rejected for the gripper; those were the final retrievals' NO_GRASP.)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from m4m_core.geometry import Pose
from m4m_core.planning.ports import (
    ArmCollisionChecker,
    BoolArray,
    FrameCollisionChecker,
    InverseKinematics,
    TolerantIK,
)

GripperGate = Callable[[Sequence[Pose]], BoolArray]
"""(N,) True for the target poses every IK solution of which collides."""


def gripper_gate(
    checker: ArmCollisionChecker, ik: InverseKinematics, frame: str
) -> GripperGate | None:
    """The gate of `checker` for IK targets of `frame` solved by `ik`.

    Args:
        checker: the test the solutions must pass.
        ik: the solver of the targets.
        frame: the frame the targets place (the grasp or the tool frame).

    Returns:
        The gate, or None if `checker` cannot test a frame's pose alone or `ik` gives no
        tolerances.
    """
    if not isinstance(checker, FrameCollisionChecker) or not isinstance(ik, TolerantIK):
        return None
    position_tolerance, orientation_tolerance = ik.pose_tolerance
    frame_checker = checker

    def gate(poses: Sequence[Pose]) -> BoolArray:
        if not poses:
            return np.zeros(0, dtype=bool)
        frames = np.stack([pose.matrix() for pose in poses])
        blocked = frame_checker.frame_in_collision(
            frames, position_tolerance, orientation_tolerance, frame
        )
        return np.asarray(blocked, dtype=bool)

    return gate
