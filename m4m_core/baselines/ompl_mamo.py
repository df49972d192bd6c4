"""The KPIECE1 and RRT baselines: OMPL sampling over the whole MAMO state space.

Paper §V ("Baselines") and reference notes §8.1 / §12 item 15: geometric RRT or KPIECE1 from
OMPL (2.0.1, nanobind bindings) with OMPL's defaults (goal bias 0.05, range 0.2 × the space's
maximum extent; KPIECE1 projects a state on the end effector's xyz with cells OMPL infers) over
the 7 arm joints. Every state carries the poses of all objects, which are never sampled:

- An OMPL state is the 7 joint positions plus one extra real dimension holding the id of a
  row of a Python-side table (`MamoSteering.rows`), scaled by `_ID_SCALE` so it adds less
  than 0.02 rad to any distance. A row stores the joint state, its parent row, the object
  poses and the edge's waypoints. OMPL cannot hold object poses itself (custom state types
  cannot be defined from Python).
- Steering (the motion validator; reference ``Robot::SteerAction``) interpolates the motion
  at 1°, truncates it before the first waypoint that hits the shelf or an immovable (rejects
  it if that is the first waypoint), accepts it unchanged if no waypoint touches a movable,
  and otherwise simulates the kept motion in PyBullet from the parent's object poses,
  rejecting it on any interaction-constraint violation and giving the new state the
  simulated poses. The validator writes the truncated joint state and the new row id into
  the OMPL state it is given, which RRT and KPIECE1 then copy into their trees.
- The goal is the pre-grasp pose of a precomputed grasp within 1.5 cm per axis and 0.05 rad,
  plus a simulated grasp–lift–retreat. Grasp "tails" (pre-grasp → grasp → lift → straight
  retreat out of the shelf) come from the retrieval planner with the immovables as
  obstacles. A state that reaches a pre-grasp pose (and is within `goal_joint_snap` of the
  tail's first state) is checked by simulating the **whole candidate plan** (root → state →
  tail, one retrieve trajectory) from the scene's initial poses, exactly as a fresh
  `Validator` replays it; it is a goal only if that replay retrieves the OoI without a
  violation. The reference simulated only the grasp from the state's poses; replaying the
  whole plan makes every reported success replay identically, at the cost of one longer
  simulation per goal candidate.

Differences from the reference, all forced by the Python bindings or by replay fidelity: the
continuous forearm and wrist roll joints are bounded to [-π, π] instead of SO(2); per-edge
simulations each end with the validator's 2 s settle while the final plan runs as one
trajectory without them, so a state's poses can differ slightly from the replay's (the goal
replay decides). OMPL's random generator is process-global: `plan_ompl_mamo` reseeds it
with the run's seed before each solve (OMPL then logs that sampling may not be deterministic;
it is, as long as no other OMPL planner runs concurrently in the process), and all other
randomness (grasps, goal sampling order) comes from a numpy generator seeded with the same
seed. Runs are reproducible only up to the time budget: a run that stops on time has seen a
machine-dependent number of samples.
"""

from __future__ import annotations

import contextlib
import enum
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from m4m_core.bench.algorithms import AlgorithmRun, baseline_run
from m4m_core.deadline import Deadline
from m4m_core.errors import OptionsError
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import ArmCollisionChecker, CollisionWorld, ForwardKinematics
from m4m_core.planning.status import PlanningStatus
from m4m_core.planning.trajectory import TimingOptions, segment_durations, whole_steps
from m4m_core.robot.pr2 import ARM_JOINTS, ARM_LIMITS, GRASP_FRAME, HOME_ARM_POSITIONS, TOOL_FRAME
from m4m_core.scene.model import Scene
from m4m_core.sim.report import SimulationReport
from m4m_core.sim.world import STEPS_PER_SECOND

FloatArray = NDArray[np.float64]
PlannerName = Literal['rrt', 'kpiece']

PLANNER_NAMES: tuple[PlannerName, ...] = ('rrt', 'kpiece')
"""The OMPL planners offered: geometric RRT and KPIECE1."""

_DOF = len(ARM_JOINTS)
_ID_SCALE = 2.0**-30
"""Value of one row id in the extra state dimension (ids below 2**24 stay under 2**-6)."""
_MAX_ROWS = 2**24


@dataclass(frozen=True, slots=True)
class OmplMamoOptions:
    """Tuning of the OMPL baselines (reference notes §8.1).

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
    return JointSpace(lower=lower, upper=upper, continuous=(False,) * _DOF)


@dataclass(frozen=True, slots=True)
class GraspTail:
    """The end of every candidate plan for one grasp: pre-grasp → grasp → lift → retreat.

    Attributes:
        pregrasp_pose: grasp-frame pose at the pre-grasp (the goal pose).
        positions: (N, 7) joint states, the pre-grasp state first, rad.
        durations: (N-1,) segment durations, seconds.
        grasp_index: row at which the gripper opens (closes at the next row).
    """

    pregrasp_pose: Pose
    positions: tuple[tuple[float, ...], ...]
    durations: tuple[float, ...]
    grasp_index: int

    @property
    def start(self) -> FloatArray:
        """(7,) pre-grasp joint state, rad."""
        return np.asarray(self.positions[0], dtype=np.float64)


def grasp_tail_from_retrieval(
    trajectory: JointTrajectory, grasp_index: int, q_pregrasp: FloatArray, pregrasp_pose: Pose
) -> GraspTail | None:
    """The part of a retrieval trajectory from its pre-grasp state on, or None if not found.

    Continuous joints are shifted by a multiple of 2π so the tail starts within [-π, π].
    """
    rows = np.array([trajectory.arm_positions(k) for k in range(len(trajectory.points))])
    times = np.array([p.time_from_start for p in trajectory.points])
    continuous = np.array([lim.continuous for lim in ARM_LIMITS])
    gap = rows[: grasp_index + 1] - q_pregrasp
    gap[:, continuous] = np.mod(gap[:, continuous] + math.pi, 2 * math.pi) - math.pi
    distances = np.max(np.abs(gap), axis=1)
    start = int(np.argmin(distances))
    if distances[start] > 1e-6:
        return None
    tail = rows[start:].copy()
    shift = np.where(continuous, 2 * math.pi * np.round(tail[0] / (2 * math.pi)), 0.0)
    tail -= shift
    return GraspTail(
        pregrasp_pose=pregrasp_pose,
        positions=tuple(tuple(float(v) for v in row) for row in tail),
        durations=tuple(float(d) for d in np.diff(times[start:])),
        grasp_index=grasp_index - start,
    )


@dataclass(slots=True)
class _Row:
    """One tree state: joints, parent row, object-pose set and the edge from the parent."""

    q: FloatArray
    parent: int
    pose_set: int
    edge: FloatArray


@dataclass(slots=True)
class SearchCounters:
    """Statistics of one run: simulations (count, wall time, physics steps), motions, goals."""

    simulations: int = 0
    simulation_time: float = 0.0
    simulated_steps: int = 0
    motions: int = 0
    goal_checks: int = 0

    def record(self, report: SimulationReport) -> None:
        """Count one simulation."""
        self.simulations += 1
        self.simulation_time += report.wall_time
        self.simulated_steps += report.steps_executed

    def steps_per_second(self) -> float:
        """A cautious simulation speed: 80 % of the measured one (300 steps/s before any)."""
        if self.simulation_time <= 0 or self.simulated_steps == 0:
            return 300.0
        return 0.8 * self.simulated_steps / self.simulation_time


class MamoSteering:
    """The steering function over (joints, object poses): truncate, then simulate if needed.

    Args:
        scene: the scene at its initial poses.
        ports: collision world and motion simulator.
        options: interpolation step and timing.
        deadline: motions are rejected once it expires.
        counters: simulation statistics, updated in place.
    """

    def __init__(
        self,
        scene: Scene,
        ports: OmplMamoPorts,
        options: OmplMamoOptions,
        deadline: Deadline,
        counters: SearchCounters,
    ) -> None:
        self.scene = scene
        self.ports = ports
        self.options = options
        self.deadline = deadline
        self.counters = counters
        self.space = joint_space()
        self.movable_ids = frozenset(o.id for o in scene.movables)
        self.immovable_checker = ports.collision.checker(
            scene, frozenset(o.id for o in scene.immovables), None
        )
        self.pose_sets: list[Mapping[int, Pose]] = [{}]
        self._movable_checkers: dict[int, ArmCollisionChecker] = {}
        home = np.asarray(HOME_ARM_POSITIONS, dtype=np.float64)
        self.rows: list[_Row] = [_Row(home, -1, 0, np.empty((0, _DOF)))]

    def start_collides(self) -> frozenset[int]:
        """Shelf parts and immovables the start state touches (empty if it is free)."""
        q = self.rows[0].q
        if not self.immovable_checker.in_collision(q[None, :])[0]:
            return frozenset()
        return self.immovable_checker.colliding_objects(q)

    def steer(self, row: int, target: FloatArray) -> int | None:
        """Steer from tree row `row` toward joint state `target`; the new row, or None.

        The motion is truncated before its first waypoint in collision with the shelf or an
        immovable (None if that is the first one); if a kept waypoint touches a movable, the
        kept motion is simulated from the row's object poses and the new row gets the
        simulated poses (None on any violation).
        """
        self.counters.motions += 1
        if self.deadline.expired or len(self.rows) >= _MAX_ROWS:
            return None
        parent = self.rows[row]
        waypoints = self.space.interpolate(parent.q, target, self.options.interpolation_step)
        hits = np.flatnonzero(self.immovable_checker.in_collision(waypoints))
        if hits.size:
            waypoints = waypoints[: int(hits[0])]
        if len(waypoints) == 0:
            return None
        pose_set: int | None = parent.pose_set
        touching = np.flatnonzero(self._movable_checker(parent.pose_set).in_collision(waypoints))
        if touching.size:
            pose_set = self._simulate(parent, waypoints, int(touching[0]))
        if pose_set is None:
            return None
        self.rows.append(_Row(waypoints[-1].copy(), row, pose_set, waypoints))
        return len(self.rows) - 1

    def path(self, row: int) -> FloatArray:
        """(N, 7) joint states from the start to row `row`, every edge's waypoints included."""
        edges = []
        while row > 0:
            edges.append(self.rows[row].edge)
            row = self.rows[row].parent
        return np.vstack([self.rows[0].q[None, :], *reversed(edges)])

    def timed(self, states: FloatArray) -> tuple[float, ...]:
        """Segment durations of joint states, whole physics steps (`segment_durations`), s."""
        return tuple(segment_durations(states, self.options.timing).tolist())

    def _movable_checker(self, pose_set: int) -> ArmCollisionChecker:
        checker = self._movable_checkers.get(pose_set)
        if checker is None:
            scene = self.scene.with_poses(self.pose_sets[pose_set])
            checker = self.ports.contact.checker(scene, self.movable_ids, None)
            self._movable_checkers[pose_set] = checker
        return checker

    def _simulate(self, parent: _Row, waypoints: FloatArray, touching: int) -> int | None:
        states = np.vstack([parent.q[None, :], waypoints])
        durations = self.timed(states)
        steps = round(sum(durations) * STEPS_PER_SECOND) + 2 * STEPS_PER_SECOND
        if steps / self.counters.steps_per_second() > self.deadline.remaining:
            return None
        touched = self._movable_checker(parent.pose_set).colliding_objects(waypoints[touching])
        movables = sorted(touched & self.movable_ids) or sorted(self.movable_ids)
        trajectory = _trajectory(states, durations)
        step = PlanStep(StepKind.PUSH, trajectory, object_id=movables[0])
        report = self.ports.motion_simulator.run(
            [step],
            poses=self.pose_sets[parent.pose_set],
            arm_start=parent.q.tolist(),
            stop_at_first=True,
        )
        self.counters.record(report)
        if report.violations:
            return None
        self.pose_sets.append(dict(report.final_poses))
        return len(self.pose_sets) - 1


def _trajectory(states: FloatArray, durations: Sequence[float]) -> JointTrajectory:
    times = np.concatenate([[0.0], np.cumsum(durations)])
    return JointTrajectory.from_arrays(times.tolist(), np.asarray(states).tolist(), ARM_JOINTS)


def _rotation_angle(a: FloatArray, b: FloatArray) -> float:
    cos = (float(np.trace(a.T @ b)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, cos)))


class MamoGoal:
    """The goal test: a pre-grasp pose reached, and the whole candidate plan replays.

    Args:
        steering: the tree table and steering function.
        tails: the grasp tails; their first states are the sampled goal states.
        ports: kinematics and the plan simulator.
        options: goal tolerances.
        scene_name: name given to the plans.
        rng: picks which tail a goal sample comes from.
    """

    def __init__(
        self,
        steering: MamoSteering,
        tails: Sequence[GraspTail],
        ports: OmplMamoPorts,
        options: OmplMamoOptions,
        scene_name: str,
        rng: np.random.Generator,
    ) -> None:
        self.steering = steering
        self.tails = tuple(tails)
        self.ports = ports
        self.options = options
        self.scene_name = scene_name
        self.rng = rng
        self.solution: Plan | None = None
        self._verdicts: dict[int, bool] = {}

    def sample(self) -> FloatArray:
        """A goal joint state: the first state of a randomly chosen tail, rad."""
        return self.tails[int(self.rng.integers(len(self.tails)))].start

    def matching_tail(self, q: FloatArray) -> GraspTail | None:
        """The first tail whose pre-grasp pose `q` reaches within the tolerances and snap."""
        frame = self.ports.kinematics.fk(q, GRASP_FRAME)
        for tail in self.tails:
            target = tail.pregrasp_pose
            offset = np.abs(frame[:3, 3] - np.asarray(target.position))
            if np.max(offset) > self.options.goal_position_tolerance:
                continue
            if _rotation_angle(frame[:3, :3], target.rotation()) > (
                self.options.goal_orientation_tolerance
            ):
                continue
            if np.max(np.abs(tail.start - q)) <= self.options.goal_joint_snap:
                return tail
        return None

    def candidate_plan(self, row: int, tail: GraspTail) -> Plan:
        """The plan root → `row` → a snap to the tail's start → the tail, as one retrieval."""
        steering = self.steering
        path = steering.path(row)
        snap = steering.space.interpolate(path[-1], tail.start, self.options.interpolation_step)
        if np.max(np.abs(tail.start - path[-1])) > 0:
            path = np.vstack([path, snap])
        tail_rows = np.asarray(tail.positions[1:], dtype=np.float64)
        states = np.vstack([path, tail_rows])
        durations = steering.timed(path) + tuple(whole_steps(tail.durations).tolist())
        trajectory = _trajectory(states, durations)
        grasp_index = len(path) - 1 + tail.grasp_index
        step = PlanStep(StepKind.RETRIEVE, trajectory, grasp_index=grasp_index)
        return Plan(self.scene_name, (step,))

    def satisfied(self, row: int) -> bool:
        """True if tree row `row` is a goal (cached per row)."""
        verdict = self._verdicts.get(row)
        if verdict is not None:
            return verdict
        if not 0 <= row < len(self.steering.rows):
            return False
        tail = self.matching_tail(self.steering.rows[row].q)
        if tail is None:
            self._verdicts[row] = False
            return False
        plan = self.candidate_plan(row, tail)
        step = plan.steps[0]
        counters = self.steering.counters
        expected = (step.trajectory.duration + 4.0) * STEPS_PER_SECOND
        if expected / counters.steps_per_second() > self.steering.deadline.remaining:
            return False
        report = self.ports.plan_simulator.run(plan.steps, stop_at_first=True)
        counters.record(report)
        counters.goal_checks += 1
        verdict = report.ok and report.retrieved
        self._verdicts[row] = verdict
        if verdict and self.solution is None:
            self.solution = plan
        return verdict


def _row_of(state: Any) -> int:
    return round(float(state[_DOF]) / _ID_SCALE)


def _joints_of(state: Any) -> FloatArray:
    return np.array([state[i] for i in range(_DOF)], dtype=np.float64)


def _write(state: Any, q: FloatArray, row: int) -> None:
    for i in range(_DOF):
        state[i] = float(q[i])
    state[_DOF] = row * _ID_SCALE


class _MotionValidator(ob.MotionValidator):  # type: ignore[misc]  # OMPL's bindings are untyped, so the base class is Any
    """OMPL motion validator over `MamoSteering`: writes the steered state into `s2`."""

    def __init__(self, si: Any, steering: MamoSteering) -> None:
        super().__init__(si)
        self.steering = steering

    def checkMotion(self, s1: Any, s2: Any, *last_valid: Any) -> bool:  # noqa: N802
        row = self.steering.steer(_row_of(s1), _joints_of(s2))
        if row is None:
            return False
        _write(s2, self.steering.rows[row].q, row)
        return True


class _Goal(ob.GoalSampleableRegion):  # type: ignore[misc]  # OMPL's bindings are untyped, so the base class is Any
    """OMPL goal over `MamoGoal` (threshold 0: distance 0 means goal)."""

    def __init__(self, si: Any, goal: MamoGoal) -> None:
        super().__init__(si)
        self.setThreshold(0.0)
        self.goal = goal

    def distanceGoal(self, state: Any) -> float:  # noqa: N802
        if self.goal.satisfied(_row_of(state)):
            return 0.0
        frame = self.goal.ports.kinematics.fk(_joints_of(state), GRASP_FRAME)
        return 1.0 + min(
            math.dist(frame[:3, 3], tail.pregrasp_pose.position) for tail in self.goal.tails
        )

    def isSatisfied(self, state: Any, *distance: Any) -> bool:  # noqa: N802
        return self.goal.satisfied(_row_of(state))

    def sampleGoal(self, state: Any) -> None:  # noqa: N802
        _write(state, self.goal.sample(), 0)

    def maxSampleCount(self) -> int:  # noqa: N802
        return len(self.goal.tails)


class _EndEffectorProjection(ob.ProjectionEvaluator):  # type: ignore[misc]  # OMPL's bindings are untyped, so the base class is Any
    """KPIECE1's projection: the tool frame's xyz (reference notes §8.1)."""

    def __init__(self, space: Any, kinematics: ForwardKinematics) -> None:
        super().__init__(space)
        self.kinematics = kinematics

    def getDimension(self) -> int:  # noqa: N802
        return 3

    def project(self, state: Any, projection: Any) -> None:
        position = self.kinematics.fk(_joints_of(state), TOOL_FRAME)[:3, 3]
        for i in range(3):
            projection[i] = float(position[i])


def _compute_tails(
    scene: Scene,
    ports: OmplMamoPorts,
    options: OmplMamoOptions,
    deadline: Deadline,
    rng: np.random.Generator,
) -> tuple[list[GraspTail], str]:
    """Up to `grasp_tails` tails, and the last retrieval message (why there are none)."""
    tails: list[GraspTail] = []
    message = ''
    immovables = frozenset(o.id for o in scene.immovables)
    home = np.asarray(HOME_ARM_POSITIONS, dtype=np.float64)
    budget = deadline.sub(min(options.grasp_time, options.grasp_time_fraction * deadline.budget))
    while len(tails) < options.grasp_tails and not budget.expired:
        result = ports.tails.plan_retrieval(scene, immovables, home, budget, rng)
        message = str(result.message)
        if result.status is not PlanningStatus.SUCCESS:
            if result.status is PlanningStatus.NO_GRASP:
                break
            continue
        grasp = result.grasp
        tail = grasp_tail_from_retrieval(
            result.trajectory, result.grasp_index, grasp.q_pregrasp, grasp.pregrasp_pose
        )
        if tail is not None and joint_space().within_limits(tail.start):
            tails.append(tail)
    return tails, message


def _state_space(space: JointSpace) -> Any:
    ompl_space = ob.RealVectorStateSpace(_DOF + 1)
    bounds = ob.RealVectorBounds(_DOF + 1)
    for i in range(_DOF):
        bounds.setLow(i, space.lower[i])
        bounds.setHigh(i, space.upper[i])
    bounds.setLow(_DOF, 0.0)
    bounds.setHigh(_DOF, _MAX_ROWS * _ID_SCALE)
    ompl_space.setBounds(bounds)
    return ompl_space


@contextlib.contextmanager
def _ompl_log_level(name: str) -> Iterator[None]:
    previous = ou.getLogLevel()
    ou.setLogLevel(getattr(ou, name))
    try:
        yield
    finally:
        ou.setLogLevel(previous)


def _seed_ompl(seed: int) -> None:
    """Reseed OMPL's process-global generator (OMPL seeds must be > 0; its warning hidden)."""
    with _ompl_log_level('LOG_NONE'):
        ou.RNG.setSeed(seed % (2**31 - 2) + 1)


def plan_ompl_mamo(
    scene: Scene,
    planner_name: str,
    budget: float,
    seed: int,
    *,
    options: OmplMamoOptions | None = None,
    ports: OmplMamoPorts | None = None,
) -> OmplMamoResult:
    """Plan the OoI's retrieval with OMPL RRT or KPIECE1 over the MAMO state space.

    Args:
        scene: the scene, objects at their initial poses; the arm starts at home.
        planner_name: 'rrt' or 'kpiece'.
        budget: time limit of the whole call (grasp tails, sampling, simulation), seconds.
        seed: seeds OMPL's generator and the numpy generator of everything else (>= 0).
        options: tuning (default `OmplMamoOptions()`).
        ports: what to plan with (default `m4m_core.wiring.ompl_mamo_ports`, built and closed
            here).
    """
    began = time.perf_counter()
    deadline = Deadline(budget) if budget >= 0 and math.isfinite(budget) else None
    problem = ''
    if planner_name not in PLANNER_NAMES:
        problem = f'unknown planner {planner_name!r}; expected one of {list(PLANNER_NAMES)}'
    elif deadline is None:
        problem = f'budget must be a finite number of seconds >= 0, got {budget}'
    elif seed < 0:
        problem = f'seed must be >= 0, got {seed}'
    if problem or deadline is None:
        return OmplMamoResult(OmplMamoStatus.INVALID_INPUT, problem)
    options = options if options is not None else OmplMamoOptions()
    if ports is not None:
        return _plan(scene, planner_name, deadline, seed, options, ports, began)
    from m4m_core.wiring import ompl_mamo_ports

    with ompl_mamo_ports(scene) as built:
        return _plan(scene, planner_name, deadline, seed, options, built, began)


def _plan(
    scene: Scene,
    planner_name: str,
    deadline: Deadline,
    seed: int,
    options: OmplMamoOptions,
    ports: OmplMamoPorts,
    began: float,
) -> OmplMamoResult:
    rng = np.random.default_rng(seed)
    counters = SearchCounters()
    steering = MamoSteering(scene, ports, options, deadline, counters)

    def result(status: OmplMamoStatus, message: str, plan: Plan | None = None) -> OmplMamoResult:
        return OmplMamoResult(
            status,
            message,
            plan,
            planning_time=time.perf_counter() - began,
            simulation_time=counters.simulation_time,
            simulations=counters.simulations,
            motions_checked=counters.motions,
            tree_states=len(steering.rows),
            goal_checks=counters.goal_checks,
        )

    blocked = steering.start_collides()
    if blocked:
        return result(
            OmplMamoStatus.INVALID_INPUT, f'the start state collides with {sorted(blocked)}'
        )
    tails, message = _compute_tails(scene, ports, options, deadline, rng)
    if not tails:
        if deadline.expired:
            return result(OmplMamoStatus.TIMEOUT, f'no grasp tail within the budget ({message})')
        return result(OmplMamoStatus.NO_GRASP, f'no grasp with a reachable pre-grasp ({message})')
    goal = MamoGoal(steering, tails, ports, options, scene.name, rng)
    with _ompl_log_level(options.ompl_log_level):
        _seed_ompl(seed)
        _solve(planner_name, steering, goal, ports, options, lambda: deadline.expired)
    algorithm = f'ompl_{planner_name}'
    if goal.solution is not None:
        plan = Plan(goal.solution.scene, goal.solution.steps, seed=seed, algorithm=algorithm)
        msg = f'{algorithm}: retrieval plan after {len(steering.rows)} states'
        return result(OmplMamoStatus.SUCCESS, msg, plan)
    msg = (
        f'{algorithm}: no goal within {deadline.budget:.1f} s ({len(steering.rows)} states, '
        f'{counters.goal_checks} goal replays failed)'
    )
    return result(OmplMamoStatus.TIMEOUT, msg)


def _solve(
    planner_name: str,
    steering: MamoSteering,
    goal: MamoGoal,
    ports: OmplMamoPorts,
    options: OmplMamoOptions,
    expired: Callable[[], bool],
) -> None:
    """Run OMPL until a goal is found or `expired` turns true."""
    space = _state_space(steering.space)
    if planner_name == 'kpiece':
        space.registerDefaultProjection(_EndEffectorProjection(space, ports.kinematics))
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda state: True)
    validator = _MotionValidator(si, steering)
    si.setMotionValidator(validator)
    si.setup()
    problem = ob.ProblemDefinition(si)
    start = si.allocState()
    _write(start, steering.rows[0].q, 0)
    problem.addStartState(start)
    ompl_goal = _Goal(si, goal)
    problem.setGoal(ompl_goal)
    planner = og.KPIECE1(si) if planner_name == 'kpiece' else og.RRT(si)
    planner.setProblemDefinition(problem)
    planner.setGoalBias(options.goal_bias)
    planner.setRange(options.range_fraction * si.getMaximumExtent())
    planner.setup()
    condition = ob.PlannerTerminationCondition(lambda: expired() or goal.solution is not None)
    planner.solve(condition)


@dataclass(frozen=True, slots=True)
class OmplAlgorithm:
    """RRT or KPIECE1 as a benchmark algorithm (`m4m_core.bench.algorithms.BenchmarkAlgorithm`).

    Attributes:
        name: 'rrt' or 'kpiece' (the registered benchmark names, paper Table I).
        options: tuning of the planner.
    """

    name: str = field(default='kpiece', metadata=bound(choices=PLANNER_NAMES))
    options: OmplMamoOptions = field(default_factory=OmplMamoOptions)

    def __post_init__(self) -> None:
        check_options(self)

    def solve(self, scene: Scene, budget: float, seed: int) -> AlgorithmRun:
        """Run `plan_ompl_mamo` with the project's ports."""
        return baseline_run(plan_ompl_mamo(scene, self.name, budget, seed, options=self.options))


def kpiece_algorithm() -> OmplAlgorithm:
    """The benchmark's ``kpiece`` algorithm (picklable factory)."""
    return OmplAlgorithm('kpiece')


def rrt_algorithm() -> OmplAlgorithm:
    """The benchmark's ``rrt`` algorithm (picklable factory)."""
    return OmplAlgorithm('rrt')
