"""The ports the M4M loop calls: PlanRetrieval, the NGR, CBS, PlanPush and SimulatePush."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.mapf.cbs import MapfResult
from m4m_core.mapf.ports import GoalRegion
from m4m_core.plan.model import JointTrajectory, PlanStep
from m4m_core.planning.push import PushCandidate, PushPlanResult
from m4m_core.planning.push_validation import ValidationResult
from m4m_core.planning.status import PlanningStatus
from m4m_core.scene.model import Scene
from m4m_core.sim.report import SimulationReport

JointArray = NDArray[np.float64]
XY = tuple[float, float]
"""A position in the shelf plane (x, y), metres."""


class RetrievalAttempt(Protocol):
    """What the loop reads from a retrieval planning result."""

    @property
    def status(self) -> PlanningStatus:
        """SUCCESS, or why no retrieval was found."""
        ...

    @property
    def message(self) -> str:
        """What happened, in words."""
        ...

    @property
    def trajectory(self) -> JointTrajectory | None:
        """Approach, grasp, lift and extraction (None unless SUCCESS)."""
        ...

    @property
    def grasp_index(self) -> int | None:
        """Index of the trajectory point where the gripper opens (None unless SUCCESS)."""
        ...


class RetrievalPort(Protocol):
    """PlanRetrieval of Algorithm 1."""

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: JointArray,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> RetrievalAttempt:
        """Retrieve ``scene.ooi`` from ``start_q`` avoiding the shelf and ``obstacle_ids``."""
        ...


class NgrPort(Protocol):
    """Builds the negative goal region from the retrieval π̂ (paper §IV)."""

    def goal_region(self, scene: Scene, retrieval: RetrievalAttempt) -> GoalRegion:
        """The NGR 𝒱(π̂): movables must end outside it."""
        ...


class RearrangementPort(Protocol):
    """CBS over the movables of a scene (paper §IV-A)."""

    def solve(self, scene: Scene, goal_region: GoalRegion, deadline: Deadline) -> MapfResult:
        """Paths for every movable of ``scene`` (latest poses) ending outside the NGR."""
        ...


class PushPlannerPort(Protocol):
    """PlanPush of Algorithm 1 (`m4m_core.planning.push.plan_push` with its ports)."""

    def plan_push(
        self,
        scene: Scene,
        object_id: int,
        path: Sequence[XY],
        q_start: JointArray,
        rng: np.random.Generator,
        deadline: Deadline,
    ) -> PushPlanResult:
        """A kinematically valid push of ``object_id`` along its MAPF ``path``, or why not."""
        ...


class PushValidationPort(Protocol):
    """SimulatePush of Algorithm 1 over a batch of candidates (`PushValidation`)."""

    def validate(
        self,
        candidates: Sequence[PushCandidate],
        committed: Sequence[PlanStep],
        poses: Mapping[int, Pose],
        deadline: Deadline,
    ) -> ValidationResult:
        """Simulate each candidate after the committed pushes and choose one (or none)."""
        ...

    def simulate(self, steps: Sequence[PlanStep], deadline: Deadline) -> SimulationReport | None:
        """Simulate a plan from the initial state; None if it would end after the deadline."""
        ...


@dataclass(frozen=True, slots=True)
class M4MPorts:
    """The stages the loop calls.

    Attributes:
        retrieval: PlanRetrieval.
        ngr: the NGR builder.
        mapf: CBS.
        push_planner: PlanPush.
        push_validation: SimulatePush.
    """

    retrieval: RetrievalPort
    ngr: NgrPort
    mapf: RearrangementPort
    push_planner: PushPlannerPort
    push_validation: PushValidationPort
