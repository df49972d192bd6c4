"""How the push-based baselines (Dogar, SelSim) end: one status enum for both."""

from __future__ import annotations

import enum

from m4m_core.planning.status import PlanningStatus


class BaselineStatus(enum.IntEnum):
    """Why `plan_dogar` or `plan_selsim` ended."""

    SUCCESS = 0
    """A plan that replays in simulation with every object was found."""
    TIMEOUT = 1
    """The budget ran out first."""
    NO_GRASP = 2
    """The retrieval planner found no usable grasp."""
    NO_RETRIEVAL_PATH = 3
    """The retrieval planner found grasps but no collision-free motion."""
    INVALID_INPUT = 4
    """The retrieval planner rejected the request (e.g. a start state in collision)."""
    FAILED = 5
    """The search ended without a plan for another reason (named in the message)."""


RETRIEVAL_FAILURES = {
    PlanningStatus.NO_GRASP: BaselineStatus.NO_GRASP,
    PlanningStatus.NO_RETRIEVAL_PATH: BaselineStatus.NO_RETRIEVAL_PATH,
    PlanningStatus.INVALID_INPUT: BaselineStatus.INVALID_INPUT,
}
"""A failed retrieval's status as the baseline's (others count as NO_RETRIEVAL_PATH)."""
