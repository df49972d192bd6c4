"""Scripted arm motions: the tool along straight lines by IK, timed into trajectories.

The simulation benchmark (``m4m bench-sim``), the demo and the simulator tests drive the arm with
these instead of planned motions. Lengths in metres, angles in radians, times in seconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from m4m_core.geometry import Pose, Vector3
from m4m_core.plan.model import JointTrajectory
from m4m_core.robot.ik import IKSolver
from m4m_core.robot.pr2 import ARM_LIMITS, HOME_ARM_POSITIONS, TOOL_FRAME
from m4m_core.sim.errors import SweepError

PUSH_HEIGHT = 0.85
"""Height of the tool frame during the benchmark sweep, metres."""
LANE_START_X = 0.47
"""Tool x at the start of the sweep (just inside the shelf opening), metres."""
LANE_END_X = 0.65
"""Tool x at the end of the sweep, metres."""

_CONTINUOUS = np.array([limit.continuous for limit in ARM_LIMITS])


def tool_line(
    start: Vector3,
    end: Vector3,
    *,
    seed_q: Sequence[float],
    rng: np.random.Generator,
    pitch: float = 0.0,
    yaw: float = 0.0,
    spacing: float = 0.01,
) -> list[tuple[float, ...]]:
    """Arm configurations moving the tool frame along a straight line at fixed orientation.

    Each waypoint is solved with `IKSolver` seeded by the previous one; continuous joints are
    unwrapped so that consecutive configurations are close.

    Args:
        start: first tool position, metres.
        end: last tool position, metres.
        seed_q: configuration to seed the first solve with (radians, `ARM_JOINTS` order).
        rng: random source of the IK restarts.
        pitch: tool pitch in radians (positive points the tool down).
        yaw: tool yaw in radians.
        spacing: largest distance between consecutive waypoints, metres (> 0).

    Raises:
        SweepError: a waypoint has no IK solution.
    """
    solver = IKSolver()
    count = max(1, math.ceil(math.dist(start, end) / spacing))
    previous = np.asarray(seed_q, dtype=np.float64)
    configurations: list[tuple[float, ...]] = []
    for i in range(count + 1):
        point = np.asarray(start) + (np.asarray(end) - np.asarray(start)) * (i / count)
        target = Pose.from_xyz_rpy(point[0], point[1], point[2], 0.0, pitch, yaw)
        result = solver.solve(target, rng, TOOL_FRAME, seed_q=previous)
        if result.best is None:
            msg = f'no IK solution for the tool at {np.round(point, 3).tolist()}'
            raise SweepError(msg)
        q = np.asarray(result.best.positions)
        turns = np.round((q - previous) / (2 * math.pi))
        q = np.where(_CONTINUOUS, q - 2 * math.pi * turns, q)
        configurations.append(tuple(float(v) for v in q))
        previous = q
    return configurations


def timed_trajectory(
    configurations: Sequence[Sequence[float]], durations: Sequence[float]
) -> JointTrajectory:
    """A trajectory through configurations with the given segment durations (seconds)."""
    times = [0.0]
    for duration in durations:
        times.append(times[-1] + duration)
    return JointTrajectory.from_arrays(times, configurations)


def sweep_push(
    lane_y: float, *, speed: float, rng: np.random.Generator, approach_duration: float = 1.5
) -> JointTrajectory:
    """Home, approach to the lane start, tool straight into the shelf and back, home again.

    Args:
        lane_y: y of the tool line, metres.
        speed: tool speed along the line, m/s (> 0).
        rng: random source of the IK restarts.
        approach_duration: duration of the joint-space moves from and to home, seconds.
    """
    line = tool_line(
        (LANE_START_X, lane_y, PUSH_HEIGHT),
        (LANE_END_X, lane_y, PUSH_HEIGHT),
        seed_q=HOME_ARM_POSITIONS,
        rng=rng,
    )
    segment = abs(LANE_END_X - LANE_START_X) / (len(line) - 1) / speed
    configurations = [HOME_ARM_POSITIONS, *line, *reversed(line[:-1]), HOME_ARM_POSITIONS]
    durations = [approach_duration] + [segment] * (2 * len(line) - 2) + [approach_duration]
    return timed_trajectory(configurations, durations)
