"""PyBullet simulation: the world of a scene and the PR2, constraint checks, plan validation."""

from m4m_core.sim.constraints import ConstraintOptions, Violation, ViolationKind
from m4m_core.sim.validator import (
    ExecutionOptions,
    PushOutcome,
    PushStatus,
    SimulationReport,
    SimulationStatus,
    Validator,
)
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
