"""Building the bodies of a `m4m_core.sim.world.SimWorld`: ground, scene objects and the PR2.

docs/reference.md §2.1-2.3 and §12.4: the ground is a static box whose top is at z = 0, the
shelf parts static boxes, every other object a dynamic box or cylinder with the scene's mass and
lateral friction; the PR2 is loaded with its torso and left arm rigid at their rest positions
(`RIGID_JOINTS`) and the left arm folded into the torso (the module docstring of
`m4m_core.sim.world` says why). Lengths are in metres, angles in radians.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import pybullet
from pybullet_utils.bullet_client import BulletClient

from m4m_core.robot.pr2 import (
    ARM_JOINTS,
    GRASP_FRAME,
    GRIPPER_JOINTS,
    LEFT_ARM_JOINTS,
    LEFT_ARM_REST,
    LEFT_GRIPPER_JOINTS,
    TOOL_FRAME,
    TORSO_JOINT,
    TORSO_POSITION,
)
from m4m_core.robot.urdf_freeze import absolute_mesh_paths, fold_fixed_subtree, freeze_joints
from m4m_core.scene.model import ObjectKind, SceneObject, Shape

GROUND_HALF_EXTENTS = (100.0, 100.0, 5.0)
"""Half-sizes of the ground box (reference ``plane.urdf``), metres; its top is at z = 0."""
GROUND_FRICTION = 1.0
"""Lateral friction of the ground (reference ``plane.urdf``)."""

Rgba = tuple[float, float, float, float]
KIND_COLOURS: Mapping[ObjectKind, Rgba] = {
    ObjectKind.SHELF: (0.55, 0.45, 0.35, 1.0),
    ObjectKind.IMMOVABLE: (0.85, 0.1, 0.1, 1.0),
    ObjectKind.MOVABLE: (0.15, 0.35, 0.9, 1.0),
}
"""Visual colour per object kind (immovables red, movables blue)."""
OOI_COLOUR: Rgba = (0.95, 0.85, 0.1, 1.0)
"""Visual colour of the object of interest (yellow)."""
RIGID_JOINTS: Mapping[str, float] = {
    TORSO_JOINT: TORSO_POSITION,
    **dict(zip(LEFT_ARM_JOINTS, LEFT_ARM_REST, strict=True)),
    **dict.fromkeys(LEFT_GRIPPER_JOINTS, 0.0),
}
"""Joints simulated as fixed, at these positions (m for the torso, rad otherwise)."""


def default_robot_urdf() -> Path:
    """Path of the project's simplified PR2 URDF (``urdf/pr2.urdf`` next to ``m4m_core``)."""
    return Path(__file__).resolve().parents[2] / 'urdf' / 'pr2.urdf'


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence the C-level prints of PyBullet (``argv[0]=`` etc.) on file descriptor 1.

    Our commands print JSON on stdout, so native prints must not end up there.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with Path(os.devnull).open('w') as sink:
            os.dup2(sink.fileno(), 1)
            try:
                yield
            finally:
                ctypes.CDLL(None).fflush(None)
                os.dup2(saved, 1)
    finally:
        os.close(saved)


@dataclass(frozen=True, slots=True)
class RobotIndices:
    """PyBullet indices of the PR2's joints and links in one world.

    Attributes:
        body: the robot's body id.
        arm_joints: joint indices of `ARM_JOINTS`, in that order.
        finger_joints: joint indices of `GRIPPER_JOINTS`.
        tool_link: link index of the tool frame (``r_gripper_tool_frame``).
        grasp_link: link index of the grasp frame (``r_gripper_finger_dummy_planning_link``).
        moving_links: every link whose pose depends on the right arm's joints.
    """

    body: int
    arm_joints: tuple[int, ...]
    finger_joints: tuple[int, ...]
    tool_link: int
    grasp_link: int
    moving_links: tuple[int, ...]


def create_ground(client: BulletClient, *, maximal_coordinates: bool) -> int:
    """The ground as the reference's ``plane.urdf`` has it: a static box, its top at z = 0.

    Unlike an infinite plane, whose bounding box pairs it with every collider, nothing above
    the ground costs collision work with it.
    """
    shape = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=GROUND_HALF_EXTENTS)
    body = int(
        client.createMultiBody(
            0.0,
            shape,
            basePosition=(0.0, 0.0, -GROUND_HALF_EXTENTS[2]),
            useMaximalCoordinates=maximal_coordinates,
        )
    )
    client.changeDynamics(body, -1, lateralFriction=GROUND_FRICTION)
    return body


def create_object(
    client: BulletClient,
    obj: SceneObject,
    *,
    ooi_id: int,
    maximal_coordinates: bool,
    sleeping: bool,
) -> int:
    """Create one scene object as a body of `client`: a static shelf part or a dynamic solid.

    Args:
        client: the world's PyBullet client.
        obj: the object (shape, pose, mass and friction as the scene gives them).
        ooi_id: the object of interest's id (coloured yellow).
        maximal_coordinates: create a rigid body instead of a one-body multibody.
        sleeping: let a non-shelf object fall asleep once it rests.

    Returns:
        The body id.
    """
    colour = OOI_COLOUR if obj.id == ooi_id else KIND_COLOURS[obj.kind]
    if obj.shape is Shape.BOX:
        collision = client.createCollisionShape(
            pybullet.GEOM_BOX, halfExtents=list(obj.half_extents)
        )
        visual = client.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=list(obj.half_extents), rgbaColor=colour
        )
    else:
        radius, height = obj.half_extents[0], obj.height
        collision = client.createCollisionShape(
            pybullet.GEOM_CYLINDER, radius=radius, height=height
        )
        visual = client.createVisualShape(
            pybullet.GEOM_CYLINDER, radius=radius, length=height, rgbaColor=colour
        )
    mass = 0.0 if obj.kind is ObjectKind.SHELF else obj.mass
    body = int(
        client.createMultiBody(
            baseMass=mass,
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=visual,
            basePosition=list(obj.pose.position),
            baseOrientation=list(obj.pose.orientation),
            useMaximalCoordinates=maximal_coordinates,
        )
    )
    client.changeDynamics(body, -1, lateralFriction=obj.friction)
    if sleeping and obj.kind is not ObjectKind.SHELF:
        client.changeDynamics(body, -1, activationState=pybullet.ACTIVATION_STATE_ENABLE_SLEEPING)
    return body


def load_robot(client: BulletClient, robot_urdf: str | Path | None) -> int:
    """Load the PR2 into `client` with `RIGID_JOINTS` fixed and the left arm folded in.

    Args:
        client: the world's PyBullet client.
        robot_urdf: the PR2 description; defaults to the project's ``urdf/pr2.urdf``.

    Returns:
        The robot's body id.

    Raises:
        FileNotFoundError: the robot description does not exist.
    """
    urdf = Path(robot_urdf) if robot_urdf is not None else default_robot_urdf()
    if not urdf.is_file():
        msg = f'robot description {urdf} does not exist'
        raise FileNotFoundError(msg)
    rigid = freeze_joints(urdf.read_text(), RIGID_JOINTS, source=str(urdf))
    rigid = fold_fixed_subtree(rigid, LEFT_ARM_JOINTS[0], source=str(urdf))
    # The rigid copy is loaded from a temporary folder, so relative mesh paths of a user's
    # description are made absolute first.
    rigid = absolute_mesh_paths(rigid, urdf.parent)
    with tempfile.TemporaryDirectory(prefix='m4m_robot_') as folder:
        rigid_urdf = Path(folder) / urdf.name
        rigid_urdf.write_text(rigid)
        with quiet_stdout():
            body = client.loadURDF(
                str(rigid_urdf), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
            )
    return int(body)


def index_robot(client: BulletClient, body: int) -> RobotIndices:
    """The indices of the robot's arm and finger joints and its tool and grasp links.

    Raises:
        ValueError: the robot description lacks one of them.
    """
    joints: dict[str, int] = {}
    links: dict[str, int] = {}
    parents: dict[int, int] = {}
    for index in range(client.getNumJoints(body)):
        info = client.getJointInfo(body, index)
        joints[info[1].decode()] = index
        links[info[12].decode()] = index
        parents[index] = int(info[16])
    needed = (*ARM_JOINTS, *GRIPPER_JOINTS, TORSO_JOINT)
    missing = [name for name in needed if name not in joints]
    missing += [name for name in (TOOL_FRAME, GRASP_FRAME) if name not in links]
    if missing:
        msg = f'the robot description lacks {missing}'
        raise ValueError(msg)

    def below(first_joint: str) -> tuple[int, ...]:
        first = joints[first_joint]

        def descends(index: int) -> bool:
            while index >= 0:
                if index == first:
                    return True
                index = parents[index]
            return False

        return tuple(i for i in sorted(parents) if descends(i))

    return RobotIndices(
        body=body,
        arm_joints=tuple(joints[n] for n in ARM_JOINTS),
        finger_joints=tuple(joints[n] for n in GRIPPER_JOINTS),
        tool_link=links[TOOL_FRAME],
        grasp_link=links[GRASP_FRAME],
        moving_links=below(ARM_JOINTS[0]),
    )
