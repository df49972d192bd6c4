"""Batched forward kinematics and Jacobians of the PR2 right arm, read from ``urdf/pr2.urdf``.

The chain runs from ``base_footprint`` through the torso lift (a parameter, 0.1 m in every plan)
to the right arm's seven joints and the gripper (docs/reference.md §1.1, §9.1-9.2). Poses are
homogeneous 4x4 transforms in ``base_footprint``, lengths in metres, angles in radians. A batch of
N configurations is an (N, 7) array in `ARM_JOINTS` order; every call is vectorised over N.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from m4m_core.geometry import Pose
from m4m_core.robot.pr2 import (
    ARM_JOINTS,
    GRASP_FRAME,
    GRIPPER_JOINTS,
    LEFT_ARM_JOINTS,
    LEFT_ARM_REST,
    TORSO_JOINT,
    TORSO_POSITION,
)
from m4m_core.robot.urdf_model import ShapeKind, UrdfJoint, UrdfModel, load_urdf, project_urdf_path

FloatArray = NDArray[np.float64]
LimitKind = Literal['soft', 'hard']

_AXIS_TOLERANCE = 1e-12


@dataclass(frozen=True, slots=True)
class LinkPrimitive:
    """One collision primitive of a robot link, in that link's frame.

    Attributes:
        link: link name.
        kind: 'box', 'cylinder' (axis along the primitive's z) or 'sphere'.
        size: box full sizes (x, y, z); cylinder (radius, length); sphere (radius,); metres.
        pose: pose of the primitive in the link frame.
        moves_with_arm: True for links carried by the right arm (arm and gripper links); False
            for the base, the torso and the left arm, which stay put while the right arm moves.
    """

    link: str
    kind: ShapeKind
    size: tuple[float, ...]
    pose: Pose
    moves_with_arm: bool

    @property
    def origin(self) -> FloatArray:
        """4x4 transform of the primitive in the link frame."""
        return self.pose.matrix()


@dataclass(frozen=True, slots=True)
class _Step:
    """How one link's frame follows from its parent's (internal, precomputed)."""

    link: str
    parent: int  # index into the step list; -1 = the arm's root link (torso_lift_link)
    rotation: FloatArray  # (3, 3) joint origin rotation
    rotation_is_identity: bool
    translation: FloatArray  # (3,) joint origin translation
    kind: str  # 'fixed', 'revolute' or 'prismatic'
    axis: FloatArray  # (3,) unit axis in the joint frame
    principal_axis: int  # 0/1/2 if the axis is +-x/y/z, else -1
    axis_sign: float
    arm_index: int  # index into ARM_JOINTS, or -1
    finger_gain: float  # joint value = finger_gain * finger_angle + finger_offset (non-arm)
    finger_offset: float


class ArmKinematics:
    """Forward kinematics of the right arm of a PR2 description, vectorised over configurations.

    Args:
        model: the parsed description (see `default_arm` for the project's URDF).
        arm_joints: the arm's joint names, base to tip.
        torso_joint: the prismatic torso joint below the arm.
        finger_leader: the finger joint the other gripper joints mimic.

    Raises:
        ValueError: the arm joints do not form one chain below the torso joint, or a joint of the
            arm's subtree moves but is neither an arm joint nor a gripper joint.
    """

    def __init__(
        self,
        model: UrdfModel,
        arm_joints: tuple[str, ...] = ARM_JOINTS,
        torso_joint: str = TORSO_JOINT,
        finger_leader: str = GRIPPER_JOINTS[0],
    ) -> None:
        self.model = model
        self.arm_joints = arm_joints
        self._joints = tuple(model.joint(name) for name in arm_joints)
        self._torso = model.joint(torso_joint)
        self.arm_root = self._joints[0].parent
        self._root_chain = model.chain(model.root, self.arm_root)
        if self._torso not in self._root_chain:
            message = f'{model.source}: {torso_joint!r} is not between the root and the arm'
            raise ValueError(message)
        self._steps = self._build_steps(finger_leader)
        self._index = {step.link: i for i, step in enumerate(self._steps)}
        tip = self._joints[-1].child
        chain = model.chain(self.arm_root, tip)
        if tuple(j.name for j in chain if j.moves) != arm_joints:
            message = f'{model.source}: {arm_joints} is not the chain {self.arm_root} -> {tip}'
            raise ValueError(message)
        self._wrist_balls: dict[float, tuple[FloatArray, float]] = {}
        """`wrist_reach` by torso height, computed on first use."""
        self._wrist_offsets: dict[str, FloatArray] = {}
        """`wrist_in` by frame, computed on first use."""

    # ----------------------------------------------------------------------------- structure

    @property
    def links(self) -> tuple[str, ...]:
        """Links that move with the arm (the arm, gripper and frame links), base to tip."""
        return tuple(step.link for step in self._steps)

    @property
    def wrist_link(self) -> str:
        """The last arm joint's child (``r_wrist_roll_link``): the links below it are rigid."""
        return self._joints[-1].child

    def wrist_reach(self, torso: float = TORSO_POSITION) -> tuple[FloatArray, float]:
        """(centre (3,), radius in m): a ball holding the wrist link's origin in every state.

        The first arm joint turns its child about that child's origin, which stays put (the
        centre, in the base frame); every joint after it adds its origin's offset turned some
        way, so the wrist link's origin lies within the sum of those offsets' lengths (the
        radius; 0.821 m on the PR2: shoulder lift 0.1, elbow 0.4, wrist 0.321) of the centre.

        Args:
            torso: torso lift in metres.

        Raises:
            ValueError: the first arm joint is not revolute (its child's origin would move).
        """
        cached = self._wrist_balls.get(torso)
        if cached is not None:
            return cached
        first = self._joints[0]
        if first.kind not in ('revolute', 'continuous'):
            message = f'{self.model.source}: arm joint {first.name!r} is not revolute'
            raise ValueError(message)
        centre = (self.root_transform(torso) @ first.origin.matrix())[:3, 3]
        centre.flags.writeable = False
        chain = self.model.chain(first.child, self.wrist_link)
        radius = float(sum(np.linalg.norm(joint.origin.position) for joint in chain))
        self._wrist_balls[torso] = (centre, radius)
        return centre, radius

    def wrist_in(self, frame: str) -> FloatArray:
        """(3,) the wrist link's origin in a frame rigid with it (the grasp or the tool frame).

        Raises:
            KeyError: `frame` is not the wrist link or a link below it.
        """
        cached = self._wrist_offsets.get(frame)
        if cached is not None:
            return cached
        self.model.chain(self.wrist_link, frame)  # raises for a frame not below the wrist
        poses = self.link_transforms(
            np.zeros(len(self.arm_joints)), links=(frame, self.wrist_link)
        )
        offset = np.asarray((np.linalg.inv(poses[frame]) @ poses[self.wrist_link])[:3, 3])
        offset.flags.writeable = False
        self._wrist_offsets[frame] = offset
        return offset

    def limits(self, kind: LimitKind = 'soft') -> tuple[FloatArray, FloatArray]:
        """(lower, upper) position limits of the arm joints, shape (7,) each, in rad.

        Continuous joints have -inf/+inf.

        Args:
            kind: 'soft' (safety-controller limits, what the planners use) or 'hard'.
        """
        if kind == 'soft':
            lower = [j.soft_lower for j in self._joints]
            upper = [j.soft_upper for j in self._joints]
        else:
            lower = [j.lower for j in self._joints]
            upper = [j.upper for j in self._joints]
        return np.array(lower), np.array(upper)

    def collision_primitives(self) -> tuple[LinkPrimitive, ...]:
        """Every collision primitive of the description, in link frames, in file order."""
        moving = set(self.links)
        return tuple(
            LinkPrimitive(link, shape.kind, shape.size, shape.origin, link in moving)
            for link, shapes in self.model.collisions
            for shape in shapes
        )

    # ------------------------------------------------------------------------ kinematics

    def root_transform(self, torso: float = TORSO_POSITION) -> FloatArray:
        """4x4 pose of the arm's root link (``torso_lift_link``) in the base frame.

        Args:
            torso: torso lift in metres.
        """
        out = np.eye(4)
        for joint in self._root_chain:
            value = torso if joint.name == self._torso.name else 0.0
            out = out @ _joint_transform(joint, value)
        return out

    def link_transforms(
        self,
        q: ArrayLike,
        torso: float = TORSO_POSITION,
        finger_angle: float = 0.0,
        links: tuple[str, ...] | None = None,
    ) -> dict[str, FloatArray]:
        """Base-frame poses of the links that move with the arm.

        Args:
            q: arm configurations, (N, 7) in `ARM_JOINTS` order (or (7,) for one), rad.
            torso: torso lift in metres.
            finger_angle: opening of ``r_gripper_l_finger_joint`` in rad (0 = closed); the other
                finger joints follow through their mimic relations.
            links: the links wanted (default: all of `links`).

        Returns:
            link name -> (N, 4, 4) transforms ((4, 4) for a single configuration).

        Raises:
            KeyError: an unknown link.
        """
        batch, single = _as_batch(q, len(self.arm_joints))
        wanted = self.links if links is None else links
        rotations, positions = self._propagate(batch, torso, finger_angle, wanted)
        out = {}
        for name in wanted:
            i = self._index[name]
            matrix = _assemble(rotations[i], positions[i])
            out[name] = matrix[0] if single else matrix
        return out

    def fk(
        self,
        q: ArrayLike,
        frame: str = GRASP_FRAME,
        torso: float = TORSO_POSITION,
        finger_angle: float = 0.0,
    ) -> FloatArray:
        """Base-frame pose of one link for a batch of configurations.

        Args:
            q: (N, 7) or (7,) arm configurations in rad.
            frame: link name (default the grasp frame ``r_gripper_finger_dummy_planning_link``).
            torso: torso lift in metres.
            finger_angle: finger opening in rad (matters only for finger links).

        Returns:
            (N, 4, 4) transforms, or (4, 4) for a single configuration.
        """
        return self.link_transforms(q, torso, finger_angle, (frame,))[frame]

    def jacobian(
        self, q: ArrayLike, frame: str = GRASP_FRAME, torso: float = TORSO_POSITION
    ) -> FloatArray:
        """Geometric Jacobian of a link's origin, in the base frame.

        Rows 0-2 map joint rates to the linear velocity of the frame's origin (m/s per rad/s),
        rows 3-5 to its angular velocity (rad/s per rad/s). Joints below `frame` get zero columns.

        Args:
            q: (N, 7) or (7,) arm configurations in rad.
            frame: link name.
            torso: torso lift in metres.

        Returns:
            (N, 6, 7), or (6, 7) for a single configuration.
        """
        return self.pose_and_jacobian(q, frame, torso)[1]

    def pose_and_jacobian(
        self, q: ArrayLike, frame: str = GRASP_FRAME, torso: float = TORSO_POSITION
    ) -> tuple[FloatArray, FloatArray]:
        """`fk` and `jacobian` of one frame together, from a single pass down the chain.

        Returns:
            ((N, 4, 4) poses, (N, 6, 7) Jacobians), without the N axis for a single configuration.
        """
        batch, single = _as_batch(q, len(self.arm_joints))
        joint_links = tuple(j.child for j in self._joints)
        rotations, positions = self._propagate(batch, torso, 0.0, (frame, *joint_links))
        ancestors = set(self._needed((frame,)))
        frame_index = self._index[frame]
        tip = positions[frame_index]
        jacobian = np.zeros((batch.shape[0], 6, len(joint_links)))
        for column, (link, joint) in enumerate(zip(joint_links, self._joints, strict=True)):
            i = self._index[link]
            if i not in ancestors:
                continue
            axis = rotations[i] @ self._steps[i].axis
            if joint.kind == 'prismatic':
                jacobian[:, :3, column] = axis
            else:
                jacobian[:, :3, column] = cross(axis, tip - positions[i])
                jacobian[:, 3:, column] = axis
        pose = _assemble(rotations[frame_index], positions[frame_index])
        if single:
            return pose[0], jacobian[0]
        return pose, jacobian

    def tree_transforms(
        self, joint_positions: Mapping[str, float] | None = None
    ) -> dict[str, FloatArray]:
        """Base-frame poses of every link of the description for one full joint state.

        Unlike the batched methods this walks the whole tree (base, torso, both arms) once, for
        placing the links that do not move with the right arm.

        Args:
            joint_positions: joint name -> position (rad or m). Missing joints take the
                defaults: torso `TORSO_POSITION`, left arm `LEFT_ARM_REST`, others 0. Mimic joints
                follow their leader.
        """
        local = self.joint_transforms(joint_positions)
        out = {self.model.root: np.eye(4)}
        pending = list(self.model.joints)
        while pending:
            remaining = []
            for joint in pending:
                if joint.parent not in out:
                    remaining.append(joint)
                    continue
                out[joint.child] = out[joint.parent] @ local[joint.name]
            pending = remaining
        return out

    def joint_transforms(
        self, joint_positions: Mapping[str, float] | None = None, *, moving_only: bool = False
    ) -> dict[str, FloatArray]:
        """Each joint's 4x4 transform from its parent link to its child link, by joint name.

        The per-joint counterpart of `tree_transforms` (what a tf tree publishes), with the same
        defaults for missing joints and the same mimic relations.

        Args:
            joint_positions: joint name -> position (rad or m).
            moving_only: only the joints with a degree of freedom.
        """
        values: dict[str, float] = {TORSO_JOINT: TORSO_POSITION}
        values.update(zip(LEFT_ARM_JOINTS, LEFT_ARM_REST, strict=True))
        values.update(joint_positions or {})
        out = {}
        for joint in self.model.joints:
            if moving_only and not joint.moves:
                continue
            if joint.mimic is not None:
                leader = values.get(joint.mimic.joint, 0.0)
                value = joint.mimic.multiplier * leader + joint.mimic.offset
            else:
                value = values.get(joint.name, 0.0)
            out[joint.name] = _joint_transform(joint, value)
        return out

    # ------------------------------------------------------------------------- internals

    def _build_steps(self, finger_leader: str) -> tuple[_Step, ...]:
        steps: list[_Step] = []
        index = {self.arm_root: -1}
        arm_names = {name: i for i, name in enumerate(self.arm_joints)}
        frontier = [self.arm_root]
        while frontier:
            parent = frontier.pop(0)
            for joint in self.model.joints:
                if joint.parent != parent or (
                    parent == self.arm_root and joint is not self._joints[0]
                ):
                    continue
                steps.append(self._step(joint, index[parent], arm_names, finger_leader))
                index[joint.child] = len(steps) - 1
                frontier.append(joint.child)
        return tuple(steps)

    def _step(
        self, joint: UrdfJoint, parent: int, arm_names: dict[str, int], finger_leader: str
    ) -> _Step:
        kind = 'revolute' if joint.kind == 'continuous' else joint.kind
        gain, offset = 0.0, 0.0
        if joint.moves and joint.name not in arm_names:
            if joint.name == finger_leader:
                gain = 1.0
            elif joint.mimic is not None and joint.mimic.joint == finger_leader:
                gain, offset = joint.mimic.multiplier, joint.mimic.offset
            else:
                message = (
                    f'{self.model.source}: joint {joint.name!r} moves with the arm but is neither '
                    f'an arm joint nor follows {finger_leader!r}'
                )
                raise ValueError(message)
        rotation = joint.origin.rotation()
        axis = np.array(joint.axis)
        principal = int(np.argmax(np.abs(axis)))
        is_principal = abs(abs(axis[principal]) - 1.0) < _AXIS_TOLERANCE
        return _Step(
            link=joint.child,
            parent=parent,
            rotation=rotation,
            rotation_is_identity=bool(np.allclose(rotation, np.eye(3), atol=1e-15)),
            translation=np.array(joint.origin.position),
            kind=kind,
            axis=axis,
            principal_axis=principal if is_principal else -1,
            axis_sign=float(np.sign(axis[principal])),
            arm_index=arm_names.get(joint.name, -1),
            finger_gain=gain,
            finger_offset=offset,
        )

    def _needed(self, links: tuple[str, ...]) -> list[int]:
        needed: set[int] = set()
        for name in links:
            if name not in self._index:
                message = (
                    f'{name!r} is not a link that moves with the arm (see ArmKinematics.links)'
                )
                raise KeyError(message)
            i = self._index[name]
            while i >= 0 and i not in needed:
                needed.add(i)
                i = self._steps[i].parent
        return sorted(needed)

    def _propagate(
        self, q: FloatArray, torso: float, finger_angle: float, links: tuple[str, ...]
    ) -> tuple[dict[int, FloatArray], dict[int, FloatArray]]:
        n = q.shape[0]
        root = self.root_transform(torso)
        root_rotation = np.broadcast_to(root[:3, :3], (n, 3, 3))
        root_position = np.broadcast_to(root[:3, 3], (n, 3))
        rotations: dict[int, FloatArray] = {}
        positions: dict[int, FloatArray] = {}
        for i in self._needed(links):
            step = self._steps[i]
            parent_rotation = root_rotation if step.parent < 0 else rotations[step.parent]
            parent_position = root_position if step.parent < 0 else positions[step.parent]
            position = parent_position + parent_rotation @ step.translation
            rotation = (
                parent_rotation if step.rotation_is_identity else parent_rotation @ step.rotation
            )
            if step.kind != 'fixed':
                if step.arm_index >= 0:
                    value: FloatArray = q[:, step.arm_index]
                else:
                    value = np.full(n, step.finger_gain * finger_angle + step.finger_offset)
                if step.kind == 'prismatic':
                    position = position + (rotation @ step.axis) * value[:, None]
                else:
                    rotation = _rotate(rotation, step, value)
            rotations[i] = rotation
            positions[i] = position
        return rotations, positions


def _rotate(rotation: FloatArray, step: _Step, angle: FloatArray) -> FloatArray:
    """``rotation @ Rot(axis, angle)`` for a batch of angles, cheaply for principal axes."""
    if step.principal_axis < 0:
        return rotation @ _axis_angle_matrices(step.axis, angle)
    a = (step.principal_axis + 1) % 3
    b = (step.principal_axis + 2) % 3
    c = np.cos(angle)[:, None]
    s = (step.axis_sign * np.sin(angle))[:, None]
    out = np.array(rotation, copy=True)
    column_a = rotation[:, :, a]
    column_b = rotation[:, :, b]
    out[:, :, a] = c * column_a + s * column_b
    out[:, :, b] = c * column_b - s * column_a
    return out


def _axis_angle_matrices(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """(N, 3, 3) rotations about a unit axis by each angle (Rodrigues' formula)."""
    skew = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s = np.sin(angle)[:, None, None]
    one_minus_c = (1.0 - np.cos(angle))[:, None, None]
    out: FloatArray = np.eye(3) + s * skew + one_minus_c * (skew @ skew)
    return out


def _joint_transform(joint: UrdfJoint, value: float) -> FloatArray:
    """4x4 transform parent link -> child link of one joint at position `value`."""
    out = joint.origin.matrix()
    axis = np.array(joint.axis)
    if joint.kind in ('revolute', 'continuous'):
        motion = np.eye(4)
        motion[:3, :3] = _axis_angle_matrices(axis, np.array([value]))[0]
        out = out @ motion
    elif joint.kind == 'prismatic':
        motion = np.eye(4)
        motion[:3, 3] = axis * value
        out = out @ motion
    return out


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross products of (..., 3) arrays along the last axis (cheaper than ``np.cross``)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _assemble(rotation: FloatArray, position: FloatArray) -> FloatArray:
    out = np.zeros((rotation.shape[0], 4, 4))
    out[:, :3, :3] = rotation
    out[:, :3, 3] = position
    out[:, 3, 3] = 1.0
    return out


def _as_batch(q: ArrayLike, dof: int) -> tuple[FloatArray, bool]:
    """(N, dof) float array and whether the input was a single configuration."""
    array = np.asarray(q, dtype=np.float64)
    if array.ndim == 1 and array.shape[0] == dof:
        return array[None, :], True
    if array.ndim == 2 and array.shape[1] == dof:
        return array, False
    message = f'arm configurations must have shape ({dof},) or (N, {dof}), got {array.shape}'
    raise ValueError(message)


@functools.cache
def default_arm() -> ArmKinematics:
    """The kinematics of the project's ``urdf/pr2.urdf`` (parsed once, then cached)."""
    return ArmKinematics(load_urdf(project_urdf_path('pr2.urdf')))
