"""The push motion of PlanPush (paper §IV-B): following the push points from a push start.

The tool moves in straight Cartesian steps between consecutive push points with its push-start
orientation held, checked against the immovable world only (touching movables is the point of
a push); a push must also touch the pushed object somewhere to count.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from m4m_core.planning.cartesian import CartesianOptions, straight_line
from m4m_core.planning.ports import ArmCollisionChecker, CollisionWorld
from m4m_core.planning.push_ports import JointArray, PushPorts
from m4m_core.robot.pr2 import TOOL_FRAME
from m4m_core.scene.model import Scene

if TYPE_CHECKING:
    from m4m_core.planning.push import PushOptions


def touches_object(scene: Scene, object_id: int, push: JointArray, world: CollisionWorld) -> bool:
    """Does the arm touch the pushed object anywhere along the push configurations?"""
    target_only = world.checker(scene, frozenset({object_id}), None)
    return bool(np.any(target_only.in_collision(push)))


@dataclass(frozen=True, slots=True)
class FollowedPush:
    """The push configurations an arm can follow from a push start.

    Attributes:
        states: (m, 7) configurations from the push start, radians.
        travelled: the tool's path length along them, metres.
        complete: they reach the last push point.
    """

    states: JointArray
    travelled: float
    complete: bool


def follow_segments(
    points: Sequence[tuple[float, float, float]],
    q_push0: JointArray,
    immovable: ArmCollisionChecker,
    ports: PushPorts,
    options: PushOptions,
) -> FollowedPush | None:
    """Cartesian straight lines through the push points, as far as the arm can follow them.

    The tool keeps its push-start orientation; each step (at most ``cartesian_step``) is
    solved by damped least squares from the previous configuration (the reference's
    Jacobian-based controller, docs/reference.md §6.6). The push may touch movables but not the
    immovable world (immovables, the object of interest, the shelf): it ends before the first
    configuration that does, or where IK stops. Such a partial push is returned only with
    `PushOptions.partial_pushes` and when the tool goes at least ``standoff +
    min_partial_advance``; None otherwise.
    """
    cartesian = CartesianOptions(
        position_step=options.cartesian_step, max_joint_step=options.max_joint_step
    )
    orientation = ports.kinematics.fk(q_push0, TOOL_FRAME)[:3, :3]
    states = [q_push0[None, :]]
    q = q_push0
    complete = True
    for point in points[1:]:
        target = np.eye(4)
        target[:3, :3] = orientation
        target[:3, 3] = point
        line = straight_line(ports.kinematics, q, target, TOOL_FRAME, ports.space, cartesian)
        states.append(line.states[1:])
        if not line.reached:
            complete = False
            break
        q = line.states[-1]
    path = np.vstack(states)
    touching = np.asarray(immovable.in_collision(path), dtype=bool)
    if touching.any():
        complete = False
        path = path[: int(np.argmax(touching))]
    if len(path) < 2:
        return None
    tool = ports.kinematics.fk(path, TOOL_FRAME)[:, :3, 3]
    travelled = float(np.sum(np.linalg.norm(np.diff(tool, axis=0), axis=1)))
    if not complete and not (
        options.partial_pushes and travelled >= options.standoff + options.min_partial_advance
    ):
        return None
    return FollowedPush(path, travelled, complete)
