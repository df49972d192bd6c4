"""The core's status enums as the error codes of the ROS interfaces, in one place.

`m4m_core.planning.status.PlanningStatus` holds the codes themselves (``int(status)`` is the
code, see ``m4m_msgs_py/README.md``); `m4m_core.mapf.cbs.MapfStatus` names its outcomes by
string, and `mapf_code` gives their codes. Every node reports its stage's outcome through these
functions, so a status has one code wherever it appears.
"""

from __future__ import annotations

from m4m_msgs.srv import PlanMapf

from m4m_core.mapf.cbs import MapfStatus
from m4m_core.planning.status import PlanningStatus

_MAPF_CODES = {
    MapfStatus.SUCCESS: PlanMapf.Response.SUCCESS,
    MapfStatus.TIMEOUT: PlanMapf.Response.TIMEOUT,
    MapfStatus.NO_SOLUTION: PlanMapf.Response.MAPF_FAILED,
    MapfStatus.INVALID_INPUT: PlanMapf.Response.INVALID_INPUT,
}


_MAPF_STATUSES = {code: status for status, code in _MAPF_CODES.items()}


def planning_code(status: PlanningStatus) -> int:
    """The error code of a planning status; a joint planner's NO_PATH is NO_RETRIEVAL_PATH."""
    if status is PlanningStatus.NO_PATH:
        return int(PlanningStatus.NO_RETRIEVAL_PATH)
    return int(status)


def mapf_code(status: MapfStatus) -> int:
    """The error code of a CBS outcome (NO_SOLUTION is MAPF_FAILED)."""
    return int(_MAPF_CODES[status])


def planning_status(code: int, otherwise: PlanningStatus) -> PlanningStatus:
    """The planning status of an error code; ``otherwise`` for a code that is not one.

    Args:
        code: a response's ``error_code``.
        otherwise: the status of a system error (e.g. INTERNAL_ERROR) or an unknown code.
    """
    try:
        return PlanningStatus(code)
    except ValueError:
        return otherwise


def mapf_status(code: int) -> MapfStatus:
    """The CBS outcome of a ``PlanMapf`` error code (a system error counts as NO_SOLUTION)."""
    return _MAPF_STATUSES.get(code, MapfStatus.NO_SOLUTION)
