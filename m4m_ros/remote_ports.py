"""The M4M loop's ports over the planning nodes' services, for the planner node.

`m4m_core.planning.m4m.loop.plan_m4m` calls these as it calls the in-process planners
(`m4m_core.wiring.default_ports`): `RemoteRetrieval` (π̂ with the NGR, and the final
retrievals) over ``/arm_planner/plan_retrieval``, `RemoteMapf` (CBS) over
``/mapf_planner/plan_mapf``, `RemotePushPlanner` (PlanPush) over ``/arm_planner/plan_push``, and
`FeedbackValidation`, the core's push validation with the goal's feedback, whose simulations run
on the sim_validator nodes (`m4m_ros.validator_pool`). Each call carries the stage's remaining
budget and a seed drawn from the loop's generator (`stage_seed`), as in-process.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from m4m_msgs.action import Retrieve
from m4m_msgs.msg import MapfPath
from m4m_msgs.srv import (
    PlanMapf,
    PlanPush,
    PlanRetrieval,
)
from rclpy.client import Client

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.mapf.cbs import MapfResult, MapfStatus
from m4m_core.mapf.ports import GoalRegion
from m4m_core.mapf.problem import cell_of
from m4m_core.plan.model import JointTrajectory, Plan, PlanStep
from m4m_core.planning.m4m.ports import RetrievalAttempt
from m4m_core.planning.m4m.stages import SceneGoalRegion, stage_seed
from m4m_core.planning.ngr import NGR
from m4m_core.planning.push import PushCandidate, PushFailure, PushPlanResult
from m4m_core.planning.push_room import ForbiddenDirections
from m4m_core.planning.push_validation import PushValidation, ValidationResult
from m4m_core.planning.status import PlanningStatus
from m4m_core.scene.model import Scene
from m4m_core.sim.report import SimulationReport
from m4m_ros.conversions import (
    mapf_path_from_msg,
    scene_to_msg,
    trajectory_from_msg,
    voxel_grid_from_msg,
    voxel_grid_to_msg,
)
from m4m_ros.remote import Progress, Remote
from m4m_ros.status_codes import mapf_status, planning_status

JointArray = np.ndarray
XY = tuple[float, float]


@dataclass(frozen=True, slots=True)
class RemoteRetrievalAttempt:
    """A `RetrievalAttempt` from ``PlanRetrieval`` (with the NGR, if asked for)."""

    status: PlanningStatus
    message: str
    trajectory: JointTrajectory | None
    grasp_index: int | None
    grasp_candidate: int
    ngr: Any


class RemoteRetrieval:
    """`RetrievalPort` and `NgrPort` over ``PlanRetrieval`` (one per goal).

    Only the first call, π̂, asks for the NGR: `plan_m4m` builds the goal region from π̂ alone.
    """

    def __init__(self, remote: Remote, client: Client) -> None:
        self.remote = remote
        self.client = client
        self.successes: list[RemoteRetrievalAttempt] = []
        self.calls = 0

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: JointArray,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> RetrievalAttempt:
        """See `RetrievalPort`; π̂ (the first call, immovables only) also brings the NGR."""
        simple = self.calls == 0
        self.calls += 1
        immovables = frozenset(o.id for o in scene.immovables)
        with_movables = bool(obstacle_ids - immovables - {scene.ooi_id})
        with_movables = with_movables or not any(o.is_movable for o in scene.objects)
        self.remote.progress.enter(Retrieve.Feedback.PHASE_RETRIEVAL)
        if with_movables:
            self.remote.progress.iteration += 1
        request = PlanRetrieval.Request(
            scene=scene_to_msg(scene),
            movables_are_obstacles=with_movables and bool(scene.movables),
            compute_ngr=simple,
            start_positions=[float(v) for v in start_q],
            time_budget=max(deadline.remaining, 1e-3),
            seed=stage_seed(rng),
        )
        response = self.remote.call(
            self.client, request, self.remote.timeout(deadline), 'PlanRetrieval'
        )
        status = planning_status(response.error_code, PlanningStatus.NO_RETRIEVAL_PATH)
        if status is not PlanningStatus.SUCCESS:
            return RemoteRetrievalAttempt(status, response.error_message, None, None, -1, None)
        attempt = RemoteRetrievalAttempt(
            status,
            'retrieval found',
            trajectory_from_msg(
                response.trajectory, 'trajectory', response.trajectory_times, 'trajectory_times'
            ),
            int(response.grasp_point_index) - 1,
            int(response.grasp_index),
            response.ngr if response.ngr.occupied_indices else None,
        )
        self.successes.append(attempt)
        return attempt

    def grasp_candidate(self, plan: Plan) -> int:
        """The grasp candidate of the plan's retrieval, π̂ included (-1 if it has none)."""
        retrieval = plan.steps[-1].trajectory if plan.steps else None
        return next((a.grasp_candidate for a in self.successes if a.trajectory is retrieval), -1)

    def goal_region(self, scene: Scene, retrieval: RetrievalAttempt) -> GoalRegion:
        """The NGR computed by the arm_planner along π̂."""
        grid = getattr(retrieval, 'ngr', None)
        if grid is None:
            msg = 'the NGR needs π̂ planned with compute_ngr'
            raise ValueError(msg)
        return SceneGoalRegion(scene, NGR.from_voxel_grid(voxel_grid_from_msg(grid)))


class RemoteMapf:
    """`RearrangementPort` over ``PlanMapf``."""

    def __init__(self, remote: Remote, client: Client) -> None:
        self.remote = remote
        self.client = client
        self.last_paths: list[MapfPath] = []

    def solve(self, scene: Scene, goal_region: GoalRegion, deadline: Deadline) -> MapfResult:
        """See `RearrangementPort`."""
        self.remote.progress.enter(Retrieve.Feedback.PHASE_MAPF)
        forbidden: list[tuple[int, float]] = []
        half_angle = 0.0
        if isinstance(goal_region, ForbiddenDirections):
            forbidden = [(k, d) for k, ds in goal_region.directions.items() for d in ds]
            half_angle = goal_region.half_angle
            goal_region = goal_region.region
        assert isinstance(goal_region, SceneGoalRegion)
        request = PlanMapf.Request(
            scene=scene_to_msg(scene),
            ngr=voxel_grid_to_msg(goal_region.ngr.to_voxel_grid()),
            forbidden_object_ids=[k for k, _ in forbidden],
            forbidden_directions=[d for _, d in forbidden],
            forbidden_half_angle=half_angle,
            time_budget=max(deadline.remaining, 1e-3),
        )
        response = self.remote.call(self.client, request, self.remote.timeout(deadline), 'CBS')
        status = mapf_status(response.error_code)
        if status is not MapfStatus.SUCCESS:
            return MapfResult(status, response.error_message, elapsed=response.planning_time)
        self.last_paths = list(response.paths)
        paths = tuple(
            mapf_path_from_msg(p, scene[p.object_id].pose, field=f'paths[{i}]')
            for i, p in enumerate(response.paths)
        )
        return MapfResult(
            status,
            '',
            paths,
            sum_of_costs=0.0,
            low_level_expansions=int(response.expansions),
            elapsed=response.planning_time,
        )


def path_to_msg(object_id: int, path: Sequence[XY]) -> MapfPath:
    """The MAPF path of a push request: the grid cells of the (x, y) points (first: the start)."""
    cells = [cell_of(x, y) for x, y in path]
    return MapfPath(
        object_id=object_id,
        cell_size=0.01,
        cells_x=[c[0] for c in cells],
        cells_y=[c[1] for c in cells],
        moved=cells[0] != cells[-1],
    )


class RemotePushPlanner:
    """`PushPlannerPort` over ``PlanPush`` (one candidate per call, as in-process)."""

    def __init__(self, remote: Remote, client: Client) -> None:
        self.remote = remote
        self.client = client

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
        self.remote.progress.enter(Retrieve.Feedback.PHASE_PUSH_PLANNING)
        request = PlanPush.Request(
            scene=scene_to_msg(scene),
            object_id=object_id,
            path=path_to_msg(object_id, path),
            start_positions=[float(v) for v in q_start],
            max_candidates=1,
            time_budget=max(deadline.remaining, 1e-3),
            seed=stage_seed(rng),
        )
        response = self.remote.call(
            self.client, request, self.remote.timeout(deadline), f'PlanPush object {object_id}'
        )
        if response.error_code != PlanPush.Response.SUCCESS or not response.candidates:
            failure = (
                PushFailure.TIMEOUT
                if response.error_code == PlanPush.Response.TIMEOUT
                else PushFailure.START_IK
            )
            self.remote.node.get_logger().info(response.error_message)  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
            return PushPlanResult(object_id, None, (failure,))
        first = response.candidates[0]
        times = list(response.candidate_times)[: len(first.points)]
        trajectory = trajectory_from_msg(first, 'candidates[0]', times, 'candidate_times')
        waypoints = np.array([trajectory.arm_positions(i) for i in range(len(trajectory.points))])
        candidate = PushCandidate(
            object_id=object_id,
            trajectory=trajectory,
            waypoints=waypoints,
            approach_end=0,
            push_end=len(trajectory.points) - 1,
            push_points=(),
            goal_xy=path[-1],
            complete=bool(response.complete[0]),
        )
        return PushPlanResult(object_id, candidate)


class FeedbackValidation:
    """`PushValidationPort`: the core's push validation, with the goal's feedback.

    Enters the simulation phase (which also checks the cancel flag) before each call and counts
    the pushes committed, for the Retrieve feedback; everything else is `PushValidation`'s.
    """

    def __init__(self, validation: PushValidation, progress: Progress) -> None:
        self.validation = validation
        self.progress = progress

    def validate(
        self,
        candidates: Sequence[PushCandidate],
        committed: Sequence[PlanStep],
        poses: Mapping[int, Pose],
        deadline: Deadline,
    ) -> ValidationResult:
        """See `PushValidationPort`."""
        self.progress.enter(Retrieve.Feedback.PHASE_SIMULATION)
        result = self.validation.validate(candidates, committed, poses, deadline)
        if result.chosen is not None:
            self.progress.pushes += 1
        return result

    def simulate(self, steps: Sequence[PlanStep], deadline: Deadline) -> SimulationReport | None:
        """See `PushValidationPort`."""
        self.progress.enter(Retrieve.Feedback.PHASE_SIMULATION)
        return self.validation.simulate(steps, deadline)
