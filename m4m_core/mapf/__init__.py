"""MAPF abstraction for manipulation and Conflict-Based Search (paper §IV-A).

Agents are the movable objects; they move on a 1 cm grid of the shelf plane and must all end
outside the negative goal region (NGR) without colliding with each other in 3-D. `solve` runs
CBS through two ports (`CollisionModel`, `GoalRegion`); `m4m_core.mapf.prioritised` is the
fallback for when CBS reaches its limits (our addition); `validate_solution` checks a solution
independently of either search.
"""

from m4m_core.mapf.cbs import MapfResult, MapfStatus, solve
from m4m_core.mapf.constraints import (
    Conflict,
    ConflictKind,
    Constraint,
    EdgeConstraint,
    PoseConstraint,
    SweptPoseConstraint,
    VertexConstraint,
)
from m4m_core.mapf.errors import InvalidProblemError, InvalidSolutionError, MapfError
from m4m_core.mapf.options import CbsOptions, ConstraintKind
from m4m_core.mapf.ports import CollisionModel, GoalRegion
from m4m_core.mapf.problem import (
    FLOOR_BOUNDS,
    GRID_RESOLUTION,
    START,
    Agent,
    AgentPath,
    Cell,
    FloorBounds,
    Location,
    MapfProblem,
    cell_centre,
    cell_of,
)
from m4m_core.mapf.validator import validate_solution

__all__ = [
    'FLOOR_BOUNDS',
    'GRID_RESOLUTION',
    'START',
    'Agent',
    'AgentPath',
    'CbsOptions',
    'Cell',
    'CollisionModel',
    'Conflict',
    'ConflictKind',
    'Constraint',
    'ConstraintKind',
    'EdgeConstraint',
    'FloorBounds',
    'GoalRegion',
    'InvalidProblemError',
    'InvalidSolutionError',
    'Location',
    'MapfError',
    'MapfProblem',
    'MapfResult',
    'MapfStatus',
    'PoseConstraint',
    'SweptPoseConstraint',
    'VertexConstraint',
    'cell_centre',
    'cell_of',
    'solve',
    'validate_solution',
]
