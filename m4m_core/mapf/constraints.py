"""CBS constraints and conflicts: frozen, hashable values (paper §IV-A; docs/reference.md §5.3).

Time steps: a vertex/pose constraint at t restricts the agent's location at t; an edge/swept
constraint at t restricts its motion from t to t + 1. An agent whose path has ended stays at its
final location, so a constraint at a time after the path's end restricts that location too.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from m4m_core.geometry import Pose
from m4m_core.mapf.problem import Location


@dataclass(frozen=True, slots=True)
class VertexConstraint:
    """Agent `agent` must not be at `location` at time step `t`."""

    agent: int
    location: Location
    t: int


@dataclass(frozen=True, slots=True)
class EdgeConstraint:
    """Agent `agent` must not move from `source` (at t) to `target` (at t + 1)."""

    agent: int
    source: Location
    target: Location
    t: int


@dataclass(frozen=True, slots=True)
class PoseConstraint:
    """Agent `agent` must not collide at time `t` with `other_agent` placed at `other_pose`.

    The reference's geometric constraint. With `other_at_start` (the other agent's pose is on
    its start cell) the constraint does not bind while `agent` is on its own start cell, as
    contact between two agents both at their start cells is never a conflict.
    """

    agent: int
    other_agent: int
    t: int
    other_pose: Pose
    other_at_start: bool = False


@dataclass(frozen=True, slots=True)
class SweptPoseConstraint:
    """Agent `agent` must not collide with `other_agent` halfway between t and t + 1.

    The agent's midpoint pose of that step is tested against `other_pose`, the other agent's
    midpoint pose. With `other_at_start` (the other agent is on its start cell at t and t + 1)
    it does not bind while `agent` too stays on its start cell at t and t + 1.
    """

    agent: int
    other_agent: int
    t: int
    other_pose: Pose
    other_at_start: bool = False


Constraint = VertexConstraint | EdgeConstraint | PoseConstraint | SweptPoseConstraint


class ConflictKind(enum.Enum):
    """Where two agents collide."""

    VERTEX = 'vertex'
    """At time step t (both at their poses of time t)."""
    SWEPT = 'swept'
    """During the step from t to t + 1 (their midpoint poses collide)."""


@dataclass(frozen=True, slots=True)
class Conflict:
    """A collision between two agents' paths.

    Attributes:
        kind: at a time step, or during a step.
        agent_a: first agent (the lower position in problem order).
        agent_b: second agent.
        t: the time step (for SWEPT: the step starts at t and ends at t + 1).
        source_a: agent a's location at t (for SWEPT), else equal to `target_a`.
        target_a: agent a's location at t (VERTEX) or t + 1 (SWEPT).
        source_b: as `source_a`, for agent b.
        target_b: as `target_a`, for agent b.
    """

    kind: ConflictKind
    agent_a: int
    agent_b: int
    t: int
    source_a: Location
    target_a: Location
    source_b: Location
    target_b: Location
