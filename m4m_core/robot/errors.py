"""Errors of the robot description."""

from __future__ import annotations

from m4m_core.errors import M4MError


class UrdfError(M4MError, ValueError):
    """A robot description that cannot be used, with the file and element at fault."""

    def __init__(self, reason: str, source: str) -> None:
        super().__init__(f'{source}: {reason}')
        self.reason = reason
        self.source = source
