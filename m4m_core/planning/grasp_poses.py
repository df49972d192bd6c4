"""The poses of a side grasp of the OoI: approach yaw, pre-grasp, grasp and lift.

The approach yaw and the pre-grasp come from the scene's published pre-grasp, or are sampled
toward the OoI without one; the grasp frame sits past the OoI centre along the yaw at a sampled
height above the shelf floor, with zero roll and pitch, and the lift is capped by the room
under the shelf top (docs/reference.md §3.4). Lengths are in metres, angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

from m4m_core.geometry import Pose
from m4m_core.planning.grasp_depth import GraspDepth
from m4m_core.planning.grasp_options import GraspOptions
from m4m_core.scene.model import Scene
from m4m_core.scene.shelf import FLOOR_TOP_Z, INTERIOR_MAX


def available_lift(scene: Scene, options: GraspOptions) -> float:
    """The lift in metres the OoI gets: the wanted lift, capped by the room under the top.

    The lifted object keeps `top_clearance` under the shelf top; where the room above the
    object is less than twice that, the object is lifted to the middle of the room instead
    (equal gaps above and below).
    """
    room = INTERIOR_MAX[2] - float(scene.ooi.world_aabb()[1][2])
    return min(options.lift_height, max(room - options.top_clearance, room / 2))


def approach_geometry(
    scene: Scene, options: GraspOptions, rng: np.random.Generator, yaw_offset: float = 0.0
) -> tuple[float, tuple[float, float]]:
    """(approach yaw in rad, pre-grasp xy in metres): the scene's, or sampled toward the OoI.

    `yaw_offset` (rad) turns the approach about the OoI centre, the pre-grasp distance kept.
    """
    cx, cy, _ = scene.ooi.pose.position
    if scene.pregrasp is not None:
        gx, gy, _ = scene.pregrasp.position
        yaw = math.atan2(cy - gy, cx - gx)
        if yaw_offset == 0.0:
            return yaw, (gx, gy)
        distance = math.hypot(cx - gx, cy - gy)
    else:
        yaw = float(rng.uniform(*options.yaw_range))
        distance = float(rng.uniform(*options.pregrasp_distance_range))
    yaw += yaw_offset
    return yaw, (cx - distance * math.cos(yaw), cy - distance * math.sin(yaw))


def height_sample_poses(
    scene: Scene,
    options: GraspOptions,
    rng: np.random.Generator,
    yaw_offset: float,
    lift: float,
    depth: GraspDepth | None,
) -> tuple[float, tuple[Pose, Pose, Pose]] | None:
    """(yaw, (grasp, pre-grasp, lifted poses)) of one height sample, drawn from `rng`.

    With `depth`, the grasp frame goes only as deep as the gripper stays off the OoI, and the
    sample has no grasp (None) where even the shallowest grasp touches it.
    """
    cx, cy, _ = scene.ooi.pose.position
    yaw, (gx, gy) = approach_geometry(scene, options, rng, yaw_offset)
    z = FLOOR_TOP_Z + float(rng.uniform(*options.height_range))
    ahead: float | None = options.beyond_centre
    if depth is not None:
        static = [o for o in (*scene.shelf_parts, *scene.immovables) if o.id != scene.ooi_id]
        ahead = depth.offset(
            scene.ooi,
            yaw,
            z,
            options.beyond_centre,
            options.gripper_clearance,
            options.max_standoff,
            static,
        )
    if ahead is None:
        return None
    grasp = Pose.from_xyz_rpy(cx + ahead * math.cos(yaw), cy + ahead * math.sin(yaw), z, 0, 0, yaw)
    pregrasp = grasp.with_position(gx, gy, z)
    lifted = grasp.with_position(grasp.position[0], grasp.position[1], z + lift)
    return yaw, (grasp, pregrasp, lifted)
