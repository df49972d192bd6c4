"""A PyBullet world of one scene and the PR2, as the reference simulator builds it but faster.

docs/reference.md §2.1-2.3 and §12.4: one ``BulletClient`` in DIRECT mode per world, gravity
-9.81 m/s², time step 1/240 s, default solver (50 iterations; fewer on request, which changes the
physics); the shelf parts static, every other object a dynamic box or cylinder with the scene's
mass and lateral friction (spinning and rolling friction 0), all of them rigid bodies in maximal
coordinates by default (below; the reference's were multibodies); the PR2 (``urdf/pr2.urdf``,
primitive collision shapes) with a fixed base at the origin, torso at 0.1 m and the left arm
tucked. The torso and the left arm (with its gripper) are loaded as fixed joints at those positions
(`world_build.RIGID_JOINTS`), where the reference held them with joint motors: they never move in a
plan, and a rigid joint costs the physics engine nothing (with them motorised, a step of a level-3
scene at rest took 0.36 ms instead of 0.26 ms). The rigid left arm is then folded into the torso
(`fold_fixed_subtree`): its links are gone, their visuals stay, and it collides with nothing.
Nothing can reach it anyway (the tucked arm stays at x < 0.36 m, the shelf's interior begins at
x = 0.48 m, and PyBullet ignores the robot's self-collisions); with its collision shapes, a rigid
left arm made rollouts depend on the rollouts before them (two replays of one plan ended up to
3e-5 m apart), and its 16 links, even without collisions, made a step of a level-3 scene at rest
about 8 % slower. The ground is the reference's ``plane.urdf`` collision box
(`world_build.GROUND_HALF_EXTENTS`, `world_build.GROUND_FRICTION`).
``deterministicOverlappingPairs`` is switched on before any body exists, so that a rollout started
from a restored state replays bit for bit.

Two optional speed-ups change the physics and are off by default (the reference used PyBullet's
defaults): *sleeping* lets objects that have rested for 2 s be deactivated, so their contacts
are no longer solved until something touches them; a larger *solver residual threshold* ends
the solver's iterations early once the residual is below it.

*Maximal coordinates* (on by default, our choice) create the ground and the scene's objects as
Bullet rigid bodies instead of the one-body Featherstone multibodies PyBullet's
``createMultiBody`` makes by default, which the reference used (``useMaximalCoordinates``; the
robot stays a multibody). A free box or cylinder has no joints to reduce, so the model is the
same rigid body, but its contacts go through Bullet's rigid-body solver instead of the
multibody one: a step of level-3 scene 300000 at rest took 0.19 ms instead of 0.31 ms. The
numbers differ: a rigid body has no velocity damping (PyBullet gives a multibody 0.04) and the
two solvers scale and order their impulses differently, so pushes end elsewhere, by as much as
the chaos of pushing already moves them (a 1e-6 change of the arm's speed moves final poses by
centimetres). PyBullet's ``restoreState`` refuses to restore rigid bodies once a
collision filter has been set, which every reset of the arm does; such a world therefore
restores its saved states itself (`restore_state`).

Bodies are created once; rollouts restore a saved state and reset poses (removing bodies leaks
collision shapes in PyBullet). `SimWorld.restore_state` also drops cached contacts, without which
restored rollouts still depend on the previous rollout.

The bodies are built by `m4m_core.sim.world_build`; this module holds the world's physics
settings, its stepping, its saved states and the control of the arm, the fingers and the held
object.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pybullet
from pybullet_utils.bullet_client import BulletClient

from m4m_core.geometry import Pose, Quaternion, Vector3
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.world_build import (
    create_ground,
    create_object,
    index_robot,
    load_robot,
    quiet_stdout,
)

TIME_STEP = 1.0 / 240.0
"""Physics time step in seconds (PyBullet's default, hard-coded in the reference)."""
STEPS_PER_SECOND = 240
GRAVITY = -9.81
"""Gravity along z in m/s²."""
DEFAULT_SOLVER_ITERATIONS = 50
"""Constraint-solver iterations per step: PyBullet's default, which the reference used."""
MAX_SOLVER_ITERATIONS = 1000
DEFAULT_SOLVER_RESIDUAL_THRESHOLD = 1e-7
"""Residual below which the constraint solver stops iterating: PyBullet's default."""
MAX_SOLVER_RESIDUAL_THRESHOLD = 1.0


@dataclass(frozen=True, slots=True)
class MotionState:
    """Where everything that moves in a world is and how fast (`SimWorld.motion_state`).

    Attributes:
        bodies: per non-shelf body, in `SimWorld.dynamic_bodies` order: position (m),
            orientation (x, y, z, w), linear velocity (m/s) and angular velocity (rad/s).
        joints: per robot joint with a degree of freedom, in joint-index order: position
            (rad or m) and velocity (rad/s or m/s).
    """

    bodies: tuple[tuple[Vector3, Quaternion, Vector3, Vector3], ...]
    joints: tuple[tuple[float, float], ...]


class SimWorld:
    """A PyBullet world holding one scene's objects and the PR2.

    Object poses can be changed at will (`set_object_poses`), but the set of objects is the
    scene's: the world is built once per scene.

    Args:
        scene: the scene whose objects to create; shelf parts become static boxes.
        robot_urdf: the PR2 description; defaults to the project's ``urdf/pr2.urdf``.
        solver_iterations: constraint-solver iterations per step, in [1, 1000]; default
            `DEFAULT_SOLVER_ITERATIONS` (the reference's physics). Fewer iterations make steps
            faster (the solver takes most of a step's time) but change the physics: contacts
            and motors are solved less exactly, and rollouts diverge from the reference's.
        sleeping: let non-shelf objects that have rested for 2 s fall asleep (Bullet's
            deactivation), so their contacts are skipped by the solver until an awake body
            touches them; default False (PyBullet's default for created bodies, the
            reference's physics). Changes the physics: sleeping objects are frozen. Every
            `restore_state` wakes all objects and clears their rest timers.
        solver_residual_threshold: the solver stops iterating once its residual is below
            this, in (0, 1]; default `DEFAULT_SOLVER_RESIDUAL_THRESHOLD` (PyBullet's). Larger
            values save iterations and change the physics.
        maximal_coordinates: create the ground and the objects as rigid bodies (maximal
            coordinates) instead of one-body multibodies; default True (ours, faster; False is
            PyBullet's default for created bodies and the reference's physics; module
            docstring).

    Raises:
        ValueError: ``solver_iterations`` or ``solver_residual_threshold`` is out of range.
        FileNotFoundError: the robot description does not exist.
    """

    def __init__(
        self,
        scene: Scene,
        *,
        robot_urdf: str | Path | None = None,
        solver_iterations: int = DEFAULT_SOLVER_ITERATIONS,
        sleeping: bool = False,
        solver_residual_threshold: float = DEFAULT_SOLVER_RESIDUAL_THRESHOLD,
        maximal_coordinates: bool = True,
    ) -> None:
        if not 1 <= solver_iterations <= MAX_SOLVER_ITERATIONS:
            msg = (
                f'solver_iterations must be in [1, {MAX_SOLVER_ITERATIONS}], '
                f'got {solver_iterations}'
            )
            raise ValueError(msg)
        if not 0.0 < solver_residual_threshold <= MAX_SOLVER_RESIDUAL_THRESHOLD:
            msg = (
                f'solver_residual_threshold must be in (0, {MAX_SOLVER_RESIDUAL_THRESHOLD}], '
                f'got {solver_residual_threshold}'
            )
            raise ValueError(msg)
        self.scene = scene
        self.solver_iterations = solver_iterations
        self.sleeping = sleeping
        self.solver_residual_threshold = solver_residual_threshold
        self.maximal_coordinates = maximal_coordinates
        self._saved_motion: list[MotionState] = []
        """With maximal coordinates: the motion states `save_state` saved, by state id."""
        with quiet_stdout():
            self.client = BulletClient(connection_mode=pybullet.DIRECT)
        client = self.client
        # Hot loops call pybullet directly with the client id: BulletClient's per-call wrapper
        # costs about 1.5 µs, a third of a pose query.
        self.client_id: int = client._client
        # Must precede body creation, else restored rollouts are not reproducible.
        client.setPhysicsEngineParameter(
            deterministicOverlappingPairs=1,
            numSolverIterations=solver_iterations,
            solverResidualThreshold=solver_residual_threshold,
        )
        client.setGravity(0.0, 0.0, GRAVITY)
        client.setTimeStep(TIME_STEP)
        self.ground = create_ground(client, maximal_coordinates=maximal_coordinates)
        self.body_of: dict[int, int] = {}
        for obj in scene.objects:
            self.body_of[obj.id] = create_object(
                client,
                obj,
                ooi_id=scene.ooi_id,
                maximal_coordinates=maximal_coordinates,
                sleeping=sleeping,
            )
        self.object_of: dict[int, int] = {body: oid for oid, body in self.body_of.items()}
        self.shelf_bodies = frozenset(self.body_of[o.id] for o in scene.shelf_parts)
        self.steps_taken = 0
        """Physics steps taken by `step` since the world was built."""
        self.finger_target: float | None = None
        """Target angle of the finger joints' position motors (`hold_fingers`), radians, or None
        while they are velocity-driven (`drive_fingers`) or were never set."""
        self.teleports = 0
        """How often objects were put somewhere other than where the physics took them
        (`restore_state`, `set_motion_state`, `set_object_poses`)."""
        self.dynamic_bodies = tuple(sorted(set(self.object_of) - self.shelf_bodies))
        """Bodies of the non-shelf objects, ascending."""
        body = load_robot(client, robot_urdf)
        self.robot = index_robot(client, body)
        self._robot_dofs = tuple(
            index
            for index in range(client.getNumJoints(body))
            if client.getJointInfo(body, index)[3] > -1
        )
        """Indices of the robot joints with a degree of freedom, ascending."""
        self._colliders = tuple(
            (body, link)
            for body in sorted((self.ground, *self.body_of.values(), body))
            for link in range(-1, client.getNumJoints(body))
        )
        """Every (body, link) of the world (link -1: the base), in a fixed order."""

    # -- state ----------------------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the PyBullet client (the world is unusable afterwards)."""
        with contextlib.suppress(pybullet.error):
            self.client.disconnect()

    def step(self) -> None:
        """Advance the simulation by one `TIME_STEP`."""
        pybullet.stepSimulation(physicsClientId=self.client_id)
        self.steps_taken += 1

    def save_state(self) -> int:
        """Save the full physics state in memory; returns its id for `restore_state`.

        Save only a world whose contacts were never computed (as right after building it):
        ``restoreState`` writes the saved contact points into the contact manifolds that exist
        when it is called, and which exist depends on the rollouts before. To come back to a
        later moment, use `motion_state` and `set_motion_state` after restoring such a state.

        With maximal coordinates the saved state is the world's `motion_state` (every pose and
        velocity), which `restore_state` puts back.
        """
        if self.maximal_coordinates:
            self._saved_motion.append(self.motion_state())
            return len(self._saved_motion) - 1
        return int(self.client.saveState())

    def restore_state(self, state_id: int) -> None:
        """Restore a state saved with `save_state`, with no contact history carried over.

        ``restoreState`` does not replace PyBullet's contact manifolds: contacts cached at the
        end of the previous rollout (with their warm-starting impulses) would survive into the
        next one and make it depend on history. So every object is first moved far apart and
        the arm to its home configuration, and one collision pass drops all those contacts.

        With sleeping on, ``restoreState`` restores neither which objects sleep nor how long
        they have rested. That collision pass is then a physics step taken with sleeping
        disabled, which wakes every object and zeroes its rest timer (the step's motion is
        undone by the restore that follows).

        With maximal coordinates, ``restoreState`` is replaced by `set_motion_state` with the
        saved motion state: the robot's joints and the objects' poses and velocities are all
        the state a freshly built world has (motors are left as they are either way). The
        scattered world then takes a physics step instead of the collision pass: with the pass
        alone, replays of one plan of scene 100000 in one world drifted apart by micrometres
        from the third replay on; with the step they are bit-identical.

        Finally the collision bookkeeping of every collider is rebuilt, in one fixed order
        (`_renew_colliders`): which objects earlier rollouts teleported the arm next to would
        otherwise change the physics.
        """
        cid = self.client_id
        for i, body in enumerate(sorted(self.object_of)):
            if body not in self.shelf_bodies:
                far = [100.0 + 3.0 * i, 100.0, 100.0]
                pybullet.resetBasePositionAndOrientation(
                    body, far, [0.0, 0.0, 0.0, 1.0], physicsClientId=cid
                )
        for index, value in zip(self.robot.arm_joints, HOME_ARM_POSITIONS, strict=True):
            pybullet.resetJointState(self.robot.body, index, value, physicsClientId=cid)
        if self.sleeping:
            self._set_sleeping(
                pybullet.ACTIVATION_STATE_DISABLE_SLEEPING | pybullet.ACTIVATION_STATE_WAKE_UP
            )
            pybullet.stepSimulation(physicsClientId=cid)
            self._set_sleeping(pybullet.ACTIVATION_STATE_ENABLE_SLEEPING)
        elif self.maximal_coordinates:
            pybullet.stepSimulation(physicsClientId=cid)
        else:
            pybullet.performCollisionDetection(physicsClientId=cid)
        if self.maximal_coordinates:
            self.set_motion_state(self._saved_motion[state_id])
        else:
            self.client.restoreState(stateId=state_id)
            self.teleports += 1
        self._renew_colliders()

    def _renew_colliders(self) -> None:
        """Set every collider's collision filter with itself, in `_colliders` order.

        Setting a collision filter pair (as `reset_arm` does when it switches the arm's
        collisions with nearby objects off and on) changes PyBullet's collision bookkeeping of
        both colliders, and nothing restores it. Measured here on replays of planned pushes
        (scenes 100000 and 300001): after the arm had once been reset next to one particular
        object, a later rollout from a restored state no longer gave the same poses as in a
        fresh world, and 300001's retrieval ended 1 mm on the other side of the retrieval line.
        Setting each collider's (meaningless: a collider never collides with itself) filter
        does that to every collider, in one fixed order, so that rollouts no longer depend on
        which objects earlier ones brought the arm next to. About 4 ms for 60 colliders.
        """
        cid = self.client_id
        for body, link in self._colliders:
            pybullet.setCollisionFilterPair(body, body, link, link, 1, physicsClientId=cid)

    def motion_state(self) -> MotionState:
        """The poses and velocities of every non-shelf object and every robot joint."""
        cid, robot = self.client_id, self.robot.body
        bodies = tuple(
            (
                *pybullet.getBasePositionAndOrientation(body, physicsClientId=cid),
                *pybullet.getBaseVelocity(body, physicsClientId=cid),
            )
            for body in self.dynamic_bodies
        )
        states = pybullet.getJointStates(robot, self._robot_dofs, physicsClientId=cid)
        return MotionState(bodies, tuple((s[0], s[1]) for s in states))

    def set_motion_state(self, state: MotionState) -> None:
        """Put every non-shelf object and robot joint where `motion_state` found them.

        Contacts, motors and attachments are left as they are: after `restore_state` of a
        freshly built world's state, the world is the same whatever ran before (and without
        the contacts cached at the moment the motion state was taken).
        """
        cid, robot = self.client_id, self.robot.body
        self.teleports += 1
        for body, (position, orientation, linear, angular) in zip(
            self.dynamic_bodies, state.bodies, strict=True
        ):
            pybullet.resetBasePositionAndOrientation(
                body, position, orientation, physicsClientId=cid
            )
            pybullet.resetBaseVelocity(body, linear, angular, physicsClientId=cid)
        for index, (angle, rate) in zip(self._robot_dofs, state.joints, strict=True):
            pybullet.resetJointState(robot, index, angle, rate, physicsClientId=cid)

    def _set_sleeping(self, activation_state: int) -> None:
        for body in self.dynamic_bodies:
            pybullet.changeDynamics(
                body, -1, activationState=activation_state, physicsClientId=self.client_id
            )

    def object_pose(self, object_id: int) -> Pose:
        """Current pose of one object."""
        position, orientation = self.client.getBasePositionAndOrientation(self.body_of[object_id])
        return Pose(tuple(position), tuple(orientation))

    def object_poses(self) -> dict[int, Pose]:
        """Current pose of every non-shelf object, by object id."""
        return {
            o.id: self.object_pose(o.id)
            for o in self.scene.objects
            if o.kind is not ObjectKind.SHELF
        }

    def set_object_poses(self, poses: Mapping[int, Pose]) -> None:
        """Teleport objects to poses and stop them.

        Args:
            poses: pose per object id; shelf parts may not be moved.
        """
        self.teleports += 1
        for object_id, pose in poses.items():
            if self.scene[object_id].kind is ObjectKind.SHELF:
                msg = f'object {object_id} is a shelf part and cannot be moved'
                raise ValueError(msg)
            body = self.body_of[object_id]
            self.client.resetBasePositionAndOrientation(
                body, list(pose.position), list(pose.orientation)
            )
            self.client.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def arm_positions(self) -> tuple[float, ...]:
        """Current right-arm joint positions in `ARM_JOINTS` order, in radians."""
        states = self.client.getJointStates(self.robot.body, self.robot.arm_joints)
        return tuple(float(s[0]) for s in states)

    def finger_positions(self) -> tuple[float, ...]:
        """Current finger joint positions in `GRIPPER_JOINTS` order, in radians."""
        states = self.client.getJointStates(self.robot.body, self.robot.finger_joints)
        return tuple(float(s[0]) for s in states)

    def reset_arm(self, positions: Sequence[float], *, fingers: float) -> None:
        """Teleport the right arm (and fingers) with robot-object collisions switched off.

        docs/reference.md §2.3: collisions between the moving arm links and the objects are
        disabled while the joints are reset, then enabled again. The arm is then held at the
        new positions by position motors.

        Args:
            positions: arm joint positions in `ARM_JOINTS` order, radians.
            fingers: position of every finger joint, radians.
        """
        client, robot = self.client, self.robot
        touched = self._objects_near_arm()
        self._set_arm_collisions(touched, enabled=False)
        for index, value in zip(robot.arm_joints, positions, strict=True):
            client.resetJointState(robot.body, index, value, 0.0)
        for index in robot.finger_joints:
            client.resetJointState(robot.body, index, fingers, 0.0)
        touched |= self._objects_near_arm()
        self._set_arm_collisions(touched, enabled=True)
        self.hold_arm()

    def _objects_near_arm(self) -> set[int]:
        """Bodies of non-shelf objects whose bounding boxes overlap the moving arm's."""
        client, robot = self.client, self.robot
        near: set[int] = set()
        for link in robot.moving_links:
            low, high = client.getAABB(robot.body, link)
            for body, _ in client.getOverlappingObjects(low, high) or ():
                if body in self.object_of and body not in self.shelf_bodies:
                    near.add(body)
        return near

    def _set_arm_collisions(self, bodies: set[int], *, enabled: bool) -> None:
        for body in sorted(bodies):
            for link in self.robot.moving_links:
                self.client.setCollisionFilterPair(self.robot.body, body, link, -1, int(enabled))

    def hold_arm(self, positions: Sequence[float] | None = None) -> tuple[float, ...]:
        """Hold the arm: zero velocity target, then position motors at ``positions``.

        Args:
            positions: the motors' targets in `ARM_JOINTS` order, radians (default: the arm's
                current state). Restoring a saved state leaves the motors as they are: to
                resume from it, hold the arm at the targets it had when the state was saved.

        Returns:
            the targets.
        """
        client, robot = self.client, self.robot
        targets = self.arm_positions() if positions is None else tuple(positions)
        client.setJointMotorControlArray(
            robot.body,
            robot.arm_joints,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[0.0] * len(robot.arm_joints),
        )
        client.setJointMotorControlArray(
            robot.body,
            robot.arm_joints,
            pybullet.POSITION_CONTROL,
            targetPositions=list(targets),
        )
        return targets

    def drive_arm(self, velocities: Sequence[float], *, max_force: float) -> None:
        """Velocity motors on the arm joints.

        Args:
            velocities: target speed per arm joint in `ARM_JOINTS` order, rad/s.
            max_force: largest motor torque per joint, N m.
        """
        robot = self.robot
        self.client.setJointMotorControlArray(
            robot.body,
            robot.arm_joints,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=list(velocities),
            forces=[max_force] * len(robot.arm_joints),
        )

    def hold_fingers(self, position: float, *, max_force: float) -> None:
        """Position motors on every finger joint.

        Args:
            position: target angle of each finger joint, radians.
            max_force: largest motor torque per joint, N m.
        """
        robot = self.robot
        self.finger_target = position
        self.client.setJointMotorControlArray(
            robot.body,
            robot.finger_joints,
            pybullet.POSITION_CONTROL,
            targetPositions=[position] * len(robot.finger_joints),
            forces=[max_force] * len(robot.finger_joints),
        )

    def drive_fingers(self, velocity: float, *, max_force: float) -> None:
        """Velocity motors on every finger joint (rad/s, positive opens), torque in N m."""
        robot = self.robot
        self.finger_target = None
        self.client.setJointMotorControlArray(
            robot.body,
            robot.finger_joints,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[velocity] * len(robot.finger_joints),
            forces=[max_force] * len(robot.finger_joints),
        )

    def link_pose(self, link: int) -> Pose:
        """World pose of a robot link frame (not its centre of mass)."""
        state = self.client.getLinkState(self.robot.body, link, computeForwardKinematics=True)
        return Pose(tuple(state[4]), tuple(state[5]))

    def attach(self, object_id: int) -> int:
        """Rigidly attach an object to the grasp frame at their current relative pose.

        Returns:
            the PyBullet constraint id, for `detach`.
        """
        client, robot = self.client, self.robot
        body = self.body_of[object_id]
        frame = client.getLinkState(robot.body, robot.grasp_link, computeForwardKinematics=True)
        link_com_pos, link_com_orn = frame[0], frame[1]
        obj_pos, obj_orn = client.getBasePositionAndOrientation(body)
        inv_pos, inv_orn = client.invertTransform(link_com_pos, link_com_orn)
        rel_pos, rel_orn = client.multiplyTransforms(inv_pos, inv_orn, obj_pos, obj_orn)
        return int(
            client.createConstraint(
                parentBodyUniqueId=robot.body,
                parentLinkIndex=robot.grasp_link,
                childBodyUniqueId=body,
                childLinkIndex=-1,
                jointType=pybullet.JOINT_FIXED,
                jointAxis=[0.0, 0.0, 0.0],
                parentFramePosition=list(rel_pos),
                childFramePosition=[0.0, 0.0, 0.0],
                parentFrameOrientation=list(rel_orn),
                childFrameOrientation=[0.0, 0.0, 0.0, 1.0],
            )
        )

    def detach(self, constraint_id: int) -> None:
        """Remove a constraint made by `attach`."""
        self.client.removeConstraint(constraint_id)
