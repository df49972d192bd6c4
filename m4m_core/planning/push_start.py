"""Push-start configurations of PlanPush (paper §IV-B): arm states with the tool at x_push^0.

Full-pose IK at the preferred tool orientations (yaw along the push, the pitches of
`PushOptions.tool_pitches`) comes first; then position-only damped least squares from many
seeds, whose solutions are kept within `PushOptions.max_tool_deviation` of the preferred
orientation, closest first. Only the starts free of every object (and, with
`PushPorts.closed_world`, with the fingers closed) are candidates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from m4m_core.geometry import Pose, quaternion_from_rpy
from m4m_core.planning.cartesian import PoseJacobianKinematics
from m4m_core.planning.gripper_gate import GripperGate
from m4m_core.planning.ports import (
    ArmCollisionChecker,
    BatchIKSolver,
    ForwardKinematics,
    WristReach,
)
from m4m_core.planning.push_ports import JointArray, PushPorts
from m4m_core.robot.pr2 import TOOL_FRAME

if TYPE_CHECKING:
    from m4m_core.planning.push import PushOptions

START_REACHED = 1e-3
"""Largest distance in metres between the tool and a push start it reaches."""


def push_start_configurations(
    ports: PushPorts,
    target: JointArray,
    preferred: JointArray,
    q_start: JointArray,
    options: PushOptions,
    rng: np.random.Generator,
) -> list[JointArray]:
    """Arm configurations placing the tool at ``target`` (3,), best orientation first.

    Position-only damped least squares from ``options.start_seeds`` starts (the current arm
    state first), like the reference, whose approach goal constrained only the position. The
    solutions within ``max_tool_deviation`` of the ``preferred`` tool rotation (3, 3) are
    returned sorted by that deviation (ties by start order).
    """
    lower = np.asarray(ports.space.lower)
    upper = np.asarray(ports.space.upper)
    continuous = np.asarray(ports.space.continuous)
    lo = np.where(continuous, -math.pi, lower)
    hi = np.where(continuous, math.pi, upper)
    q = rng.uniform(lo, hi, size=(options.start_seeds, len(lo)))
    q[0] = q_start
    kinematics = ports.kinematics
    if _beyond_reach(kinematics, target):
        return []
    damping2 = 0.02**2
    joint = kinematics if isinstance(kinematics, PoseJacobianKinematics) else None
    for _ in range(options.start_iterations):
        if joint is not None:  # one pass down the chain for both (the same values)
            pose, full = joint.pose_and_jacobian(q, TOOL_FRAME)
        else:
            pose, full = kinematics.fk(q, TOOL_FRAME), kinematics.jacobian(q, TOOL_FRAME)
        error = target[None, :] - pose[:, :3, 3]
        jac = full[:, :3, :]
        gram = jac @ jac.transpose(0, 2, 1) + damping2 * np.eye(3)
        step = (jac.transpose(0, 2, 1) @ np.linalg.solve(gram, error[:, :, None]))[:, :, 0]
        scale = np.maximum(1.0, np.max(np.abs(step), axis=1) / 0.3)
        q = np.clip(
            q + step / scale[:, None],
            np.where(continuous, -np.inf, lower),
            np.where(continuous, np.inf, upper),
        )
    poses = ports.kinematics.fk(q, TOOL_FRAME)
    reached = np.linalg.norm(poses[:, :3, 3] - target[None, :], axis=1) <= START_REACHED
    cosine = (np.trace(preferred.T[None] @ poses[:, :3, :3], axis1=1, axis2=2) - 1.0) / 2.0
    deviation = np.arccos(np.clip(cosine, -1.0, 1.0))
    keep = np.flatnonzero(reached & (deviation <= options.max_tool_deviation))
    order = keep[np.argsort(deviation[keep], kind='stable')]
    # Continuous joints are taken nearest the current state so the approach does not spin.
    wrapped = q_start + np.where(
        continuous, np.mod(q - q_start + math.pi, 2 * math.pi) - math.pi, q - q_start
    )
    return [np.asarray(wrapped[i], dtype=np.float64) for i in order]


def _beyond_reach(kinematics: ForwardKinematics, target: JointArray) -> bool:
    """Is the tool position ``target`` (3,) out of the arm's reach (no start can reach it)?

    The wrist lies within `WristReach.wrist_reach` of its centre, and the tool a fixed
    distance from the wrist, so a target farther away than both (and `START_REACHED`) is out
    of reach whatever the orientation. (Measured on level-3 problem 300004: 61 of the 63 push
    starts without a full-pose IK solution were that far.)
    """
    if not isinstance(kinematics, WristReach):
        return False
    centre, radius = kinematics.wrist_reach()
    offset = float(np.linalg.norm(kinematics.wrist_in(TOOL_FRAME)))
    return float(np.linalg.norm(target - centre)) > radius + offset + START_REACHED


def preferred_starts(
    ports: PushPorts,
    point: tuple[float, float, float],
    yaw: float,
    q_now: JointArray,
    options: PushOptions,
    rng: np.random.Generator,
    gate: GripperGate | None = None,
) -> list[Sequence[JointArray]]:
    """Full-pose IK of the tool at ``point`` with each preferred pitch, yaw ``yaw``.

    Each pitch has its own generator, spawned from ``rng``; a `BatchIKSolver` solves them
    together, with the same solutions as one at a time. (Measured on level-3 problem 300019:
    the three IK calls of each push attempt were 60 % of the push planning time.) The pitches
    `gate` blocks (`m4m_core.planning.gripper_gate`: the gripper there touches an object, so
    every solution would fail `free_starts`) get no solutions and are not solved.
    """
    targets = [Pose(point, quaternion_from_rpy(0.0, pitch, yaw)) for pitch in options.tool_pitches]
    rngs = rng.spawn(len(targets))
    blocked = [False] * len(targets) if gate is None else gate(targets).tolist()
    wanted = [k for k, hit in enumerate(blocked) if not hit]
    found: dict[int, Sequence[JointArray]] = {k: [] for k, hit in enumerate(blocked) if hit}
    if isinstance(ports.ik, BatchIKSolver):
        solved = ports.ik.solutions_many(
            [targets[k] for k in wanted],
            TOOL_FRAME,
            [rngs[k] for k in wanted],
            options.ik_solutions,
            seed_q=q_now,
        )
    else:
        solved = [
            ports.ik.solutions(targets[k], TOOL_FRAME, rngs[k], q_now, options.ik_solutions)
            for k in wanted
        ]
    found.update(zip(wanted, solved, strict=True))
    return [found[k] for k in range(len(targets))]


def free_starts(
    starts: Sequence[JointArray],
    checker: ArmCollisionChecker,
    closed: ArmCollisionChecker | None,
) -> list[JointArray]:
    """The `starts` free under `checker` (and `closed`, if given), in order; one batch each."""
    if not starts:
        return []
    batch = np.stack(starts)
    free = ~np.asarray(checker.in_collision(batch), dtype=bool)
    if closed is not None and free.any():
        free[free] = ~np.asarray(closed.in_collision(batch[free]), dtype=bool)
    return [starts[i] for i in np.flatnonzero(free).tolist()]
