"""OMPL glue of the baselines: the state space, motion validator, goal and KPIECE1 projection.

An OMPL state is the 7 joint positions plus one real dimension holding a row id of the tree
table of `m4m_core.baselines.ompl_mamo_search.MamoSteering`, scaled by `ID_SCALE`; the
motion validator steers and writes the new row into the state, the goal defers to
`MamoGoal`, and KPIECE1 projects a state on the tool frame's xyz (docs/reference.md §8.1).
OMPL's bindings are untyped, so the subclasses here derive from `Any`.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from m4m_core.baselines.ompl_mamo_search import MAX_ROWS, MamoGoal, MamoSteering
from m4m_core.baselines.ompl_mamo_types import DOF, FloatArray, OmplMamoOptions, OmplMamoPorts
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import ForwardKinematics
from m4m_core.robot.pr2 import GRASP_FRAME, TOOL_FRAME

ID_SCALE = 2.0**-30
"""Value of one row id in the extra state dimension (ids below 2**24 stay under 2**-6)."""


def _row_of(state: Any) -> int:
    return round(float(state[DOF]) / ID_SCALE)


def _joints_of(state: Any) -> FloatArray:
    return np.array([state[i] for i in range(DOF)], dtype=np.float64)


def _write(state: Any, q: FloatArray, row: int) -> None:
    for i in range(DOF):
        state[i] = float(q[i])
    state[DOF] = row * ID_SCALE


class _MotionValidator(ob.MotionValidator):  # type: ignore[misc]  # OMPL's bindings are untyped, so the base class is Any
    """OMPL motion validator over `MamoSteering`: writes the steered state into `s2`."""

    def __init__(self, si: Any, steering: MamoSteering) -> None:
        super().__init__(si)
        self.steering = steering

    def checkMotion(self, s1: Any, s2: Any, *last_valid: Any) -> bool:  # noqa: N802
        row = self.steering.steer(_row_of(s1), _joints_of(s2))
        if row is None:
            return False
        _write(s2, self.steering.rows[row].q, row)
        return True


class _Goal(ob.GoalSampleableRegion):  # type: ignore[misc]  # OMPL's bindings are untyped, so the base class is Any
    """OMPL goal over `MamoGoal` (threshold 0: distance 0 means goal)."""

    def __init__(self, si: Any, goal: MamoGoal) -> None:
        super().__init__(si)
        self.setThreshold(0.0)
        self.goal = goal

    def distanceGoal(self, state: Any) -> float:  # noqa: N802
        if self.goal.satisfied(_row_of(state)):
            return 0.0
        frame = self.goal.ports.kinematics.fk(_joints_of(state), GRASP_FRAME)
        return 1.0 + min(
            math.dist(frame[:3, 3], tail.pregrasp_pose.position) for tail in self.goal.tails
        )

    def isSatisfied(self, state: Any, *distance: Any) -> bool:  # noqa: N802
        return self.goal.satisfied(_row_of(state))

    def sampleGoal(self, state: Any) -> None:  # noqa: N802
        _write(state, self.goal.sample(), 0)

    def maxSampleCount(self) -> int:  # noqa: N802
        return len(self.goal.tails)


class _EndEffectorProjection(ob.ProjectionEvaluator):  # type: ignore[misc]  # OMPL's bindings are untyped, so the base class is Any
    """KPIECE1's projection: the tool frame's xyz (docs/reference.md §8.1)."""

    def __init__(self, space: Any, kinematics: ForwardKinematics) -> None:
        super().__init__(space)
        self.kinematics = kinematics

    def getDimension(self) -> int:  # noqa: N802
        return 3

    def project(self, state: Any, projection: Any) -> None:
        position = self.kinematics.fk(_joints_of(state), TOOL_FRAME)[:3, 3]
        for i in range(3):
            projection[i] = float(position[i])


def _state_space(space: JointSpace) -> Any:
    ompl_space = ob.RealVectorStateSpace(DOF + 1)
    bounds = ob.RealVectorBounds(DOF + 1)
    for i in range(DOF):
        bounds.setLow(i, space.lower[i])
        bounds.setHigh(i, space.upper[i])
    bounds.setLow(DOF, 0.0)
    bounds.setHigh(DOF, MAX_ROWS * ID_SCALE)
    ompl_space.setBounds(bounds)
    return ompl_space


@contextlib.contextmanager
def ompl_logging(name: str) -> Iterator[None]:
    """Set OMPL's console log level to `name` (an `ompl.util.LogLevel` name) for a block."""
    previous = ou.getLogLevel()
    ou.setLogLevel(getattr(ou, name))
    try:
        yield
    finally:
        ou.setLogLevel(previous)


def seed_ompl(seed: int) -> None:
    """Reseed OMPL's process-global generator (OMPL seeds must be > 0; its warning hidden)."""
    with ompl_logging('LOG_NONE'):
        ou.RNG.setSeed(seed % (2**31 - 2) + 1)


def solve_with_ompl(
    planner_name: str,
    steering: MamoSteering,
    goal: MamoGoal,
    ports: OmplMamoPorts,
    options: OmplMamoOptions,
    expired: Callable[[], bool],
) -> None:
    """Run OMPL until a goal is found or `expired` turns true."""
    space = _state_space(steering.space)
    if planner_name == 'kpiece':
        space.registerDefaultProjection(_EndEffectorProjection(space, ports.kinematics))
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda state: True)
    validator = _MotionValidator(si, steering)
    si.setMotionValidator(validator)
    si.setup()
    problem = ob.ProblemDefinition(si)
    start = si.allocState()
    _write(start, steering.rows[0].q, 0)
    problem.addStartState(start)
    ompl_goal = _Goal(si, goal)
    problem.setGoal(ompl_goal)
    planner = og.KPIECE1(si) if planner_name == 'kpiece' else og.RRT(si)
    planner.setProblemDefinition(problem)
    planner.setGoalBias(options.goal_bias)
    planner.setRange(options.range_fraction * si.getMaximumExtent())
    planner.setup()
    condition = ob.PlannerTerminationCondition(lambda: expired() or goal.solution is not None)
    planner.solve(condition)
