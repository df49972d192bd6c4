"""sim_pr2 as a separate process over real DDS: joint states, trajectories, garbage, reset."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from builtin_interfaces.msg import Duration  # noqa: E402
from m4m_msgs.msg import ObjectDetectionArray  # noqa: E402
from m4m_msgs.msg import Scene as SceneMsg  # noqa: E402
from node_processes import SpinningNode, stop_node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from m4m_core.robot.pr2 import ARM_JOINTS, GRIPPER_JOINTS, HOME_ARM_POSITIONS  # noqa: E402
from m4m_core.scene.library import load_reference_scene  # noqa: E402
from m4m_core.scene.object_classes import object_database_yaml  # noqa: E402
from m4m_ros.conversions import scene_to_msg  # noqa: E402
from m4m_ros.object_database import load_object_database  # noqa: E402
from m4m_ros.qos import LATCHED  # noqa: E402

DOMAIN_ID = 19  # distinct per ROS test module (see test/ros/README.md)
TIMEOUT = 20.0
RTF = 5.0
TOLERANCE = 0.02
SCENE = '000010'
"""A level-0 reference scene (immovables only)."""


def _env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(DOMAIN_ID),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(tmp),
        PYTHONUNBUFFERED='1',
    )
    return env


class Probe(SpinningNode):
    """A test-side node spinning in a background thread, recording what sim_pr2 publishes."""

    def __init__(self) -> None:
        super().__init__('sim_pr2_probe', DOMAIN_ID)
        self.states: list[tuple[float, JointState]] = []
        self.errors: list[str] = []
        self.status: dict[str, Any] = {}
        self.detections: list[tuple[float, Any]] = []
        self.followed: dict[str, Any] = {}
        self.database = Path()
        self.lock = threading.Lock()
        node = self.node
        node.create_subscription(
            ObjectDetectionArray,
            '/sim_pr2/detections',
            lambda m: self.detections.append((time.monotonic(), m)),
            10,
        )
        node.create_subscription(String, '/sim_pr2_follow/status', self._on_followed, LATCHED)
        self.scenes = node.create_publisher(SceneMsg, '/test_scene', LATCHED)
        node.create_subscription(JointState, '/joint_states', self._on_state, 10)
        node.create_subscription(String, '/sim_pr2/errors', self._on_error, 10)
        node.create_subscription(String, '/sim_pr2/status', self._on_status, LATCHED)
        self.arm = node.create_publisher(JointTrajectory, '/r_arm_controller/joint_trajectory', 10)
        self.gripper = node.create_publisher(
            JointTrajectory, '/r_gripper_controller/joint_trajectory', 10
        )
        self.reset_client = node.create_client(Trigger, '/sim_pr2/reset')
        self.start()

    def _on_state(self, msg: JointState) -> None:
        with self.lock:
            self.states.append((time.monotonic(), msg))

    def _on_followed(self, msg: String) -> None:
        with self.lock:
            self.followed = json.loads(msg.data)

    def _on_error(self, msg: String) -> None:
        with self.lock:
            self.errors.append(msg.data)

    def _on_status(self, msg: String) -> None:
        with self.lock:
            self.status = json.loads(msg.data)

    def latest(self) -> JointState | None:
        with self.lock:
            return self.states[-1][1] if self.states else None

    def arm_positions(self) -> np.ndarray:
        state = self.latest()
        assert state is not None
        by_name = dict(zip(state.name, state.position, strict=True))
        return np.array([by_name[n] for n in ARM_JOINTS])

    def wait_for(self, condition: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            time.sleep(0.01)
        return False

    def wait_for_subscribers(self) -> None:
        assert self.wait_for(
            lambda: (
                self.arm.get_subscription_count() > 0 and self.gripper.get_subscription_count() > 0
            )
        )

    def reset(self) -> None:
        assert self.reset_client.wait_for_service(timeout_sec=TIMEOUT)
        future = self.reset_client.call_async(Trigger.Request())
        assert self.wait_for(future.done)
        response = future.result()  # type: ignore[no-untyped-call]  # rclpy's Future.result has no annotations
        assert response is not None and response.success, response


def _trajectory(names: list[str], rows: list[list[float]], times: list[float]) -> JointTrajectory:
    return JointTrajectory(
        joint_names=names,
        points=[
            JointTrajectoryPoint(
                positions=row, time_from_start=Duration(sec=int(t), nanosec=round(t % 1 * 1e9))
            )
            for row, t in zip(rows, times, strict=True)
        ],
    )


def _stamp(state: JointState) -> float:
    stamp = state.header.stamp
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


@pytest.fixture(scope='module')
def sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Probe]:
    tmp = tmp_path_factory.mktemp('sim_pr2')
    database = tmp / 'database.yaml'
    database.write_text(object_database_yaml([load_reference_scene(SCENE)]))
    command = [sys.executable, '-m', 'm4m_ros.nodes.sim_pr2', '--ros-args']
    command += ['-p', f"scene:='{SCENE}'", '-p', f'real_time_factor:={RTF}']
    command += ['-p', f'object_database:={database}']
    process = subprocess.Popen(
        command, env=_env(tmp), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    probe = Probe()
    probe.database = database
    try:
        assert probe.wait_for(lambda: probe.latest() is not None), 'no /joint_states'
        probe.wait_for_subscribers()
        yield probe
    finally:
        probe.close()
        assert stop_node(process) == 0


def test_joint_states_start_at_home(sim: Probe) -> None:
    state = sim.latest()
    assert state is not None
    assert list(state.name[:7]) == list(ARM_JOINTS)
    assert set(GRIPPER_JOINTS) | {'torso_lift_joint'} <= set(state.name)
    np.testing.assert_allclose(sim.arm_positions(), HOME_ARM_POSITIONS, atol=1e-3)
    by_name = dict(zip(state.name, state.position, strict=True))
    assert by_name['torso_lift_joint'] == pytest.approx(0.1, abs=1e-3)
    assert np.abs(state.velocity[:7]).max() < 0.01
    assert sim.wait_for(lambda: bool(sim.status))
    assert sim.status['scene'] == SCENE
    assert not sim.status['retrieved'] and sim.status['violation_count'] == 0


def _move(sim: Probe, target: np.ndarray, duration: float) -> tuple[float, float]:
    """Send home → target and return (sim time it took, error at the end)."""
    start = sim.latest()
    assert start is not None
    rows = [list(sim.arm_positions()), list(target)]
    sim.arm.publish(_trajectory(list(ARM_JOINTS), rows, [0.0, duration]))
    reached = sim.wait_for(lambda: np.abs(sim.arm_positions() - target).max() < TOLERANCE)
    end = sim.latest()
    assert reached and end is not None
    return _stamp(end) - _stamp(start), float(np.abs(sim.arm_positions() - target).max())


def test_a_trajectory_moves_the_arm_to_its_final_point(sim: Probe) -> None:
    home = np.array(HOME_ARM_POSITIONS)
    target = home + np.array([0.25, 0.15, 0.0, 0.3, 0.0, -0.2, 0.5])
    took, error = _move(sim, target, 2.0)
    assert error < TOLERANCE
    assert took == pytest.approx(2.0, abs=0.3)  # simulated time: followed, not teleported
    time.sleep(0.3)
    assert np.abs(sim.arm_positions() - target).max() < TOLERANCE  # holds there
    sim.reset()
    assert sim.wait_for(lambda: np.abs(sim.arm_positions() - home).max() < 1e-3)


def test_garbage_trajectories_are_reported_and_ignored(sim: Probe) -> None:
    home = list(HOME_ARM_POSITIONS)
    names = list(ARM_JOINTS)
    wrong_names = [*names[:6], 'l_wrist_roll_joint']
    garbage = [
        (_trajectory(wrong_names, [home, home], [0.0, 1.0]), 'unknown joint names'),
        (_trajectory(names, [home, home[:5]], [0.0, 1.0]), 'points[1].positions'),
        (_trajectory(names, [home, home, home], [0.0, 1.0, 1.0]), 'points[2].time_from_start'),
        (_trajectory(list(GRIPPER_JOINTS), [[0.9] * 4], [1.0]), 'positions'),
    ]
    for message, _ in garbage[:3]:
        sim.arm.publish(message)
    sim.gripper.publish(garbage[3][0])
    assert sim.wait_for(lambda: len(sim.errors) >= 4), sim.errors
    arm_errors = [e for e in sim.errors if e.startswith('arm trajectory ignored')]
    gripper_errors = [e for e in sim.errors if e.startswith('gripper trajectory ignored')]
    assert len(arm_errors) == 3 and len(gripper_errors) == 1, sim.errors
    # Callbacks may run on several executor threads, so the reports can come in any order:
    # each bad trajectory must be named by exactly one of them.
    for _, expected in garbage[:3]:
        assert sum(expected in error for error in arm_errors) == 1, (expected, arm_errors)
    assert garbage[3][1] in gripper_errors[0]
    np.testing.assert_allclose(sim.arm_positions(), HOME_ARM_POSITIONS, atol=1e-3)
    # Still serving: a valid trajectory after the garbage is followed.
    target = np.array(HOME_ARM_POSITIONS) + np.array([0.2, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0])
    _took, final_error = _move(sim, target, 1.0)
    assert final_error < TOLERANCE
    sim.reset()


def test_gripper_command_moves_the_fingers(sim: Probe) -> None:
    sim.gripper.publish(_trajectory(list(GRIPPER_JOINTS), [[0.45] * 4], [1.0]))

    def finger() -> float:
        state = sim.latest()
        assert state is not None
        return float(dict(zip(state.name, state.position, strict=True))[GRIPPER_JOINTS[0]])

    assert sim.wait_for(lambda: abs(finger() - 0.45) < 0.01)
    assert sim.wait_for(lambda: not sim.status['gripper_moving'])
    assert not sim.status['ooi_attached']  # nothing between the fingers
    sim.reset()
    assert sim.wait_for(lambda: abs(finger() - 0.2) < 0.01)


def test_detections_carry_the_database_classes_on_a_topic_of_their_own(sim: Probe) -> None:
    assert sim.wait_for(lambda: bool(sim.detections))
    database = load_object_database(sim.database)

    msg = sim.detections[-1][1]
    scene = load_reference_scene(SCENE)
    assert sorted(int(d.id) for d in msg.detections) == sorted(
        o.id for o in scene.objects if o.kind.name != 'SHELF'
    )
    for detection in msg.detections:
        assert detection.class_id == f'ref{SCENE}_obj{detection.id}'
        assert detection.class_id in database
        assert (detection.size.x, detection.size.y, detection.size.z) == (0.0, 0.0, 0.0)
    # scene_ingestion reads 'detections': the simulator must not feed it its own poses
    assert sim.node.count_publishers('/detections') == 0
    assert sim.node.count_publishers('/sim_pr2/detections') == 1


def test_at_rest_physics_pauses_and_joint_states_keep_their_rate(sim: Probe) -> None:
    sim.reset()
    time.sleep(2.0)  # settled: the arm holds, nothing moves
    with sim.lock:
        sim.states.clear()
        sim.detections.clear()
    time.sleep(3.0)
    with sim.lock:
        states = [(t, _stamp(m)) for t, m in sim.states]
        detections = len(sim.detections)
    rate = (len(states) - 1) / (states[-1][0] - states[0][0])
    assert rate > 0.6 * 50.0, rate  # the configured 50 Hz (lenient: a shared machine)
    assert states[-1][1] - states[0][1] > 0.5 * 3.0 * RTF  # simulated time runs on
    assert detections <= 5  # once a second while paused, not at object_pose_rate 10 Hz


def test_a_new_scene_on_the_scene_topic_replaces_the_simulated_one(
    sim: Probe, tmp_path: Path
) -> None:
    command = [sys.executable, '-m', 'm4m_ros.nodes.sim_pr2', '--ros-args']
    command += ['-r', '__node:=sim_pr2_follow', '-r', '/joint_states:=/follow/joint_states']
    command += ['-p', 'scene_topic:=/test_scene', '-p', 'publish_clock:=false']
    command += ['-p', 'controller_name:=follow_arm', '-p', 'gripper_controller_name:=follow_grip']
    log = tmp_path / 'follow.log'
    with log.open('wb') as out:
        process = subprocess.Popen(command, env=_env(tmp_path), stdout=out, stderr=out)
    try:
        first, second = load_reference_scene(SCENE), load_reference_scene('100013')
        sim.scenes.publish(scene_to_msg(first, 'base_footprint'))
        assert sim.wait_for(lambda: sim.followed.get('scene') == SCENE, 60.0), log.read_text()
        sim.scenes.publish(scene_to_msg(second, 'base_footprint'))
        assert sim.wait_for(lambda: sim.followed.get('scene') == '100013'), log.read_text()
        assert sim.followed['ooi_id'] == second.ooi_id
    finally:
        assert stop_node(process) == 0
    assert "new scene '100013' on the scene topic: resetting to it" in log.read_text()
