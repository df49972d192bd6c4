"""PyBullet simulation: the world of a scene and the PR2, constraint checks, plan validation."""

from m4m_core.sim.constraints import ConstraintOptions, Violation, ViolationKind
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.report import PushOutcome, PushStatus, SimulationReport, SimulationStatus
from m4m_core.sim.validator import Validator
from m4m_core.sim.world import SimWorld

__all__ = [
    'ConstraintOptions',
    'ExecutionOptions',
    'PushOutcome',
    'PushStatus',
    'SimWorld',
    'SimulationReport',
    'SimulationStatus',
    'Validator',
    'Violation',
    'ViolationKind',
]
