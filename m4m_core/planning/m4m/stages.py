"""The project's planners bound to the M4M loop's ports."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from m4m_core.collision.arm_spheres import ArmSphereModel
from m4m_core.collision.arm_world import ArmCollisionOptions, Attachment
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.mapf.cbs import MapfResult, MapfStatus
from m4m_core.mapf.cbs import solve as cbs_solve
from m4m_core.mapf.options import CbsOptions
from m4m_core.mapf.ports import GoalRegion
from m4m_core.mapf.prioritised import PrioritisedOptions, solve_prioritised
from m4m_core.mapf.problem import MapfProblem
from m4m_core.mapf.scene_adapter import SceneCollisionModel
from m4m_core.options import bound, check_options
from m4m_core.planning.m4m.ports import (
    XY,
    JointArray,
    PushPlannerPort,
    RetrievalAttempt,
    RetrievalPort,
)
from m4m_core.planning.ngr import NGR, NGROptions, build_ngr
from m4m_core.planning.ports import ForwardKinematics
from m4m_core.planning.push import PushPlanResult
from m4m_core.planning.push_room import PushRoomGoalRegion, PushRoomOptions
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.scene.model import Scene


class SceneGoalRegion:
    """The MAPF `GoalRegion` port over an `NGR`: agents are the scene's objects by id.

    Args:
        scene: the scene whose objects (shapes and sizes) the agent ids name.
        ngr: the negative goal region.
    """

    def __init__(self, scene: Scene, ngr: NGR) -> None:
        self.scene = scene
        self.ngr = ngr

    def is_outside(self, agent_id: int, pose: Pose) -> bool:
        """True if object ``agent_id`` at ``pose`` does not touch the NGR."""
        return self.ngr.is_outside(self.scene[agent_id], pose)


@dataclass(frozen=True, slots=True)
class NgrFromRetrieval:
    """The `NgrPort`: the volume the arm's spheres and the carried OoI sweep along π̂.

    The fingers are closed along π̂ (the reference's NGR). With `open_gripper` they are open to
    `finger_opening` on the segment from the opening state (``grasp_index``) to the grasp
    state, as the executor moves them: an object next to the OoI that only the open fingers
    touch is then inside the NGR. (Seen on 100002: such an object is left in place by CBS and
    the final retrievals keep failing for want of room to open the gripper; but the larger NGR
    also asks for pushes that may be harder, so it is an option.)

    Attributes:
        kinematics: the arm, for the grasp frame's pose (the OoI is attached at the grasp).
        options: NGR grid and sweep options.
        open_gripper: also sweep the open gripper over the opening segment.
        finger_opening: finger angle of the open gripper, rad, in [0, 0.548] (the retrieval
            planner's `RetrievalOptions.finger_opening`).
    """

    kinematics: ForwardKinematics
    options: NGROptions = field(default_factory=NGROptions)
    open_gripper: bool = False
    finger_opening: float = field(default=0.5, metadata=bound(unit='rad', min=0.0, max=0.548))

    def __post_init__(self) -> None:
        check_options(self)

    def goal_region(self, scene: Scene, retrieval: RetrievalAttempt) -> GoalRegion:
        """`build_ngr` over π̂, the OoI held from the grasp state (the point after ``grasp_index``).

        The gripper opens at ``grasp_index`` and closes on the OoI at ``grasp_index + 1``, so the
        held object's transform is taken at the closing point.
        """
        trajectory = retrieval.trajectory
        grasp_index = retrieval.grasp_index
        if trajectory is None or grasp_index is None or grasp_index < 0:
            msg = 'the NGR needs a successful retrieval with a grasp index'
            raise ValueError(msg)
        states = np.array([trajectory.arm_positions(i) for i in range(len(trajectory.points))])
        attach_index = grasp_index + 1
        grasp_frame = self.kinematics.fk(states[attach_index], GRASP_FRAME)
        in_frame = Pose.from_matrix(np.linalg.inv(grasp_frame) @ scene.ooi.pose.matrix())
        held = Attachment(scene.ooi, GRASP_FRAME, in_frame)
        spheres = ArmSphereModel(scene, ArmCollisionOptions(object_ids=frozenset()))
        ngr = build_ngr(states, spheres, self.kinematics, held, attach_index, self.options)
        if not self.open_gripper:
            return SceneGoalRegion(scene, ngr)
        open_spheres = ArmSphereModel(
            scene, ArmCollisionOptions(object_ids=frozenset(), finger_angle=self.finger_opening)
        )
        opened = build_ngr(
            states[grasp_index : attach_index + 1],
            open_spheres,
            self.kinematics,
            options=self.options,
        )
        union = NGR(ngr.occupancy | opened.occupancy, ngr.origin, ngr.resolution)
        return SceneGoalRegion(scene, union)


@dataclass(frozen=True, slots=True)
class CbsRearrangement:
    """The `RearrangementPort`: CBS over the scene's movables at their latest poses.

    Attributes:
        options: CBS options.
        push_room: the goal test's room to push (`m4m_core.planning.push_room`; our addition,
            disable it for the paper's goal test).
        fallback: prioritised planning when CBS reaches its limits (`solve`; our addition,
            disable it for the paper's CBS alone).
    """

    options: CbsOptions = field(default_factory=CbsOptions)
    push_room: PushRoomOptions = field(default_factory=PushRoomOptions)
    fallback: PrioritisedOptions = field(default_factory=PrioritisedOptions)

    def solve(self, scene: Scene, goal_region: GoalRegion, deadline: Deadline) -> MapfResult:
        """`m4m_core.mapf.cbs.solve` on `MapfProblem.from_scene`, then the fallback.

        Prioritised planning (`m4m_core.mapf.prioritised`) runs when CBS ends without a
        solution but not because an agent has no reachable goal or the deadline passed: at
        its work limits, or with every constraint-tree node pruned (the default geometric
        constraints can prune every solution).
        """
        problem = MapfProblem.from_scene(scene)
        if self.push_room.enabled:
            goal_region = PushRoomGoalRegion(goal_region, scene, self.push_room)
        collision = SceneCollisionModel(scene)
        result = cbs_solve(problem, collision, goal_region, self.options, deadline)
        if (
            result
            or not self.fallback.enabled
            or result.status is MapfStatus.INVALID_INPUT
            or result.failed_agent is not None
            or deadline.expired
        ):
            return result
        backup = solve_prioritised(
            problem,
            collision,
            goal_region,
            self.options,
            self.fallback,
            deadline.sub(self.options.time_limit),
        )
        return backup if backup else result


def stage_seed(rng: np.random.Generator) -> int:
    """The seed (32 bits) of one retrieval or push planning call, drawn from the loop's generator.

    Every such call plans with its own ``default_rng(stage_seed(rng))``, so a stage's result does
    not depend on how many numbers the stages before it drew, and a remote planner (the ROS
    planner node sends the seed with each request) plans exactly what the in-process one does.
    """
    return int(rng.integers(2**32))


@dataclass(frozen=True, slots=True)
class ReseededRetrieval:
    """A `RetrievalPort` calling ``inner`` with its own generator per call (`stage_seed`)."""

    inner: RetrievalPort

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: JointArray,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> RetrievalAttempt:
        """See `RetrievalPort`."""
        stage = np.random.default_rng(stage_seed(rng))
        return self.inner.plan_retrieval(scene, obstacle_ids, start_q, deadline, stage)


@dataclass(frozen=True, slots=True)
class ReseededPushPlanner:
    """A `PushPlannerPort` calling ``inner`` with its own generator per call (`stage_seed`)."""

    inner: PushPlannerPort

    def plan_push(
        self,
        scene: Scene,
        object_id: int,
        path: Sequence[XY],
        q_start: JointArray,
        rng: np.random.Generator,
        deadline: Deadline,
    ) -> PushPlanResult:
        """See `PushPlannerPort`."""
        stage = np.random.default_rng(stage_seed(rng))
        return self.inner.plan_push(scene, object_id, path, q_start, stage, deadline)
