"""arm_planner: retrieval planning (with the NGR) and push planning as ROS services.

Two services, each wrapping the in-process core planner that `m4m plan`
uses (`m4m_core.wiring.default_ports`):

- ``~/plan_retrieval`` (``m4m_msgs/PlanRetrieval``): `RetrievalPlannerImpl.plan_retrieval` with
  the shelf and the immovables as obstacles (``movables_are_obstacles: false``, π̂ of
  Algorithm 1) or every object (``true``); with ``compute_ngr`` also the negative goal region
  swept along the trajectory (`NgrFromRetrieval`, paper §IV).
- ``~/plan_push`` (``m4m_msgs/PlanPush``): `PushPlanner.plan_push` along an object's MAPF path,
  up to ``max_candidates`` candidates (each a further call with the same generator), each
  marked ``complete`` or not (a partial push, `PushOptions.partial_pushes`).

All randomness comes from ``numpy.random.default_rng(request.seed)``: the same request gives the
same answer. Malformed requests (bad scene, joint vector, budget, path) are answered with
INVALID_INPUT or UNKNOWN_OBJECT and a message naming the field; the node keeps serving.
Parameters: ``push.*`` = `PushOptions`, ``ngr.*`` = `NGROptions`, ``ik_restarts`` (push IK).
"""

from __future__ import annotations

import numpy as np
from m4m_msgs.srv import PlanPush, PlanRetrieval
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from m4m_core.deadline import Deadline
from m4m_core.planning.m4m.stages import NgrFromRetrieval, SceneGoalRegion
from m4m_core.planning.ngr import NGROptions
from m4m_core.planning.push import PushOptions, PushPlanner
from m4m_core.planning.retrieval import RetrievalPlannerImpl, RetrievalResult
from m4m_core.robot.kinematics import default_arm
from m4m_core.scene.model import ObjectKind
from m4m_core.wiring import PUSH_IK_RESTARTS, ArmCollisionWorld, NumericIK, default_push_ports
from m4m_ros.conversions import (
    MessageError,
    mapf_path_from_msg,
    trajectory_times,
    trajectory_to_msg,
    voxel_grid_to_msg,
)
from m4m_ros.nodes import run_node
from m4m_ros.params import declare_options
from m4m_ros.requests import RequestError, answer, request_scene, start_positions, time_budget
from m4m_ros.status_codes import planning_code


class ArmPlannerNode(Node):
    """The ``~/plan_retrieval`` and ``~/plan_push`` services (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('arm_planner')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        push_options = declare_options(self, PushOptions, 'push.')
        ngr_options = declare_options(self, NGROptions, 'ngr.')
        descriptor = ParameterDescriptor(
            description='IK restarts of the push planner (>= 1), as `m4m plan`',
            integer_range=[IntegerRange(from_value=1, to_value=1000, step=1)],
            read_only=True,
        )
        restarts = self.declare_parameter('ik_restarts', PUSH_IK_RESTARTS, descriptor).value
        kinematics = default_arm()
        self._retrieval = RetrievalPlannerImpl(kinematics, NumericIK(), ArmCollisionWorld())
        self._ngr = NgrFromRetrieval(kinematics, ngr_options)
        self._push = PushPlanner(default_push_ports(int(restarts)), push_options)
        group = ReentrantCallbackGroup()
        self.create_service(
            PlanRetrieval, '~/plan_retrieval', self._on_retrieval, callback_group=group
        )
        self.create_service(PlanPush, '~/plan_push', self._on_push, callback_group=group)
        self._log.info('serving ~/plan_retrieval and ~/plan_push')

    def _on_retrieval(
        self, request: PlanRetrieval.Request, response: PlanRetrieval.Response
    ) -> PlanRetrieval.Response:
        response.seed = request.seed
        response.grasp_index = -1
        response.planning_time = answer(
            'plan_retrieval', self._plan_retrieval, request, response, self._log
        )
        return response

    def _plan_retrieval(
        self, request: PlanRetrieval.Request, response: PlanRetrieval.Response
    ) -> None:
        scene = request_scene(request.scene)
        q = start_positions(request.start_positions)
        deadline = Deadline(time_budget(request.time_budget))
        kinds = {ObjectKind.IMMOVABLE, ObjectKind.MOVABLE}
        if not request.movables_are_obstacles:
            kinds = {ObjectKind.IMMOVABLE}
        obstacles = frozenset(o.id for o in scene.objects if o.kind in kinds)
        rng = np.random.default_rng(request.seed)
        result: RetrievalResult = self._retrieval.plan_retrieval(
            scene, obstacles, q, deadline, rng
        )
        response.error_code = planning_code(result.status)
        if not result.succeeded or result.trajectory is None:
            response.error_message = (
                f'plan_retrieval, object {scene.ooi_id} (OoI): {result.status.name}: '
                f'{result.message}'
            )
            return
        response.trajectory = trajectory_to_msg(result.trajectory)
        response.trajectory_times = trajectory_times(result.trajectory)
        response.grasp_index = max(0, result.grasps_tried - 1)  # grasps are tried in order
        response.grasp_point_index = result.attach_index
        if request.compute_ngr:
            region = self._ngr.goal_region(scene, result)
            assert isinstance(region, SceneGoalRegion)
            response.ngr = voxel_grid_to_msg(region.ngr.to_voxel_grid())

    def _on_push(
        self, request: PlanPush.Request, response: PlanPush.Response
    ) -> PlanPush.Response:
        response.seed = request.seed
        response.planning_time = answer('plan_push', self._plan_push, request, response, self._log)
        return response

    def _plan_push(self, request: PlanPush.Request, response: PlanPush.Response) -> None:
        scene = request_scene(request.scene)
        object_id = int(request.object_id)
        if object_id not in scene or scene[object_id].kind is not ObjectKind.MOVABLE:
            what = 'not in the scene' if object_id not in scene else 'not a movable object'
            raise RequestError(
                PlanPush.Response.UNKNOWN_OBJECT, f'object_id: object {object_id} is {what}'
            )
        if int(request.path.object_id) != object_id:
            raise MessageError(
                field='path.object_id',
                reason=f'is {request.path.object_id}, not the object_id {object_id}',
            )
        path = mapf_path_from_msg(request.path, scene[object_id].pose)
        positions = [path.pose(t).position for t in range(len(path.cells))]
        xy = [(p[0], p[1]) for p in positions]
        q = start_positions(request.start_positions)
        deadline = Deadline(time_budget(request.time_budget))
        wanted = max(1, int(request.max_candidates))
        rng = np.random.default_rng(request.seed)
        failures: list[str] = []
        candidates: list[JointTrajectoryMsg] = []
        times: list[float] = []
        complete: list[bool] = []
        while len(candidates) < wanted and not deadline.expired:
            planned = self._push.plan_push(scene, object_id, xy, q, rng, deadline)
            if planned.candidate is None:
                failures.append(planned.describe())
                if len(failures) >= wanted:
                    break
                continue
            candidates.append(trajectory_to_msg(planned.candidate.trajectory))
            times += trajectory_times(planned.candidate.trajectory)
            complete.append(planned.candidate.complete)
        response.candidates = candidates
        response.candidate_times = times
        response.complete = complete
        if candidates:
            response.error_code = PlanPush.Response.SUCCESS
            return
        timed_out = deadline.expired
        response.error_code = PlanPush.Response.TIMEOUT if timed_out else PlanPush.Response.NO_PUSH
        detail = '; '.join(failures) or 'no sample tried'
        response.error_message = f'plan_push, object {object_id}: no push found: {detail}'


def main(args: list[str] | None = None) -> int:
    """Run the arm_planner node until SIGINT."""
    return run_node(ArmPlannerNode, 'arm_planner', args, threads=2)


if __name__ == '__main__':
    raise SystemExit(main())
