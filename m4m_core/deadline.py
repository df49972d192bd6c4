"""A time budget shared by every stage of a planning request."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from m4m_core.errors import M4MError


class DeadlineExpired(M4MError):  # noqa: N818 - reads as a state, like TimeoutError's cousins
    """Raised by `Deadline.check` once the budget is spent."""


@dataclass(frozen=True, slots=True)
class Deadline:
    """A point in monotonic time by which work must finish.

    One deadline is created per request and passed down, so every stage spends from the same
    budget (MAPF, push planning, simulation, retrieval planning).

    Attributes:
        budget: the whole budget in seconds (>= 0; ``inf`` for none).
        start: `time.monotonic()` when the budget started, in seconds.
    """

    budget: float
    start: float = field(default_factory=time.monotonic)

    def __post_init__(self) -> None:
        if not self.budget >= 0:
            msg = f'a time budget must be >= 0 s, got {self.budget}'
            raise ValueError(msg)

    @property
    def elapsed(self) -> float:
        """Seconds since the start."""
        return time.monotonic() - self.start

    @property
    def remaining(self) -> float:
        """Seconds left (never negative)."""
        return max(0.0, self.budget - self.elapsed)

    @property
    def expired(self) -> bool:
        """True once the budget is spent."""
        return self.elapsed >= self.budget

    def check(self) -> None:
        """Raise `DeadlineExpired` if the budget is spent."""
        if self.expired:
            msg = f'time budget of {self.budget:.3f} s exhausted'
            raise DeadlineExpired(msg)

    def sub(self, seconds: float) -> Deadline:
        """A deadline of at most `seconds` from now that never outlives this one."""
        now = time.monotonic()
        return Deadline(max(0.0, min(seconds, self.budget - (now - self.start))), now)
