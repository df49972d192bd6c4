"""The base of every exception the m4m packages raise, and the errors of `m4m_core.options`."""

from __future__ import annotations


class M4MError(Exception):
    """Base class of the project's exceptions.

    Each project exception also keeps its built-in base (e.g. ``ValueError``), so callers'
    ``except ValueError`` still catch it.
    """


class OptionsError(M4MError, ValueError):
    """An options dataclass field outside the bounds declared in its metadata."""
