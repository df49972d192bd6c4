"""A streaming simulation of the PR2's right arm and a shelf scene, run like a controller.

`LiveSim` is the core of the ``sim_pr2`` node, with no ROS in it: a caller hands it joint
trajectories to follow (a new one replaces the current one, like the topic interface of
ros2_control's ``joint_trajectory_controller``), gripper commands, and steps the physics at
240 Hz; it reports joint states, object poses and constraint violations as they happen.

The arm is driven exactly as `m4m_core.sim.validator` drives it (docs/reference.md §2.3, §12.5):
each segment of a trajectory with VELOCITY_CONTROL at the wrapped Δq/Δt for round(Δt·240) steps,
then POSITION_CONTROL holding the arm where it is. A gripper command moves the fingers at the
constant speed that reaches its target in its duration, then holds them where they are (finite
torque, so fingers closing on the OoI squeeze it). A closing that starts from a wide opening is
a grasp: if the grasp frame is then within `ExecutionOptions.grasp_tolerance` of the object of
interest (OoI), the OoI is fixed to the grasp frame, as the validator does; otherwise it is a
`ViolationKind.GRASP_FAILED`. The constraints are checked after every step with the validator's
`ConstraintChecker`: the OoI counts as immovable until the gripper opens for the grasp; robot
contact with another object after a trajectory that carried the grasped OoI (the validator's
post-retrieval settle) is a wrong grasp.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet

from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.plan.model import JointTrajectory
from m4m_core.robot.pr2 import (
    ARM_JOINTS,
    ARM_LIMITS,
    GRIPPER_JOINTS,
    HOME_ARM_POSITIONS,
    TORSO_JOINT,
)
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.scene.shelf import INTERIOR_MIN
from m4m_core.sim.constraints import (
    ConstraintChecker,
    ConstraintOptions,
    Violation,
    ViolationKind,
)
from m4m_core.sim.execution import create_world, distance_to_object
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.world import STEPS_PER_SECOND, TIME_STEP
from m4m_core.sim.world_build import RIGID_JOINTS

MAX_FINGER_POSITION = 0.548
"""Largest finger joint angle of the PR2 gripper (fully open), radians."""

STATE_JOINTS: tuple[str, ...] = (*ARM_JOINTS, TORSO_JOINT, *GRIPPER_JOINTS)
"""Joints reported by `LiveSim.joint_state`, in this order. The torso is simulated rigid, at its
`RIGID_JOINTS` position."""

_CONTINUOUS = np.array([limit.continuous for limit in ARM_LIMITS])


def wrapped_joint_gap(to: Sequence[float], frm: Sequence[float]) -> np.ndarray:
    """``to - frm`` per arm joint, wrapped to (-π, π] for the continuous joints, radians."""
    delta = np.subtract(to, frm)
    wrapped = np.mod(delta + math.pi, 2 * math.pi) - math.pi
    return np.where(_CONTINUOUS, wrapped, delta)


@dataclass(frozen=True, slots=True)
class LiveSimOptions:
    """Options of the streaming simulation beyond the validator's `ExecutionOptions`.

    Attributes:
        grasp_min_opening: a gripper closing that starts with the fingers opened at least this
            far is a grasp attempt, radians, in (0, 0.548]; default 0.3 (the validator opens to
            0.5 before grasping and pushes with 0.2).
        hold_final_point: when a trajectory has been followed to its end, the position motors
            hold its final point (a joint trajectory controller's last setpoint), which takes
            out any tracking error; False: they hold where the arm is, as the validator's
            settle does. A stopped or replaced trajectory always holds where the arm is.
    """

    grasp_min_opening: float = field(
        default=0.3,
        metadata=bound(unit='rad', min=0.0, max=MAX_FINGER_POSITION, min_exclusive=True),
    )
    hold_final_point: bool = True

    def __post_init__(self) -> None:
        check_options(self)


@dataclass(frozen=True, slots=True)
class JointStateSample:
    """Joint states at one instant, like ``sensor_msgs/JointState``.

    Attributes:
        time: simulated seconds since the last reset.
        names: `STATE_JOINTS`.
        positions: radians (metres for the torso), one per name.
        velocities: rad/s (m/s for the torso), one per name.
    """

    time: float
    names: tuple[str, ...]
    positions: tuple[float, ...]
    velocities: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class LiveStatus:
    """What the simulation is doing.

    Attributes:
        time: simulated seconds since the last reset.
        trajectory_active: an arm trajectory is being followed.
        trajectories_received: arm trajectories accepted since the last reset (the index of the
            current one is this minus 1; violations carry it as their ``step_index``).
        gripper_moving: a gripper command is being executed.
        gripper_position: the first finger joint's angle, radians.
        ooi_attached: the OoI is fixed to the grasp frame.
        retrieved: the OoI is attached and its centre is out of the shelf (x below the
            opening minus `ExecutionOptions.retrieval_clearance`).
        violation_count: violations found since the last reset.
    """

    time: float
    trajectory_active: bool
    trajectories_received: int
    gripper_moving: bool
    gripper_position: float
    ooi_attached: bool
    retrieved: bool
    violation_count: int

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dictionary (field names as keys)."""
        return {
            'time': self.time,
            'trajectory_active': self.trajectory_active,
            'trajectories_received': self.trajectories_received,
            'gripper_moving': self.gripper_moving,
            'gripper_position': self.gripper_position,
            'ooi_attached': self.ooi_attached,
            'retrieved': self.retrieved,
            'violation_count': self.violation_count,
        }


@dataclass(frozen=True, slots=True)
class _Segment:
    steps: int
    velocities: tuple[float, ...]


class LiveSim:
    """The PR2's right arm and a scene in PyBullet, stepped by the caller (240 Hz).

    Not thread-safe: one thread owns it (the ROS node runs it in its simulation thread).

    Args:
        scene: the scene; its object poses are the spawn poses tilt is measured from.
        constraints: the interaction-constraint thresholds.
        execution: the physics settings, arm and finger motors, grasp tolerance, continuity
            tolerance, retrieval clearance (the validator's options; settle, push displacement
            and the fast-forward are unused).
        options: grasp detection.
        robot_urdf: the PR2 description (default: the project's ``urdf/pr2.urdf``).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        constraints: ConstraintOptions | None = None,
        execution: ExecutionOptions | None = None,
        options: LiveSimOptions | None = None,
        robot_urdf: str | Path | None = None,
    ) -> None:
        self.scene = scene
        self.constraints = constraints or ConstraintOptions()
        self.execution = execution or ExecutionOptions()
        self.options = options or LiveSimOptions()
        self.world = create_world(scene, self.execution, robot_urdf=robot_urdf)
        self.world.reset_arm(HOME_ARM_POSITIONS, fingers=self.execution.push_finger_position)
        self._initial_state = self.world.save_state()
        client, body = self.world.client, self.world.robot.body
        index_of = {
            client.getJointInfo(body, i)[1].decode(): i for i in range(client.getNumJoints(body))
        }
        self._state_indices = [index_of[name] for name in STATE_JOINTS if name != TORSO_JOINT]
        self._torso_slot = STATE_JOINTS.index(TORSO_JOINT)
        spawn = {o.id: o.pose.orientation for o in scene.objects if o.kind is not ObjectKind.SHELF}
        self._checker = ConstraintChecker(self.world, self.constraints, spawn)
        self._steps = 0
        self._violations: list[Violation] = []
        self._pending: list[Violation] = []
        self._segments: list[_Segment] = []
        self._final: Sequence[float] = HOME_ARM_POSITIONS
        self._segment_steps_left = 0
        self._received = 0
        self._finger_steps_left = 0
        self._grasp_attempt = False
        self._exempt_ooi = False
        self._attachment: int | None = None
        self._carrying_since_start = False
        self._post_grasp_settle = False
        self.reset()

    # -- life cycle -----------------------------------------------------------------------------

    def close(self) -> None:
        """Release the PyBullet client."""
        self.world.close()

    def __enter__(self) -> LiveSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reset(self, arm_positions: Sequence[float] | None = None) -> None:
        """Back to the scene's poses, time 0, no trajectory, nothing attached or reported.

        Args:
            arm_positions: where the arm starts, `ARM_JOINTS` order, radians (default: home);
                the fingers start at `ExecutionOptions.push_finger_position`.
        """
        world = self.world
        if self._attachment is not None:
            world.detach(self._attachment)
            self._attachment = None
        world.restore_state(self._initial_state)
        fingers = self.execution.push_finger_position
        if arm_positions is not None:
            if len(arm_positions) != len(ARM_JOINTS):
                msg = f'arm_positions needs {len(ARM_JOINTS)} values, got {len(arm_positions)}'
                raise ValueError(msg)
            world.reset_arm(arm_positions, fingers=fingers)
        world.hold_arm()  # restoring a state does not restore the motors' targets
        world.hold_fingers(fingers, max_force=self.execution.finger_max_force)
        self._steps = 0
        self._violations.clear()
        self._pending.clear()
        self._segments = []
        self._segment_steps_left = 0
        self._received = 0
        self._finger_steps_left = 0
        self._grasp_attempt = False
        self._exempt_ooi = False
        self._carrying_since_start = False
        self._post_grasp_settle = False
        self._checker.reset()

    # -- commands -------------------------------------------------------------------------------

    def follow(self, trajectory: JointTrajectory | None) -> None:
        """Follow a trajectory from now on, replacing the current one; None stops and holds.

        Times are relative to now. As in a joint trajectory controller, a first point with a
        time after 0 is reached from the arm's current state; a first point at time 0 must be
        the current state (within `ExecutionOptions.continuity_tolerance`), else a
        `ViolationKind.DISCONTINUOUS_TRAJECTORY` is reported and the arm keeps the offset.
        """
        self._finish_trajectory(completed=False)
        if trajectory is None:
            return
        self._received += 1
        self._configure_checker()
        current = self.world.arm_positions()
        positions = [trajectory.arm_positions(k) for k in range(len(trajectory.points))]
        times = [p.time_from_start for p in trajectory.points]
        if times[0] > 0.0:
            positions.insert(0, current)
            times.insert(0, 0.0)
        else:
            gap = wrapped_joint_gap(positions[0], current)
            worst = int(np.argmax(np.abs(gap)))
            if abs(gap[worst]) > self.execution.continuity_tolerance:
                text = (
                    f'first waypoint is {math.degrees(abs(gap[worst])):.2f} deg from the arm '
                    f'state at joint {ARM_JOINTS[worst]}'
                )
                self._add(
                    Violation(
                        ViolationKind.DISCONTINUOUS_TRAJECTORY, None, self.time, self._index, text
                    )
                )
        segments = []
        for k in range(1, len(positions)):
            dt = times[k] - times[k - 1]
            count = round(dt * STEPS_PER_SECOND)
            if count > 0:
                velocity = wrapped_joint_gap(positions[k], positions[k - 1]) / dt
                segments.append(_Segment(count, tuple(float(v) for v in velocity)))
        self._segments = segments
        self._final = positions[-1]
        self._segment_steps_left = 0
        self._carrying_since_start = self._attachment is not None
        self._post_grasp_settle = False
        if not segments:
            self._finish_trajectory(completed=True)

    def command_gripper(self, position: float, duration: float) -> None:
        """Move every finger joint to ``position`` in ``duration``, replacing a running command.

        Opening (to a target above the current angle) while the OoI is attached releases it.

        Args:
            position: target finger angle, radians, in [0, 0.548] (0 closed).
            duration: time to get there, seconds, >= 0; 0 means at
                `ExecutionOptions.finger_speed`.

        Raises:
            ValueError: a position or duration out of range.
        """
        if not (math.isfinite(position) and 0.0 <= position <= MAX_FINGER_POSITION):
            msg = f'gripper position must be in [0, {MAX_FINGER_POSITION}] rad, got {position}'
            raise ValueError(msg)
        if not (math.isfinite(duration) and duration >= 0.0):
            msg = f'gripper duration must be a finite number of seconds >= 0, got {duration}'
            raise ValueError(msg)
        world, execution = self.world, self.execution
        current = world.finger_positions()[0]
        delta = position - current
        if duration <= 0.0:
            duration = abs(delta) / execution.finger_speed
        steps = round(duration * STEPS_PER_SECOND)
        opening = delta > 0.0
        if opening and self._attachment is not None:
            world.detach(self._attachment)
            self._attachment = None
            self._post_grasp_settle = False
        if opening and position >= self.options.grasp_min_opening:
            self._exempt_ooi = True
        self._grasp_attempt = not opening and current >= self.options.grasp_min_opening
        self._configure_checker()
        if steps == 0:
            world.hold_fingers(position, max_force=execution.finger_max_force)
            self._finger_steps_left = 0
            self._finish_gripper()
            return
        world.drive_fingers(delta / (steps * TIME_STEP), max_force=execution.finger_max_force)
        self._finger_steps_left = steps

    # -- stepping -------------------------------------------------------------------------------

    def step(self, count: int = 1) -> list[Violation]:
        """Advance the simulation by ``count`` steps of 1/240 s.

        Returns:
            the violations found since the previous call (each kind and object at most once
            per trajectory).
        """
        world, checker = self.world, self._checker
        for _ in range(count):
            if self._segments and self._segment_steps_left == 0:
                world.drive_arm(
                    self._segments[0].velocities, max_force=self.execution.arm_max_force
                )
                self._segment_steps_left = self._segments[0].steps
            world.step()
            self._steps += 1
            for violation in checker.check(self.time):
                self._add(violation)
            if self._segments:
                self._segment_steps_left -= 1
                if self._segment_steps_left == 0:
                    self._segments.pop(0)
                    if not self._segments:
                        self._finish_trajectory(completed=True)
            if self._finger_steps_left > 0:
                self._finger_steps_left -= 1
                if self._finger_steps_left == 0:
                    self._finish_gripper()
        found, self._pending = self._pending, []
        return found

    def advance(self, duration: float) -> list[Violation]:
        """Advance by ``duration`` seconds (rounded to whole steps); see `step`."""
        return self.step(round(duration * STEPS_PER_SECOND))

    # -- state ----------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated seconds since the last reset."""
        return self._steps * TIME_STEP

    @property
    def steps(self) -> int:
        """Physics steps since the last reset."""
        return self._steps

    @property
    def violations(self) -> tuple[Violation, ...]:
        """Every violation found since the last reset, in order."""
        return tuple(self._violations)

    @property
    def trajectory_active(self) -> bool:
        """An arm trajectory is being followed."""
        return bool(self._segments)

    def at_rest(self, linear: float = 1e-3, angular: float = 1e-2) -> bool:
        """Nothing moves: no trajectory or finger motion, every object and joint nearly still.

        Args:
            linear: largest object speed counted as still, m/s.
            angular: largest object or joint angular speed counted as still, rad/s.
        """
        if self._segments or self._finger_steps_left > 0:
            return False
        state = self.world.motion_state()
        for _position, _orientation, velocity, spin in state.bodies:
            if math.hypot(*velocity) > linear or math.hypot(*spin) > angular:
                return False
        return all(abs(rate) <= angular for _angle, rate in state.joints)

    def joint_state(self) -> JointStateSample:
        """Positions and velocities of `STATE_JOINTS`."""
        world = self.world
        states = world.client.getJointStates(world.robot.body, self._state_indices)
        positions = [float(s[0]) for s in states]
        velocities = [float(s[1]) for s in states]
        positions.insert(self._torso_slot, RIGID_JOINTS[TORSO_JOINT])
        velocities.insert(self._torso_slot, 0.0)
        return JointStateSample(
            time=self.time,
            names=STATE_JOINTS,
            positions=tuple(positions),
            velocities=tuple(velocities),
        )

    def object_poses(self) -> Mapping[int, Pose]:
        """Current pose of every non-shelf object, by object id."""
        return self.world.object_poses()

    def status(self) -> LiveStatus:
        """A snapshot of what the simulation is doing."""
        attached = self._attachment is not None
        out_x = INTERIOR_MIN[0] - self.execution.retrieval_clearance
        ooi_x = self.world.object_pose(self.scene.ooi_id).position[0]
        return LiveStatus(
            time=self.time,
            trajectory_active=self.trajectory_active,
            trajectories_received=self._received,
            gripper_moving=self._finger_steps_left > 0,
            gripper_position=self.world.finger_positions()[0],
            ooi_attached=attached,
            retrieved=attached and ooi_x < out_x,
            violation_count=len(self._violations),
        )

    # -- internals ------------------------------------------------------------------------------

    @property
    def _index(self) -> int:
        return max(self._received - 1, 0)

    def _add(self, violation: Violation) -> None:
        self._violations.append(violation)
        self._pending.append(violation)

    def _configure_checker(self) -> None:
        self._checker.configure(
            step_index=self._index,
            exempt=self.scene.ooi_id if self._exempt_ooi or self._attachment is not None else None,
            flag_other_robot_contacts=self._post_grasp_settle,
        )

    def _finish_trajectory(self, *, completed: bool) -> None:
        """Stop following: hold the arm where it is."""
        if not self._segments and not completed:
            return
        self._segments = []
        self._segment_steps_left = 0
        world = self.world
        world.hold_arm()
        if completed and self.options.hold_final_point:
            current = world.arm_positions()
            target = np.add(current, wrapped_joint_gap(self._final, current))
            world.client.setJointMotorControlArray(
                world.robot.body,
                world.robot.arm_joints,
                pybullet.POSITION_CONTROL,
                targetPositions=target.tolist(),
                forces=[self.execution.arm_max_force] * len(ARM_JOINTS),
            )
        if completed and self._carrying_since_start and self._attachment is not None:
            self._post_grasp_settle = True
            self._configure_checker()

    def _finish_gripper(self) -> None:
        """Hold the fingers where they are; complete a grasp attempt."""
        world = self.world
        world.hold_fingers(world.finger_positions()[0], max_force=self.execution.finger_max_force)
        if not self._grasp_attempt:
            return
        self._grasp_attempt = False
        ooi = self.scene.ooi
        frame = world.link_pose(world.robot.grasp_link)
        gap = distance_to_object(frame.position, ooi, world.object_pose(ooi.id))
        if gap > self.execution.grasp_tolerance:
            text = f'the grasp frame is {gap:.3f} m from the OoI after closing the gripper'
            self._add(Violation(ViolationKind.GRASP_FAILED, ooi.id, self.time, self._index, text))
            return
        self._attachment = world.attach(ooi.id)
        self._configure_checker()
