"""Named benchmark configurations: ``quick`` (a smoke run) and ``paper`` (Table I, paper §V)."""

from __future__ import annotations

from dataclasses import dataclass, field

from m4m_core.bench.algorithms import PAPER_ALGORITHMS
from m4m_core.options import bound, check_options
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
    algorithms: tuple[str, ...] = field(metadata=bound(min_length=1))
    levels: tuple[int, ...] = field(metadata=bound(choices=REFERENCE_LEVELS, min_length=1))
    problems_per_level: int = field(metadata=bound(min=1, max=100))
    budget: float = field(metadata=bound(unit='s', min=0.0, min_exclusive=True))
    seeds: tuple[int, ...] = field(metadata=bound(min=0, min_length=1))

    def __post_init__(self) -> None:
        check_options(self)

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
