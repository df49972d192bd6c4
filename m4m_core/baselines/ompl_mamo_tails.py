"""Grasp tails of the OMPL baselines: the pre-grasp → grasp → lift → retreat end of a plan.

The tails come from the retrieval planner with the immovables as obstacles, before sampling
starts (paper §V, docs/reference.md §8.1); their pre-grasp poses are the goal poses of the
search and their first states the sampled goal states. Joint states are in radians, durations
in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from m4m_core.baselines.ompl_mamo_types import (
    FloatArray,
    OmplMamoOptions,
    OmplMamoPorts,
    joint_space,
)
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory
from m4m_core.planning.status import PlanningStatus
from m4m_core.robot.pr2 import ARM_LIMITS, HOME_ARM_POSITIONS
from m4m_core.scene.model import Scene


@dataclass(frozen=True, slots=True)
class GraspTail:
    """The end of every candidate plan for one grasp: pre-grasp → grasp → lift → retreat.

    Attributes:
        pregrasp_pose: grasp-frame pose at the pre-grasp (the goal pose).
        positions: (N, 7) joint states, the pre-grasp state first, rad.
        durations: (N-1,) segment durations, seconds.
        grasp_index: row at which the gripper opens (closes at the next row).
    """

    pregrasp_pose: Pose
    positions: tuple[tuple[float, ...], ...]
    durations: tuple[float, ...]
    grasp_index: int

    @property
    def start(self) -> FloatArray:
        """(7,) pre-grasp joint state, rad."""
        return np.asarray(self.positions[0], dtype=np.float64)


def grasp_tail_from_retrieval(
    trajectory: JointTrajectory, grasp_index: int, q_pregrasp: FloatArray, pregrasp_pose: Pose
) -> GraspTail | None:
    """The part of a retrieval trajectory from its pre-grasp state on, or None if not found.

    Continuous joints are shifted by a multiple of 2π so the tail starts within [-π, π].
    """
    rows = np.array([trajectory.arm_positions(k) for k in range(len(trajectory.points))])
    times = np.array([p.time_from_start for p in trajectory.points])
    continuous = np.array([lim.continuous for lim in ARM_LIMITS])
    gap = rows[: grasp_index + 1] - q_pregrasp
    gap[:, continuous] = np.mod(gap[:, continuous] + math.pi, 2 * math.pi) - math.pi
    distances = np.max(np.abs(gap), axis=1)
    start = int(np.argmin(distances))
    if distances[start] > 1e-6:
        return None
    tail = rows[start:].copy()
    shift = np.where(continuous, 2 * math.pi * np.round(tail[0] / (2 * math.pi)), 0.0)
    tail -= shift
    return GraspTail(
        pregrasp_pose=pregrasp_pose,
        positions=tuple(tuple(float(v) for v in row) for row in tail),
        durations=tuple(float(d) for d in np.diff(times[start:])),
        grasp_index=grasp_index - start,
    )


def compute_tails(
    scene: Scene,
    ports: OmplMamoPorts,
    options: OmplMamoOptions,
    deadline: Deadline,
    rng: np.random.Generator,
) -> tuple[list[GraspTail], str]:
    """Up to `grasp_tails` tails, and the last retrieval message (why there are none)."""
    tails: list[GraspTail] = []
    message = ''
    immovables = frozenset(o.id for o in scene.immovables)
    home = np.asarray(HOME_ARM_POSITIONS, dtype=np.float64)
    budget = deadline.sub(min(options.grasp_time, options.grasp_time_fraction * deadline.budget))
    while len(tails) < options.grasp_tails and not budget.expired:
        result = ports.tails.plan_retrieval(scene, immovables, home, budget, rng)
        message = str(result.message)
        if result.status is not PlanningStatus.SUCCESS:
            if result.status is PlanningStatus.NO_GRASP:
                break
            continue
        grasp = result.grasp
        tail = grasp_tail_from_retrieval(
            result.trajectory, result.grasp_index, grasp.q_pregrasp, grasp.pregrasp_pose
        )
        if tail is not None and joint_space().within_limits(tail.start):
            tails.append(tail)
    return tails, message
