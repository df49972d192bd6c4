"""What `m4m_core.planning.m4m.loop.plan_m4m` returns: status, plan, statistics and trace."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from m4m_core.geometry import Pose
from m4m_core.mapf.cbs import MapfResult
from m4m_core.mapf.ports import GoalRegion
from m4m_core.plan.model import Plan
from m4m_core.planning.m4m.options import Algorithm
from m4m_core.planning.m4m.ports import RetrievalAttempt
from m4m_core.planning.push import PushCandidate
from m4m_core.planning.status import PlanningStatus
from m4m_core.scene.model import Scene


@dataclass(frozen=True, slots=True)
class M4MStats:
    """Where the time went, and how much work was done.

    Attributes:
        planning_time: wall time of the whole call, seconds.
        retrieval_time: time in PlanRetrieval (π̂ and the final attempts), seconds.
        mapf_time: time in CBS, seconds.
        push_planning_time: time in PlanPush, seconds.
        simulation_time: time in SimulatePush (waiting for the pool included), seconds.
        cbs_calls: number of CBS calls.
        retrieval_calls: number of PlanRetrieval calls.
        pushes_planned: push candidates PlanPush produced.
        pushes_probed: PlanPush calls made to probe directions (`M4MOptions.probe_directions`).
        pushes_simulated: push simulations completed.
        pushes_committed: pushes in the plan.
        pushes_undone: committed pushes undone because CBS found no solution after them
            (`M4MOptions.max_undone_pushes`); they are not in the plan.
        iterations: iterations of the outer loop.
    """

    planning_time: float = 0.0
    retrieval_time: float = 0.0
    mapf_time: float = 0.0
    push_planning_time: float = 0.0
    simulation_time: float = 0.0
    cbs_calls: int = 0
    retrieval_calls: int = 0
    pushes_planned: int = 0
    pushes_probed: int = 0
    pushes_simulated: int = 0
    pushes_committed: int = 0
    pushes_undone: int = 0
    iterations: int = 0

    def to_dict(self) -> dict[str, float | int]:
        """The statistics as a JSON-ready dictionary (seconds and counts)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


@dataclass(frozen=True, slots=True)
class M4MTrace:
    """Intermediate results of a run.

    Attributes:
        goal_region: the NGR built from π̂ (None if π̂ failed).
        simple_retrieval: π̂, the retrieval with the immovables only (None before it ran).
        mapf: every CBS result, in call order.
        scenes: the scene before the first push and after each committed push.
        pushes: the committed push candidates, in order.
    """

    goal_region: GoalRegion | None = None
    simple_retrieval: RetrievalAttempt | None = None
    mapf: tuple[MapfResult, ...] = ()
    scenes: tuple[Scene, ...] = ()
    pushes: tuple[PushCandidate, ...] = ()


@dataclass(frozen=True, slots=True)
class M4MResult:
    """Outcome of `plan_m4m`.

    Attributes:
        status: SUCCESS, TIMEOUT, NO_GRASP, NO_RETRIEVAL_PATH, MAPF_FAILED or INVALID_INPUT.
        message: the stage and object concerned, and the reason.
        plan: Ψ: the committed pushes, then (on SUCCESS only) the retrieval.
        stats: timing and counts.
        seed: the seed the run used.
        algorithm: ``'m4m'`` or ``'m4m_hat'``.
        poses: every non-shelf object's pose after the committed pushes (as simulated).
        trace: what the search saw, for figures and debugging.
    """

    status: PlanningStatus
    message: str
    plan: Plan
    stats: M4MStats
    seed: int
    algorithm: Algorithm
    poses: Mapping[int, Pose] = field(hash=False, default_factory=dict)
    trace: M4MTrace = field(hash=False, compare=False, default_factory=M4MTrace)

    @property
    def succeeded(self) -> bool:
        """True if the plan retrieves the object of interest."""
        return self.status is PlanningStatus.SUCCESS
