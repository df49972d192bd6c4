"""Errors of the MAPF abstraction (paper §IV-A)."""

from __future__ import annotations

from m4m_core.errors import M4MError


class MapfError(M4MError):
    """Base class of the MAPF errors."""


class InvalidProblemError(MapfError, ValueError):
    """A MAPF problem is malformed (duplicate agent ids, bad numbers, ...)."""


class InvalidSolutionError(MapfError):
    """A set of MAPF paths breaks a rule of the abstraction.

    Attributes:
        reason: what is wrong, in words.
        agent_id: the agent whose path breaks the rule.
        time_step: the time step at which it happens (for a swept conflict, the step the
            motion starts at, i.e. the motion from ``time_step`` to ``time_step + 1``).
        other_agent_id: the other agent of a conflict, else None.
    """

    def __init__(
        self, reason: str, *, agent_id: int, time_step: int, other_agent_id: int | None = None
    ) -> None:
        self.reason = reason
        self.agent_id = agent_id
        self.time_step = time_step
        self.other_agent_id = other_agent_id
        other = '' if other_agent_id is None else f' and agent {other_agent_id}'
        super().__init__(f'agent {agent_id}{other} at time step {time_step}: {reason}')
