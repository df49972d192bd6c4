"""Robust validation: a push or a plan holds only if it holds in perturbed worlds too.

The nominal scene is the world as perceived; the robot meets a slightly different one
(`m4m_core.sim.uncertainty`). With robust validation on, `PushValidation` accepts a candidate
push that is valid in the nominal world only if it also violates no constraint in at least
`Robustness.required` of the run's K perturbed worlds, each simulated after replaying the
committed pushes from that world's initial state; and a final plan only if it also replays
without violation, the object retrieved, in as many worlds. In a perturbed world only the
constraints count: how far the pushed object moves there is not judged.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import PlanStep
from m4m_core.planning.simulator_pool import PushTask, SimulatorPool
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.report import PushOutcome, PushStatus, SimulationReport
from m4m_core.sim.uncertainty import UncertaintyOptions, perturbed_worlds

Estimate = Callable[[Sequence[PlanStep]], float]
"""Expected wall time of simulating the given (not resumed) steps, seconds."""

Learn = Callable[[float, float], None]
"""Told (stepped simulated seconds, wall seconds) after each simulation."""


@dataclass(frozen=True, slots=True)
class Robustness:
    """The perturbed worlds of a run and how many must hold.

    Attributes:
        worlds: each perturbed world's initial pose of every non-shelf object (world k at
            index k - 1); the pool simulates world k as its world k.
        min_fraction: the share of the worlds in which a push or plan must hold, in (0, 1].
    """

    worlds: tuple[Mapping[int, Pose], ...]
    min_fraction: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.min_fraction <= 1.0:
            msg = f'Robustness.min_fraction must be in (0, 1], got {self.min_fraction}'
            raise ValueError(msg)

    @property
    def required(self) -> int:
        """The worlds that must hold: ceil(min_fraction * K)."""
        return math.ceil(self.min_fraction * len(self.worlds) - 1e-9)

    def push_tasks(self, task: PushTask) -> list[PushTask]:
        """The candidate of ``task`` in every perturbed world."""
        return [
            dataclasses.replace(
                task,
                world=k,
                poses=task.poses if task.committed else self.worlds[k - 1],
                min_displacement=0.0,
            )
            for k in range(1, len(self.worlds) + 1)
        ]

    def check_push(
        self,
        pool: SimulatorPool,
        task: PushTask,
        nominal: PushOutcome,
        deadline: Deadline,
        cost: tuple[Estimate, Learn, float],
    ) -> tuple[PushOutcome | None, int]:
        """A nominally valid push judged in the perturbed worlds.

        Args:
            pool: where the simulations run (side by side if it can).
            task: the candidate in the nominal world.
            nominal: its nominal outcome (valid).
            deadline: nothing starts that is not expected to end before it.
            cost: the wall-time estimate, the learner, and the time margin factor.

        Returns:
            The outcome (the nominal one, or NOT_ROBUST with one failed world's violations)
            and the simulations run; None if they would not fit in the time left.
        """
        estimate, learn, margin = cost
        tasks = self.push_tasks(task)
        expected = sum(estimate(t.steps[pool.resumable_steps(t.steps, t.world) :]) for t in tasks)
        if deadline.expired or expected / pool.parallel * margin > deadline.remaining:
            return None, 0
        if pool.parallel > 1:
            outcomes = [future.result() for future in [pool.submit(t) for t in tasks]]
        else:
            outcomes = [pool.simulate(t) for t in tasks]
        for outcome in outcomes:
            learn(outcome.simulated_time - outcome.resumed_time, outcome.wall_time)
        failed = [o for o in outcomes if o.violations]
        if len(outcomes) - len(failed) >= self.required:
            return nominal, len(outcomes)
        worst = dataclasses.replace(
            nominal, status=PushStatus.NOT_ROBUST, violations=failed[0].violations
        )
        return worst, len(outcomes)

    def check_plan(
        self,
        pool: SimulatorPool,
        steps: Sequence[PlanStep],
        nominal: SimulationReport,
        deadline: Deadline,
        cost: tuple[Estimate, Learn, float],
    ) -> SimulationReport | None:
        """A plan that replays in the nominal world, replayed in the perturbed worlds.

        Returns:
            The nominal report if enough worlds hold, else the first failed world's report;
            None if the replays would not fit in the time left.
        """
        estimate, learn, margin = cost
        failed: list[SimulationReport] = []
        for k in range(1, len(self.worlds) + 1):
            if len(self.worlds) - len(failed) < self.required:
                break
            resumed = pool.resumable_steps(steps, k)
            if deadline.expired or estimate(steps[resumed:]) * margin > deadline.remaining:
                return None
            report = pool.run(steps, k)
            learn(report.simulated_time - report.resumed_time, report.wall_time)
            if not report.ok:
                failed.append(report)
        return nominal if len(self.worlds) - len(failed) >= self.required else failed[0]


def robustness_for(
    scene: Scene, uncertainty: UncertaintyOptions, seed: int, count: int, min_fraction: float
) -> tuple[tuple[Scene, ...], Robustness | None]:
    """A run's perturbed worlds and their `Robustness` (None when ``count`` is 0).

    Args:
        scene: the nominal scene.
        uncertainty: the model the worlds are drawn from.
        seed: the run's seed (world k is drawn from it and k alone).
        count: the number of perturbed worlds, K.
        min_fraction: the share of them that must hold.
    """
    worlds = perturbed_worlds(scene, uncertainty, seed, count)
    if not worlds:
        return (), None
    poses = tuple(
        {o.id: o.pose for o in world.objects if o.kind is not ObjectKind.SHELF} for world in worlds
    )
    return worlds, Robustness(poses, min_fraction)
