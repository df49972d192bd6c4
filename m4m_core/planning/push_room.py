"""Room to push: a MAPF goal test that asks for space behind the object (our addition).

The paper's MAPF abstraction (§IV-A) knows nothing of the robot: any goal outside the NGR is
accepted. CBS's cheapest goals are often a centimetre or two away, and the move's direction
decides where PlanPush (§IV-B) must put the gripper: behind the object, against the direction of
motion. When that spot is inside an immovable obstacle, the object of interest or a shelf wall,
no push can ever realise the move, CBS returns the same goal after every replan (its search is
deterministic), and the M4M loop spends its budget sampling impossible pushes. (Measured on
level-3 problem 300001: CBS moved object 24 by 1.6 cm away from the robot, straight into the
object of interest's footprint for the push start; 659 push attempts, none with a collision-free
start.)

`PushRoomGoalRegion` wraps the NGR test: a goal that moves the agent must also leave a free box
for the fingers between the object's far side and the push start, at push height, tested with
exact FCL against the static bodies only (the movables may still be pushed away). It is a
necessary condition of the push planner's first sample point, not a sufficient one; with
`PushRoomOptions.enabled` off CBS sees the paper's goal test.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from m4m_core.collision.objects import ObjectCollisionChecker
from m4m_core.geometry import Pose, quaternion_from_rpy, wrap_angle
from m4m_core.mapf.ports import GoalRegion
from m4m_core.options import bound, check_options
from m4m_core.planning.push_path import aabb_exit_point
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import FLOOR_TOP_Z

FINGER_BOX_ID = -2
"""Id of the finger box (no scene object has it; the robot body is -1)."""


@dataclass(frozen=True, slots=True)
class PushRoomOptions:
    """The finger box behind a moved object (`PushRoomGoalRegion`).

    Attributes:
        enabled: ask for the room (False: the paper's goal test, NGR only).
        standoff: distance from the object's far side to the push start, metres (>= 0; use
            `PushOptions.standoff`, reference 0.05).
        height: height of the box's centre above the shelf floor, metres (> 0; use
            `PushOptions.push_height`, paper 0.03).
        finger_length: how far the box reaches behind the push start, metres (>= 0): the part
            of the fingers that must fit there.
        width: the box's width across the push direction, metres (> 0).
        thickness: the box's height, metres (> 0).
    """

    enabled: bool = True
    standoff: float = field(default=0.05, metadata=bound(unit='m', min=0.0, max=0.5))
    height: float = field(
        default=0.03, metadata=bound(unit='m', min=0.0, max=0.3, min_exclusive=True)
    )
    finger_length: float = field(default=0.04, metadata=bound(unit='m', min=0.0, max=0.3))
    width: float = field(
        default=0.03, metadata=bound(unit='m', min=0.0, max=0.3, min_exclusive=True)
    )
    thickness: float = field(
        default=0.02, metadata=bound(unit='m', min=0.0, max=0.3, min_exclusive=True)
    )

    def __post_init__(self) -> None:
        check_options(self)


class PushRoomGoalRegion:
    """The `GoalRegion` port: outside the NGR and, if the agent moved, room to push it there.

    Args:
        region: the NGR test.
        scene: the scene at the start of the CBS call (the agents' start poses).
        options: the finger box.
    """

    def __init__(self, region: GoalRegion, scene: Scene, options: PushRoomOptions) -> None:
        self.region = region
        self.scene = scene
        self.options = options
        self._static = ObjectCollisionChecker(scene)
        self._box = _finger_box(options)

    def is_outside(self, agent_id: int, pose: Pose) -> bool:
        """True if the agent at ``pose`` is outside the NGR and can be pushed there."""
        if not self.region.is_outside(agent_id, pose):
            return False
        return not self.options.enabled or self.has_room(agent_id, pose)

    def has_room(self, agent_id: int, goal: Pose) -> bool:
        """Is the finger box behind agent ``agent_id``, for a push toward ``goal``, free?

        The box spans from the object's tight AABB, on the side away from the goal, back by
        ``standoff + finger_length`` along the straight move from start to ``goal``.
        """
        obj = self.scene[agent_id]
        start = obj.pose.position
        dx, dy = goal.position[0] - start[0], goal.position[1] - start[1]
        distance = math.hypot(dx, dy)
        if distance < 1e-9:
            return True
        ux, uy = dx / distance, dy / distance
        lower, upper = obj.world_aabb()
        far_x, far_y = aabb_exit_point(lower, upper, (start[0], start[1]), (-ux, -uy))
        length = self.options.standoff + self.options.finger_length
        centre = (
            far_x - 0.5 * length * ux,
            far_y - 0.5 * length * uy,
            FLOOR_TOP_Z + self.options.height,
        )
        placed = Pose(centre, quaternion_from_rpy(0.0, 0.0, math.atan2(uy, ux)))
        return not self._static.object_against_static(self._box, placed)


def _finger_box(options: PushRoomOptions) -> SceneObject:
    """The box the fingers need behind an object (its pose is given per check)."""
    length = options.standoff + options.finger_length
    return SceneObject(
        id=FINGER_BOX_ID,
        shape=Shape.BOX,
        kind=ObjectKind.SHELF,
        pose=Pose((0.0, 0.0, 0.0)),
        half_extents=(max(0.5 * length, 1e-3), 0.5 * options.width, 0.5 * options.thickness),
        mass=0.0,
        friction=0.0,
        name='finger_box',
    )


class ForbiddenDirections:
    """The `GoalRegion` port: ``region`` minus the directions pushes failed in (our addition).

    When every push toward an object's CBS goal fails (no collision-free start, the arm
    blocked, ...), CBS would return the same goal after every replan. The M4M loop then forbids,
    for that object, the goals within ``half_angle`` of the failed direction of motion from its
    current pose, and replans.

    Args:
        region: the goal test to restrict.
        scene: the scene at the start of the CBS call (the agents' start poses).
        directions: per agent id, the forbidden directions of motion, radians (atan2 of the
            move in the planning frame's x-y plane).
        half_angle: half the opening of each forbidden cone, radians, in (0, π].
    """

    def __init__(
        self,
        region: GoalRegion,
        scene: Scene,
        directions: Mapping[int, Sequence[float]],
        half_angle: float,
    ) -> None:
        if not 0 < half_angle <= math.pi:
            msg = f'ForbiddenDirections.half_angle must be in (0, π] rad, got {half_angle}'
            raise ValueError(msg)
        self.region = region
        self.scene = scene
        self.directions = {k: tuple(v) for k, v in directions.items()}
        self.half_angle = half_angle

    def is_outside(self, agent_id: int, pose: Pose) -> bool:
        """True if ``region`` accepts the pose and the move to it is in no forbidden direction."""
        if not self.region.is_outside(agent_id, pose):
            return False
        forbidden = self.directions.get(agent_id)
        if not forbidden:
            return True
        start = self.scene[agent_id].pose.position
        dx, dy = pose.position[0] - start[0], pose.position[1] - start[1]
        if math.hypot(dx, dy) < 1e-9:
            return True
        heading = math.atan2(dy, dx)
        return all(abs(wrap_angle(heading - d)) >= self.half_angle for d in forbidden)
