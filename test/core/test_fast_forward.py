"""The validator's fast-forward over quiescent stretches (`m4m_core.sim.fast_forward`).

Each run with the fast-forward is checked against the same run stepped through every physics
step (`ExecutionOptions(fast_forward=False)`): the same violations, and final poses and arm
states that agree to what a resting world can drift in the jumped steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import pybullet
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_scenes import (
    LANE_START_X,
    LANE_Y,
    OOI_ID,
    PUSH_Z,
    box,
    cylinder,
    displacement,
    lane_configurations,
    lane_push,
    lane_retrieval,
    lane_scene,
    shelf_objects,
    still,
)

from m4m_core.plan.model import JointTrajectory, PlanStep, StepKind
from m4m_core.robot.pr2 import ARM_LIMITS, HOME_ARM_POSITIONS
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.constraints import ViolationKind
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.fast_forward import FastForward
from m4m_core.sim.report import SimulationReport
from m4m_core.sim.scripted import timed_trajectory, tool_line
from m4m_core.sim.validator import Validator
from m4m_core.sim.world import SimWorld

STEPPED = ExecutionOptions(fast_forward=False)
FAR = 8


def _scene(*extra: object) -> Scene:
    far = box(FAR, ObjectKind.MOVABLE, 0.9, -0.2, (0.03, 0.03, 0.09))
    return lane_scene(far, *extra)  # type: ignore[arg-type]  # the extra objects are SceneObjects passed as object


def _front_of_shelf() -> tuple[float, ...]:
    """An arm state with the tool 3 cm in front of the shelf opening, in the lane."""
    line = tool_line(
        (LANE_START_X, LANE_Y, PUSH_Z + 0.04),
        (0.45, LANE_Y, PUSH_Z + 0.04),
        seed_q=lane_configurations(0.60)[0],
        rng=np.random.default_rng(5),
    )
    return tuple(line[-1])


def _free_motion(start: Sequence[float], end: Sequence[float], duration: float) -> JointTrajectory:
    """A straight joint-space motion in 40 equal segments."""
    a, b = np.asarray(start), np.asarray(end)
    states = [tuple(a + (b - a) * i / 40) for i in range(41)]
    return timed_trajectory(states, [duration / 40] * 40)


def _both(scene: Scene, steps: list[PlanStep]) -> tuple[SimulationReport, SimulationReport]:
    """The run stepped through every step, and the run with the fast-forward."""
    with Validator(scene, execution=STEPPED) as stepped:
        reference = stepped.run(steps)
    with Validator(scene) as fast:
        report = fast.run(steps)
    return reference, report


def _kinds(report: SimulationReport) -> list[tuple[ViolationKind, int | None, int]]:
    return [(v.kind, v.object_id, v.step_index) for v in report.violations]


def test_the_fast_forward_is_on_by_default_and_validated() -> None:
    assert ExecutionOptions().fast_forward is True
    for name in ('fast_forward_clearance', 'rest_linear_speed', 'rest_angular_speed'):
        for bad in (0.0, -1.0, math.nan, math.inf):
            with pytest.raises(ValueError, match=name):
                ExecutionOptions(**cast(dict[str, Any], {name: bad}))
    for bad in (0.0, 1e-3, 61.0, math.nan):
        with pytest.raises(ValueError, match='rest_duration'):
            ExecutionOptions(rest_duration=bad)
    assert ExecutionOptions(rest_duration=0.25).rest_steps == 60


def test_a_free_motion_and_its_settle_are_jumped_and_end_where_stepping_ends() -> None:
    scene = _scene()
    motion = _free_motion(HOME_ARM_POSITIONS, _front_of_shelf(), 4.0)
    steps = [PlanStep(StepKind.PUSH, motion, object_id=FAR)]
    reference, report = _both(scene, steps)
    assert reference.fast_forwarded_steps == 0
    # More than the settle alone (480 steps): part of the motion was jumped as well.
    assert report.fast_forwarded_steps > ExecutionOptions().settle_steps
    assert report.steps_executed == reference.steps_executed
    assert report.simulated_time == reference.simulated_time
    assert report.violations == reference.violations == ()
    for oid, pose in reference.final_poses.items():
        assert displacement(report.final_poses[oid], pose) < 1e-3
    with Validator(scene) as fast, Validator(scene, execution=STEPPED) as stepped:
        fast.run(steps)
        stepped.run(steps)
        gap = np.subtract(fast.world.arm_positions(), stepped.world.arm_positions())
    assert np.max(np.abs(gap)) < 1e-3


def test_a_push_is_stepped_through_and_moves_its_object_alike() -> None:
    pushed = cylinder(7, ObjectKind.MOVABLE, 0.55, LANE_Y, 0.05, 0.15)
    scene = _scene(pushed)
    trajectory = lane_push(0.60, speed=0.1)
    wait = still(trajectory.arm_positions(0), 0.5)
    steps = [PlanStep(StepKind.PUSH, t, object_id=7) for t in (wait, trajectory)]
    reference, report = _both(scene, steps)
    assert report.violations == reference.violations == ()
    start = scene[7].pose
    moved = displacement(report.final_poses[7], start)
    assert moved > 0.03
    assert moved == pytest.approx(displacement(reference.final_poses[7], start), abs=0.005)
    # The wait and the settles rest; the push itself (5 cm at 0.1 m/s) is never jumped.
    assert 0 < report.fast_forwarded_steps <= report.steps_executed - 120


def test_contact_with_an_immovable_is_found_with_the_fast_forward() -> None:
    # 8 cm wide: a 6 cm box is knocked over right at the tilt and speed thresholds (25.1-25.2°,
    # 1.008 m/s), where the smallest difference decides which of them a run reports.
    obstacle = box(7, ObjectKind.IMMOVABLE, 0.58, LANE_Y, (0.04, 0.04, 0.09))
    scene = _scene(obstacle)
    trajectory = lane_push(0.60, speed=0.1)
    wait = still(trajectory.arm_positions(0), 1.0)
    steps = [PlanStep(StepKind.PUSH, t, object_id=FAR) for t in (wait, trajectory)]
    reference, report = _both(scene, steps)
    assert report.fast_forwarded_steps > 0
    assert (ViolationKind.IMMOVABLE_CONTACT, 7, 1) in _kinds(report)
    assert _kinds(report) == _kinds(reference)


def test_a_carried_object_moves_with_the_gripper_through_a_jump() -> None:
    ooi = cylinder(OOI_ID, ObjectKind.IMMOVABLE, 0.57, LANE_Y, 0.03, 0.15)
    far = box(FAR, ObjectKind.MOVABLE, 0.9, -0.2, (0.03, 0.03, 0.09))
    scene = Scene((*shelf_objects(), ooi, far), ooi_id=OOI_ID)
    trajectory = lane_retrieval(0.57, home_segments=40, home_duration=3.0)
    step = PlanStep(StepKind.RETRIEVE, trajectory, grasp_index=0)
    reference, report = _both(scene, [step])
    assert reference.retrieved and report.retrieved
    assert report.fast_forwarded_steps > 240  # (most of the settle, the OoI held, at least)
    held, expected = report.final_poses[OOI_ID], reference.final_poses[OOI_ID]
    assert displacement(held, expected) < 2e-3
    assert held.position[2] > PUSH_Z  # still held, at the gripper


@pytest.fixture(scope='module')
def world() -> SimWorld:
    return SimWorld(_scene())


@settings(max_examples=30, deadline=None)
@given(
    start=st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7),
    turn=st.lists(st.floats(-0.15, 0.15), min_size=7, max_size=7),
)
def test_no_point_of_the_arm_travels_farther_than_the_reach_bound(
    world: SimWorld, start: list[float], turn: list[float]
) -> None:
    fast = FastForward(
        world, clearance=0.02, rest_linear_speed=1e-3, rest_angular_speed=1e-2, rest_steps=1
    )
    reach = fast._reach  # the bound under test
    lows = np.array(
        [limit.lower if math.isfinite(limit.lower) else -math.pi for limit in ARM_LIMITS]
    )
    highs = np.array(
        [limit.upper if math.isfinite(limit.upper) else math.pi for limit in ARM_LIMITS]
    )
    q0 = np.clip(lows + (np.array(start) + 1.0) / 2.0 * (highs - lows), lows, highs)
    q1 = q0 + np.array(turn)
    bound = float(np.sum(np.abs(turn) * np.array(reach)))

    def points(q: np.ndarray) -> np.ndarray:
        robot = world.robot
        for index, value in zip(robot.arm_joints, q, strict=True):
            pybullet.resetJointState(
                robot.body, index, float(value), physicsClientId=world.client_id
            )
        found = []
        for link in robot.moving_links:
            state = pybullet.getLinkState(robot.body, link, computeForwardKinematics=1)
            found.append(state[4])
            # Points on the link's geometry: the far ends of its collision boxes.
            for shape in pybullet.getCollisionShapeData(robot.body, link):
                frame_pos, frame_orn = pybullet.multiplyTransforms(
                    state[0], state[1], shape[5], shape[6]
                )
                half = [d / 2 for d in shape[3]] if shape[2] == pybullet.GEOM_BOX else [0, 0, 0]
                for corner in ((1, 1, 1), (-1, -1, -1), (1, -1, 1), (-1, 1, -1)):
                    offset = [c * h for c, h in zip(corner, half, strict=True)]
                    found.append(
                        pybullet.multiplyTransforms(frame_pos, frame_orn, offset, (0, 0, 0, 1))[0]
                    )
        return np.array(found)

    travelled = np.linalg.norm(points(q1) - points(q0), axis=1)
    assert travelled.max() <= bound + 1e-6  # (PyBullet's poses are single precision)
