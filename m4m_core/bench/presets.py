"""Named benchmark configurations: ``quick`` (a smoke run) and ``paper`` (Table I, paper §V)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from m4m_core.bench.algorithms import PAPER_ALGORITHMS
from m4m_core.scene.library import REFERENCE_LEVELS, reference_scene_ids


@dataclass(frozen=True, slots=True)
class BenchmarkPreset:
    """What to run: algorithms × the first problems of each level × seeds, with a budget.

    Attributes:
        name: the preset name.
        algorithms: registered algorithm names, in table column order.
        levels: numbers of movables of the levels (0, 5, 10, 15; paper levels 1-3 = 5, 10, 15).
        problems_per_level: the first N ids of each level (1..100).
        budget: planning time budget per run, seconds (> 0; the paper used 120).
        seeds: seeds of the runs (each >= 0, at least one).
    """

    name: str
    algorithms: tuple[str, ...]
    levels: tuple[int, ...]
    problems_per_level: int
    budget: float
    seeds: tuple[int, ...]

    def __post_init__(self) -> None:
        if not self.algorithms:
            msg = f'preset {self.name}: algorithms must not be empty'
            raise ValueError(msg)
        bad_levels = [level for level in self.levels if level not in REFERENCE_LEVELS]
        if not self.levels or bad_levels:
            msg = (
                f'preset {self.name}: levels must be some of {REFERENCE_LEVELS}, got {self.levels}'
            )
            raise ValueError(msg)
        if not 1 <= self.problems_per_level <= 100:
            msg = (
                f'preset {self.name}: problems_per_level must be in 1..100, '
                f'got {self.problems_per_level}'
            )
            raise ValueError(msg)
        if not (self.budget > 0 and math.isfinite(self.budget)):
            msg = f'preset {self.name}: budget must be finite seconds > 0, got {self.budget}'
            raise ValueError(msg)
        if not self.seeds or any(seed < 0 for seed in self.seeds):
            msg = f'preset {self.name}: seeds must be one or more integers >= 0, got {self.seeds}'
            raise ValueError(msg)

    def problem_ids(self) -> tuple[str, ...]:
        """The first `problems_per_level` ids of each level, level by level."""
        return tuple(
            problem
            for level in self.levels
            for problem in reference_scene_ids(level)[: self.problems_per_level]
        )


PAPER_LEVELS: tuple[int, ...] = (5, 10, 15)
"""The paper's levels 1, 2, 3 (5, 10, 15 movable objects)."""

PRESETS: dict[str, BenchmarkPreset] = {
    'quick': BenchmarkPreset('quick', PAPER_ALGORITHMS, PAPER_LEVELS, 10, 60.0, (0,)),
    'paper': BenchmarkPreset('paper', PAPER_ALGORITHMS, PAPER_LEVELS, 100, 120.0, (0,)),
}
"""The named presets: ``quick`` (10 problems a level, 60 s) and ``paper`` (100, 120 s)."""
