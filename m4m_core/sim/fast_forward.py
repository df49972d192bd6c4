"""Jumping over the quiescent stretches of a simulated run.

Most of a run's physics steps change nothing but the arm's joint angles: every object rests on
the shelf while the arm moves through free space toward it or back home, or holds still during
the end of a settle. Over such a stretch a step is known in advance. Resting objects stay where
they are, and each arm joint, its velocity motor keeping up, turns by its velocity times the
step; an object held in the gripper moves rigidly with the grasp frame. So the run can put the
arm (and the held object) where those steps take it and go on from there, without simulating
them.

A stretch qualifies (`FastForward.try_skip`) when:

- every other non-shelf object has been at rest for a while (linear and angular speeds below
  thresholds for `rest_duration`; `observe` counts the steps), and the fingers have been at
  their motors' target meanwhile (unless they hold an object, which they squeeze and wobble
  against);
- each arm joint turns at its commanded velocity (zero when holding), within a tolerance;
- the arm cannot come near anything during the stretch: every body but the robot's own is
  farther from the arm's moving links (and from the held object) than the clearance plus the
  farthest any of their points can travel. That travel is bounded by the sum over the arm's
  joints of the joint's turn times its reach (the largest distance from the joint's axis to any
  point of the links it carries, bounded from link frame distances and link bounding boxes,
  which do not depend on the configuration).

When the arm holds still too, nothing is moved and no distance is checked: a world at rest
stays as it is.

This is our addition (the reference steps every 1/240 s). It is deterministic, so runs stay
reproducible. What it leaves out is what a resting world would do in the skipped steps: the
creep of resting contacts (about 5e-5 m/s) and the velocity motors' tracking error (about
1e-4 rad/s). Pushes amplify such differences like any other: on replayed level-3 plans, scaling
the arm's velocities by 1 + 1e-6 moves final poses by 1-2.5 cm, and the fast-forward by as much.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pybullet

from m4m_core.sim.world import TIME_STEP, SimWorld

JOINT_SPEED_TOLERANCE = 1e-3
"""Largest gap between an arm joint's velocity and its command for a skip, rad/s."""

FINGER_TOLERANCE = 2e-3
"""Largest gap between a finger joint and its position motor's target at rest, rad (the fingers
jitter about their target at up to 0.1 rad/s, by less than that)."""


class FastForward:
    """Decides when a run may jump over its next physics steps, and makes the jump.

    Args:
        world: the simulated world.
        clearance: smallest distance the arm and a held object keep from every other body
            during a skipped stretch, metres, > 0.
        rest_linear_speed: objects count as at rest below this linear speed, m/s, > 0.
        rest_angular_speed: objects count as at rest below this angular speed, rad/s, > 0.
        rest_steps: physics steps every object must have rested before a skip, >= 1.
    """

    def __init__(
        self,
        world: SimWorld,
        *,
        clearance: float,
        rest_linear_speed: float,
        rest_angular_speed: float,
        rest_steps: int,
    ) -> None:
        self._world = world
        self._clearance = clearance
        self._rest_v2 = rest_linear_speed**2
        self._rest_w2 = rest_angular_speed**2
        self._rest_steps = rest_steps
        self._rest = 0
        robot = world.robot
        self._moving_links = frozenset(robot.moving_links)
        self._others = tuple(
            sorted(b for b in (world.ground, *world.object_of) if b != robot.body)
        )
        self._reach, self._grasp_lever = _arm_reach(world)

    def reset(self) -> None:
        """Forget how long the world has rested (a run starts, or resumes from a state)."""
        self._rest = 0

    def observe(self, held: int | None) -> None:
        """Count one more physics step if every object but ``held`` and the fingers rest."""
        world = self._world
        cid = world.client_id
        # Fingers squeezing a held object wobble against it: with the object, they move as one.
        if held is None:
            target = world.finger_target
            robot = world.robot
            states = pybullet.getJointStates(robot.body, robot.finger_joints, cid)
            if target is None or any(abs(s[0] - target) > FINGER_TOLERANCE for s in states):
                self._rest = 0
                return
        v2_max, w2_max = self._rest_v2, self._rest_w2
        for body in self._world.dynamic_bodies:
            if body == held:
                continue
            (vx, vy, vz), (wx, wy, wz) = pybullet.getBaseVelocity(body, cid)
            if vx * vx + vy * vy + vz * vz > v2_max or wx * wx + wy * wy + wz * wz > w2_max:
                self._rest = 0
                return
        self._rest += 1

    def try_skip(self, steps: int, command: Sequence[float] | None, held: int | None) -> bool:
        """Jump over the next ``steps`` physics steps if they are quiescent (module docstring).

        Args:
            steps: physics steps to jump over, >= 1.
            command: the arm joints' commanded velocities in `ARM_JOINTS` order, rad/s, or
                None while the arm holds its position.
            held: the body attached to the gripper, or None.

        Returns:
            True if the arm (and ``held``) were moved to where the steps take them; the caller
            counts the steps as simulated. False if the stretch does not qualify; nothing
            changed.
        """
        if self._rest < self._rest_steps:
            return False
        world = self._world
        cid, robot = world.client_id, world.robot
        states = pybullet.getJointStates(robot.body, robot.arm_joints, cid)
        rates = [state[1] for state in states]
        targets = command if command is not None else [0.0] * len(rates)
        if any(abs(r - t) > JOINT_SPEED_TOLERANCE for r, t in zip(rates, targets, strict=True)):
            return False
        duration = steps * TIME_STEP
        if held is not None and not self._held_rigidly(held):
            return False
        if all(abs(r) <= JOINT_SPEED_TOLERANCE for r in rates):
            return True  # a world at rest stays as it is, contacts and all
        if not self._clear(rates, duration, held):
            return False
        held_offset = self._held_offset(held) if held is not None else None
        for index, state, rate in zip(robot.arm_joints, states, rates, strict=True):
            pybullet.resetJointState(robot.body, index, state[0] + rate * duration, rate, cid)
        if held is not None and held_offset is not None:
            self._carry(held, held_offset)
        world.teleports += 1
        return True

    def _clear(self, rates: Sequence[float], duration: float, held: int | None) -> bool:
        """Whether the arm (and ``held``) keep the clearance from every body for ``duration``."""
        cid, robot = self._world.client_id, self._world.robot
        levers = self._reach if held is None else self._held_reach(held)
        travel = duration * math.fsum(
            abs(r) * lever for r, lever in zip(rates, levers, strict=True)
        )
        reach = travel + self._clearance
        moving = self._moving_links
        for body in self._others:
            if body == held:
                continue
            points = pybullet.getClosestPoints(robot.body, body, reach, physicsClientId=cid)
            if any(point[3] in moving for point in points):
                return False
            if held is not None and pybullet.getClosestPoints(
                held, body, reach, physicsClientId=cid
            ):
                return False
        return True

    def _held_reach(self, held: int) -> tuple[float, ...]:
        """Per arm joint, the larger of its reach and that of any point of ``held``."""
        world = self._world
        frame = world.link_pose(world.robot.grasp_link).position
        low, high = pybullet.getAABB(held, physicsClientId=world.client_id)
        radius = max(math.dist(frame, corner) for corner in _corners(low, high))
        return tuple(
            max(reach, lever + radius)
            for reach, lever in zip(self._reach, self._grasp_lever, strict=True)
        )

    def _held_rigidly(self, held: int) -> bool:
        """Whether ``held`` moves with the grasp frame (no slip beyond the rest speeds)."""
        world = self._world
        cid = world.client_id
        link = pybullet.getLinkState(
            world.robot.body, world.robot.grasp_link, 1, 1, physicsClientId=cid
        )
        position, _ = pybullet.getBasePositionAndOrientation(held, cid)
        linear, angular = pybullet.getBaseVelocity(held, cid)
        expected = _point_velocity(link[6], link[7], link[0], position)
        slip = [a - b for a, b in zip(linear, expected, strict=True)]
        spin = [a - b for a, b in zip(angular, link[7], strict=True)]
        slip_squared = math.fsum(v * v for v in slip)
        spin_squared = math.fsum(w * w for w in spin)
        return slip_squared <= self._rest_v2 and spin_squared <= self._rest_w2

    def _held_offset(self, held: int) -> tuple[Sequence[float], Sequence[float]]:
        """Pose of ``held`` in the grasp link's centre-of-mass frame."""
        world = self._world
        cid = world.client_id
        link = pybullet.getLinkState(world.robot.body, world.robot.grasp_link, 0, 1, cid)
        inverse = pybullet.invertTransform(link[0], link[1])
        position, orientation = pybullet.getBasePositionAndOrientation(held, cid)
        offset_position, offset_orientation = pybullet.multiplyTransforms(
            *inverse, position, orientation
        )
        return tuple(offset_position), tuple(offset_orientation)

    def _carry(self, held: int, offset: tuple[Sequence[float], Sequence[float]]) -> None:
        """Put ``held`` at ``offset`` from the grasp link, moving with it."""
        world = self._world
        cid = world.client_id
        link = pybullet.getLinkState(world.robot.body, world.robot.grasp_link, 1, 1, cid)
        position, orientation = pybullet.multiplyTransforms(link[0], link[1], *offset)
        pybullet.resetBasePositionAndOrientation(held, position, orientation, cid)
        linear = _point_velocity(link[6], link[7], link[0], position)
        pybullet.resetBaseVelocity(held, linear, link[7], cid)


def _point_velocity(
    linear: Sequence[float],
    angular: Sequence[float],
    origin: Sequence[float],
    point: Sequence[float],
) -> tuple[float, float, float]:
    """Velocity of ``point`` on a rigid body moving at (linear, angular) at ``origin``."""
    rx, ry, rz = (p - o for p, o in zip(point, origin, strict=True))
    wx, wy, wz = angular
    return (
        linear[0] + wy * rz - wz * ry,
        linear[1] + wz * rx - wx * rz,
        linear[2] + wx * ry - wy * rx,
    )


def _corners(low: Sequence[float], high: Sequence[float]) -> list[tuple[float, float, float]]:
    """The eight corners of an axis-aligned box."""
    return [
        (x, y, z) for x in (low[0], high[0]) for y in (low[1], high[1]) for z in (low[2], high[2])
    ]


def _arm_reach(world: SimWorld) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Per arm joint: how far its axis is from any point it carries, and from the grasp frame.

    Both are bounds that hold in every configuration, metres. Along the chain, a link's frame
    origin stays at a fixed distance from its parent's (the joint origin is fixed in the parent
    frame), and a link's geometry lies within its bounding box. So a joint's reach is at most
    the longest path of frame distances from the joint (its child link's origin, on its axis)
    to a link, plus the largest distance from that link's origin to a corner of its bounding
    box.
    """
    client, robot = world.client, world.robot
    parent: dict[int, int] = {}
    origin: dict[int, tuple[float, ...]] = {}
    extent: dict[int, float] = {}
    for link in robot.moving_links:
        parent[link] = int(client.getJointInfo(robot.body, link)[16])
        origin[link] = tuple(client.getLinkState(robot.body, link, computeForwardKinematics=1)[4])
        low, high = client.getAABB(robot.body, link)
        extent[link] = max(math.dist(origin[link], corner) for corner in _corners(low, high))

    def path(joint_link: int, link: int) -> float | None:
        length = 0.0
        while link != joint_link:
            if link not in parent or parent[link] not in origin:
                return None
            length += math.dist(origin[link], origin[parent[link]])
            link = parent[link]
        return length

    reach: list[float] = []
    lever: list[float] = []
    for joint_link in robot.arm_joints:
        paths = {link: path(joint_link, link) for link in robot.moving_links}
        reach.append(
            max(length + extent[link] for link, length in paths.items() if length is not None)
        )
        to_grasp = paths[robot.grasp_link]
        if to_grasp is None:
            msg = 'the grasp frame is not carried by every arm joint'
            raise ValueError(msg)
        lever.append(to_grasp)
    return tuple(reach), tuple(lever)
