"""Executing plan steps in PyBullet and collecting constraint violations (`Execution`).

docs/reference.md §2.3-2.5 and §12.5: the arm is teleported (robot-object collisions off) to the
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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from m4m_core.collision.primitives import point_signed_distance
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.robot.pr2 import ARM_JOINTS, ARM_LIMITS
from m4m_core.scene.model import Scene, SceneObject
from m4m_core.sim.constraints import ConstraintChecker, Violation, ViolationKind
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.fast_forward import FastForward
from m4m_core.sim.world import (
    STEPS_PER_SECOND,
    TIME_STEP,
    SimWorld,
)

_RETRY_STEPS = 24
"""Physics steps between two tries of the fast-forward within one stretch of steps (0.1 s)."""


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


_CONTINUOUS = np.array([limit.continuous for limit in ARM_LIMITS])


def _joint_gap(to: Sequence[float], frm: Sequence[float]) -> np.ndarray:
    """Difference ``to - frm`` per arm joint, wrapped to (-π, π] for continuous joints, radians."""
    delta = np.subtract(to, frm)
    wrapped = np.mod(delta + math.pi, 2 * math.pi) - math.pi
    return np.where(_CONTINUOUS, wrapped, delta)


def distance_to_object(point: Sequence[float], obj: SceneObject, pose: Pose) -> float:
    """Distance from a point to a box or cylinder at a pose (0 inside), metres."""
    return max(point_signed_distance(point, obj, pose), 0.0)


class Execution:
    """One simulation run: drives the arm and fingers along plan steps and collects violations."""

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
        """Simulated time so far, seconds."""
        return self.steps * TIME_STEP

    def add(self, violations: Sequence[Violation]) -> None:
        """Record violations; the run stops at the first if ``stop_at_first``."""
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
        """DISCONTINUOUS_TRAJECTORY if step ``index`` does not start where the arm is."""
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
        """Drive the arm and fingers along step ``index``, then settle the world."""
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
