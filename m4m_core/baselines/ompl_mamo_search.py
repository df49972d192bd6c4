"""The MAMO search of the OMPL baselines: steering over (joints, object poses) and the goal test.

`MamoSteering` keeps the tree table (one row per state: joints, parent, object poses, the
edge's waypoints), truncates each motion at the shelf and the immovables and simulates the
motions that touch a movable (docs/reference.md §8.1, the reference's ``Robot::SteerAction``);
`MamoGoal` accepts a state at a grasp tail's pre-grasp pose only if the whole candidate plan
replays and retrieves the OoI. Joint states are in radians, times in seconds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from m4m_core.baselines.ompl_mamo_tails import GraspTail
from m4m_core.baselines.ompl_mamo_types import (
    DOF,
    FloatArray,
    OmplMamoOptions,
    OmplMamoPorts,
    joint_space,
)
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind
from m4m_core.planning.ports import ArmCollisionChecker
from m4m_core.planning.trajectory import segment_durations, whole_steps
from m4m_core.robot.pr2 import ARM_JOINTS, GRASP_FRAME, HOME_ARM_POSITIONS
from m4m_core.scene.model import Scene
from m4m_core.sim.report import SimulationReport
from m4m_core.sim.world import STEPS_PER_SECOND

MAX_ROWS = 2**24
"""Most rows of the tree table (their ids must fit the OMPL state's extra dimension)."""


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
        self.rows: list[_Row] = [_Row(home, -1, 0, np.empty((0, DOF)))]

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
        if self.deadline.expired or len(self.rows) >= MAX_ROWS:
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
