"""Errors raised for bad plans and plan files."""

from __future__ import annotations

from m4m_core.errors import M4MError


class PlanError(M4MError, ValueError):
    """A plan (or plan file) that is malformed.

    The message reads ``<source>:<location>: <reason>``; the parts are kept as attributes.

    Attributes:
        source: the file the plan came from ('' for an in-memory plan).
        location: where the problem is, e.g. ``step 2 point 5 field positions``.
        reason: what is wrong.
    """

    def __init__(self, reason: str, *, source: str = '', location: str = '') -> None:
        self.source = source
        self.location = location
        self.reason = reason
        prefix = ':'.join(p for p in (source, location) if p)
        super().__init__(f'{prefix}: {reason}' if prefix else reason)

    def within(self, *, source: str | None = None, location: str | None = None) -> PlanError:
        """The same error with the source and/or an outer location (e.g. ``step 2``) added."""
        loc = self.location
        if location:
            loc = f'{location} {loc}' if loc else location
        return PlanError(self.reason, source=self.source or (source or ''), location=loc)
