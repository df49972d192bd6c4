"""The sim_validator nodes as a `SimulatorPool`: push validation's transport over ROS.

`m4m_core.planning.push_validation.PushValidation` decides what is simulated, in which order,
which candidate is chosen and what still fits in the time left, over ROS as in-process; this
pool only carries each simulation to a ``sim_validator``'s ``~/validate`` service
(``m4m_msgs/srv/ValidateTrajectories``) and its outcome back. A `PushTask` travels as the
problem's initial scene, the committed steps, the objects' current poses and the candidate; the
node judges it with the core's `m4m_core.planning.simulator_pool.evaluate`, so a candidate gets
the outcome it gets in-process, and the plan is the one `m4m plan` makes.

Candidates of a batch go out side by side, one per instance, round robin; a simulation whose
instance dies or does not answer goes to the next instance. Each instance keeps its own
snapshots of the committed pushes (one `Validator` per scene), so a later push costs only its
own simulation there too.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from m4m_msgs.msg import ObjectPose
from m4m_msgs.srv import ValidateTrajectories
from rclpy.client import Client

from m4m_core.plan.model import PlanStep, StepKind
from m4m_core.planning.simulator_pool import PushTask
from m4m_core.scene.model import Scene
from m4m_core.sim.report import PushOutcome, PushStatus, SimulationReport
from m4m_ros.conversions import (
    plan_step_to_msg,
    pose_from_msg,
    pose_to_msg,
    scene_to_msg,
    trajectory_times,
    trajectory_to_msg,
    violation_from_msg,
)
from m4m_ros.remote import NodeUnavailableError, Remote

Response = ValidateTrajectories.Response


class ValidatorNodePool:
    """`SimulatorPool` over the ``~/validate`` services of the sim_validator nodes.

    Args:
        remote: the goal's call helper (cancel flag, discovery wait).
        scene: the problem's initial scene (every simulation starts from it).
        clients: the sim_validator clients, in preference order.
        timeout: timeout of one simulation call, seconds.
        executor: threads for the simulations of a batch side by side.
        worlds: the perturbed worlds' initial scenes; world k is ``worlds[k - 1]``.

    Attributes:
        lost: the services that stopped answering (not used again by this pool).
        answered: simulations answered, by service name.
    """

    def __init__(
        self,
        remote: Remote,
        scene: Scene,
        clients: Sequence[Client],
        timeout: float,
        executor: ThreadPoolExecutor,
        worlds: Sequence[Scene] = (),
    ) -> None:
        self.remote = remote
        self.scene = scene
        self.clients = list(clients)
        self.timeout = timeout
        self.lost: list[str] = []
        self.answered = {c.srv_name: 0 for c in self.clients}
        self._executor = executor
        self._scene_msgs = [scene_to_msg(s) for s in (scene, *worlds)]
        self._lock = threading.Lock()
        self._submitted = 0
        self._prefixes: dict[tuple[str, int], tuple[PlanStep, ...]] = {}

    @property
    def parallel(self) -> int:
        """The instances still answering (at least 1, so that a lost one is reported)."""
        return max(1, len(self._alive()))

    def _alive(self) -> list[Client]:
        with self._lock:
            return [c for c in self.clients if c.srv_name not in self.lost]

    def resumable_steps(self, steps: Sequence[PlanStep], world: int = 0) -> int:
        """See `SimulatorPool`: the committed steps the preferred instance last replayed."""
        alive = self._alive()
        if not alive:
            return 0
        with self._lock:
            seen = self._prefixes.get((alive[0].srv_name, world), ())
        shared = 0
        for mine, theirs in zip(steps[:-1], seen, strict=False):
            if mine != theirs:
                break
            shared += 1
        return shared

    def simulate(self, task: PushTask) -> PushOutcome:
        """See `SimulatorPool`: on the first instance that answers."""
        return self._push(task, 0)

    def submit(self, task: PushTask) -> Future[PushOutcome]:
        """See `SimulatorPool`: the batch's candidates go to the instances in turn."""
        with self._lock:
            slot = self._submitted
            self._submitted += 1
        return self._executor.submit(self._push, task, slot)

    def run(self, steps: Sequence[PlanStep], world: int = 0) -> SimulationReport:
        """See `SimulatorPool`: the whole plan on the first instance that answers."""
        *committed, last = steps
        request = self._request(committed, last, {}, world, stop_at_first=False)
        outcome = self._call(request, tuple(committed), world, 0)
        return SimulationReport(
            violations=tuple(violation_from_msg(v) for v in outcome.violations),
            final_poses={p.id: pose_from_msg(p.pose) for p in outcome.final_poses},
            retrieval_attempted=last.kind is StepKind.RETRIEVE,
            retrieved=bool(outcome.retrieved),
            simulated_time=float(outcome.simulated_duration),
            wall_time=float(outcome.simulation_time),
            steps_executed=0,
            stopped_early=False,
            resumed_time=float(outcome.resumed_duration),
        )

    def close(self) -> None:
        """Nothing to release: the instances live on, the executor is the node's."""

    def _push(self, task: PushTask, slot: int) -> PushOutcome:
        push = PlanStep(StepKind.PUSH, task.trajectory, object_id=task.object_id)
        request = self._request(task.committed, push, task.poses, task.world, stop_at_first=True)
        request.min_push_displacement = task.min_displacement
        outcome = self._call(request, task.committed, task.world, slot)
        poses = {p.id: pose_from_msg(p.pose) for p in outcome.final_poses}
        violations = tuple(violation_from_msg(v) for v in outcome.violations)
        if violations:
            status = PushStatus.VIOLATION
        elif outcome.valid:
            status = PushStatus.VALID
        else:
            status = PushStatus.NOT_MOVED
        before = task.poses[task.object_id].position
        return PushOutcome(
            status=status,
            violations=violations,
            poses=poses,
            displacement=math.dist(before, poses[task.object_id].position),
            simulated_time=float(outcome.simulated_duration),
            wall_time=float(outcome.simulation_time),
            resumed_time=float(outcome.resumed_duration),
        )

    def _request(
        self,
        committed: Sequence[PlanStep],
        step: PlanStep,
        poses: Any,
        world: int,
        *,
        stop_at_first: bool,
    ) -> ValidateTrajectories.Request:
        trajectory = step.trajectory
        request = ValidateTrajectories.Request(
            scene=self._scene_msgs[world],
            committed=[plan_step_to_msg(s) for s in committed],
            current_poses=[
                ObjectPose(id=oid, pose=pose_to_msg(pose)) for oid, pose in sorted(poses.items())
            ],
            candidates=[trajectory_to_msg(trajectory)],
            candidate_times=trajectory_times(trajectory),
            pushed_object_id=step.object_id if step.kind is StepKind.PUSH else -1,
            grasp_object_id=self.scene.ooi_id if step.kind is StepKind.RETRIEVE else -1,
            start_positions=[] if committed else [float(v) for v in trajectory.arm_positions(0)],
            stop_at_first_violation=stop_at_first,
            time_budget=self.timeout,
        )
        if step.kind is StepKind.RETRIEVE:
            if step.grasp_index is None:
                msg = 'a retrieve step without a grasp index cannot be simulated'
                raise ValueError(msg)
            request.grasp_point_index = step.grasp_index + 1
        return request

    def _call(
        self,
        request: ValidateTrajectories.Request,
        committed: tuple[PlanStep, ...],
        world: int,
        slot: int,
    ) -> Any:
        """The one outcome of a one-candidate request; fails over to the other instances."""
        while True:
            alive = [c for c in self._alive() if c.service_is_ready()]
            if not alive:
                alive = [c for c in self._alive() if self.remote.ready(c, self.remote.discovery)]
            if not alive:
                names = ', '.join(c.srv_name for c in self.clients) or 'none found'
                msg = f'SimulatePush: no sim_validator answers (tried {names})'
                raise NodeUnavailableError(msg)
            client = alive[slot % len(alive)]
            try:
                response = self.remote.call(client, request, self.timeout, 'SimulatePush')
            except NodeUnavailableError as err:
                log = self.remote.node.get_logger()  # type: ignore[no-untyped-call]  # untyped rclpy
                log.warning(f'{err}; failing over')
                with self._lock:
                    self.lost.append(client.srv_name)
                continue
            if response.error_code != Response.SUCCESS or not response.outcomes:
                msg = f'SimulatePush: {client.srv_name}: {response.error_message or "no outcome"}'
                raise NodeUnavailableError(msg)
            with self._lock:
                self._prefixes[client.srv_name, world] = committed
                self.answered[client.srv_name] += 1
            return response.outcomes[0]
