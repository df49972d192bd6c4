"""The robot's and the scene's coordinate frames as tf2 transforms (docs/ros.md, "Conventions").

Like ``robot_state_publisher``, every URDF joint gives one transform from its parent link to its
child link: fixed joints once on ``/tf_static``, moving joints (and the joints that mimic them)
on ``/tf`` for each joint state. The transforms come from `m4m_core`'s kinematics of the URDF
(`ArmKinematics.joint_transforms`, the per-joint form of its `tree_transforms`). Scene objects
get the frames ``shelf_<id>`` (shelf parts, static) and ``object_<id>`` (every other object,
moving), children of the planning frame. Lengths in metres.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from std_msgs.msg import Header

from m4m_core.geometry import Pose
from m4m_core.robot.kinematics import ArmKinematics
from m4m_core.scene.model import ObjectKind, Scene


@dataclass(frozen=True, slots=True)
class Frame:
    """One transform: the pose of `child` in `parent`.

    Attributes:
        parent: the parent frame.
        child: the child frame.
        pose: the child's pose in the parent frame (m, unit quaternion).
    """

    parent: str
    child: str
    pose: Pose


def object_frame(object_id: int, kind: ObjectKind) -> str:
    """The tf frame of a scene object: ``shelf_<id>`` for shelf parts, else ``object_<id>``."""
    return f'shelf_{object_id}' if kind is ObjectKind.SHELF else f'object_{object_id}'


def joint_frames(
    kinematics: ArmKinematics, positions: Mapping[str, float] | None, *, moving: bool
) -> list[Frame]:
    """The transform of every fixed (``moving=False``) or moving joint of the description.

    Args:
        kinematics: the description's kinematics.
        positions: joint name -> position, rad or m (missing joints take the kinematics'
            defaults; mimic joints follow their leaders).
        moving: False for the fixed joints, True for the others.
    """
    transforms = kinematics.joint_transforms(positions, moving_only=moving)
    frames = []
    for joint in kinematics.model.joints:
        if joint.moves == moving:
            pose = Pose.from_matrix(transforms[joint.name])
            frames.append(Frame(joint.parent, joint.child, pose))
    return frames


def scene_frames(scene: Scene, frame_id: str, *, shelf: bool) -> list[Frame]:
    """The frames of the shelf parts (``shelf=True``) or of the other objects of a scene."""
    return [
        Frame(frame_id, object_frame(obj.id, obj.kind), obj.pose)
        for obj in scene.objects
        if (obj.kind is ObjectKind.SHELF) == shelf
    ]


def transform_to_msg(frame: Frame, stamp: Time) -> TransformStamped:
    """A `Frame` as a ``geometry_msgs/TransformStamped`` stamped `stamp`."""
    (x, y, z), (qx, qy, qz, qw) = frame.pose.position, frame.pose.orientation
    return TransformStamped(
        header=Header(stamp=stamp, frame_id=frame.parent),
        child_frame_id=frame.child,
        transform=Transform(
            translation=Vector3(x=float(x), y=float(y), z=float(z)),
            rotation=Quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw)),
        ),
    )


def transforms_to_msgs(frames: Iterable[Frame], stamp: Time) -> list[TransformStamped]:
    """`transform_to_msg` of each frame."""
    return [transform_to_msg(frame, stamp) for frame in frames]
