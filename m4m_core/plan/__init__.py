"""Plans: the ordered arm trajectories (pushes, then the retrieval) and their JSON files."""

from m4m_core.plan.errors import PlanError
from m4m_core.plan.io import plan_from_json, plan_to_json, read_plan, write_plan
from m4m_core.plan.model import (
    JointTrajectory,
    Plan,
    PlanStep,
    StepKind,
    TrajectoryPoint,
)

__all__ = [
    'JointTrajectory',
    'Plan',
    'PlanError',
    'PlanStep',
    'StepKind',
    'TrajectoryPoint',
    'plan_from_json',
    'plan_to_json',
    'read_plan',
    'write_plan',
]
