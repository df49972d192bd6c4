"""Errors raised by the simulation helpers."""

from __future__ import annotations

from m4m_core.errors import M4MError


class SweepError(M4MError, RuntimeError):
    """No inverse-kinematics solution along a requested tool line."""
