"""Errors raised for bad scenes."""

from __future__ import annotations

from m4m_core.errors import M4MError


class SceneError(M4MError, ValueError):
    """A scene (or scene file) that is malformed or physically invalid.

    The message always names where the problem is and why, as
    ``<source>:<location>: <reason>``; the parts are kept as attributes for callers that
    report them separately (the ROS nodes answer with them).

    Attributes:
        source: the file or stream the scene came from ('' for an in-memory scene).
        location: the line, field or object the problem is in, e.g. ``line 7`` or
            ``object 12 field half_extents``.
        reason: what is wrong.
    """

    def __init__(self, reason: str, *, source: str = '', location: str = '') -> None:
        self.source = source
        self.location = location
        self.reason = reason
        parts = [p for p in (source, location) if p]
        prefix = ':'.join(parts)
        super().__init__(f'{prefix}: {reason}' if prefix else reason)

    def within(self, *, source: str | None = None, location: str | None = None) -> SceneError:
        """The same error with the source and/or an outer location filled in.

        Args:
            source: file name to attach if the error has none yet.
            location: outer location (e.g. a line) to prepend to the error's own.
        """
        loc = self.location
        if location:
            loc = f'{location} {loc}' if loc else location
        return SceneError(self.reason, source=self.source or (source or ''), location=loc)
