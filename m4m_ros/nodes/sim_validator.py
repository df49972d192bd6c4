"""sim_validator: PyBullet simulation of candidate trajectories as the ``~/validate`` service.

``m4m_msgs/ValidateTrajectories``: every candidate is simulated with
`m4m_core.sim.validator.Validator` (the simulator `m4m plan` validates with), after the
request's committed steps, followed by the settling period. A candidate that pushes
``pushed_object_id`` is judged by the core's `m4m_core.planning.simulator_pool.evaluate` (the
judgement of `m4m plan`, paper §IV-C): with nothing committed it is simulated alone from the
current poses, otherwise after replaying the committed steps from the scene; it is valid if
nothing is violated and the object moved more than the request's ``min_push_displacement`` (or
``execution.min_push_displacement``). A push's rollout always ends at its first violation. A
retrieval (``grasp_object_id`` = the OoI, the gripper closing at ``grasp_point_index``) is valid
if nothing is violated and the OoI came out of the shelf. Each outcome lists the violations
(``step_index`` = the candidate's index), every non-shelf object's final pose, the ids of the
objects that moved and the simulated and resumed durations.

Several instances may run (``--ros-args -r __node:=sim_validator_1``); the planner spreads
candidates over them. One request is simulated at a time per instance (PyBullet is not
thread-safe); validators are kept for the last `CACHED_SCENES` scenes. Parameters:
``constraints.*`` = `ConstraintOptions`, ``execution.*`` = `ExecutionOptions`.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from m4m_msgs.msg import CandidateOutcome, ObjectPose
from m4m_msgs.srv import ValidateTrajectories
from rclpy.node import Node

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.errors import PlanError
from m4m_core.plan.model import PlanStep, StepKind
from m4m_core.planning.simulator_pool import PushTask, evaluate
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.constraints import ConstraintOptions
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.validator import Validator
from m4m_ros.conversions import (
    MessageError,
    plan_step_from_msg,
    pose_from_msg,
    pose_to_msg,
    trajectory_from_msg,
    violation_to_msg,
)
from m4m_ros.nodes import run_node
from m4m_ros.params import declare_options
from m4m_ros.requests import RequestError, answer, request_scene, start_positions, time_budget

CACHED_SCENES = 12
"""Validators (one PyBullet world each) kept for reuse, most recently used first: a planning
run uses one per world, its nominal scene and each perturbed copy."""

MOVED_DISTANCE = 1e-3
"""An object counts as moved if its centre ends farther than this from its scene pose, metres."""

Response = ValidateTrajectories.Response


class SimValidatorNode(Node):
    """The ``~/validate`` service (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('sim_validator')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        self._constraints = declare_options(self, ConstraintOptions, 'constraints.')
        self._execution = declare_options(self, ExecutionOptions, 'execution.')
        self._validators: OrderedDict[Scene, Validator] = OrderedDict()
        self.create_service(ValidateTrajectories, '~/validate', self._on_validate)
        self._log.info('serving ~/validate')

    def close(self) -> None:
        """Release every PyBullet client."""
        for validator in self._validators.values():
            validator.close()
        self._validators.clear()

    def destroy_node(self) -> None:
        """Release the simulators, then the node."""
        self.close()
        super().destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations

    def _validator(self, scene: Scene) -> Validator:
        validator = self._validators.pop(scene, None)
        if validator is None:
            validator = Validator(scene, constraints=self._constraints, execution=self._execution)
            while len(self._validators) >= CACHED_SCENES:
                _, old = self._validators.popitem(last=False)
                old.close()
        self._validators[scene] = validator
        return validator

    def _on_validate(
        self, request: ValidateTrajectories.Request, response: ValidateTrajectories.Response
    ) -> ValidateTrajectories.Response:
        response.seed = request.seed
        response.first_valid_index = -1
        quiet = (Response.SUCCESS, Response.TIMEOUT)
        response.simulation_time = answer(
            'validate', self._validate, request, response, self._log, quiet=quiet
        )
        if response.error_code not in quiet:
            response.outcomes = []
        return response

    def _steps(self, request: ValidateTrajectories.Request, scene: Scene) -> list[PlanStep]:
        pushed, grasped = int(request.pushed_object_id), int(request.grasp_object_id)
        if (pushed >= 0) == (grasped >= 0):
            raise MessageError(
                field='pushed_object_id',
                reason='exactly one of pushed_object_id and grasp_object_id must be >= 0 '
                f'(got {pushed} and {grasped})',
            )
        if pushed >= 0 and (pushed not in scene or scene[pushed].kind is not ObjectKind.MOVABLE):
            what = 'not in the scene' if pushed not in scene else 'not a movable object'
            raise RequestError(
                Response.UNKNOWN_OBJECT, f'pushed_object_id: object {pushed} is {what}'
            )
        if grasped >= 0 and grasped != scene.ooi_id:
            what = 'not in the scene' if grasped not in scene else 'not the OoI'
            raise RequestError(
                Response.UNKNOWN_OBJECT, f'grasp_object_id: object {grasped} is {what}'
            )
        if not request.candidates:
            raise MessageError(field='candidates', reason='no candidate trajectory')
        times = list(request.candidate_times)
        if times and len(times) != sum(len(msg.points) for msg in request.candidates):
            reason = f'has {len(times)} times, not one per candidate point'
            raise MessageError(field='candidate_times', reason=reason)
        steps = []
        for index, msg in enumerate(request.candidates):
            mine, times = times[: len(msg.points)], times[len(msg.points) :]
            trajectory = trajectory_from_msg(msg, f'candidates[{index}]', mine, 'candidate_times')
            try:
                if pushed >= 0:
                    steps.append(PlanStep(StepKind.PUSH, trajectory, object_id=pushed))
                else:
                    grasp = int(request.grasp_point_index) - 1
                    steps.append(PlanStep(StepKind.RETRIEVE, trajectory, grasp_index=grasp))
            except PlanError as err:
                field = 'grasp_point_index' if 'grasp' in err.location else f'candidates[{index}]'
                raise MessageError(field=field, reason=err.reason) from err
        return steps

    def _validate(
        self, request: ValidateTrajectories.Request, response: ValidateTrajectories.Response
    ) -> None:
        scene = request_scene(request.scene)
        arm_start = start_positions(request.start_positions)
        deadline = Deadline(time_budget(request.time_budget))
        steps = self._steps(request, scene)
        committed = tuple(
            plan_step_from_msg(s, f'committed[{i}]') for i, s in enumerate(request.committed)
        )
        poses = _current_poses(request, scene)
        validator = self._validator(scene)
        outcomes: list[CandidateOutcome] = []
        response.error_code = Response.SUCCESS
        for index, step in enumerate(steps):
            skip = response.first_valid_index >= 0 and request.stop_at_first_valid
            if skip or deadline.expired:
                if deadline.expired and not skip:
                    response.error_code = Response.TIMEOUT
                    response.error_message = (
                        f'validate: the budget of {request.time_budget:g} s ran out after '
                        f'{index} of {len(steps)} candidates'
                    )
                outcomes.append(CandidateOutcome(simulated=False))
                continue
            run = _Candidate(committed, step, poses, arm_start, index)
            outcome = self._simulate(validator, run, request)
            if outcome.valid and response.first_valid_index < 0:
                response.first_valid_index = index
            outcomes.append(outcome)
        response.outcomes = outcomes

    def _simulate(
        self, validator: Validator, run: _Candidate, request: ValidateTrajectories.Request
    ) -> CandidateOutcome:
        started = time.perf_counter()
        step = run.step
        if step.kind is StepKind.PUSH:
            assert step.object_id is not None
            start = step.trajectory.arm_positions(0)
            if not run.committed and not np.allclose(run.arm_start, start, atol=1e-9):
                raise MessageError(
                    field='start_positions',
                    reason=f'candidates[{run.index}] is a push: it starts at its first point',
                )
            displacement = float(request.min_push_displacement)
            task = PushTask(
                run.committed,
                step.trajectory,
                step.object_id,
                run.poses,
                displacement if displacement > 0 else self._execution.min_push_displacement,
            )
            push = evaluate(validator, task)
            violations, final, valid, retrieved = push.violations, push.poses, push.valid, False
            simulated, resumed = push.simulated_time, push.resumed_time
        else:
            report = validator.run(
                [*run.committed, step],
                arm_start=None if run.committed else [float(v) for v in run.arm_start],
                stop_at_first=bool(request.stop_at_first_violation),
            )
            violations, final, valid = report.violations, report.final_poses, report.ok
            retrieved, simulated, resumed = (
                report.retrieved,
                report.simulated_time,
                report.resumed_time,
            )
        violation_msgs = [violation_to_msg(v) for v in violations]
        for v in violation_msgs:
            v.step_index = run.index
        moved = [
            oid
            for oid, pose in sorted(final.items())
            if oid in run.poses
            and math.dist(pose.position, run.poses[oid].position) > MOVED_DISTANCE
        ]
        return CandidateOutcome(
            simulated=True,
            valid=bool(valid),
            violations=violation_msgs,
            final_poses=[
                ObjectPose(id=oid, pose=pose_to_msg(p)) for oid, p in sorted(final.items())
            ],
            moved_ids=moved,
            simulation_time=time.perf_counter() - started,
            simulated_duration=float(simulated),
            resumed_duration=float(resumed),
            retrieved=bool(retrieved),
        )


@dataclass(frozen=True, slots=True)
class _Candidate:
    """One candidate of a request, with what it is simulated after."""

    committed: tuple[PlanStep, ...]
    step: PlanStep
    poses: Mapping[int, Pose]
    arm_start: np.ndarray
    index: int


def _current_poses(request: ValidateTrajectories.Request, scene: Scene) -> dict[int, Pose]:
    """Each non-shelf object's pose after the committed steps (the request's, else the scene's)."""
    poses = {o.id: o.pose for o in scene.objects if o.kind is not ObjectKind.SHELF}
    for index, item in enumerate(request.current_poses):
        if int(item.id) not in poses:
            raise MessageError(
                field=f'current_poses[{index}].id',
                reason=f'object {item.id} is not a non-shelf object of the scene',
            )
        poses[int(item.id)] = pose_from_msg(item.pose, f'current_poses[{index}].pose')
    return poses


def main(args: list[str] | None = None) -> int:
    """Run one sim_validator node until SIGINT."""
    return run_node(SimValidatorNode, 'sim_validator', args)


if __name__ == '__main__':
    raise SystemExit(main())
