"""Helpers for the simulator tests: small hand-built scenes and tool-line trajectories.

Test scenes hold the five reference shelf parts, an object of interest (OoI) out of the way at
the back right, and the objects a test needs in the tool's lane: the tool sweeps along +x at
y = `LANE_Y`, z = `PUSH_Z` from just inside the shelf opening. The joint trajectories are
computed at test time with the project's IK (seeded, a few ms per waypoint), so no joint values
are hard-coded.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import FLOOR_TOP_Z, SHELF_FRICTION, shelf_part_poses
from m4m_core.sim.scripted import timed_trajectory, tool_line

LANE_Y = -0.5
PUSH_Z = 0.85
LANE_START_X = 0.47
OOI_ID = 6


def shelf_objects() -> list[SceneObject]:
    return [
        SceneObject(oid, Shape.BOX, ObjectKind.SHELF, pose, half, 0.0, SHELF_FRICTION, name)
        for oid, name, pose, half in shelf_part_poses()
    ]


def box(
    oid: int,
    kind: ObjectKind,
    x: float,
    y: float,
    half: tuple[float, float, float],
    *,
    mass: float = 0.3,
    yaw: float = 0.0,
) -> SceneObject:
    pose = Pose.from_xyz_rpy(x, y, FLOOR_TOP_Z + half[2], yaw=yaw)
    return SceneObject(oid, Shape.BOX, kind, pose, half, mass, 1.0)


def cylinder(
    oid: int,
    kind: ObjectKind,
    x: float,
    y: float,
    radius: float,
    height: float,
    *,
    mass: float = 0.3,
) -> SceneObject:
    pose = Pose.from_xyz_rpy(x, y, FLOOR_TOP_Z + height / 2)
    return SceneObject(oid, Shape.CYLINDER, kind, pose, (radius, radius, height / 2), mass, 1.0)


def lane_scene(*objects: SceneObject, name: str = 'lane') -> Scene:
    """Shelf, the OoI at the back right (id 6), and the given objects (ids >= 7)."""
    ooi = cylinder(OOI_ID, ObjectKind.IMMOVABLE, 1.0, -0.8, 0.03, 0.15)
    return Scene((*shelf_objects(), ooi, *objects), ooi_id=OOI_ID, name=name)


@functools.lru_cache(maxsize=16)
def lane_configurations(end_x: float, z: float = PUSH_Z) -> tuple[tuple[float, ...], ...]:
    """Arm configurations moving the tool from `LANE_START_X` to ``end_x`` (1 cm apart)."""
    line = tool_line(
        (LANE_START_X, LANE_Y, z),
        (end_x, LANE_Y, z),
        seed_q=HOME_ARM_POSITIONS,
        rng=np.random.default_rng(7),
    )
    return tuple(line)


def lane_push(end_x: float, *, speed: float, z: float = PUSH_Z) -> JointTrajectory:
    """The tool from the lane start to ``end_x`` at ``speed`` m/s (starts inside the shelf)."""
    line = lane_configurations(end_x, z)
    segment = abs(end_x - LANE_START_X) / (len(line) - 1) / speed
    return timed_trajectory(line, [segment] * (len(line) - 1))


Configurations = list[tuple[float, ...]]


def lane_grasp_lines(
    ooi_x: float,
) -> tuple[Configurations, Configurations, Configurations, Configurations]:
    """The tool lines of a lane grasp of an OoI at ``ooi_x``, as joint configurations (each line
    solved from the one before): the pre-grasp 13 cm before it, the grasp pose, the 4 cm lift,
    and the way back out to x 0.45 m."""
    rng = np.random.default_rng(3)

    def line(
        a: tuple[float, ...], b: tuple[float, ...], seed: tuple[float, ...]
    ) -> Configurations:
        return tool_line(a, b, seed_q=seed, rng=rng)  # type: ignore[arg-type]  # a and b are 3-vectors; tuple[float, ...] cannot say so

    tool_x = ooi_x - 0.02  # the grasp frame is 2 cm ahead of the tool frame
    pre = line((ooi_x - 0.13, LANE_Y, PUSH_Z), (ooi_x - 0.13, LANE_Y, PUSH_Z), HOME_ARM_POSITIONS)
    grasp = line((tool_x, LANE_Y, PUSH_Z), (tool_x, LANE_Y, PUSH_Z), pre[0])
    lift = line((tool_x, LANE_Y, PUSH_Z), (tool_x, LANE_Y, PUSH_Z + 0.04), grasp[0])
    back = line((tool_x, LANE_Y, PUSH_Z + 0.04), (0.45, LANE_Y, PUSH_Z + 0.04), lift[-1])
    return pre, grasp, lift, back


def lane_retrieval(
    ooi_x: float, *, home_segments: int = 1, home_duration: float = 1.5
) -> JointTrajectory:
    """Pre-grasp 13 cm before ``ooi_x``, grasp (waypoint 0), lift 4 cm, back out to x 0.45 m,
    then home in ``home_segments`` equal straight joint-space segments over ``home_duration`` s.
    """
    pre, grasp, lift, back = lane_grasp_lines(ooi_x)
    out, home = np.asarray(back[-1]), np.asarray(HOME_ARM_POSITIONS)
    way_home = [
        tuple(float(v) for v in out + (home - out) * i / home_segments)
        for i in range(1, home_segments)
    ]
    way_home.append(HOME_ARM_POSITIONS)
    configurations = [pre[0], grasp[0], *lift[1:], *back[1:], *way_home]
    carried = len(lift) - 1 + len(back) - 1
    durations = [1.0] + [0.1] * carried + [home_duration / home_segments] * home_segments
    return timed_trajectory(configurations, durations)


def still(positions: tuple[float, ...], duration: float) -> JointTrajectory:
    """Hold ``positions`` for ``duration`` seconds."""
    return timed_trajectory([positions, positions], [duration])


def displacement(a: Pose, b: Pose) -> float:
    return math.dist(a.position, b.position)
