"""Outcome codes shared by the planning stages (grasps, joint planning, retrieval, M4M loop)."""

from __future__ import annotations

import enum


class PlanningStatus(enum.IntEnum):
    """Why a planning call ended.

    The values are the error codes of the ROS interfaces (``m4m_msgs``), value for value: a
    status crosses a process boundary as ``int(status)`` and comes back as
    ``PlanningStatus(code)``. Stages that need more outcomes add members here, with the code
    the messages declare for them.
    """

    SUCCESS = 0
    """A valid result was produced."""
    TIMEOUT = 101
    """The time budget ran out first."""
    NO_GRASP = 102
    """No collision-free, reachable grasp (with pre-grasp and lift) was found."""
    NO_RETRIEVAL_PATH = 103
    """Grasps exist but no collision-free approach or extraction motion was found."""
    MAPF_FAILED = 104
    """The abstract multi-agent pathfinding problem had no solution within its limits."""
    NO_PATH = 107
    """A joint-space query has no path within the planner's limits (iterations, not time); a
    stage inside a retrieval, reported by the nodes as NO_RETRIEVAL_PATH."""
    INVALID_INPUT = 201
    """The request itself is unusable (e.g. a start state in collision or out of limits)."""
