"""robot_state as a separate process over real DDS: /robot_description, /tf and /tf_static.

The transforms this process receives are chained from ``base_footprint`` down to each link and
compared with the poses `m4m_core`'s batched arm kinematics (`ArmKinematics.link_transforms`)
gives for the same joint state.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Iterator

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')
pytest.importorskip('tf2_msgs')

from builtin_interfaces.msg import Time  # noqa: E402
from m4m_msgs.msg import ObjectDetection, ObjectDetectionArray  # noqa: E402
from m4m_msgs.msg import Scene as SceneMsg  # noqa: E402
from node_processes import SpinningNode, start_node, stop_node, wait_for  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Header, String  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

from m4m_core.geometry import Pose  # noqa: E402
from m4m_core.robot.kinematics import default_arm  # noqa: E402
from m4m_core.robot.pr2 import (  # noqa: E402
    ARM_JOINTS,
    ARM_LIMITS,
    BASE_FRAME,
    GRIPPER_JOINTS,
    HOME_ARM_POSITIONS,
    TORSO_JOINT,
)
from m4m_core.robot.urdf_model import project_urdf_path  # noqa: E402
from m4m_core.scene.library import load_reference_scene  # noqa: E402
from m4m_core.scene.model import ObjectKind  # noqa: E402
from m4m_ros.conversions import pose_to_msg, scene_to_msg  # noqa: E402
from m4m_ros.qos import LATCHED  # noqa: E402

DOMAIN_ID = 36  # distinct per ROS test module (see test/ros/README.md)
TIMEOUT = 20.0
TOLERANCE = 1e-6
SCENE = '000010'
SCENE_TOPIC = '/robot_state_test/scene'
DETECTIONS_TOPIC = '/robot_state_test/detections'
STATIC = QoSProfile(  # type: ignore[no-untyped-call]  # rclpy's QoSProfile.__init__ has no annotations
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
Frames = dict[str, tuple[str, np.ndarray]]
"""child frame -> (parent frame, 4x4 transform of the child in the parent)."""


def _frames(msg: TFMessage) -> Frames:
    out: Frames = {}
    for t in msg.transforms:
        p, q = t.transform.translation, t.transform.rotation
        pose = Pose((p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
        assert t.child_frame_id not in out, f'{t.child_frame_id} twice in one message'
        out[t.child_frame_id] = (t.header.frame_id, pose.matrix())
    return out


def _chain(frames: Frames, link: str) -> np.ndarray:
    """The pose of `link` in the base frame, chained through `frames`."""
    out = np.eye(4)
    while link != BASE_FRAME:
        parent, transform = frames[link]
        out = transform @ out
        link = parent
    return out


class Listener(SpinningNode):
    """The test's publisher of joint states and scenes, and subscriber of tf and the URDF."""

    def __init__(self) -> None:
        super().__init__('robot_state_test', DOMAIN_ID)
        node = self.node
        self.lock = threading.Lock()
        self.tf: list[TFMessage] = []
        self.static: TFMessage | None = None
        self.description: str | None = None
        node.create_subscription(TFMessage, '/tf', self._on_tf, 100)
        node.create_subscription(TFMessage, '/tf_static', self._on_static, STATIC)
        node.create_subscription(String, '/robot_description', self._on_description, LATCHED)
        self.joints = node.create_publisher(JointState, '/joint_states', 10)
        self.scene = node.create_publisher(SceneMsg, SCENE_TOPIC, LATCHED)
        self.detections = node.create_publisher(ObjectDetectionArray, DETECTIONS_TOPIC, 10)
        self.start()

    def _on_tf(self, msg: TFMessage) -> None:
        with self.lock:
            self.tf.append(msg)

    def _on_static(self, msg: TFMessage) -> None:
        with self.lock:
            self.static = msg

    def _on_description(self, msg: String) -> None:
        with self.lock:
            self.description = msg.data

    def tf_stamped(self, stamp: Time) -> TFMessage | None:
        with self.lock:
            for msg in self.tf:
                if msg.transforms and msg.transforms[0].header.stamp == stamp:
                    return msg
        return None

    def has_tf(self, stamp: Time) -> bool:
        return self.tf_stamped(stamp) is not None

    def static_frames(self) -> Frames:
        with self.lock:
            assert self.static is not None
            return _frames(self.static)


@pytest.fixture(scope='module')
def listener(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Listener]:
    tmp = tmp_path_factory.mktemp('robot_state')
    process = start_node(
        'robot_state',
        tmp,
        DOMAIN_ID,
        '-p',
        f'scene_topic:={SCENE_TOPIC}',
        '-p',
        f'detections_topic:={DETECTIONS_TOPIC}',
    )
    listener = Listener()
    try:
        assert wait_for(lambda: listener.static is not None, TIMEOUT), 'no /tf_static'
        yield listener
    finally:
        listener.close()
        code = stop_node(process)
        assert code == 0, [p.read_text() for p in tmp.glob('*.log')]


def test_the_urdf_is_on_robot_description(listener: Listener) -> None:
    assert wait_for(lambda: listener.description is not None, TIMEOUT)
    assert listener.description == project_urdf_path('pr2.urdf').read_text(encoding='utf-8')


def test_fixed_joints_are_static_and_moving_joints_follow_the_joint_states(
    listener: Listener,
) -> None:
    kinematics = default_arm()
    model = kinematics.model
    rng = np.random.default_rng(3)
    lower = np.array([max(limit.lower, -np.pi) for limit in ARM_LIMITS])
    upper = np.array([min(limit.upper, np.pi) for limit in ARM_LIMITS])
    cases = [
        (np.array(HOME_ARM_POSITIONS), 0.1, 0.0),
        (rng.uniform(lower, upper), 0.15, 0.3),
        (rng.uniform(lower, upper), 0.02, 0.5),
    ]
    static = listener.static_frames()
    fixed = {j.child for j in model.joints if not j.moves}
    assert fixed <= set(static)
    for index, (q, torso, finger) in enumerate(cases):
        stamp = Time(sec=100 + index, nanosec=250)
        names = [*ARM_JOINTS, TORSO_JOINT, GRIPPER_JOINTS[0]]
        state = JointState(
            header=Header(stamp=stamp), name=names, position=[*q.tolist(), torso, finger]
        )
        listener.joints.publish(state)
        assert wait_for(functools.partial(listener.has_tf, stamp), TIMEOUT)
        message = listener.tf_stamped(stamp)
        assert message is not None
        moving = _frames(message)
        assert set(moving) == {j.child for j in model.joints if j.moves}
        assert not set(moving) & set(static)
        frames = {**static, **moving}
        expected = kinematics.link_transforms(q, torso=torso, finger_angle=finger)
        for link, pose in expected.items():
            error = np.abs(_chain(frames, link) - pose).max()
            assert error < TOLERANCE, (index, link, error)


def test_a_bad_joint_state_is_skipped_and_the_next_one_served(listener: Listener) -> None:
    bad = JointState(
        header=Header(stamp=Time(sec=200)), name=list(ARM_JOINTS), position=[0.0, 0.0]
    )
    listener.joints.publish(bad)
    good_stamp = Time(sec=201)
    good = JointState(
        header=Header(stamp=good_stamp), name=list(ARM_JOINTS), position=list(HOME_ARM_POSITIONS)
    )
    listener.joints.publish(good)
    assert wait_for(lambda: listener.tf_stamped(good_stamp) is not None, TIMEOUT)
    assert listener.tf_stamped(Time(sec=200)) is None


def test_the_shelf_is_static_and_the_objects_follow_the_detections(listener: Listener) -> None:
    scene = load_reference_scene(SCENE)
    listener.scene.publish(scene_to_msg(scene, BASE_FRAME, Time(sec=300)))
    shelf = [o for o in scene.objects if o.kind is ObjectKind.SHELF]
    movable = [o for o in scene.objects if o.kind is not ObjectKind.SHELF]

    def has_shelf() -> bool:
        with listener.lock:
            static = listener.static
        return static is not None and f'shelf_{shelf[0].id}' in _frames(static)

    assert wait_for(has_shelf, TIMEOUT)
    static = listener.static_frames()
    for obj in shelf:
        parent, transform = static[f'shelf_{obj.id}']
        assert parent == BASE_FRAME
        assert np.abs(transform - obj.pose.matrix()).max() < TOLERANCE
    assert 'base_link' in static  # the robot's static frames are still there
    assert wait_for(lambda: listener.tf_stamped(Time(sec=300)) is not None, TIMEOUT)
    message = listener.tf_stamped(Time(sec=300))
    assert message is not None
    frames = _frames(message)
    assert set(frames) == {f'object_{o.id}' for o in movable}
    for obj in movable:
        assert np.abs(frames[f'object_{obj.id}'][1] - obj.pose.matrix()).max() < TOLERANCE
    moved = movable[0]
    pose = Pose.from_xyz_rpy(0.7, -0.1, 0.8, yaw=0.4)
    detection = ObjectDetection(id=str(moved.id), class_id='x', score=1.0, pose=pose_to_msg(pose))
    header = Header(stamp=Time(sec=301), frame_id=BASE_FRAME)
    listener.detections.publish(ObjectDetectionArray(header=header, detections=[detection]))
    assert wait_for(lambda: listener.tf_stamped(Time(sec=301)) is not None, TIMEOUT)
    update = listener.tf_stamped(Time(sec=301))
    assert update is not None
    parent, transform = _frames(update)[f'object_{moved.id}']
    assert parent == BASE_FRAME
    assert np.abs(transform - pose.matrix()).max() < TOLERANCE
