"""Outcome codes shared by the planning stages (grasps, joint planning, retrieval, M4M loop)."""

from __future__ import annotations

import enum


class PlanningStatus(enum.IntEnum):
    """Why a planning call ended.

    Values are stable integers so they can cross a process boundary (a ROS message field);
    stages that need more outcomes add members here.
    """

    SUCCESS = 0
    """A valid result was produced."""
    TIMEOUT = 1
    """The time budget ran out first."""
    NO_GRASP = 2
    """No collision-free, reachable grasp (with pre-grasp and lift) was found."""
    NO_RETRIEVAL_PATH = 3
    """Grasps exist but no collision-free approach or extraction motion was found."""
    MAPF_FAILED = 4
    """The abstract multi-agent pathfinding problem had no solution within its limits."""
    INVALID_INPUT = 5
    """The request itself is unusable (e.g. a start state in collision or out of limits)."""
    NO_PATH = 6
    """A joint-space query has no path within the planner's limits (iterations, not time)."""
