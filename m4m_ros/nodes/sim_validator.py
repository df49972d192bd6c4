"""sim_validator: PyBullet simulation of candidate trajectories as the ``~/validate`` service.

Design "sim_validator". ``m4m_msgs/ValidateTrajectories``: every candidate is simulated with
`m4m_core.sim.validator.Validator` (the simulator `m4m plan` validates with) from the request's
scene and arm state, followed by the settling period. A candidate that pushes
``pushed_object_id`` is valid if nothing is violated and the object moved more than
``execution.min_push_displacement`` (`Validator.simulate_push`, reference notes §2.5); a
retrieval (``grasp_object_id`` = the OoI, the gripper closing at ``grasp_point_index``) is valid
if nothing is violated and the OoI came out of the shelf. Each outcome lists the violations
(``step_index`` = the candidate's index), every non-shelf object's final pose and the ids of the
objects that moved.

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

import numpy as np
from m4m_msgs.msg import CandidateOutcome, ObjectPose
from m4m_msgs.srv import ValidateTrajectories
from rclpy.node import Node

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import PlanError, PlanStep, StepKind
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.constraints import ConstraintOptions
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.validator import Validator
from m4m_ros.conversions import MessageError, pose_to_msg, trajectory_from_msg, violation_to_msg
from m4m_ros.nodes import run_node
from m4m_ros.nodes.arm_planner import RequestError, request_scene, start_positions, time_budget
from m4m_ros.params import declare_options

CACHED_SCENES = 4
"""Validators (one PyBullet world each) kept for reuse, most recently used first."""

MOVED_DISTANCE = 1e-3
"""An object counts as moved if its centre ends farther than this from its scene pose, metres."""

Response = ValidateTrajectories.Response


class SimValidatorNode(Node):
    """The ``~/validate`` service (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('sim_validator')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]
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
        super().destroy_node()  # type: ignore[no-untyped-call]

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
        started = time.perf_counter()
        response.seed = request.seed
        response.first_valid_index = -1
        try:
            self._validate(request, response)
        except RequestError as err:
            response.error_code, response.error_message = err.code, f'validate: {err.message}'
        except MessageError as err:
            response.error_code = Response.INVALID_INPUT
            response.error_message = f'validate: {err}'
        except Exception as err:  # answered, logged, the node keeps serving
            response.error_code = Response.INTERNAL_ERROR
            response.error_message = f'validate: internal error: {err!r}'
        if response.error_code not in (Response.SUCCESS, Response.TIMEOUT):
            response.outcomes = []
            self._log.warning(response.error_message)
        response.simulation_time = time.perf_counter() - started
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
        steps = []
        for index, msg in enumerate(request.candidates):
            trajectory = trajectory_from_msg(msg, f'candidates[{index}]')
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
        validator = self._validator(scene)
        poses = {o.id: o.pose for o in scene.objects if o.kind is not ObjectKind.SHELF}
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
            outcome = self._simulate(validator, step, poses, arm_start, request, index)
            if outcome.valid and response.first_valid_index < 0:
                response.first_valid_index = index
            outcomes.append(outcome)
        response.outcomes = outcomes

    def _simulate(
        self,
        validator: Validator,
        step: PlanStep,
        poses: Mapping[int, Pose],
        arm_start: np.ndarray,
        request: ValidateTrajectories.Request,
        index: int,
    ) -> CandidateOutcome:
        started = time.perf_counter()
        stop = bool(request.stop_at_first_violation)
        if step.kind is StepKind.PUSH:
            assert step.object_id is not None
            push = validator.simulate_push(
                poses,
                [float(v) for v in arm_start],
                step.trajectory,
                step.object_id,
                stop_at_first=stop,
            )
            violations, final, valid = push.violations, push.poses, push.valid
        else:
            report = validator.run(
                [step],
                arm_start=[float(v) for v in arm_start],
                stop_at_first=stop,
            )
            violations, final, valid = report.violations, report.final_poses, report.ok
        violation_msgs = [violation_to_msg(v) for v in violations]
        for v in violation_msgs:
            v.step_index = index
        moved = [
            oid
            for oid, pose in sorted(final.items())
            if oid in poses and math.dist(pose.position, poses[oid].position) > MOVED_DISTANCE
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
        )


def main(args: list[str] | None = None) -> int:
    """Run one sim_validator node until SIGINT."""
    return run_node(SimValidatorNode, 'sim_validator', args)


if __name__ == '__main__':
    raise SystemExit(main())
