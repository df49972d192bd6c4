"""planner: the M4M loop (paper Algorithm 1) over the planning nodes, as the Retrieve action.

`m4m_core.planning.m4m.loop.plan_m4m` runs here unchanged, with the remote ports of
`m4m_ros.remote_ports`: retrieval (π̂ with the NGR, and the final retrievals) on
``/arm_planner/plan_retrieval``, CBS on ``/mapf_planner/plan_mapf``, PlanPush on
``/arm_planner/plan_push``, and SimulatePush by the core's
`m4m_core.planning.push_validation.PushValidation` (what is simulated, the order, the choice by
the ``selection`` parameter, the time margin) on ``~/validate`` of every ``sim_validator``
instance found (the ``validators`` parameter, or every ``ValidateTrajectories`` service named
``.../validate``; `m4m_ros.validator_pool`). This module holds only the goal handling.

Randomness: each retrieval and push planning call gets its own seed, drawn from the loop's one
generator (`m4m_core.planning.m4m.stages.stage_seed`), and the node plans with
``default_rng(seed)``: the in-process ports of `m4m plan` (`m4m_core.wiring.default_ports`) seed
every call the same way, so this node gives the plan `m4m plan` gives for the same scene,
options and seed.

Interfaces: the ``~/retrieve`` action (``m4m_msgs/action/Retrieve``; ``/retrieve`` is a
deprecated alias, served for one release) and the ``~/retrieve_object`` service
(``m4m_msgs/srv/RetrieveObject``, the same as one blocking call). One retrieval at a time (BUSY
otherwise); unknown object → UNKNOWN_OBJECT; bad algorithm or budget (not a finite number of
seconds > 0; 0 is refused, there is no default budget) → INVALID_INPUT; no
scene on ``scene_topic`` nor from ``get_scene_service`` → NO_SCENE; a planning node that does not
answer → NODE_UNAVAILABLE (no call outlasts the budget plus ``call_margin``; a node restarted
during a call is asked again, `m4m_ros.remote.Remote.call`). On shutdown (SIGINT, SIGTERM) the
goal in flight ends with NODE_UNAVAILABLE within `POLL` seconds and its result is sent before
the node is destroyed (`m4m_ros.nodes.Draining`); goals arriving meanwhile get NODE_UNAVAILABLE
at once. Cancelling stops the search within `POLL` seconds (a simulation already sent finishes
on its sim_validator unwaited). With ``execute``, the plan goes to the executor's ``ExecutePlan``
action and the result reports its outcome (EXECUTION_FAILED if it failed).
The scene, NGR, MAPF paths, pushes and retrieval are published as latched RViz markers on
``~/markers``.

Parameters (``m4m_ros.params.declare_options``, with their documented bounds;
``config/planner.yaml``): the `M4MOptions` fields except `NODE_EXCLUDED_OPTIONS`, and the
node's own wiring and timeouts, `PlannerNodeOptions`.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from m4m_msgs.action import ExecutePlan, Retrieve
from m4m_msgs.msg import MapfPath, PlanningStatistics
from m4m_msgs.msg import Scene as SceneMsg
from m4m_msgs.srv import (
    GetScene,
    PlanMapf,
    PlanPush,
    PlanRetrieval,
    RetrieveObject,
    ValidateTrajectories,
)
from rclpy.action import ActionServer, CancelResponse  # type: ignore[attr-defined]  # rclpy.action re-exports these implicitly (no __all__)
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.client import Client
from rclpy.node import Node

from m4m_core.deadline import Deadline
from m4m_core.options import bound, check_options
from m4m_core.planning.m4m.loop import plan_m4m
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.m4m.ports import M4MPorts
from m4m_core.planning.m4m.results import M4MResult
from m4m_core.planning.push_validation import PushValidation
from m4m_core.planning.robustness import robustness_for
from m4m_core.planning.status import PlanningStatus
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.uncertainty import UncertaintyOptions
from m4m_ros.action_client import LockedActionClient
from m4m_ros.conversions import (
    MessageError,
    plan_to_msg,
    scene_from_msg,
    statistics_to_msg,
)
from m4m_ros.marker_topic import MarkerTopic
from m4m_ros.markers import plan_markers
from m4m_ros.nodes import run_node
from m4m_ros.params import declare_options, options_from_params
from m4m_ros.qos import LATCHED
from m4m_ros.remote import (
    POLL,
    GoalCancelledError,
    NodeStoppingError,
    NodeUnavailableError,
    Progress,
    Remote,
)
from m4m_ros.remote_ports import (
    FeedbackValidation,
    RemoteMapf,
    RemotePushPlanner,
    RemoteRetrieval,
)
from m4m_ros.status_codes import planning_code
from m4m_ros.validator_pool import ValidatorNodePool

DEPRECATED_ACTION = '/retrieve'
"""The Retrieve action's former global name, still served for one release (docs/ros.md)."""
NODE_EXCLUDED_OPTIONS = frozenset(
    {'budget', 'seed', 'algorithm', 'push', 'workers', 'uncertainty'}
)
"""`M4MOptions` fields that are not parameters of this node: the budget, seed and algorithm come
with each request; PlanPush's options are the arm_planner's (``push.*``); ``workers`` sizes the
in-process simulator pool, and this node simulates on the sim_validator nodes it finds; the
uncertainty model's fields are the parameters ``uncertainty.*``."""
R = Retrieve.Result


@dataclass(frozen=True, slots=True)
class RetrieveRequest:
    """The fields shared by the Retrieve goal and the RetrieveObject request."""

    object_id: int
    algorithm: str
    time_budget: float
    seed: int
    execute: bool


@dataclass(frozen=True, slots=True)
class PlannerNodeOptions:
    """The node's own parameters: where the other nodes are, and its timeouts.

    Attributes:
        arm_planner: the arm_planner node's name (its ``plan_retrieval`` and ``plan_push``
            services); read at start.
        mapf_planner: the mapf_planner node's name (its ``plan_mapf`` service); read at start.
        validators: the ValidateTrajectories services to use; ``['']``: every service named
            ``.../validate`` found.
        scene_topic: the latched ``m4m_msgs/Scene`` topic; read at start.
        get_scene_service: the GetScene service asked when no scene came on the topic; read at
            start.
        execute_action: the executor's ExecutePlan action; read at start.
        discovery_timeout: how long to wait for a service to appear, seconds (> 0).
        call_margin: added to the remaining budget as a service call's timeout, seconds (>= 0).
        validation_timeout: timeout of one SimulatePush call, seconds (> 0).
        execution_timeout: timeout of the ExecutePlan goal, seconds (> 0).
        min_push_displacement: least displacement of the pushed object for a valid push,
            metres (>= 0).
    """

    arm_planner: str = field(default='/arm_planner', metadata={'read_only': True})
    mapf_planner: str = field(default='/mapf_planner', metadata={'read_only': True})
    validators: tuple[str, ...] = ('',)
    scene_topic: str = field(default='/scene_ingestion/scene', metadata={'read_only': True})
    get_scene_service: str = field(
        default='/scene_ingestion/get_scene', metadata={'read_only': True}
    )
    execute_action: str = field(default='/executor/execute_plan', metadata={'read_only': True})
    discovery_timeout: float = field(
        default=5.0, metadata=bound(unit='s', min=0.0, min_exclusive=True)
    )
    call_margin: float = field(default=10.0, metadata=bound(unit='s', min=0.0))
    validation_timeout: float = field(
        default=60.0, metadata=bound(unit='s', min=0.0, min_exclusive=True)
    )
    execution_timeout: float = field(
        default=600.0, metadata=bound(unit='s', min=0.0, min_exclusive=True)
    )
    min_push_displacement: float = field(default=0.01, metadata=bound(unit='m', min=0.0))

    def __post_init__(self) -> None:
        check_options(self)


class PlannerNode(Node):
    """The Retrieve action and RetrieveObject service (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('planner')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        declare_options(self, M4MOptions, exclude=NODE_EXCLUDED_OPTIONS)
        declare_options(self, UncertaintyOptions, 'uncertainty.')
        wiring = declare_options(self, PlannerNodeOptions)
        self._group = ReentrantCallbackGroup()
        self._busy = threading.Lock()
        self._stopping = threading.Event()
        self._scene_lock = threading.Lock()
        self._scene_msg: SceneMsg | None = None
        self._pool = ThreadPoolExecutor(max_workers=8, thread_name_prefix='planner')
        self._progress: Progress | None = None
        self._arm_retrieval = self.create_client(
            PlanRetrieval,
            f'{wiring.arm_planner}/plan_retrieval',
            callback_group=self._group,
        )
        self._arm_push = self.create_client(
            PlanPush, f'{wiring.arm_planner}/plan_push', callback_group=self._group
        )
        self._mapf = self.create_client(
            PlanMapf, f'{wiring.mapf_planner}/plan_mapf', callback_group=self._group
        )
        self._get_scene = self.create_client(
            GetScene, wiring.get_scene_service, callback_group=self._group
        )
        self._validator_clients: dict[str, Client] = {}
        self.create_subscription(
            SceneMsg,
            wiring.scene_topic,
            self._on_scene,
            LATCHED,
            callback_group=self._group,
        )
        self._markers = MarkerTopic(self, '~/markers')
        self._execute = LockedActionClient(
            self, ExecutePlan, wiring.execute_action, callback_group=self._group
        )
        self._servers = [
            ActionServer(  # type: ignore[no-untyped-call]  # rclpy's ActionServer has no annotations
                self,
                Retrieve,
                name,
                execute_callback=self._on_goal,
                cancel_callback=lambda _goal: CancelResponse.ACCEPT,
                callback_group=self._group,
            )
            for name in ('~/retrieve', DEPRECATED_ACTION)
        ]
        self.create_service(
            RetrieveObject, '~/retrieve_object', self._on_service, callback_group=self._group
        )
        self._log.info(
            f'serving the action ~/retrieve (and {DEPRECATED_ACTION}, deprecated) and '
            '~/retrieve_object'
        )

    # Scene ------------------------------------------------------------------------------

    def _on_scene(self, msg: SceneMsg) -> None:
        with self._scene_lock:
            self._scene_msg = msg

    def _current_scene(self, remote: Remote) -> Scene | None:
        with self._scene_lock:
            msg = self._scene_msg
        if msg is None:
            try:
                response = remote.call(self._get_scene, GetScene.Request(), 10.0, 'get_scene')
            except NodeUnavailableError:
                return None
            if response.error_code != GetScene.Response.SUCCESS:
                return None
            msg = response.scene
        return scene_from_msg(msg)

    # Validators ---------------------------------------------------------------------------

    def _validators(self, configured: Sequence[str], discovery_timeout: float) -> list[Client]:
        """Clients of the configured validate services, or of every one found.

        With none configured, discovery waits up to ``discovery_timeout`` seconds for one to
        appear (a sim_validator started with the planner may not be discovered yet).
        """
        names = [n for n in configured if n]
        waited = Deadline(discovery_timeout)
        while not names:
            names = sorted(
                name
                for name, types in self.get_service_names_and_types()
                if name.endswith('/validate') and 'm4m_msgs/srv/ValidateTrajectories' in types
            )
            if names or waited.expired:
                break
            time.sleep(POLL)
        for name in names:
            if name not in self._validator_clients:
                self._validator_clients[name] = self.create_client(
                    ValidateTrajectories, name, callback_group=self._group
                )
        return [self._validator_clients[n] for n in names]

    # Goals --------------------------------------------------------------------------------

    def _on_goal(self, handle: ServerGoalHandle) -> Retrieve.Result:
        goal = handle.request
        request = RetrieveRequest(
            int(goal.object_id),
            str(goal.algorithm),
            float(goal.time_budget),
            int(goal.seed),
            bool(goal.execute),
        )

        def feedback(progress: Progress) -> None:
            msg = Retrieve.Feedback(
                phase=progress.phase,
                iteration=progress.iteration,
                elapsed=progress.elapsed,
                pushes_committed=progress.pushes,
            )
            handle.publish_feedback(msg)  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations

        progress = Progress(publish=feedback, stopping=self._stopping)
        watcher = threading.Thread(target=self._watch_cancel, args=(handle, progress), daemon=True)
        watcher.start()
        result = self._serve(request, progress)
        if result.error_code == R.CANCELED:
            handle.canceled()  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
        elif result.error_code == R.SUCCESS:
            handle.succeed()  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
        else:
            handle.abort()  # type: ignore[no-untyped-call]  # rclpy's ServerGoalHandle has no annotations
        return result

    @staticmethod
    def _watch_cancel(handle: ServerGoalHandle, progress: Progress) -> None:
        while handle.is_active:
            if handle.is_cancel_requested:
                progress.cancel.set()
                return
            time.sleep(POLL)

    def _on_service(
        self, request: RetrieveObject.Request, response: RetrieveObject.Response
    ) -> RetrieveObject.Response:
        goal = RetrieveRequest(
            int(request.object_id),
            str(request.algorithm),
            float(request.time_budget),
            int(request.seed),
            bool(request.execute),
        )
        result = self._serve(goal, Progress(stopping=self._stopping))
        for name in ('error_code', 'error_message', 'plan', 'statistics', 'seed'):
            setattr(response, name, getattr(result, name))
        return response

    def _serve(self, request: RetrieveRequest, progress: Progress) -> Retrieve.Result:
        result = Retrieve.Result(seed=request.seed)
        if self._stopping.is_set():
            result.error_code = R.NODE_UNAVAILABLE
            result.error_message = 'retrieve: the planner node is shutting down'
            return result
        if not self._busy.acquire(blocking=False):
            result.error_code = R.BUSY
            result.error_message = 'retrieve: another retrieval is running; try again later'
            return result
        try:
            self._progress = progress
            self._plan(request, progress, result)
        except GoalCancelledError:
            result.error_code = R.CANCELED
            result.error_message = f'retrieve: cancelled after {progress.elapsed:.2f} s'
        except (NodeUnavailableError, NodeStoppingError) as err:
            result.error_code = R.NODE_UNAVAILABLE
            result.error_message = f'retrieve, stage {progress.phase}: {err}'
        except MessageError as err:
            result.error_code = R.INTERNAL_ERROR
            result.error_message = f'retrieve: a node answered with a malformed message: {err}'
        except Exception as err:  # answered, logged, the node keeps serving
            result.error_code = R.INTERNAL_ERROR
            result.error_message = f'retrieve: internal error: {err!r}'
        finally:
            self._progress = None
            self._busy.release()
        text = f'retrieve object {request.object_id}: code {result.error_code}'
        if result.error_code == R.SUCCESS:
            self._log.info(f'{text}, {len(result.plan.steps)} plan steps')
        else:
            self._log.warning(f'{text}: {result.error_message}')
        result.seed = request.seed
        return result

    def _options(self, request: RetrieveRequest) -> M4MOptions | str:
        budget = float(request.time_budget)
        if not (math.isfinite(budget) and budget > 0):
            return f'time_budget: must be a finite number of seconds > 0, got {budget}'

        if request.algorithm not in (Retrieve.Goal.ALGORITHM_M4M, Retrieve.Goal.ALGORITHM_M4M_HAT):
            return f"algorithm: must be 'm4m' or 'm4m_hat', got {request.algorithm!r}"
        try:
            configured = options_from_params(self, M4MOptions, exclude=NODE_EXCLUDED_OPTIONS)
            return dataclasses.replace(
                configured,
                uncertainty=options_from_params(self, UncertaintyOptions, 'uncertainty.'),
                budget=budget,
                seed=request.seed,
                algorithm=request.algorithm,  # type: ignore[arg-type]  # checked against the Literal just above
            )
        except ValueError as err:
            return str(err)

    def _plan(self, request: RetrieveRequest, progress: Progress, result: Retrieve.Result) -> None:
        settings = options_from_params(self, PlannerNodeOptions)
        options = self._options(request)
        if isinstance(options, str):
            result.error_code, result.error_message = R.INVALID_INPUT, f'retrieve: {options}'
            return
        remote = Remote(
            self,
            progress,
            settings.call_margin,
            settings.discovery_timeout,
            options.budget,
        )
        scene = self._current_scene(remote)
        if scene is None:
            result.error_code = R.NO_SCENE
            result.error_message = 'retrieve: no scene received on the scene topic or get_scene'
            return
        target = scene[request.object_id] if request.object_id in scene else None  # noqa: SIM401
        if target is None or target.kind is not ObjectKind.IMMOVABLE:
            what = 'not in the scene' if target is None else f'a {target.kind.name.lower()} object'
            result.error_code = R.UNKNOWN_OBJECT
            result.error_message = (
                f'retrieve: object {request.object_id} is {what}; the object of interest must '
                f'be an immovable object of scene {scene.name!r} '
                f'({sorted(o.id for o in scene.immovables)})'
            )
            return
        if request.object_id != scene.ooi_id:
            scene = dataclasses.replace(scene, ooi_id=request.object_id, pregrasp=None)
        retrieval = RemoteRetrieval(remote, self._arm_retrieval)
        mapf = RemoteMapf(remote, self._mapf)
        worlds, robustness = robustness_for(
            scene,
            options.uncertainty,
            options.seed,
            options.robust_worlds,
            options.robust_min_fraction,
        )
        pool = ValidatorNodePool(
            remote,
            scene,
            self._validators(settings.validators, settings.discovery_timeout),
            settings.validation_timeout,
            self._pool,
            worlds,
        )
        core = PushValidation(pool, options.selection, settings.min_push_displacement, robustness)
        validation = FeedbackValidation(core, progress)
        ports = M4MPorts(
            retrieval, retrieval, mapf, RemotePushPlanner(remote, self._arm_push), validation
        )
        outcome = plan_m4m(scene, ports, options)
        self._fill(result, outcome, scene, retrieval)
        self._pool.submit(self._publish_markers, scene, outcome, list(mapf.last_paths))
        if outcome.status is PlanningStatus.SUCCESS and request.execute:
            progress.enter(Retrieve.Feedback.PHASE_EXECUTION)
            self._run_plan(result, progress, remote, settings.execution_timeout)

    def _publish_markers(self, scene: Scene, outcome: M4MResult, paths: list[MapfPath]) -> None:
        """Publish the plan's markers (on the pool: the NGR's voxels take ~0.1 s to build)."""
        try:
            self._markers.publish(plan_markers(scene, outcome, paths))
        except Exception as err:  # logged; the goal's result is already on its way
            self._log.warning(f'retrieve: markers not published: {err!r}')

    def _fill(
        self, result: Retrieve.Result, outcome: M4MResult, scene: Scene, retrieval: RemoteRetrieval
    ) -> None:
        result.error_code = planning_code(outcome.status)
        result.error_message = '' if outcome.succeeded else f'retrieve: {outcome.message}'
        grasp = retrieval.grasp_candidate(outcome.plan)
        result.plan = plan_to_msg(outcome.plan, ooi_id=scene.ooi_id, grasp_candidate=grasp)
        result.statistics = statistics_to_msg(outcome.stats)

    def _run_plan(
        self, result: Retrieve.Result, progress: Progress, remote: Remote, timeout: float
    ) -> None:
        statistics: PlanningStatistics = result.statistics
        if not self._execute.wait_for_server(timeout_sec=remote.discovery):  # type: ignore[no-untyped-call]  # rclpy's ActionClient has no annotations
            result.error_code = R.NODE_UNAVAILABLE
            result.error_message = (
                'retrieve, stage execution: the ExecutePlan action is not available'
            )
            return
        goal_future = self._execute.send_goal_async(ExecutePlan.Goal(plan=result.plan))
        handle = self._wait(goal_future, progress, remote.discovery * 2, 'ExecutePlan goal')
        if handle is None or not handle.accepted:
            result.error_code = R.EXECUTION_FAILED
            result.error_message = 'retrieve, stage execution: the executor rejected the plan'
            return
        result_future = handle.get_result_async()
        try:
            wrapped = self._wait(
                result_future,
                progress,
                timeout,
                'ExecutePlan result',
            )
        except GoalCancelledError:
            handle.cancel_goal_async()
            raise
        executed = wrapped.result if wrapped is not None else None
        if executed is None:
            result.error_code = R.NODE_UNAVAILABLE
            result.error_message = 'retrieve, stage execution: no ExecutePlan result'
            return
        if executed.error_code != ExecutePlan.Result.SUCCESS or not executed.retrieved:
            result.error_code = R.EXECUTION_FAILED
            kinds = ', '.join(f'{v.kind}@{v.object_id}' for v in executed.violations)
            result.error_message = (
                f'retrieve, stage execution: code {executed.error_code}: '
                f'{executed.error_message or "the object was not retrieved"}'
                + (f' (violations {kinds})' if kinds else '')
            )
        result.statistics = statistics

    @staticmethod
    def _wait(future: Any, progress: Progress, timeout: float, what: str) -> Any:
        end = time.monotonic() + timeout
        while not future.done():
            progress.check()
            if time.monotonic() > end:
                msg = f'{what}: no answer within {timeout:.0f} s'
                raise NodeUnavailableError(msg)
            time.sleep(POLL)
        return future.result()

    def stop_serving(self) -> None:
        """See `Draining`: the goal in flight ends with NODE_UNAVAILABLE, new ones at once."""
        self._stopping.set()

    def serving(self) -> bool:
        """See `Draining`: a retrieval is still running (its answer follows within the flush)."""
        return self._busy.locked()

    def destroy_node(self) -> None:
        """Stop the worker pool (its simulations end with the goal), then the node."""
        self._stopping.set()
        self._pool.shutdown(wait=not self.serving(), cancel_futures=True)
        super().destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations


def main(args: list[str] | None = None) -> int:
    """Run the planner node until SIGINT."""
    return run_node(PlannerNode, 'planner', args, threads=8)


if __name__ == '__main__':
    raise SystemExit(main())
