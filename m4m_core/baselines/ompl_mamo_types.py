"""Options, ports and results of the KPIECE1 and RRT baselines (`m4m_core.baselines.ompl_mamo`).

Paper §V ("Baselines"); the OMPL defaults and the reference's tolerances are those of
docs/reference.md §8.1 and §12.15. Also the joint box the planners sample.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray
from ompl import util as ou

from m4m_core.deadline import Deadline
from m4m_core.errors import OptionsError
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.plan.model import Plan, PlanStep
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import CollisionWorld, ForwardKinematics
from m4m_core.planning.trajectory import TimingOptions
from m4m_core.robot.pr2 import ARM_JOINTS, ARM_LIMITS
from m4m_core.scene.model import Scene
from m4m_core.sim.report import SimulationReport

DOF = len(ARM_JOINTS)
"""Joints of the sampled arm state (the OMPL state has one more dimension, the row id)."""


FloatArray = NDArray[np.float64]
PlannerName = Literal['rrt', 'kpiece']

PLANNER_NAMES: tuple[PlannerName, ...] = ('rrt', 'kpiece')
"""The OMPL planners offered: geometric RRT and KPIECE1."""


@dataclass(frozen=True, slots=True)
class OmplMamoOptions:
    """Tuning of the OMPL baselines (docs/reference.md §8.1).

    Attributes:
        goal_bias: probability of sampling a goal state, in [0, 1] (OMPL default 0.05).
        range_fraction: longest motion of one extension as a fraction of the state space's
            maximum extent, in (0, 1] (OMPL default 0.2).
        interpolation_step: largest per-joint change between the checked (and simulated)
            waypoints of a motion, rad, in (0, 0.2] (reference 1°).
        goal_position_tolerance: largest per-axis distance of the grasp frame from a
            pre-grasp position, metres, > 0 (reference 0.015).
        goal_orientation_tolerance: largest rotation of the grasp frame from a pre-grasp
            orientation, rad, > 0 (reference 0.05).
        goal_joint_snap: largest per-joint gap between a state at a pre-grasp pose and the
            first state of that grasp's tail, bridged by one interpolated segment, rad, >= 0.
        grasp_tails: grasp tails (pre-grasp → retreat) computed before sampling, >= 1.
        grasp_time: longest time spent computing them, seconds, > 0 (taken from the budget).
        grasp_time_fraction: and at most this fraction of the budget, in (0, 1].
        timing: time profiling of the motions (reference: 10 % of the URDF velocity limits).
        ompl_log_level: OMPL's console log level while planning (`ompl.util.LogLevel`
            names: 'LOG_NONE', 'LOG_ERROR', 'LOG_WARN', 'LOG_INFO', 'LOG_DEBUG').
    """

    goal_bias: float = field(default=0.05, metadata=bound(min=0.0, max=1.0))
    range_fraction: float = field(
        default=0.2, metadata=bound(min=0.0, max=1.0, min_exclusive=True)
    )
    interpolation_step: float = field(
        default=math.radians(1.0), metadata=bound(unit='rad', min=0.0, max=0.2, min_exclusive=True)
    )
    goal_position_tolerance: float = field(
        default=0.015, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    goal_orientation_tolerance: float = field(
        default=0.05, metadata=bound(unit='rad', min=0.0, max=math.pi, min_exclusive=True)
    )
    goal_joint_snap: float = field(
        default=math.radians(10.0), metadata=bound(unit='rad', min=0.0, max=math.pi)
    )
    grasp_tails: int = field(default=3, metadata=bound(min=1))
    grasp_time: float = field(default=5.0, metadata=bound(unit='s', min=0.0, min_exclusive=True))
    grasp_time_fraction: float = field(
        default=0.25, metadata=bound(min=0.0, max=1.0, min_exclusive=True)
    )
    timing: TimingOptions = field(default_factory=TimingOptions)
    ompl_log_level: str = 'LOG_ERROR'

    def __post_init__(self) -> None:
        check_options(self)
        # OMPL's own names, which a choices list here would repeat
        if not self.ompl_log_level.startswith('LOG_') or not hasattr(ou, self.ompl_log_level):
            msg = f'OmplMamoOptions.ompl_log_level: unknown OMPL log level {self.ompl_log_level!r}'
            raise OptionsError(msg)


class OmplMamoStatus(enum.Enum):
    """How a baseline run ended."""

    SUCCESS = 'success'
    """A plan was found and its simulated replay retrieved the OoI without violation."""
    TIMEOUT = 'timeout'
    """The budget ran out before a goal state was found."""
    NO_GRASP = 'no_grasp'
    """No grasp of the OoI with a reachable pre-grasp exists (immovables as obstacles)."""
    INVALID_INPUT = 'invalid_input'
    """The request is unusable (unknown planner, bad budget, start state in collision)."""


@dataclass(frozen=True, slots=True)
class OmplMamoResult:
    """Outcome of `plan_ompl_mamo`.

    Attributes:
        status: SUCCESS, TIMEOUT, NO_GRASP or INVALID_INPUT.
        message: what happened, in words.
        plan: one retrieve step (the tree path, then the grasp tail); None unless SUCCESS.
        planning_time: wall time of the whole call, seconds (simulation included).
        simulation_time: wall time spent simulating (motions and goal replays), seconds.
        simulations: number of simulations (motions that touched a movable, plus goal
            replays).
        motions_checked: motions the steering function was asked to validate.
        tree_states: states in the tree (the start included).
        goal_checks: candidate plans replayed as goal checks.
    """

    status: OmplMamoStatus
    message: str
    plan: Plan | None = None
    planning_time: float = 0.0
    simulation_time: float = 0.0
    simulations: int = 0
    motions_checked: int = 0
    tree_states: int = 0
    goal_checks: int = 0

    @property
    def succeeded(self) -> bool:
        """True on SUCCESS."""
        return self.status is OmplMamoStatus.SUCCESS


class StepSimulator(Protocol):
    """Simulates trajectories from given object poses (`m4m_core.sim.validator.Validator`)."""

    def run(
        self,
        steps: Sequence[PlanStep],
        *,
        poses: Mapping[int, Pose] | None = None,
        arm_start: Sequence[float] | None = None,
        stop_at_first: bool = False,
    ) -> SimulationReport:
        """Simulate `steps` in order from `poses` and `arm_start` (see `Validator.run`)."""
        ...


class GraspTailPlanner(Protocol):
    """Plans retrievals (the `RetrievalPlanner` port; `RetrievalPlannerImpl`)."""

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: FloatArray,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> Any:
        """A retrieval of ``scene.ooi`` from `start_q` avoiding `obstacle_ids`."""
        ...


@dataclass(frozen=True, slots=True)
class OmplMamoPorts:
    """What the baselines plan with.

    Attributes:
        kinematics: forward kinematics of the arm (goal test and KPIECE projection).
        collision: builds the checkers against the shelf and immovables (truncation).
        contact: builds the checkers that detect a touched movable.
        tails: plans the grasp tails (retrievals with the immovables as obstacles).
        motion_simulator: simulates motions that touch movables; it must run the gripper
            closed (the retrieve step's setting), i.e. ``push_finger_position = 0``.
        plan_simulator: replays candidate plans; a validator with default options, like
            the one a plan is later judged by.
    """

    kinematics: ForwardKinematics
    collision: CollisionWorld
    contact: CollisionWorld
    tails: GraspTailPlanner
    motion_simulator: StepSimulator
    plan_simulator: StepSimulator


def joint_space() -> JointSpace:
    """The sampled joint box: soft limits, continuous joints bounded to [-π, π] (no wrap)."""
    lower = tuple(-math.pi if lim.continuous else lim.soft_lower for lim in ARM_LIMITS)
    upper = tuple(math.pi if lim.continuous else lim.soft_upper for lim in ARM_LIMITS)
    return JointSpace(lower=lower, upper=upper, continuous=(False,) * DOF)
