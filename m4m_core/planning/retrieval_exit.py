"""Straight moves of the grasp frame out of the shelf, for the retrieval planner.

The approach's staging state is reached by a straight move out from the pre-grasp, and the
carried extraction is a straight retreat from the lift state with the grasp frame's
orientation held (roll and pitch of the held object unchanged, docs/reference.md §3.5);
both go toward -x, else back along the grasp's approach yaw. Positions are in metres, joint
states in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from m4m_core.geometry import Pose
from m4m_core.planning.cartesian import straight_line
from m4m_core.planning.grasps import GraspCandidate
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import ArmCollisionChecker, ForwardKinematics
from m4m_core.planning.retrieval_options import RetrievalOptions
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.scene.model import Scene
from m4m_core.scene.shelf import INTERIOR_MIN

FloatArray = NDArray[np.float64]

SHELF_FRONT_X = INTERIOR_MIN[0]
"""x of the shelf's open face (front edge of the floor), in metres."""


@dataclass(frozen=True, slots=True)
class StageFailure:
    """Why a grasp gave no retrieval.

    Attributes:
        stage: the stage that failed.
        detail: why.
        movables_in_the_way: a straight retreat was stopped by movable objects only, so
            pushing them may free it (the M4M loop's job, not the level extraction's).
    """

    stage: str
    detail: str
    movables_in_the_way: bool = False


@dataclass(frozen=True, slots=True)
class ShelfExit:
    """The straight moves out of the shelf of `RetrievalPlannerImpl`.

    Attributes:
        kinematics: forward kinematics and Jacobians of the arm.
        space: the joint limits the moves respect.
        options: the retrieval options (Cartesian steps and the clearances in front of the
            shelf).
    """

    kinematics: ForwardKinematics
    space: JointSpace
    options: RetrievalOptions

    def straight_out(
        self,
        grasp: GraspCandidate,
        q_from: FloatArray,
        pose: Pose,
        checker: ArmCollisionChecker,
        front: float | None = None,
    ) -> FloatArray | None:
        """A free straight move of the grasp frame out of the shelf, or None.

        The frame keeps its orientation and moves toward -x (else back along the approach
        yaw) until its x is `front` (default `staging_clearance` in front of the shelf).
        """
        limit = SHELF_FRONT_X - self.options.staging_clearance if front is None else front
        needed = pose.position[0] - limit
        if needed <= 0:
            return q_from[None, :]
        directions = [np.array([-1.0, 0.0, 0.0])]
        back = np.array([-math.cos(grasp.yaw), -math.sin(grasp.yaw), 0.0])
        if back[0] < -0.3:
            directions.append(back)
        for direction in directions:
            target = pose.matrix()
            target[:3, 3] += (needed / -direction[0]) * direction
            path = straight_line(
                self.kinematics, q_from, target, GRASP_FRAME, self.space, self.options.cartesian
            )
            if path.reached and not checker.in_collision(path.states[1:]).any():
                return path.states
        return None

    def extracted(self, scene: Scene, q: FloatArray, held_at: Pose) -> bool:
        """Is the OoI held at `held_at` (grasp frame) out of the shelf at arm state `q`?

        Out means all of it in front of the shelf's open face, and its centre
        `RetrievalOptions.extraction_clearance` in front of it.
        """
        pose = Pose.from_matrix(self.kinematics.fk(q, GRASP_FRAME) @ held_at.matrix())
        front = float(scene.ooi.moved_to(pose).world_aabb()[1][0])
        centre = pose.position[0]
        return (
            front <= SHELF_FRONT_X and centre <= SHELF_FRONT_X - self.options.extraction_clearance
        )

    def retreat(
        self,
        scene: Scene,
        grasp: GraspCandidate,
        carry: ArmCollisionChecker,
        held_at: Pose,
        *,
        finish_at_home: bool,
    ) -> FloatArray | StageFailure:
        """Straight carried retreat out of the shelf: toward -x, else back along the approach.

        It goes until the object's front-most point is `RetrievalOptions.retreat_clearance`
        and its centre `RetrievalOptions.extraction_clearance` in front of the shelf's open
        face. A retreat cut short by the arm's reach is accepted where it has already
        extracted the object (`extracted`), or with `finish_at_home`, where the search to home
        finishes it.
        """
        options = self.options
        lift_pose = grasp.lift_pose.matrix()
        needed = max(
            float(scene.ooi.world_aabb()[1][0]) - (SHELF_FRONT_X - options.retreat_clearance),
            scene.ooi.pose.position[0] - (SHELF_FRONT_X - options.extraction_clearance),
        )
        q_lift = grasp.q_lift
        if needed <= 0:
            return q_lift[None, :]
        directions = [np.array([-1.0, 0.0, 0.0])]
        back = np.array([-math.cos(grasp.yaw), -math.sin(grasp.yaw), 0.0])
        if back[0] < -0.3:
            directions.append(back)
        detail = ''
        movables = frozenset(o.id for o in scene.movables)
        movables_in_the_way = False
        for direction in directions:
            distance = needed / -direction[0]
            target = lift_pose.copy()
            target[:3, 3] += distance * direction
            path = straight_line(
                self.kinematics, q_lift, target, GRASP_FRAME, self.space, self.options.cartesian
            )
            short = not path.reached
            if short and not (
                len(path.states) > 1
                and (finish_at_home or self.extracted(scene, path.states[-1], held_at))
            ):
                detail = path.message
                continue
            hits = np.flatnonzero(carry.in_collision(path.states[1:]))
            if hits.size:
                blocking = carry.colliding_objects(path.states[1 + int(hits[0])])
                detail = f'the carried object or arm hits {sorted(blocking)}'
                movables_in_the_way |= bool(blocking) and blocking <= movables
                continue
            return path.states
        return StageFailure('extraction out of the shelf', detail, movables_in_the_way)
