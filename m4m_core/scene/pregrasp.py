"""A pre-grasp for a scene that publishes none (a perceived scene), from the OoI's pose.

The benchmark scenes publish a pre-grasp pose of the gripper's planning frame in front of the
object of interest (paper §V); the grasp sampler takes its approach yaw from it
(`m4m_core.planning.grasps`). A scene built from perception has none. `derive_pregrasp` gives it
one by a fixed rule, so that every path plans from the same scene: `plan_m4m` derives it before
planning when the scene has none, for ``m4m plan`` and for the ROS planner alike.

The rule, deterministic: the pre-grasp stands `DISTANCE` from the OoI's centre at the centre's
height, level, pointing at the centre. Approach yaws are tried from the direction from the right
shoulder to the OoI outwards, in `YAW_STEP` steps within the generator's yaw range; the first
whose gripper box is clear of the shelf and the immovables and whose pre-grasp, grasp and lift
the arm's IK reaches (`IKPregraspCheck`, seeded with 0) is taken. Movables are ignored: they may
block the pre-grasp, which is what rearrangement is for.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from m4m_core.geometry import Pose
from m4m_core.scene.generator import GeneratorOptions, IKPregraspCheck, gripper_is_clear
from m4m_core.scene.model import Scene

DISTANCE = 0.10
"""Distance of the derived pre-grasp from the OoI's centre, metres (the middle of the
generator's 0.075-0.125 m)."""

YAW_STEP = math.radians(5.0)
"""Spacing of the approach yaws tried, radians."""

SHOULDER_XY = (-0.05, -0.188)
"""The right shoulder pan joint in ``base_footprint`` (x, y), metres (``urdf/pr2.urdf``)."""


def candidate_yaws(scene: Scene) -> list[float]:
    """The approach yaws tried, radians: from the shoulder's direction outwards, in range."""
    low, high = GeneratorOptions().pregrasp_yaw
    ox, oy, _ = scene.ooi.pose.position
    preferred = min(max(math.atan2(oy - SHOULDER_XY[1], ox - SHOULDER_XY[0]), low), high)
    steps = math.ceil((high - low) / YAW_STEP) + 1
    yaws = [preferred]
    for k in range(1, steps):
        for sign in (1.0, -1.0):
            yaw = preferred + sign * k * YAW_STEP
            if low <= yaw <= high:
                yaws.append(yaw)
    return yaws


def derive_pregrasp(scene: Scene) -> Pose | None:
    """The pre-grasp of the module docstring, or None if no yaw in range is clear and reachable.

    Args:
        scene: the scene; its own pre-grasp, if any, is not looked at.
    """
    ox, oy, oz = scene.ooi.pose.position
    check = IKPregraspCheck(np.random.default_rng(0))
    for yaw in candidate_yaws(scene):
        pose = Pose.from_xyz_rpy(
            ox - DISTANCE * math.cos(yaw), oy - DISTANCE * math.sin(yaw), oz, yaw=yaw
        )
        if gripper_is_clear(scene, pose) and check(scene, pose):
            return pose
    return None


def with_pregrasp(scene: Scene) -> Scene:
    """The scene itself if it has a pre-grasp, else with the derived one (if any)."""
    if scene.pregrasp is not None:
        return scene
    derived = derive_pregrasp(scene)
    return scene if derived is None else dataclasses.replace(scene, pregrasp=derived)
