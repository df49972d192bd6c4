"""mapf_planner: the MAPF abstraction and CBS (paper §IV-A) as the ``~/plan_mapf`` service.

``m4m_msgs/PlanMapf``: the scene's movables at their poses must all end
outside the negative goal region given as a sparse voxel grid; the answer is one
``m4m_msgs/MapfPath`` per movable object, in object id order. It wraps
`m4m_core.planning.m4m.stages.CbsRearrangement` (`m4m_core.mapf.cbs.solve` on
`MapfProblem.from_scene`, then prioritised planning when CBS reaches its limits), the port
`m4m plan` uses. Parameters: ``cbs.*`` = `CbsOptions`, ``push_room.*`` = `PushRoomOptions`
(goals must leave room behind the object to push it), ``prioritised.*`` = `PrioritisedOptions`
(the fallback).
Goals in the request's forbidden directions of motion (per object) are refused
(`m4m_core.planning.push_room.ForbiddenDirections`, the planner's replan after failed pushes).
Malformed requests get INVALID_INPUT naming the field; the node keeps serving.
"""

from __future__ import annotations

import math

from m4m_msgs.srv import PlanMapf
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from m4m_core.deadline import Deadline
from m4m_core.mapf.options import CbsOptions
from m4m_core.mapf.ports import GoalRegion
from m4m_core.mapf.prioritised import PrioritisedOptions
from m4m_core.mapf.problem import AgentPath
from m4m_core.planning.m4m.stages import CbsRearrangement, SceneGoalRegion
from m4m_core.planning.ngr import NGR
from m4m_core.planning.push_room import ForbiddenDirections, PushRoomOptions
from m4m_core.scene.model import Scene
from m4m_ros.conversions import MessageError, mapf_path_to_msg, voxel_grid_from_msg
from m4m_ros.nodes import run_node
from m4m_ros.params import declare_options
from m4m_ros.requests import answer, request_scene, time_budget
from m4m_ros.status_codes import mapf_code


class MapfPlannerNode(Node):
    """The ``~/plan_mapf`` service (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('mapf_planner')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        self._cbs = CbsRearrangement(
            declare_options(self, CbsOptions, 'cbs.'),
            declare_options(self, PushRoomOptions, 'push_room.'),
            declare_options(self, PrioritisedOptions, 'prioritised.'),
        )
        self.create_service(
            PlanMapf, '~/plan_mapf', self._on_mapf, callback_group=ReentrantCallbackGroup()
        )
        self._log.info('serving ~/plan_mapf')

    def _on_mapf(
        self, request: PlanMapf.Request, response: PlanMapf.Response
    ) -> PlanMapf.Response:
        response.seed = request.seed
        response.planning_time = answer('plan_mapf', self._plan_mapf, request, response, self._log)
        return response

    def _plan_mapf(self, request: PlanMapf.Request, response: PlanMapf.Response) -> None:
        scene = request_scene(request.scene)
        grid = voxel_grid_from_msg(request.ngr)
        if not grid.occupied:
            raise MessageError(field='ngr.occupied_indices', reason='the NGR has no cell')
        deadline = Deadline(time_budget(request.time_budget))
        region: GoalRegion = SceneGoalRegion(scene, NGR.from_voxel_grid(grid))
        forbidden = forbidden_directions(request, scene)
        if forbidden:
            region = ForbiddenDirections(
                region, scene, forbidden, float(request.forbidden_half_angle)
            )
        result = self._cbs.solve(scene, region, deadline)
        response.error_code = mapf_code(result.status)
        response.expansions = result.low_level_expansions
        if result:
            response.paths = [mapf_path_to_msg(p) for p in sorted(result.paths, key=_id)]
        else:
            which = f', object {result.failed_agent}' if result.failed_agent is not None else ''
            response.error_message = f'plan_mapf{which}: {result.status.value}: {result.message}'


def forbidden_directions(request: PlanMapf.Request, scene: Scene) -> dict[int, list[float]]:
    """The request's forbidden directions of motion (rad) per movable object id.

    Raises:
        MessageError: arrays of different lengths, a non-finite direction, an id that is not a
            movable object of the scene, or a half angle outside (0, π] with directions given.
    """
    ids = [int(i) for i in request.forbidden_object_ids]
    directions = [float(d) for d in request.forbidden_directions]
    if len(ids) != len(directions):
        raise MessageError(
            field='forbidden_directions',
            reason=f'has {len(directions)} values for {len(ids)} forbidden_object_ids',
        )
    forbidden: dict[int, list[float]] = {}
    for index, (object_id, direction) in enumerate(zip(ids, directions, strict=True)):
        if object_id not in scene or not scene[object_id].is_movable:
            raise MessageError(
                field=f'forbidden_object_ids[{index}]',
                reason=f'object {object_id} is not a movable object of the scene',
            )
        if not math.isfinite(direction):
            raise MessageError(
                field=f'forbidden_directions[{index}]', reason=f'must be finite, got {direction}'
            )
        forbidden.setdefault(object_id, []).append(direction)
    half_angle = float(request.forbidden_half_angle)
    if forbidden and not 0 < half_angle <= math.pi:
        raise MessageError(
            field='forbidden_half_angle', reason=f'must be in (0, π] rad, got {half_angle}'
        )
    return forbidden


def _id(path: AgentPath) -> int:
    return path.agent_id


def main(args: list[str] | None = None) -> int:
    """Run the mapf_planner node until SIGINT."""
    return run_node(MapfPlannerNode, 'mapf_planner', args)


if __name__ == '__main__':
    raise SystemExit(main())
