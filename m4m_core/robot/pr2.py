"""PR2 joint data used for planning and simulation.

Values are those of the reference PR2 URDF (``pr2_description``, BSD) as listed in
docs/reference.md §9.1-9.2: joint names, hard limits, the soft (safety-controller) limits the
reference planner searched within, and velocity limits. Angles in radians, lengths in metres,
velocities in rad/s (m/s for the torso).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ARM_JOINTS: tuple[str, ...] = (
    'r_shoulder_pan_joint',
    'r_shoulder_lift_joint',
    'r_upper_arm_roll_joint',
    'r_elbow_flex_joint',
    'r_forearm_roll_joint',
    'r_wrist_flex_joint',
    'r_wrist_roll_joint',
)
"""The seven right-arm joints, base to tip: the joints of ``r_arm_controller``."""

LEFT_ARM_JOINTS: tuple[str, ...] = tuple(name.replace('r_', 'l_', 1) for name in ARM_JOINTS)

GRIPPER_JOINTS: tuple[str, ...] = (
    'r_gripper_l_finger_joint',
    'r_gripper_r_finger_joint',
    'r_gripper_l_finger_tip_joint',
    'r_gripper_r_finger_tip_joint',
)
"""Finger joints of the right gripper, each driven separately in simulation."""

LEFT_GRIPPER_JOINTS: tuple[str, ...] = tuple(
    name.replace('r_', 'l_', 1) for name in GRIPPER_JOINTS
)
"""Finger joints of the left gripper (closed, never driven)."""

TORSO_JOINT = 'torso_lift_joint'
TORSO_POSITION = 0.1
"""Torso lift used for every plan, in metres (reference ``problem.yaml``)."""

BASE_FRAME = 'base_footprint'
TOOL_FRAME = 'r_gripper_tool_frame'
"""Tool frame, 0.18 m ahead of the wrist roll joint; the push planner's end effector."""
GRASP_FRAME = 'r_gripper_finger_dummy_planning_link'
"""Grasp (planning) frame, 0.20 m ahead of the wrist roll joint; the retrieval's end effector."""

PALM_LINK = 'r_gripper_palm_link'
"""The gripper's palm; it and the links after it in the arm's chain make up the gripper."""
FINGERTIP_LINKS: tuple[str, ...] = ('r_gripper_l_finger_tip_link', 'r_gripper_r_finger_tip_link')

HOME_ARM_POSITIONS: tuple[float, ...] = (
    -1.68651,
    -0.184315,
    -1.67611,
    -1.66215,
    0.285096,
    -0.658798,
    1.41563,
)
"""Start ("home") configuration of the right arm (reference ``problem.yaml``)."""

LEFT_ARM_REST: tuple[float, ...] = (math.pi / 2, math.pi / 2, 0.0, -math.pi / 4, 0.0, 0.0, 0.0)
"""Tucked left arm (reference ``REST_LEFT_ARM``)."""


@dataclass(frozen=True, slots=True)
class JointLimit:
    """Limits of one arm joint.

    Attributes:
        lower: hard lower limit in rad (-inf for continuous joints).
        upper: hard upper limit in rad (+inf for continuous joints).
        soft_lower: safety-controller lower limit in rad, the bound planners use.
        soft_upper: safety-controller upper limit in rad.
        velocity: maximum speed in rad/s.
        effort: maximum effort in N m.
    """

    lower: float
    upper: float
    soft_lower: float
    soft_upper: float
    velocity: float
    effort: float

    @property
    def continuous(self) -> bool:
        """True for joints without position limits."""
        return math.isinf(self.lower)


_INF = math.inf
ARM_LIMITS: tuple[JointLimit, ...] = (
    JointLimit(-2.2853981634, 0.714601836603, -2.1353981634, 0.564601836603, 2.088, 30.0),
    JointLimit(-0.5236, 1.3963, -0.3536, 1.2963, 2.082, 30.0),
    JointLimit(-3.9, 0.8, -3.75, 0.65, 3.27, 30.0),
    JointLimit(-2.3213, 0.0, -2.1213, -0.15, 3.3, 30.0),
    JointLimit(-_INF, _INF, -_INF, _INF, 3.6, 30.0),
    JointLimit(-2.18, 0.0, -2.0, -0.1, 3.078, 10.0),
    JointLimit(-_INF, _INF, -_INF, _INF, 3.6, 10.0),
)
"""Limits of `ARM_JOINTS`, in the same order."""
