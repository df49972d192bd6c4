"""M4M-hat (paper §V): CBS once, pushes along its first paths, the retrieval after every push.

An object already pushed is pushed from where it is toward its first MAPF goal, and skipped
once it is outside the NGR.
"""

from __future__ import annotations

import math

from m4m_core.mapf.cbs import MapfResult
from m4m_core.mapf.ports import GoalRegion
from m4m_core.planning.m4m.ports import XY
from m4m_core.planning.m4m.results import M4MResult
from m4m_core.planning.m4m.run import (
    Run,
    agent_path_xy,
    final_retrieval,
    mapf_failure,
    moving_objects,
)
from m4m_core.planning.status import PlanningStatus


def m4m_hat_loop(run: Run, goal_region: GoalRegion, every_id: frozenset[int]) -> M4MResult:
    """M4M-hat from π̂'s NGR: CBS once, then pushes along its paths (module docstring)."""
    final = final_retrieval(run, every_id)
    if final is not None:
        return run.result(PlanningStatus.SUCCESS, 'retrieval found', final)
    if run.deadline.expired or run.out_of_time:
        return run.timeout('PlanRetrieval(O_I ∪ O_M)')
    mapf = run.cbs(goal_region)
    if not mapf:
        return mapf_failure(run, mapf)
    if not mapf.moved_agents:
        message = (
            f'stage PlanRetrieval(O_I ∪ O_M), object {run.scene.ooi_id} (OoI): CBS moves no '
            f'object but no retrieval avoids them; {run.last_failure}'
        )
        return run.result(PlanningStatus.NO_RETRIEVAL_PATH, message)
    pushed: set[int] = set()
    while not (run.deadline.expired or run.out_of_time):
        run.counts['iterations'] += 1
        for object_id in moving_objects(run, mapf):
            if run.deadline.expired or run.out_of_time:
                break
            path = _hat_path(run, mapf, object_id, pushed, goal_region)
            if path is None or not run.try_push(object_id, path):
                continue
            pushed.add(object_id)
            final = final_retrieval(run, every_id)
            if final is not None:
                return run.result(PlanningStatus.SUCCESS, 'retrieval found', final)
            if run.out_of_time:
                return run.timeout('final simulation')
    return run.timeout('M4M-hat loop')


def _hat_path(
    run: Run, mapf: MapfResult, object_id: int, pushed: set[int], goal_region: GoalRegion
) -> list[XY] | None:
    """The first CBS path, or for an object already pushed: from where it is to its goal."""
    if object_id not in pushed:
        return agent_path_xy(mapf, object_id)
    pose = run.scene[object_id].pose
    if goal_region.is_outside(object_id, pose):
        return None
    goal = mapf.path(object_id).final_pose.position
    here = (pose.position[0], pose.position[1])
    if math.dist(here, goal[:2]) < 0.01:
        return None
    return [here, (goal[0], goal[1])]
