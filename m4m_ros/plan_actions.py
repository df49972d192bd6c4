"""The executor's plan checks and the actions a plan step runs as (m4m_ros/nodes/executor.py).

`validate_plan` turns an ``ExecutePlan`` goal into a core plan (or an `ExecutionError` with the
result code); a step runs as a sequence of `ArmMove`, `GripperMove` and `Wait` actions.
"""

from __future__ import annotations

from dataclasses import dataclass

from m4m_msgs.action import ExecutePlan
from m4m_msgs.msg import Plan as PlanMsg

from m4m_core.errors import M4MError
from m4m_core.plan.model import JointTrajectory, Plan
from m4m_core.robot.pr2 import ARM_JOINTS
from m4m_ros.conversions import MessageError, plan_from_msg


class ExecutionError(M4MError):
    """Execution stopped; carries the ExecutePlan result code and a message."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


@dataclass(frozen=True, slots=True)
class ArmMove:
    """Follow a trajectory with the arm."""

    trajectory: JointTrajectory
    what: str


@dataclass(frozen=True, slots=True)
class GripperMove:
    """Move the fingers to a position in a duration (seconds; < 0: at the gripper speed)."""

    position: float
    duration: float
    what: str


@dataclass(frozen=True, slots=True)
class Wait:
    """Wait a duration, seconds."""

    duration: float
    what: str


Action = ArmMove | GripperMove | Wait
"""One thing a plan step does."""


def duration_of(action: Action) -> float:
    """How long an action takes, seconds (a gripper move at the gripper speed: < 0)."""
    if isinstance(action, ArmMove):
        return action.trajectory.duration
    return action.duration


def validate_plan(msg: PlanMsg) -> Plan:
    """The core plan of an ExecutePlan goal.

    Raises:
        ExecutionError: INVALID_JOINTS for joint names other than the seven arm joints,
            INVALID_PLAN for an empty plan or a malformed step, naming step, point and field.
    """
    result = ExecutePlan.Result
    if not msg.steps:
        raise ExecutionError(result.INVALID_PLAN, 'the plan has no steps')
    for index, step in enumerate(msg.steps):
        names = list(step.trajectory.joint_names)
        if sorted(names) != sorted(ARM_JOINTS):
            text = (
                f'steps[{index}].trajectory.joint_names: must be the arm joints '
                f'{list(ARM_JOINTS)} (any order, each once), got {names}'
            )
            raise ExecutionError(result.INVALID_JOINTS, text)
    try:
        return plan_from_msg(msg)
    except MessageError as err:
        raise ExecutionError(result.INVALID_PLAN, str(err)) from err
