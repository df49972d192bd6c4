"""Executing plans and candidate pushes in PyBullet and reporting constraint violations.

Reference notes §2.3-2.5 and §12.5: the arm is teleported (robot-object collisions off) to the
first waypoint of the first trajectory, then each segment is driven with VELOCITY_CONTROL at the
wrapped Δq/Δt for round(Δt·240) steps; after each trajectory the arm holds its position under
POSITION_CONTROL while the world settles for 2 s, all checks still running. Pushes keep the
fingers at 0.2 rad; the retrieval keeps them closed, opens them (+0.5 rad/s for 1 s) on reaching
waypoint ``grasp_index``, closes them (-0.5 rad/s for 1 s) on reaching ``grasp_index + 1`` and,
if the OoI is at the grasp frame, fixes it to ``r_gripper_finger_dummy_planning_link`` at their
relative pose. Unlike the reference, the arm is not teleported between the steps of a plan: a
trajectory that does not start where the arm is counts as a violation. Quiescent stretches
(everything at rest, the arm moving through free space or holding) are jumped over rather than
stepped through (`ExecutionOptions.fast_forward`, `m4m_core.sim.fast_forward`).

Candidate pushes (`Validator.simulate_push`, reference `SimPushesDefault`) restore a state saved
once after the world was built, so each call is cheap and bit-for-bit reproducible.

Push validation replays the committed pushes before every candidate (and the final plan once
more), so a run from the scene's poses keeps a snapshot of the world after each of its pushes
while nothing has been violated: a later run whose steps begin with the same pushes, from the
same arm start, resumes from the longest such prefix instead of simulating it again. A snapshot
is the world's motion state (`SimWorld.motion_state`: every pose and velocity) plus what the run
knew at that point (simulated steps, the arm motors' targets). Resuming restores the state saved
after building the world, which drops PyBullet's contact caches (`SimWorld.restore_state`), then
the motion state and the motors. So that a resumed run is bit-for-bit the run from scratch,
every run resumes like that after each push step but the last, whether or not it keeps or uses
a snapshot: from there on both execute the same PyBullet calls. (PyBullet's own saved states
cannot serve: restoring one written after contacts were computed depends on history,
`SimWorld.save_state`.)
"""

from __future__ import annotations

import enum
import json
import math
import struct
import time
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from m4m_core.collision.primitives import point_signed_distance
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, Plan, PlanError, PlanStep, StepKind
from m4m_core.robot.pr2 import ARM_JOINTS, ARM_LIMITS, HOME_ARM_POSITIONS
from m4m_core.scene.model import ObjectKind, Scene, SceneObject
from m4m_core.scene.shelf import INTERIOR_MIN
from m4m_core.sim.constraints import (
    ConstraintChecker,
    ConstraintOptions,
    Violation,
    ViolationKind,
)
from m4m_core.sim.fast_forward import FastForward
from m4m_core.sim.world import (
    DEFAULT_SOLVER_ITERATIONS,
    DEFAULT_SOLVER_RESIDUAL_THRESHOLD,
    MAX_SOLVER_ITERATIONS,
    MAX_SOLVER_RESIDUAL_THRESHOLD,
    STEPS_PER_SECOND,
    TIME_STEP,
    MotionState,
    SimWorld,
)


@dataclass(frozen=True, slots=True)
class ExecutionOptions:
    """How trajectories are executed (reference notes §2.3, §12.5).

    Attributes:
        settle_duration: settling time after each trajectory, seconds, in [0, 60]; default 2.
        arm_max_force: largest torque of each arm joint motor, N m, > 0; default 1e5 (PyBullet's
            default, which the reference used: the arm follows its trajectory regardless of
            what it pushes).
        push_finger_position: finger joint angle during pushes, radians, in [0, 0.548].
        finger_speed: finger opening/closing speed during the grasp, rad/s, > 0; default 0.5.
        finger_motion_duration: duration of the opening and of the closing, seconds, > 0.
        finger_max_force: largest torque of each finger motor, N m, > 0; default 10 (finite, so
            closing fingers squeeze the OoI instead of crushing through it).
        grasp_tolerance: the grasp succeeds if the grasp frame is within this distance of the
            OoI's surface (or inside it) after closing, metres, >= 0; default 0.03.
        continuity_tolerance: largest per-joint gap between the arm's state and the first
            waypoint of a trajectory, radians, >= 0; default 2°. A run whose last step is a
            push without other violations also checks the settled arm against that push's
            last waypoint, where the plan's next trajectory will start
            (DISCONTINUOUS_TRAJECTORY).
        retrieval_clearance: the OoI counts as retrieved when its centre ends at least this far
            in front of the shelf opening (x < 0.48 m - clearance), metres, >= 0; default 0.05.
        min_push_displacement: a candidate push is valid only if the pushed object's centre
            moved more than this, metres, >= 0; default 0.01 (reference notes §2.5).
        solver_iterations: PyBullet constraint-solver iterations per physics step, in
            [1, 1000]; default 50 (PyBullet's default, which the reference used). Fewer are
            faster (20: about 1.5x) but change the physics, so rollouts and their violations
            differ from the reference's (`SimWorld`).
        sleeping: let objects that have rested for 2 s fall asleep until touched, so the
            solver skips their contacts; default False (PyBullet's default, the reference's
            physics). Faster, but changes the physics (`SimWorld`).
        solver_residual_threshold: the solver stops iterating once its residual is below
            this, in (0, 1]; default 1e-7 (PyBullet's default, the reference's physics).
            Larger values are faster but change the physics (`SimWorld`).
        maximal_coordinates: simulate the ground and the scene's objects as rigid bodies
            (PyBullet's maximal coordinates) rather than one-body multibodies; default True
            (ours: a level-3 step at rest is about 1.7x faster). False gives the reference's
            physics (PyBullet's default for created bodies), with other rollouts
            (`m4m_core.sim.world`).
        fast_forward: jump over quiescent stretches instead of simulating them step by step
            (`m4m_core.sim.fast_forward`, our addition; the reference steps through them);
            default True.
        fast_forward_clearance: smallest distance the arm and the held object keep from every
            other body during a jumped stretch, metres, > 0; default 0.02 (PyBullet creates
            contact points from 0.02 m on).
        rest_linear_speed: objects count as at rest below this speed, m/s, > 0; default 1e-3
            (resting objects creep at about 5e-5 m/s).
        rest_angular_speed: objects count as at rest below this angular speed, rad/s, > 0;
            default 1e-2 (resting objects: about 1e-3 rad/s).
        rest_duration: how long every object must have rested before a jump, seconds, in
            [1/240, 60] (at least one physics step); default 0.25.
    """

    settle_duration: float = 2.0
    arm_max_force: float = 1e5
    push_finger_position: float = 0.2
    finger_speed: float = 0.5
    finger_motion_duration: float = 1.0
    finger_max_force: float = 10.0
    grasp_tolerance: float = 0.03
    continuity_tolerance: float = math.radians(2.0)
    retrieval_clearance: float = 0.05
    min_push_displacement: float = 0.01
    solver_iterations: int = DEFAULT_SOLVER_ITERATIONS
    sleeping: bool = False
    solver_residual_threshold: float = DEFAULT_SOLVER_RESIDUAL_THRESHOLD
    maximal_coordinates: bool = True
    fast_forward: bool = True
    fast_forward_clearance: float = 0.02
    rest_linear_speed: float = 1e-3
    rest_angular_speed: float = 1e-2
    rest_duration: float = 0.25

    def __post_init__(self) -> None:
        bounds = {
            'settle_duration': (0.0, 60.0),
            'rest_duration': (1.0 / STEPS_PER_SECOND, 60.0),
            'push_finger_position': (0.0, 0.548),
            'grasp_tolerance': (0.0, math.inf),
            'continuity_tolerance': (0.0, math.inf),
            'retrieval_clearance': (0.0, math.inf),
            'min_push_displacement': (0.0, math.inf),
        }
        for name, (low, high) in bounds.items():
            value = getattr(self, name)
            if not (math.isfinite(value) and low <= value <= high):
                msg = f'{name} must be finite and in [{low}, {high}], got {value}'
                raise ValueError(msg)
        for name in (
            'arm_max_force',
            'finger_speed',
            'finger_motion_duration',
            'finger_max_force',
            'fast_forward_clearance',
            'rest_linear_speed',
            'rest_angular_speed',
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                msg = f'{name} must be finite and > 0, got {value}'
                raise ValueError(msg)
        if not 1 <= self.solver_iterations <= MAX_SOLVER_ITERATIONS:
            msg = (
                f'solver_iterations must be in [1, {MAX_SOLVER_ITERATIONS}], '
                f'got {self.solver_iterations}'
            )
            raise ValueError(msg)
        threshold = self.solver_residual_threshold
        if not (math.isfinite(threshold) and 0.0 < threshold <= MAX_SOLVER_RESIDUAL_THRESHOLD):
            msg = (
                f'solver_residual_threshold must be in (0, {MAX_SOLVER_RESIDUAL_THRESHOLD}], '
                f'got {threshold}'
            )
            raise ValueError(msg)

    @property
    def settle_steps(self) -> int:
        """Number of physics steps of the settle."""
        return round(self.settle_duration * STEPS_PER_SECOND)

    @property
    def rest_steps(self) -> int:
        """Physics steps every object must have rested before a jump (`fast_forward`)."""
        return max(1, round(self.rest_duration * STEPS_PER_SECOND))

    @property
    def finger_steps(self) -> int:
        """Number of physics steps of the gripper opening (and of the closing)."""
        return max(1, round(self.finger_motion_duration * STEPS_PER_SECOND))


def create_world(
    scene: Scene, execution: ExecutionOptions, *, robot_urdf: str | Path | None = None
) -> SimWorld:
    """A `SimWorld` of ``scene`` with the physics settings of ``execution``.

    Args:
        scene: the scene whose objects to create.
        execution: its solver iterations, sleeping, residual threshold and coordinates are used.
        robot_urdf: the PR2 description (default: the project's ``urdf/pr2.urdf``).
    """
    return SimWorld(
        scene,
        robot_urdf=robot_urdf,
        solver_iterations=execution.solver_iterations,
        sleeping=execution.sleeping,
        solver_residual_threshold=execution.solver_residual_threshold,
        maximal_coordinates=execution.maximal_coordinates,
    )


class SimulationStatus(enum.Enum):
    """Outcome of simulating a plan."""

    OK = 'ok'
    """No violation and, if the plan has a retrieval, the OoI was retrieved."""
    VIOLATION = 'violation'
    """At least one constraint was violated."""
    NOT_RETRIEVED = 'not_retrieved'
    """No violation, but the OoI did not end up grasped and out of the shelf."""


def _pose_to_dict(pose: Pose) -> dict[str, list[float]]:
    return {'position': list(pose.position), 'orientation': list(pose.orientation)}


@dataclass(frozen=True, slots=True)
class SimulationReport:
    """What happened when a sequence of trajectories was simulated.

    Attributes:
        violations: every violated constraint, in the order found (each kind and object at
            most once per step).
        final_poses: every non-shelf object's pose at the end, by object id.
        retrieval_attempted: the sequence ended with a retrieve step.
        retrieved: the OoI was grasped and carried out of the shelf without any violation.
        simulated_time: simulated seconds (a prefix resumed from a snapshot included).
        wall_time: seconds of wall-clock time the simulation took.
        steps_executed: physics steps of the sequence (a prefix resumed from a snapshot
            included, so the same whether or not the run resumed).
        stopped_early: the run stopped at the first violation (remaining steps not simulated).
        fast_forwarded_steps: of ``steps_executed``, those the fast-forward jumped over
            (`ExecutionOptions.fast_forward`).
        resumed_time: of ``simulated_time``, the seconds of the prefix resumed from a snapshot
            rather than simulated by this run.
    """

    violations: tuple[Violation, ...]
    final_poses: Mapping[int, Pose] = field(hash=False)
    retrieval_attempted: bool
    retrieved: bool
    simulated_time: float
    wall_time: float
    steps_executed: int
    stopped_early: bool
    fast_forwarded_steps: int = 0
    resumed_time: float = 0.0

    @property
    def status(self) -> SimulationStatus:
        """OK, VIOLATION or NOT_RETRIEVED."""
        if self.violations:
            return SimulationStatus.VIOLATION
        if self.retrieval_attempted and not self.retrieved:
            return SimulationStatus.NOT_RETRIEVED
        return SimulationStatus.OK

    @property
    def ok(self) -> bool:
        """True if the status is OK."""
        return self.status is SimulationStatus.OK

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dictionary."""
        return {
            'status': self.status.value,
            'ok': self.ok,
            'retrieval_attempted': self.retrieval_attempted,
            'retrieved': self.retrieved,
            'violations': [v.to_dict() for v in self.violations],
            'final_poses': {str(k): _pose_to_dict(p) for k, p in sorted(self.final_poses.items())},
            'simulated_time': self.simulated_time,
            'wall_time': self.wall_time,
            'steps_executed': self.steps_executed,
            'stopped_early': self.stopped_early,
            'fast_forwarded_steps': self.fast_forwarded_steps,
            'resumed_time': self.resumed_time,
        }

    def to_json(self) -> str:
        """The report as indented JSON text."""
        return json.dumps(self.to_dict(), indent=1)


class PushStatus(enum.Enum):
    """Outcome of a candidate push."""

    VALID = 'valid'
    """No violation and the pushed object moved."""
    VIOLATION = 'violation'
    """A constraint was violated."""
    NOT_MOVED = 'not_moved'
    """No violation, but the pushed object moved less than the minimum displacement."""


@dataclass(frozen=True, slots=True)
class PushOutcome:
    """Result of simulating one candidate push (reference notes §2.5).

    Attributes:
        status: valid, violation or not moved.
        violations: the violations found (empty unless status is VIOLATION).
        poses: every non-shelf object's pose after the push and the settle, by object id.
        displacement: how far the pushed object's centre moved, metres.
        simulated_time: simulated seconds.
        wall_time: wall-clock seconds.
        resumed_time: of ``simulated_time``, the seconds resumed from a snapshot
            (`SimulationReport.resumed_time`).
    """

    status: PushStatus
    violations: tuple[Violation, ...]
    poses: Mapping[int, Pose] = field(hash=False)
    displacement: float
    simulated_time: float
    wall_time: float
    resumed_time: float = 0.0

    @property
    def valid(self) -> bool:
        """True if the push is valid."""
        return self.status is PushStatus.VALID

    @classmethod
    def judge(
        cls, report: SimulationReport, object_id: int, before: Pose, min_displacement: float
    ) -> PushOutcome:
        """The outcome of a simulated push (reference notes §2.5).

        Args:
            report: the simulation report of the push (possibly after a committed prefix).
            object_id: the pushed object.
            before: its pose before the push, for the displacement.
            min_displacement: the least displacement of a valid push, metres.
        """
        displacement = math.dist(before.position, report.final_poses[object_id].position)
        if report.violations:
            status = PushStatus.VIOLATION
        elif displacement > min_displacement:
            status = PushStatus.VALID
        else:
            status = PushStatus.NOT_MOVED
        return cls(
            status=status,
            violations=report.violations,
            poses=report.final_poses,
            displacement=displacement,
            simulated_time=report.simulated_time,
            wall_time=report.wall_time,
            resumed_time=report.resumed_time,
        )


_CONTINUOUS = np.array([limit.continuous for limit in ARM_LIMITS])


def _joint_gap(to: Sequence[float], frm: Sequence[float]) -> np.ndarray:
    """Difference ``to - frm`` per arm joint, wrapped to (-π, π] for continuous joints, radians."""
    delta = np.subtract(to, frm)
    wrapped = np.mod(delta + math.pi, 2 * math.pi) - math.pi
    return np.where(_CONTINUOUS, wrapped, delta)


def distance_to_object(point: Sequence[float], obj: SceneObject, pose: Pose) -> float:
    """Distance from a point to a box or cylinder at a pose (0 inside), metres."""
    return max(point_signed_distance(point, obj, pose), 0.0)


class _Run:
    """Mutable state of one simulation run."""

    def __init__(
        self,
        world: SimWorld,
        checker: ConstraintChecker,
        options: ExecutionOptions,
        *,
        stop_at_first: bool,
        fast_forward: FastForward | None,
    ) -> None:
        self.world = world
        self.checker = checker
        self.options = options
        self.stop_at_first = stop_at_first
        self.fast_forward = fast_forward
        self.steps = 0
        self.skipped = 0
        """Of `steps`, those jumped over by the fast-forward."""
        self.violations: list[Violation] = []
        self.stopped = False
        self.grasped = False
        self.attachment: int | None = None
        self.arm_hold: tuple[float, ...] = ()
        """Targets of the arm's position motors during the last settle, radians."""

    @property
    def time(self) -> float:
        return self.steps * TIME_STEP

    def add(self, violations: Sequence[Violation]) -> None:
        self.violations.extend(violations)
        if violations and self.stop_at_first:
            self.stopped = True

    def advance(self, count: int, command: Sequence[float] | None = None) -> None:
        """Simulate ``count`` physics steps, jumping over them once they are quiescent.

        Args:
            count: physics steps.
            command: the arm's commanded joint velocities (rad/s), or None while it holds.
        """
        step, check, fast = self.world.step, self.checker.check, self.fast_forward
        held = None if self.attachment is None else self.world.body_of[self.world.scene.ooi_id]
        next_try = 1
        for done in range(count):
            if fast is not None and done >= next_try:
                if fast.try_skip(count - done, command, held):
                    self.steps += count - done
                    self.skipped += count - done
                    return
                next_try = done + _RETRY_STEPS
            step()
            self.steps += 1
            found = check(self.steps * TIME_STEP)
            if found:
                self.add(found)
                if self.stopped:
                    return
            if fast is not None:
                fast.observe(held)

    def check_start(self, index: int, trajectory: JointTrajectory) -> None:
        found = self.gap_violation(index, trajectory.arm_positions(0), 'first waypoint is')
        if found is not None:
            self.add([found])

    def gap_violation(self, index: int, waypoint: Sequence[float], what: str) -> Violation | None:
        """DISCONTINUOUS_TRAJECTORY if the arm is off ``waypoint`` by more than the tolerance."""
        gap = _joint_gap(waypoint, self.world.arm_positions())
        worst = int(np.argmax(np.abs(gap)))
        if abs(gap[worst]) <= self.options.continuity_tolerance:
            return None
        text = (
            f'{what} {math.degrees(abs(gap[worst])):.2f} deg from the arm state at joint '
            f'{ARM_JOINTS[worst]}'
        )
        return Violation(ViolationKind.DISCONTINUOUS_TRAJECTORY, None, self.time, index, text)

    def execute(self, index: int, step: PlanStep) -> None:
        world, options = self.world, self.options
        trajectory = step.trajectory
        retrieving = step.kind is StepKind.RETRIEVE
        ooi = world.scene.ooi_id
        self.checker.configure(step_index=index, exempt=None, flag_other_robot_contacts=False)
        fingers = 0.0 if retrieving else options.push_finger_position
        world.hold_fingers(fingers, max_force=options.finger_max_force)
        for k in range(len(trajectory.points)):
            if k > 0:
                self._segment(trajectory, k)
            if self.stopped:
                return
            if k == step.grasp_index:
                self.checker.configure(
                    step_index=index, exempt=ooi, flag_other_robot_contacts=False
                )
                self._move_fingers(+options.finger_speed)
                world.hold_fingers(world.finger_positions()[0], max_force=options.finger_max_force)
            elif step.grasp_index is not None and k == step.grasp_index + 1:
                self._move_fingers(-options.finger_speed)
                self._grasp(index)
            if self.stopped:
                return
        self.arm_hold = world.hold_arm()
        if retrieving:
            self.checker.configure(
                step_index=index, exempt=ooi, flag_other_robot_contacts=self.grasped
            )
        self.advance(options.settle_steps)

    def _segment(self, trajectory: JointTrajectory, k: int) -> None:
        dt = trajectory.points[k].time_from_start - trajectory.points[k - 1].time_from_start
        count = round(dt * STEPS_PER_SECOND)
        if count == 0:
            return
        gap = _joint_gap(trajectory.arm_positions(k), trajectory.arm_positions(k - 1))
        velocities = (gap / dt).tolist()
        self.world.drive_arm(velocities, max_force=self.options.arm_max_force)
        self.advance(count, velocities)

    def _move_fingers(self, velocity: float) -> None:
        self.world.hold_arm()
        self.world.drive_fingers(velocity, max_force=self.options.finger_max_force)
        self.advance(self.options.finger_steps)

    def _grasp(self, index: int) -> None:
        world = self.world
        ooi = world.scene.ooi
        frame = world.link_pose(world.robot.grasp_link)
        gap = distance_to_object(frame.position, ooi, world.object_pose(ooi.id))
        if gap > self.options.grasp_tolerance:
            text = f'the grasp frame is {gap:.3f} m from the OoI after closing the gripper'
            self.add([Violation(ViolationKind.GRASP_FAILED, ooi.id, self.time, index, text)])
            return
        self.grasped = True
        self.attachment = world.attach(ooi.id)


_RETRY_STEPS = 24
"""Physics steps between two tries of the fast-forward within one stretch of steps (0.1 s)."""


DEFAULT_MAX_SNAPSHOTS = 8
"""Snapshots a `Validator` keeps by default. Push validation and the final simulation resume
from the one after the last committed push; the others are kept after candidates' replays (one
of which becomes the next committed push)."""


@dataclass(frozen=True, slots=True)
class _Snapshot:
    """The world after a violation-free prefix of push steps of a run from the scene's poses.

    Attributes:
        state: every pose and velocity.
        steps: physics steps simulated up to here.
        skipped: of those, the steps the fast-forward jumped over.
        arm_hold: targets of the arm's position motors (`_Run.arm_hold`), radians.
        poses: every non-shelf object's pose, by object id.
        off_plan: the violation a run ending with this push reports because the settled arm
            is away from the push's last waypoint (`Validator.run`), or None.
    """

    state: MotionState
    steps: int
    skipped: int
    arm_hold: tuple[float, ...]
    poses: Mapping[int, Pose] = field(hash=False)
    off_plan: Violation | None = None


def _floats(values: Sequence[float]) -> bytes:
    """The exact bits of floats (``0.0`` and ``-0.0`` differ, unlike for ``==``)."""
    return struct.pack(f'<{len(values)}d', *values)


def _step_key(step: PlanStep) -> bytes:
    """Everything of a step that its simulation depends on, exactly."""
    trajectory = step.trajectory
    head = f'{step.kind.value} {step.object_id} {step.grasp_index} {trajectory.joint_names}'
    values = [v for point in trajectory.points for v in (point.time_from_start, *point.positions)]
    return head.encode() + b'|' + _floats(values)


class Validator:
    """A PyBullet validator of plans and candidate pushes for one scene.

    The world (scene objects and the PR2) is built once; every run restores the state saved
    right after building, or a snapshot taken by an earlier run after the same first pushes
    (module docstring), so runs are independent and bit-for-bit reproducible. Not thread-safe:
    use one validator per thread or process.

    Args:
        scene: the scene; its object poses are the spawn poses tilt is measured from.
        constraints: the interaction-constraint thresholds.
        execution: how trajectories are executed.
        robot_urdf: the PR2 description (default: the project's ``urdf/pr2.urdf``).
        max_snapshots: snapshots kept, >= 0, least recently used dropped first (about 25 kB
            each for a level-3 scene). 0 keeps none: every run simulates from the start, with
            the same results.

    Raises:
        ValueError: ``max_snapshots`` is negative.
    """

    def __init__(
        self,
        scene: Scene,
        *,
        constraints: ConstraintOptions | None = None,
        execution: ExecutionOptions | None = None,
        robot_urdf: str | Path | None = None,
        max_snapshots: int = DEFAULT_MAX_SNAPSHOTS,
    ) -> None:
        if max_snapshots < 0:
            msg = f'max_snapshots must be >= 0, got {max_snapshots}'
            raise ValueError(msg)
        self.scene = scene
        self.constraints = constraints or ConstraintOptions()
        self.execution = execution or ExecutionOptions()
        self.world = create_world(scene, self.execution, robot_urdf=robot_urdf)
        self.world.reset_arm(HOME_ARM_POSITIONS, fingers=self.execution.push_finger_position)
        self._initial_state = self.world.save_state()
        spawn = {o.id: o.pose.orientation for o in scene.objects if o.kind is not ObjectKind.SHELF}
        self._checker = ConstraintChecker(self.world, self.constraints, spawn)
        execution = self.execution
        self._fast_forward = (
            FastForward(
                self.world,
                clearance=execution.fast_forward_clearance,
                rest_linear_speed=execution.rest_linear_speed,
                rest_angular_speed=execution.rest_angular_speed,
                rest_steps=execution.rest_steps,
            )
            if execution.fast_forward
            else None
        )
        self._max_snapshots = max_snapshots
        self._snapshots: OrderedDict[tuple[bytes, ...], _Snapshot] = OrderedDict()
        self._resumed = 0
        self._physics_steps = 0

    @property
    def resumed_runs(self) -> int:
        """Runs so far that resumed from a snapshot instead of simulating their first steps."""
        return self._resumed

    @property
    def physics_steps(self) -> int:
        """Physics steps simulated so far by this validator.

        Resumed prefixes and fast-forwarded steps are not counted.
        """
        return self._physics_steps

    @property
    def snapshot_count(self) -> int:
        """Snapshots currently kept (at most ``max_snapshots``)."""
        return len(self._snapshots)

    def close(self) -> None:
        """Release the PyBullet client and the snapshots."""
        self._snapshots.clear()
        self.world.close()

    def __enter__(self) -> Validator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def simulate_plan(self, plan: Plan, *, stop_at_first: bool = False) -> SimulationReport:
        """Simulate every step of a plan from the scene's poses (see `run`)."""
        return self.run(plan.steps, stop_at_first=stop_at_first)

    def run(
        self,
        steps: Sequence[PlanStep],
        *,
        poses: Mapping[int, Pose] | None = None,
        arm_start: Sequence[float] | None = None,
        stop_at_first: bool = False,
    ) -> SimulationReport:
        """Simulate trajectories in order, each followed by the settle.

        Args:
            steps: the trajectories (pushes, optionally ending with the retrieval).
            poses: start poses of some or all non-shelf objects (default: the scene's).
            arm_start: start state of the arm in `ARM_JOINTS` order, radians; the first
                trajectory must begin there. Default: the first trajectory's first waypoint.
            stop_at_first: stop at the first violation instead of reporting all.

        Without ``poses`` (or with the scene's own), the run resumes from the snapshot of the
        longest prefix of its steps kept by an earlier run from the same ``arm_start`` (module
        docstring) and keeps a snapshot after each of its pushes while nothing has been
        violated; the report is the same as from scratch, `SimulationReport.wall_time` aside.
        An ``arm_start`` equal to the first waypoint is the same start as none, so a candidate
        first push screened by `simulate_push` leaves the snapshot the final plan resumes from.

        Raises:
            PlanError: a push step names an object that is not a movable object of the scene.
        """
        self._check_steps(steps)
        started = time.perf_counter()
        if poses and all(pose == self.scene[oid].pose for oid, pose in poses.items()):
            poses = None  # the scene's own poses: a run from the built world, which it keeps
        if (
            arm_start is not None
            and steps
            and _floats([float(v) for v in arm_start])
            == _floats(steps[0].trajectory.arm_positions(0))
        ):
            arm_start = None  # the first waypoint, where a run without an arm start begins
        world = self.world
        run = _Run(
            world,
            self._checker,
            self.execution,
            stop_at_first=stop_at_first,
            fast_forward=self._fast_forward,
        )
        keys = self._keys(steps, arm_start) if not poses else None
        first, snapshot = self._longest_prefix(keys)
        if snapshot is None:
            world.restore_state(self._initial_state)
            if poses:
                world.set_object_poses(poses)
        else:
            self._resumed += 1
            run.steps, run.arm_hold = snapshot.steps, snapshot.arm_hold
            run.skipped = snapshot.skipped
        resumed_steps, resumed_skips = run.steps, run.skipped
        self._checker.reset()
        if self._fast_forward is not None:
            self._fast_forward.reset()
        fingers = self.execution.push_finger_position
        if steps and steps[0].kind is StepKind.RETRIEVE:
            fingers = 0.0
        try:
            if snapshot is not None:
                if first < len(steps):
                    self._resume(snapshot.state, run)
            elif arm_start is not None:
                world.reset_arm(arm_start, fingers=fingers)
            elif steps:
                world.reset_arm(steps[0].trajectory.arm_positions(0), fingers=fingers)
            for index in range(first, len(steps)):
                step = steps[index]
                if arm_start is not None or index > 0:
                    run.check_start(index, step.trajectory)
                if not run.stopped:
                    run.execute(index, step)
                if run.stopped:
                    break
                if step.kind is StepKind.PUSH:
                    self._after_push(run, keys[: index + 2] if keys else None, index, steps)
            if snapshot is not None and first == len(steps):
                final = dict(snapshot.poses)
                if snapshot.off_plan is not None:
                    run.add([snapshot.off_plan])
            else:
                final = world.object_poses()
        finally:
            self._physics_steps += (run.steps - run.skipped) - (resumed_steps - resumed_skips)
            if run.attachment is not None:
                world.detach(run.attachment)
        attempted = bool(steps) and steps[-1].kind is StepKind.RETRIEVE
        out_x = INTERIOR_MIN[0] - self.execution.retrieval_clearance
        retrieved = (
            attempted
            and run.grasped
            and not run.violations
            and final[self.scene.ooi_id].position[0] < out_x
        )
        return SimulationReport(
            violations=tuple(run.violations),
            final_poses=final,
            retrieval_attempted=attempted,
            retrieved=retrieved,
            simulated_time=run.time,
            wall_time=time.perf_counter() - started,
            steps_executed=run.steps,
            fast_forwarded_steps=run.skipped,
            stopped_early=run.stopped,
            resumed_time=resumed_steps * TIME_STEP,
        )

    def resumable_steps(self, steps: Sequence[PlanStep]) -> int:
        """How many leading steps ``run(steps)`` would resume from a snapshot, not simulate.

        For a run from the scene's poses and the first waypoint (no ``poses``, no
        ``arm_start``); 0 if no snapshot covers its first step. The snapshot found counts as
        used, as by a run.
        """
        return self._longest_prefix(self._keys(steps, None))[0]

    def _keys(
        self, steps: Sequence[PlanStep], arm_start: Sequence[float] | None
    ) -> tuple[bytes, ...] | None:
        """The snapshot keys of a run's start and steps, or None if none are kept."""
        if self._max_snapshots == 0:
            return None
        start = b'-' if arm_start is None else _floats([float(v) for v in arm_start])
        return (start, *(_step_key(step) for step in steps))

    def _longest_prefix(self, keys: tuple[bytes, ...] | None) -> tuple[int, _Snapshot | None]:
        """The longest prefix of steps with a snapshot: (its length, the snapshot) or (0, None).

        Args:
            keys: the start key, then one key per step (None: the run keeps no snapshots).
        """
        if keys is None:
            return 0, None
        for length in range(len(keys) - 1, 0, -1):
            prefix = keys[: length + 1]
            snapshot = self._snapshots.get(prefix)
            if snapshot is not None:
                self._snapshots.move_to_end(prefix)
                return length, snapshot
        return 0, None

    def _after_push(
        self,
        run: _Run,
        prefix: tuple[bytes, ...] | None,
        index: int,
        steps: Sequence[PlanStep],
    ) -> None:
        """Keep a snapshot after push ``index`` and, unless it is the last step, resume from it.

        Resuming from the world just saved is what a later run resuming from this snapshot
        does, so both continue identically (module docstring).

        Args:
            run: the run, just after the push and its settle.
            prefix: the keys of the run's start and steps up to ``index``, or None if the run
                keeps no snapshots.
            index: the push's index in ``steps``.
            steps: the run's steps.
        """
        last = index == len(steps) - 1
        off_plan = None
        if not any(v.step_index == index for v in run.violations):
            # (After any other violation of the push, the arm's end is no news.)
            off_plan = run.gap_violation(
                index,
                steps[index].trajectory.arm_positions(-1),
                'after the settle, the last waypoint is',
            )
        clean = not run.violations and not run.grasped
        if last and off_plan is not None:
            run.add([off_plan])
        key = prefix if clean else None
        if last and key is None:
            return
        state = self.world.motion_state()
        if key is not None:
            poses = self.world.object_poses()
            self._snapshots[key] = _Snapshot(
                state, run.steps, run.skipped, run.arm_hold, poses, off_plan
            )
            while len(self._snapshots) > self._max_snapshots:
                self._snapshots.popitem(last=False)
        if not last:
            self._resume(state, run)

    def _resume(self, state: MotionState, run: _Run) -> None:
        """Continue from the motion state after a push, with no contacts cached.

        The world's built state is restored first (dropping the contacts), then the motion
        state, then the motors as they were during the push's settle (no state holds those).
        """
        world, options = self.world, self.execution
        world.restore_state(self._initial_state)
        world.set_motion_state(state)
        world.hold_fingers(options.push_finger_position, max_force=options.finger_max_force)
        world.hold_arm(run.arm_hold)
        if self._fast_forward is not None:
            self._fast_forward.reset()

    def simulate_push(
        self,
        scene_poses: Mapping[int, Pose],
        arm_start: Sequence[float],
        trajectory: JointTrajectory,
        pushed_object_id: int,
        *,
        stop_at_first: bool = True,
    ) -> PushOutcome:
        """Simulate one candidate push (the push validation's SimulatePush); reference notes §2.5.

        Args:
            scene_poses: current poses of some or all non-shelf objects (others: scene poses).
            arm_start: the arm state before the push, `ARM_JOINTS` order, radians.
            trajectory: the push trajectory; it must start at ``arm_start``.
            pushed_object_id: the movable object meant to move.
            stop_at_first: stop simulating at the first violation (the push is invalid anyway).

        Raises:
            PlanError: ``pushed_object_id`` is not a movable object of the scene.
        """
        step = PlanStep(StepKind.PUSH, trajectory, object_id=pushed_object_id)
        report = self.run(
            [step], poses=scene_poses, arm_start=arm_start, stop_at_first=stop_at_first
        )
        before = scene_poses.get(pushed_object_id, self.scene[pushed_object_id].pose)
        return PushOutcome.judge(
            report, pushed_object_id, before, self.execution.min_push_displacement
        )

    def _check_steps(self, steps: Sequence[PlanStep]) -> None:
        for index, step in enumerate(steps):
            if step.kind is not StepKind.PUSH:
                continue
            oid = step.object_id
            if oid is None or oid not in self.scene or not self.scene[oid].is_movable:
                what = 'not in the scene' if oid not in self.scene else 'not movable'
                msg = f'pushed object {oid} is {what} (scene {self.scene.name or "?"})'
                raise PlanError(msg, location=f'step {index} field object_id')
