"""The port every benchmarked planner implements, and the registry of the planners.

A planner plugs into the benchmark by implementing `BenchmarkAlgorithm` and registering a
factory under its name (`register_algorithm`). Factories must be picklable (a module-level
class or function, a `functools.partial` of one, or an `ImportedFactory`), because benchmark
workers are separate processes that build their own planner, simulator and PyBullet client.

Registered here: ``m4m`` and ``m4m_hat`` (paper Algorithm 1 and its CBS-once variant, §V). The
paper's baselines (``dogar``, ``selsim``, ``kpiece``, ``rrt``) are registered the same way once
they exist, e.g. ``register_algorithm('dogar', ImportedFactory('m4m_core.x.dogar:Dogar'))``.
"""

from __future__ import annotations

import enum
import functools
import importlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from m4m_core.bench.errors import UnknownAlgorithmError
from m4m_core.options import bound, check_options
from m4m_core.plan.model import Plan
from m4m_core.scene.model import Scene

SUCCESS = 'SUCCESS'
"""The status name of a successful run (as `PlanningStatus.SUCCESS.name`)."""

PAPER_ALGORITHMS: tuple[str, ...] = ('m4m', 'm4m_hat', 'dogar', 'selsim', 'kpiece', 'rrt')
"""The six algorithms of the paper's Table I, in its column order."""


@dataclass(frozen=True, slots=True)
class AlgorithmRun:
    """What a planner reports for one problem.

    Attributes:
        status: the status name (``'SUCCESS'`` for a success, else e.g. ``'TIMEOUT'``).
        planning_time: total planning time, seconds (>= 0).
        simulation_time: the part of it spent in the physics simulator, seconds (>= 0).
        pushes: pushes in the plan (>= 0).
        cbs_calls: CBS calls made (>= 0; 0 for planners without MAPF).
        failure_reason: why it failed ('' for a success).
        plan: the plan (on success the full plan; on failure possibly the partial one, or
            None).
    """

    status: str
    planning_time: float
    simulation_time: float
    pushes: int
    cbs_calls: int
    failure_reason: str = ''
    plan: Plan | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not self.status:
            msg = 'AlgorithmRun.status must be a status name, got an empty string'
            raise ValueError(msg)
        for name in ('planning_time', 'simulation_time'):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                msg = f'AlgorithmRun.{name} must be a finite number of seconds >= 0, got {value}'
                raise ValueError(msg)
        for name in ('pushes', 'cbs_calls'):
            if getattr(self, name) < 0:
                msg = f'AlgorithmRun.{name} must be >= 0, got {getattr(self, name)}'
                raise ValueError(msg)
        if self.succeeded and self.plan is None:
            msg = 'a successful AlgorithmRun must carry its plan'
            raise ValueError(msg)

    @property
    def succeeded(self) -> bool:
        """True if the planner reports a success (before the benchmark's replay check)."""
        return self.status == SUCCESS


class BaselineResult(Protocol):
    """What `baseline_run` reads from the result of a baseline (Dogar, SelSim, OMPL)."""

    @property
    def status(self) -> enum.Enum:
        """SUCCESS or why not (the member's name is the run's status)."""
        ...

    @property
    def message(self) -> str:
        """What happened, in words."""
        ...

    @property
    def plan(self) -> Plan | None:
        """The plan found, or the partial one, or None."""
        ...

    @property
    def planning_time(self) -> float:
        """Wall time of the call, seconds."""
        ...

    @property
    def simulation_time(self) -> float:
        """Wall time spent simulating, seconds."""
        ...

    @property
    def succeeded(self) -> bool:
        """True if the plan retrieves the object of interest."""
        ...


def baseline_run(result: BaselineResult, pushes: int = 0) -> AlgorithmRun:
    """The `AlgorithmRun` of a baseline's result (no CBS calls).

    Args:
        result: the baseline's result.
        pushes: pushes in its plan (>= 0).
    """
    return AlgorithmRun(
        status=result.status.name,
        planning_time=result.planning_time,
        simulation_time=result.simulation_time,
        pushes=pushes,
        cbs_calls=0,
        failure_reason='' if result.succeeded else result.message,
        plan=result.plan,
    )


class BenchmarkAlgorithm(Protocol):
    """A planner under benchmark."""

    @property
    def name(self) -> str:
        """The registered name (e.g. ``'m4m'``)."""
        ...

    def solve(self, scene: Scene, budget: float, seed: int) -> AlgorithmRun:
        """Plan the retrieval of ``scene.ooi`` within ``budget`` seconds.

        Args:
            scene: the problem.
            budget: planning time budget, seconds (> 0).
            seed: seed of all the run's randomness (>= 0).
        """
        ...


AlgorithmFactory = Callable[[], BenchmarkAlgorithm]
"""Builds a planner (called in the worker process that runs it)."""


@dataclass(frozen=True, slots=True)
class ImportedFactory:
    """A factory named by ``'package.module:attribute'``, imported when first called.

    Lets the registry name planners without importing their (heavy) modules.

    Attributes:
        target: ``'package.module:attribute'``; the attribute is called with no arguments.
    """

    target: str

    def __post_init__(self) -> None:
        module, _, attribute = self.target.partition(':')
        if not module or not attribute:
            msg = f"ImportedFactory.target must be 'package.module:attribute', got {self.target!r}"
            raise ValueError(msg)

    def __call__(self) -> BenchmarkAlgorithm:
        """Import the module and call the attribute."""
        module, _, attribute = self.target.partition(':')
        factory: AlgorithmFactory = getattr(importlib.import_module(module), attribute)
        return factory()


ALGORITHMS: dict[str, AlgorithmFactory] = {}
"""Registered factories by algorithm name (use `register_algorithm`)."""


def register_algorithm(name: str, factory: AlgorithmFactory) -> None:
    """Register (or replace) a planner under ``name``.

    Raises:
        ValueError: for an empty name or one with a comma or whitespace (names are given as
            comma-separated lists on the command line).
    """
    if not name or any(c.isspace() or c == ',' for c in name):
        msg = f'an algorithm name must be a non-empty word without commas, got {name!r}'
        raise ValueError(msg)
    ALGORITHMS[name] = factory


def resolve_algorithms(
    names: Sequence[str], registry: Mapping[str, AlgorithmFactory] | None = None
) -> dict[str, AlgorithmFactory]:
    """The factories of the named algorithms, in the given order.

    Raises:
        UnknownAlgorithmError: naming every unknown name and listing the registered ones.
    """
    registry = ALGORITHMS if registry is None else registry
    unknown = [name for name in names if name not in registry]
    if unknown:
        planned = [n for n in unknown if n in PAPER_ALGORITHMS]
        note = (
            f' ({", ".join(planned)}: paper baseline(s) not implemented/registered yet)'
            if planned
            else ''
        )
        msg = (
            f'unknown algorithm(s) {", ".join(unknown)}{note}; '
            f'available: {", ".join(sorted(registry)) or "none"}'
        )
        raise UnknownAlgorithmError(msg)
    return {name: registry[name] for name in names}


@dataclass(frozen=True, slots=True)
class M4MAlgorithm:
    """M4M or M4M-hat (`m4m_core.wiring.plan_scene`) as a `BenchmarkAlgorithm`.

    The benchmark's budget and seed replace those of ``options``; the algorithm follows
    ``name``.

    Attributes:
        name: ``'m4m'`` (paper Algorithm 1) or ``'m4m_hat'`` (CBS called once, paper §V).
        simulate_final: passed to `M4MOptions.simulate_final` (simulate the whole plan before
            accepting a retrieval).
    """

    name: str = field(default='m4m', metadata=bound(choices=('m4m', 'm4m_hat')))
    simulate_final: bool = True

    def __post_init__(self) -> None:
        check_options(self)

    def solve(self, scene: Scene, budget: float, seed: int) -> AlgorithmRun:
        """Run `plan_scene` with the project's planners."""
        # heavy: imported in the worker that runs it
        from m4m_core.planning.m4m.options import M4MOptions
        from m4m_core.wiring import plan_scene

        options = M4MOptions(
            budget=budget,
            seed=seed,
            algorithm='m4m' if self.name == 'm4m' else 'm4m_hat',
            simulate_final=self.simulate_final,
        )
        result = plan_scene(scene, options)
        stats = result.stats
        return AlgorithmRun(
            status=result.status.name,
            planning_time=stats.planning_time,
            simulation_time=stats.simulation_time,
            pushes=stats.pushes_committed,
            cbs_calls=stats.cbs_calls,
            failure_reason='' if result.succeeded else result.message,
            plan=result.plan,
        )


register_algorithm('m4m', functools.partial(M4MAlgorithm, 'm4m'))
register_algorithm('m4m_hat', functools.partial(M4MAlgorithm, 'm4m_hat'))
register_algorithm('kpiece', ImportedFactory('m4m_core.baselines.ompl_mamo:kpiece_algorithm'))
register_algorithm('rrt', ImportedFactory('m4m_core.baselines.ompl_mamo:rrt_algorithm'))
register_algorithm('dogar', ImportedFactory('m4m_core.baselines.dogar:dogar_algorithm'))
register_algorithm('selsim', ImportedFactory('m4m_core.baselines.selsim:selsim_algorithm'))
