"""sim_pr2: a stand-in for the PR2's ``r_arm_controller``, simulating arm and scene in PyBullet.

It impersonates the topic interface of a ros2_control ``joint_trajectory_controller`` (docs/ros.md,
"Conventions"): trajectories on ``/<controller_name>/joint_trajectory``
replace the current one, an empty one stops the arm where it is. The physics (`LiveSim`, the
validator's control law at 240 Hz) runs in its own thread at ``real_time_factor`` times real
time. The node publishes ``/joint_states``, the objects' poses on ``~/detections`` as perception
would (classes of the object database: an object's name if the database knows it, else
``ref<scene>_obj<id>``; on a topic of its own, so that scene_ingestion, which reads
``detections``, does not mix the simulated poses into the scene it plans on), constraint
violations on ``~/violations`` as they happen, a JSON status on ``~/status`` (retrieved, OoI
attached, violation count) and, when ``publish_clock`` is set, the simulated time on ``/clock``
(run other nodes with ``use_sim_time:=true`` to follow it). The controller's action interface,
``/<controller_name>/follow_joint_trajectory``, is served too
(m4m_ros/follow_joint_trajectory.py).

Without a ``scene`` parameter it simulates the scene of ``scene_topic``; a different scene
arriving there replaces the simulated one (reset to it, logged). When the arm holds and nothing
moves, physics pauses until the next command while simulated time runs on: ``/joint_states``
keeps its rate (the same state, restamped), ``/clock`` comes at 10 Hz at least, detections and
status once a second.
"""

from __future__ import annotations

import json
import math
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from builtin_interfaces.msg import Time
from m4m_msgs.msg import ObjectDetectionArray
from m4m_msgs.msg import Scene as SceneMsg
from m4m_msgs.msg import Violation as ViolationMsg
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy._rclpy_pybind11 import RCLError
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from m4m_core.plan.model import JointTrajectory
from m4m_core.robot.pr2 import GRIPPER_JOINTS
from m4m_core.scene.errors import SceneError
from m4m_core.scene.library import load_scene
from m4m_core.scene.model import Scene
from m4m_core.sim.constraints import ConstraintOptions
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.live import MAX_FINGER_POSITION, LiveSim, LiveSimOptions
from m4m_core.sim.world import STEPS_PER_SECOND
from m4m_ros.conversions import (
    PLANNING_FRAME,
    MessageError,
    duration_from_msg,
    scene_from_msg,
    trajectory_from_msg,
    violation_to_msg,
)
from m4m_ros.follow_joint_trajectory import FollowJointTrajectoryServer
from m4m_ros.nodes import run_node
from m4m_ros.nodes.scene_publisher import detections_of
from m4m_ros.object_database import DEFAULT_DATABASE, load_object_database, resolve_config_path
from m4m_ros.params import declare_options
from m4m_ros.qos import LATCHED, RELIABLE_STREAM

TICK = 0.004
"""Wall-clock period of the simulation thread's loop, seconds."""
MAX_BATCH = 0.01
"""Most simulated time per loop iteration, in wall-clock seconds at the real-time factor; a
simulation that falls further behind runs slower than the factor instead of catching up (long
batches hold the GIL and starve the subscriptions)."""
MIN_SLEEP = 0.0005
"""Sleep between iterations of a simulation that is behind, seconds."""
REST_CHECK = 0.5
"""Wall-clock seconds between checks whether everything is at rest (physics then pauses)."""
IDLE_PERIOD = 1.0
"""Period of detections and status while physics pauses, wall-clock seconds."""
IDLE_CLOCK_PERIOD = 0.1
"""Longest period of ``/clock`` while physics pauses, wall-clock seconds."""


@dataclass(frozen=True, slots=True)
class _Follow:
    trajectory: JointTrajectory | None


@dataclass(frozen=True, slots=True)
class _Gripper:
    position: float
    duration: float


@dataclass(frozen=True, slots=True)
class _Reset:
    done: threading.Event


@dataclass(frozen=True, slots=True)
class _NewScene:
    scene: Scene


_Command = _Follow | _Gripper | _Reset | _NewScene


def _stamp(seconds: float) -> Time:
    nanoseconds = round(seconds * 1e9)
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def _rate(value: float, name: str) -> float:
    if not (math.isfinite(value) and value > 0):
        msg = f'parameter {name} must be a positive rate in Hz, got {value}'
        raise ValueError(msg)
    return value


class SimPr2Node(Node):
    """The simulated PR2 right arm, gripper and shelf scene (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('sim_pr2')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        self._declare_parameters()
        self._constraints = declare_options(self, ConstraintOptions, 'constraints.')
        self._execution = declare_options(self, ExecutionOptions, 'execution.')
        self._live_options = declare_options(self, LiveSimOptions, 'live.')
        value = self.get_parameter
        self._scene_spec = str(value('scene').value)
        self._rtf = float(value('real_time_factor').value)
        if not (math.isfinite(self._rtf) and 0.01 <= self._rtf <= 100.0):
            msg = f'parameter real_time_factor must be in [0.01, 100], got {self._rtf}'
            raise ValueError(msg)
        self._joint_period = 1.0 / _rate(
            float(value('joint_state_rate').value), 'joint_state_rate'
        )
        self._object_period = 1.0 / _rate(
            float(value('object_pose_rate').value), 'object_pose_rate'
        )
        self._status_period = 1.0 / _rate(float(value('status_rate').value), 'status_rate')
        self._clock_period = 1.0 / _rate(float(value('clock_rate').value), 'clock_rate')
        self._publish_clock = bool(value('publish_clock').value)
        self._frame_id = str(value('frame_id').value)
        self._database = load_object_database(
            resolve_config_path(str(value('object_database').value))
        )
        controller = str(value('controller_name').value)
        gripper = str(value('gripper_controller_name').value)

        group = ReentrantCallbackGroup()
        self._commands: queue.Queue[_Command] = queue.Queue()
        self._scene: Scene | None = None
        self._scene_ready = threading.Event()
        self._stop = threading.Event()
        self._clock_steps = 0
        self._resting_state: JointState | None = None
        """The joint state while physics pauses (it cannot change), restamped per message."""

        self._joint_pub = self.create_publisher(JointState, '/joint_states', 10)
        self._detections_pub = self.create_publisher(
            ObjectDetectionArray, str(value('detections_topic').value), 10
        )
        self._violations_pub = self.create_publisher(ViolationMsg, '~/violations', RELIABLE_STREAM)
        self._status_pub = self.create_publisher(String, '~/status', LATCHED)
        self._errors_pub = self.create_publisher(String, '~/errors', RELIABLE_STREAM)
        self._clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.create_subscription(
            JointTrajectoryMsg,
            f'/{controller}/joint_trajectory',
            self._on_arm_trajectory,
            10,
            callback_group=group,
        )
        self.create_subscription(
            JointTrajectoryMsg,
            f'/{gripper}/joint_trajectory',
            self._on_gripper_trajectory,
            10,
            callback_group=group,
        )
        self.create_service(Trigger, '~/reset', self._on_reset, callback_group=group)
        # The controller's action interface beside its topic (m4m_ros/follow_joint_trajectory.py).
        self._follow_server = FollowJointTrajectoryServer(
            self, controller, lambda trajectory: self._commands.put(_Follow(trajectory)), group
        )
        if self._scene_spec:
            self._set_scene(load_scene(self._scene_spec))
        else:
            topic = str(value('scene_topic').value)
            self.create_subscription(
                SceneMsg, topic, self._on_scene, LATCHED, callback_group=group
            )
            self._log.info(f'waiting for the first scene on {topic}')
        self._thread = threading.Thread(target=self._run, name='sim_pr2_physics', daemon=True)
        self._thread.start()

    def _declare_parameters(self) -> None:
        def declare(name: str, default: object, description: str, **ranges: object) -> None:
            descriptor = ParameterDescriptor(description=description, read_only=True, **ranges)
            self.declare_parameter(name, default, descriptor)

        declare(
            'scene',
            '',
            'scene file (.yaml m4m YAML, else benchmark format) or reference id (a number '
            'is read as an id); empty: the first scene received on scene_topic',
            dynamic_typing=True,
        )
        declare('scene_topic', '/scene_ingestion/scene', 'm4m_msgs/Scene topic (latched)')
        declare('controller_name', 'r_arm_controller', 'arm controller name impersonated')
        declare('gripper_controller_name', 'r_gripper_controller', 'gripper controller name')
        declare(
            'real_time_factor',
            1.0,
            'simulated seconds per wall-clock second, in [0.01, 100] (1: real time)',
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=100.0)],
        )
        declare('joint_state_rate', 50.0, '/joint_states rate, Hz (wall clock), > 0')
        declare('object_pose_rate', 10.0, 'detections rate, Hz (wall clock), > 0')
        declare('status_rate', 10.0, '~/status rate, Hz (wall clock), > 0')
        declare('publish_clock', True, 'publish the simulated time on /clock')
        declare('clock_rate', 100.0, '/clock rate, Hz (wall clock), > 0')
        declare('frame_id', PLANNING_FRAME, 'frame of the published object poses')
        declare(
            'object_database',
            DEFAULT_DATABASE,
            'object database YAML (path or shipped config file) naming the detections classes',
        )
        declare(
            'detections_topic',
            '~/detections',
            'topic of the simulated detections (scene_ingestion reads detections)',
        )

    # -- inputs (executor threads) ----------------------------------------------------------------

    def _reject(self, text: str) -> None:
        self._log.error(text)
        self._errors_pub.publish(String(data=text))

    def _on_scene(self, msg: SceneMsg) -> None:
        try:
            scene = scene_from_msg(msg)
        except (MessageError, SceneError) as err:
            self._reject(f'scene rejected: {err}')
            return
        if self._scene is None:
            self._set_scene(scene)
        elif scene != self._scene:
            self._log.info(f'new scene {scene.name!r} on the scene topic: resetting to it')
            self._scene = scene
            self._commands.put(_NewScene(scene))

    def _set_scene(self, scene: Scene) -> None:
        self._scene = scene
        self._scene_ready.set()

    def _on_arm_trajectory(self, msg: JointTrajectoryMsg) -> None:
        if not msg.points:
            self._commands.put(_Follow(None))
            return
        try:
            trajectory = trajectory_from_msg(msg)
        except MessageError as err:
            self._reject(f'arm trajectory ignored: {err}')
            return
        self._commands.put(_Follow(trajectory))

    def _on_gripper_trajectory(self, msg: JointTrajectoryMsg) -> None:
        try:
            command = self._gripper_command(msg)
        except MessageError as err:
            self._reject(f'gripper trajectory ignored: {err}')
            return
        if command is not None:
            self._commands.put(command)

    @staticmethod
    def _gripper_command(msg: JointTrajectoryMsg) -> _Gripper | None:
        names = list(msg.joint_names)
        unknown = [n for n in names if n not in GRIPPER_JOINTS]
        if unknown or not names or len(set(names)) != len(names):
            reason = f'must be distinct gripper joints {list(GRIPPER_JOINTS)}, got {names}'
            where = 'joint_names'
            raise MessageError(where, reason)
        if not msg.points:
            return None
        last = msg.points[-1]
        field = f'points[{len(msg.points) - 1}].positions'
        positions = [float(v) for v in last.positions]
        if len(positions) != len(names):
            reason = f'has {len(positions)} positions for {len(names)} joint names'
            raise MessageError(field, reason)
        if not all(math.isfinite(v) and 0.0 <= v <= MAX_FINGER_POSITION for v in positions):
            reason = f'must be in [0, {MAX_FINGER_POSITION}] rad, got {positions}'
            raise MessageError(field, reason)
        if max(positions) - min(positions) > 1e-6:
            reason = f'fingers move together, got {positions}'
            raise MessageError(field, reason)
        return _Gripper(positions[0], duration_from_msg(last.time_from_start))

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._scene is None:
            response.success = False
            response.message = 'no scene yet'
            return response
        done = threading.Event()
        self._commands.put(_Reset(done))
        response.success = done.wait(10.0)
        response.message = 'scene reset' if response.success else 'reset timed out'
        return response

    # -- the physics thread ---------------------------------------------------------------------

    def destroy_node(self) -> None:
        """Stop the physics thread and wait for it, then the node."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        super().destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations

    def _run(self) -> None:
        while not self._scene_ready.wait(0.1):
            if self._stop.is_set():
                return
        scene: Scene | None = self._scene
        while scene is not None:
            try:
                sim = LiveSim(
                    scene,
                    constraints=self._constraints,
                    execution=self._execution,
                    options=self._live_options,
                )
            except Exception as err:  # a node reports and keeps running
                self._reject(f'cannot build the simulation: {err}')
                return
            self._log.info(
                f'simulating scene {scene.name!r}: {len(scene.objects)} objects, '
                f'OoI {scene.ooi_id}'
            )
            try:
                scene = self._loop(sim)
            except RCLError:
                if self.context.ok():
                    raise
                return  # SIGINT shut the context down while a message was being published.
            finally:
                sim.close()

    def _loop(self, sim: LiveSim) -> Scene | None:
        """Run ``sim`` until the node stops (None) or a new scene replaces it (that scene)."""
        started = time.monotonic()
        stepped = 0
        next_joint = next_object = next_status = next_clock = next_rest = started
        batch = max(1, math.ceil(self._rtf * STEPS_PER_SECOND * MAX_BATCH))
        lag_reported = False
        paused = False
        while not self._stop.is_set() and self.context.ok():
            commands = self._apply_commands(sim)
            if isinstance(commands, Scene):
                return commands
            paused = paused and not commands
            due = int((time.monotonic() - started) * self._rtf * STEPS_PER_SECOND) - stepped
            if paused:  # at rest: simulated time runs on, physics waits for a command
                stepped += due
                self._clock_steps += due
                due = 0
            behind = due > batch
            if behind:  # too slow for the factor: drop the backlog, run slower
                if not lag_reported:
                    self._log.warning(
                        f'the simulation runs slower than real_time_factor {self._rtf}'
                    )
                    lag_reported = True
                stepped += due - batch
                due = batch
            if due > 0:
                for violation in sim.step(due):
                    self._violations_pub.publish(violation_to_msg(violation))
                    self._log.warning(
                        f'violation {violation.kind.name} object {violation.object_id} '
                        f'at {violation.time:.3f} s: {violation.detail}'
                    )
                stepped += due
                self._clock_steps += due
            now = time.monotonic()
            if not paused and now >= next_rest:
                paused = sim.at_rest()
                next_rest = now + REST_CHECK
            if not paused:
                self._resting_state = None
            if self._publish_clock:
                clock_period = max(self._clock_period, IDLE_CLOCK_PERIOD) if paused else None
                next_clock = self._maybe(
                    now, next_clock, clock_period or self._clock_period, sim, self._send_clock
                )
            next_joint = self._maybe(now, next_joint, self._joint_period, sim, self._joints)
            object_period = IDLE_PERIOD if paused else self._object_period
            next_object = self._maybe(now, next_object, object_period, sim, self._objects)
            status_period = IDLE_PERIOD if paused else self._status_period
            next_status = self._maybe(now, next_status, status_period, sim, self._status)
            # Sleeping releases the GIL, so the subscriptions and the service get served.
            if paused:
                self._resting_state = self._resting_state or self._joint_state_msg(sim)
                wake = min(next_joint, next_clock if self._publish_clock else next_joint)
                time.sleep(min(max(wake - time.monotonic(), MIN_SLEEP), TICK * 5))
            else:
                time.sleep(MIN_SLEEP if behind else TICK)
        return None

    @staticmethod
    def _maybe(
        now: float, due: float, period: float, sim: LiveSim, publish: Callable[[LiveSim], None]
    ) -> float:
        if now < due:
            return due
        publish(sim)
        return max(due + period, now)

    def _apply_commands(self, sim: LiveSim) -> bool | Scene:
        """Apply the queued commands: whether there were any, or a scene to switch to."""
        applied = False
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return applied
            applied = True
            if isinstance(command, _NewScene):
                return command.scene
            if isinstance(command, _Follow):
                sim.follow(command.trajectory)
                trajectory = command.trajectory
                self._log.debug(
                    'holding the arm'
                    if trajectory is None
                    else f'following {len(trajectory.points)} points over '
                    f'{trajectory.duration:.3f} s from t = {sim.time:.3f} s'
                )
            elif isinstance(command, _Gripper):
                self._log.debug(
                    f'gripper to {command.position:.3f} rad in {command.duration:.3f} s '
                    f'from t = {sim.time:.3f} s'
                )
                try:
                    sim.command_gripper(command.position, command.duration)
                except ValueError as err:
                    self._reject(f'gripper command ignored: {err}')
            else:
                sim.reset()
                self._log.info('scene reset')
                self._status(sim)
                command.done.set()

    def _now(self) -> Time:
        if self._publish_clock:
            return _stamp(self._clock_steps / STEPS_PER_SECOND)
        return self.get_clock().now().to_msg()

    def _send_clock(self, _sim: LiveSim) -> None:
        self._clock_pub.publish(Clock(clock=self._now()))

    def _joint_state_msg(self, sim: LiveSim) -> JointState:
        state = sim.joint_state()
        return JointState(
            header=Header(stamp=self._now()),
            name=list(state.names),
            position=list(state.positions),
            velocity=list(state.velocities),
        )

    def _joints(self, sim: LiveSim) -> None:
        msg = self._resting_state
        if msg is None:
            msg = self._joint_state_msg(sim)
        else:
            msg.header.stamp = self._now()
        self._joint_pub.publish(msg)

    def _objects(self, sim: LiveSim) -> None:
        poses = sim.object_poses()
        scene = sim.scene.with_poses(poses)
        msg = detections_of(scene, self._database, self._frame_id, 1.0)
        msg.header.stamp = self._now()
        self._detections_pub.publish(msg)

    def _status(self, sim: LiveSim) -> None:
        status = {'scene': sim.scene.name, 'ooi_id': sim.scene.ooi_id, **sim.status().to_dict()}
        self._status_pub.publish(String(data=json.dumps(status)))


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT; returns the process exit code."""
    return run_node(SimPr2Node, 'sim_pr2', args, threads=3)


if __name__ == '__main__':
    sys.exit(main())
