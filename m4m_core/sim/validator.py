"""A PyBullet validator of plans and candidate pushes for one scene (`Validator`).

Candidate pushes (`Validator.simulate_push`, reference `SimPushesDefault`) restore a state saved
once after the world was built, so each call is cheap and bit-for-bit reproducible.

Runs from the scene's poses resume from snapshots of earlier runs' first pushes
(`m4m_core.sim.snapshots`); how steps are executed is `m4m_core.sim.execution`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from m4m_core.geometry import Pose
from m4m_core.plan.errors import PlanError
from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.scene.shelf import INTERIOR_MIN
from m4m_core.sim.constraints import ConstraintChecker, ConstraintOptions
from m4m_core.sim.execution import Execution, create_world
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.fast_forward import FastForward
from m4m_core.sim.report import PushOutcome, SimulationReport
from m4m_core.sim.snapshots import DEFAULT_MAX_SNAPSHOTS, Snapshot, SnapshotCache, float_bits
from m4m_core.sim.world import (
    TIME_STEP,
    MotionState,
)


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
        self._snapshots = SnapshotCache(max_snapshots)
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
            and float_bits([float(v) for v in arm_start])
            == float_bits(steps[0].trajectory.arm_positions(0))
        ):
            arm_start = None  # the first waypoint, where a run without an arm start begins
        world = self.world
        run = Execution(
            world,
            self._checker,
            self.execution,
            stop_at_first=stop_at_first,
            fast_forward=self._fast_forward,
        )
        keys = self._snapshots.keys(steps, arm_start) if not poses else None
        first, snapshot = self._snapshots.longest_prefix(keys)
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
        return self._snapshots.longest_prefix(self._snapshots.keys(steps, None))[0]

    def _after_push(
        self,
        run: Execution,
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
            self._snapshots.keep(
                key, Snapshot(state, run.steps, run.skipped, run.arm_hold, poses, off_plan)
            )
        if not last:
            self._resume(state, run)

    def _resume(self, state: MotionState, run: Execution) -> None:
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
        """Simulate one candidate push (SimulatePush; docs/reference.md §2.5).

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
