"""The streaming simulation (`LiveSim`): tracking, agreement with the Validator, grasping.

Scenes and tool-line trajectories come from `sim_scenes` (the tool sweeps along +x in a lane
of the shelf); the offline `Validator` is the independent reference for the final poses.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest
from sim_scenes import (
    LANE_Y,
    OOI_ID,
    cylinder,
    displacement,
    lane_grasp_lines,
    lane_push,
    lane_scene,
    shelf_objects,
)

from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.robot.pr2 import ARM_JOINTS, HOME_ARM_POSITIONS, TORSO_JOINT, TORSO_POSITION
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.constraints import ViolationKind
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.live import LiveSim, LiveSimOptions, wrapped_joint_gap
from m4m_core.sim.scripted import timed_trajectory
from m4m_core.sim.validator import Validator

PUSHED = 7
LANE_END = 0.60
TOLERANCE = 0.02
"""Goal tolerance per joint, radians (the PR2 arm controller's)."""


def _arm(sim: LiveSim) -> tuple[float, ...]:
    state = sim.joint_state()
    return state.positions[: len(ARM_JOINTS)]


def _gap(sim: LiveSim, target: tuple[float, ...]) -> float:
    return float(np.abs(wrapped_joint_gap(target, _arm(sim))).max())


@pytest.fixture(scope='module')
def push_scene() -> Scene:
    """A low-friction movable cylinder in the lane, 3 cm ahead of the tool."""
    pushed = cylinder(PUSHED, ObjectKind.MOVABLE, 0.55, LANE_Y, 0.05, 0.15)
    return lane_scene(replace(pushed, friction=0.4))


@pytest.fixture(scope='module')
def push_sim(push_scene: Scene) -> Iterator[LiveSim]:
    sim = LiveSim(push_scene)
    yield sim
    sim.close()


def test_follows_a_trajectory_to_its_end_within_tolerance(push_sim: LiveSim) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    start, end = trajectory.arm_positions(0), trajectory.arm_positions(-1)
    push_sim.reset(start)
    push_sim.follow(trajectory)
    assert push_sim.trajectory_active
    half = trajectory.duration / 2
    push_sim.advance(half)
    assert push_sim.trajectory_active
    assert _gap(push_sim, end) > 5 * TOLERANCE  # on its way, not teleported
    push_sim.advance(trajectory.duration - half + 0.1)
    assert not push_sim.trajectory_active
    assert _gap(push_sim, end) < TOLERANCE
    push_sim.advance(0.5)  # held there
    assert _gap(push_sim, end) < TOLERANCE
    state = push_sim.joint_state()
    arm_speed = np.abs(state.velocities[: len(ARM_JOINTS)]).max()
    assert arm_speed < 0.01
    # The rigid torso is reported at its fixed lift, like the real robot's joint state.
    torso = state.names.index(TORSO_JOINT)
    assert (state.positions[torso], state.velocities[torso]) == (TORSO_POSITION, 0.0)
    assert len(state.names) == len(state.positions) == len(state.velocities)
    assert push_sim.status().trajectories_received == 1
    push_sim.reset()
    push_sim.advance(0.5)
    assert _gap(push_sim, HOME_ARM_POSITIONS) < 1e-3  # back home, and staying there
    assert push_sim.time == pytest.approx(0.5)
    assert push_sim.status().trajectories_received == 0


def test_final_poses_match_the_offline_validator(push_scene: Scene, push_sim: LiveSim) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    settle = ExecutionOptions().settle_duration
    with Validator(push_scene) as validator:
        report = validator.run([PlanStep(StepKind.PUSH, trajectory, object_id=PUSHED)])
    assert report.violations == ()
    push_sim.reset(trajectory.arm_positions(0))
    push_sim.follow(trajectory)
    found = push_sim.advance(trajectory.duration + settle)
    assert found == []
    live = push_sim.object_poses()
    moved = displacement(push_scene[PUSHED].pose, report.final_poses[PUSHED])
    assert moved > 0.02  # the push did something to compare
    for oid, pose in report.final_poses.items():
        assert displacement(live[oid], pose) < 1e-3, oid
    assert push_sim.time == pytest.approx(report.simulated_time, abs=2 / 240)


def test_the_physics_settings_are_the_validators(push_scene: Scene) -> None:
    execution = ExecutionOptions(maximal_coordinates=False, solver_iterations=30)
    trajectory = lane_push(LANE_END, speed=0.1)
    with Validator(push_scene, execution=execution) as validator:
        report = validator.run([PlanStep(StepKind.PUSH, trajectory, object_id=PUSHED)])
    with LiveSim(push_scene, execution=execution) as sim:
        assert not sim.world.maximal_coordinates and sim.world.solver_iterations == 30
        sim.reset(trajectory.arm_positions(0))
        sim.follow(trajectory)
        assert sim.advance(trajectory.duration + execution.settle_duration) == []
        live = sim.object_poses()
    assert displacement(push_scene[PUSHED].pose, report.final_poses[PUSHED]) > 0.02
    for oid, pose in report.final_poses.items():
        assert displacement(live[oid], pose) < 1e-3, oid


def test_a_new_trajectory_replaces_the_current_one_and_none_stops(push_sim: LiveSim) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    push_sim.reset(trajectory.arm_positions(0))
    push_sim.follow(trajectory)
    push_sim.advance(0.5)
    push_sim.follow(None)
    stopped = _arm(push_sim)
    push_sim.advance(0.5)
    assert not push_sim.trajectory_active
    assert _gap(push_sim, stopped) < 1e-3
    # A first point after time 0 is reached from the current state (no discontinuity).
    target = trajectory.arm_positions(0)
    push_sim.follow(JointTrajectory.from_arrays([1.0], [target]))
    assert push_sim.advance(1.1) == []
    assert _gap(push_sim, target) < TOLERANCE
    # A first point at time 0 away from the arm is reported.
    push_sim.follow(timed_trajectory([HOME_ARM_POSITIONS, HOME_ARM_POSITIONS], [0.2]))
    found = push_sim.step()
    assert [(v.kind, v.step_index) for v in found] == [
        (ViolationKind.DISCONTINUOUS_TRAJECTORY, push_sim.status().trajectories_received - 1)
    ]


def test_at_rest_only_when_nothing_moves(push_sim: LiveSim) -> None:
    trajectory = lane_push(LANE_END, speed=0.1)
    push_sim.reset(trajectory.arm_positions(0))
    push_sim.advance(0.5)
    assert push_sim.at_rest()  # the arm holds, the objects stand
    push_sim.follow(trajectory)
    assert not push_sim.at_rest()  # a trajectory to follow
    push_sim.advance(trajectory.duration / 2)
    assert not push_sim.at_rest()
    push_sim.follow(None)
    push_sim.command_gripper(0.4, 0.5)
    assert not push_sim.at_rest()  # the fingers move
    push_sim.advance(3.0)
    assert push_sim.at_rest()


def test_bad_gripper_commands_and_options_are_rejected(push_sim: LiveSim) -> None:
    with pytest.raises(ValueError, match='gripper position'):
        push_sim.command_gripper(0.9, 1.0)
    with pytest.raises(ValueError, match='gripper duration'):
        push_sim.command_gripper(0.1, math.nan)
    with pytest.raises(ValueError, match='grasp_min_opening'):
        LiveSimOptions(grasp_min_opening=0.0)


def _approach_and_extraction(
    ooi_x: float,
) -> tuple[JointTrajectory, JointTrajectory, JointTrajectory]:
    """Home to pre-grasp 13 cm before the OoI; on to the grasp pose; lift 4 cm, back out, home."""
    pre, grasp, lift, back = lane_grasp_lines(ooi_x)
    approach = timed_trajectory([HOME_ARM_POSITIONS, pre[0]], [1.5])
    enter = timed_trajectory([pre[0], grasp[0]], [1.0])
    out = [grasp[0], *lift[1:], *back[1:], HOME_ARM_POSITIONS]
    extraction = timed_trajectory(out, [0.1] * (len(out) - 2) + [1.5])
    return approach, enter, extraction


def _grasp(sim: LiveSim, approach: JointTrajectory, enter: JointTrajectory) -> None:
    """The validator's order: closed to the pre-grasp, open, into the grasp pose, close."""
    sim.reset()
    sim.command_gripper(0.0, 0.4)
    sim.follow(approach)
    sim.advance(approach.duration + 0.1)
    sim.command_gripper(0.5, 1.0)
    sim.advance(1.05)
    sim.follow(enter)
    sim.advance(enter.duration + 0.1)
    sim.command_gripper(0.0, 1.0)
    sim.advance(1.05)


def test_closing_on_the_ooi_attaches_it_and_carries_it_out() -> None:
    ooi_x = 0.57
    ooi = cylinder(OOI_ID, ObjectKind.IMMOVABLE, ooi_x, LANE_Y, 0.03, 0.15)
    scene = Scene((*shelf_objects(), ooi), ooi_id=OOI_ID)
    approach, enter, extraction = _approach_and_extraction(ooi_x)
    with LiveSim(scene) as sim:
        _grasp(sim, approach, enter)
        status = sim.status()
        assert status.ooi_attached and not status.retrieved  # held, still in the shelf
        assert status.gripper_position > 0.01  # the fingers rest on the object, not closed
        sim.follow(extraction)
        sim.advance(extraction.duration + 1.0)
        status = sim.status()
        assert sim.violations == ()
        assert status.ooi_attached and status.retrieved
        held = sim.object_poses()[OOI_ID]
        assert held.position[0] < 0.43 and held.position[2] > 0.85
        # Opening the gripper releases the OoI: it drops.
        sim.command_gripper(0.5, 0.5)
        sim.advance(1.0)
        assert not sim.status().ooi_attached
        assert sim.object_poses()[OOI_ID].position[2] < held.position[2] - 0.1


def test_closing_on_nothing_is_a_failed_grasp() -> None:
    scene = lane_scene()  # the OoI is at the back right, far from the lane
    approach, enter, _ = _approach_and_extraction(0.57)
    with LiveSim(scene) as sim:
        _grasp(sim, approach, enter)
        assert [(v.kind, v.object_id) for v in sim.violations] == [
            (ViolationKind.GRASP_FAILED, OOI_ID)
        ]
        assert not sim.status().ooi_attached
