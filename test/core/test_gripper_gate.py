"""The gripper gate: a pose it blocks leaves no IK solution that passes the checker.

The oracle is the checker itself (`ExactArmChecker.in_collision`) on configurations whose
frame lies within the IK tolerances of the tested pose; the planners must yield the same grasps
and pushes with the gate as without it, from fewer IK targets.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from m4m_core.collision.arm_exact import ExactArmChecker
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.planning.grasp_options import GraspOptions
from m4m_core.planning.grasps import sample_grasps
from m4m_core.planning.gripper_gate import gripper_gate
from m4m_core.planning.push import PushOptions, plan_push
from m4m_core.robot.ik import IKSolver
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import ARM_LIMITS, GRASP_FRAME, HOME_ARM_POSITIONS, TOOL_FRAME
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import Scene
from m4m_core.wiring import ArmCollisionWorld, NumericIK, default_push_ports

ARM = default_arm()
LOWER = np.array([max(limit.soft_lower, -np.pi) for limit in ARM_LIMITS])
UPPER = np.array([min(limit.soft_upper, np.pi) for limit in ARM_LIMITS])
POSITION_TOLERANCE, ORIENTATION_TOLERANCE = NumericIK().pose_tolerance


def _every_object(scene: Scene) -> frozenset[int]:
    return frozenset(o.id for o in (*scene.obstacles, *scene.movables))


def _gripper_in_the_shelf(rng: np.random.Generator, count: int) -> NDArray[np.float64]:
    """Configurations with the grasp frame among the shelf's objects (rejection sampling)."""
    kept: list[NDArray[np.float64]] = []
    while sum(len(k) for k in kept) < count:
        q = rng.uniform(LOWER, UPPER, size=(20000, 7))
        p = ARM.fk(q)[:, :3, 3]
        inside = np.all((p > (0.50, -0.90, 0.78)) & (p < (1.05, -0.10, 0.95)), axis=1)
        kept.append(q[inside])
    return np.concatenate(kept)[:count]


def _nudged(poses: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
    """The poses moved and turned by random amounts just within the IK tolerances."""
    out = poses.copy()
    for pose in out:
        shift = rng.normal(size=3)
        pose[:3, 3] += 0.99 * POSITION_TOLERANCE * shift / np.linalg.norm(shift)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = 0.99 * ORIENTATION_TOLERANCE
        skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        turn = np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew
        pose[:3, :3] = turn @ pose[:3, :3]
    return out


@pytest.mark.parametrize(
    ('frame', 'finger_angle'), [(GRASP_FRAME, 0.0), (TOOL_FRAME, 0.2), (GRASP_FRAME, 0.5)]
)
def test_a_blocked_pose_leaves_every_configuration_near_it_in_collision(
    frame: str, finger_angle: float
) -> None:
    scene = load_reference_scene('300004')
    world = ArmCollisionWorld(finger_angle=finger_angle)
    checker = world.checker(scene, _every_object(scene), None)
    assert isinstance(checker, ExactArmChecker)
    rng = np.random.default_rng(3)
    q = _gripper_in_the_shelf(rng, 600)
    poses = _nudged(ARM.fk(q, frame), rng)
    blocked = checker.frame_in_collision(poses, POSITION_TOLERANCE, ORIENTATION_TOLERANCE, frame)
    colliding = checker.in_collision(q)
    # Each configuration places the frame within the tolerances of its nudged pose.
    assert colliding[blocked].all()
    # The gate is not vacuous: it finds most of the colliding configurations in the shelf.
    assert blocked.sum() >= 0.5 * colliding.sum() > 0


def test_an_object_slid_off_the_gripper_stops_blocking_no_later_than_it_stops_colliding() -> None:
    # Level-1 problem 100000: at grasp states, the OoI slid sideways out of the closed gripper
    # (which reaches through it) in 0.5 mm steps; the gate may only answer where the checker
    # collides, and stops soon before it.
    scene = load_reference_scene('100000')
    immovables = frozenset(o.id for o in scene.obstacles)
    without_ooi = ArmCollisionWorld().checker(scene, immovables, None)
    options = GraspOptions(height_samples=6, offset_height_samples=1, ik_solutions=3)
    grasps = list(
        sample_grasps(
            scene, ARM, NumericIK(), without_ooi, Deadline(60.0), np.random.default_rng(1), options
        )
    )
    assert len(grasps) >= 3
    ooi = scene.ooi
    for grasp in grasps[:3]:
        q = grasp.q_grasp
        direction = np.array([-np.sin(grasp.yaw), np.cos(grasp.yaw)])
        last_hit = last_block = -1
        for step in range(200):
            x, y, z = ooi.pose.position
            moved = ooi.pose.with_position(
                x + 0.0005 * step * direction[0], y + 0.0005 * step * direction[1], z
            )
            world = scene.with_poses({ooi.id: moved})
            checker = ArmCollisionWorld().checker(world, immovables | {ooi.id}, None)
            assert isinstance(checker, ExactArmChecker)
            hit = bool(checker.in_collision(q[None])[0])
            blocked = bool(
                checker.frame_in_collision(
                    ARM.fk(q)[None], POSITION_TOLERANCE, ORIENTATION_TOLERANCE
                )[0]
            )
            assert hit or not blocked, f'step {step}: blocked where the checker finds no collision'
            last_hit = step if hit else last_hit
            last_block = step if blocked else last_block
        assert 0 < last_hit < 199
        # The tolerances cost about half a millimetre (a step or two).
        assert last_hit - 3 <= last_block <= last_hit


def test_without_padding_nothing_is_certain_and_a_frame_off_the_gripper_is_refused() -> None:
    scene = load_reference_scene('300004')
    unpadded = ArmCollisionWorld(padding=0.0).checker(scene, _every_object(scene), None)
    assert isinstance(unpadded, ExactArmChecker)
    q = _gripper_in_the_shelf(np.random.default_rng(4), 200)
    assert unpadded.in_collision(q).any()
    blocked = unpadded.frame_in_collision(ARM.fk(q), POSITION_TOLERANCE, ORIENTATION_TOLERANCE)
    assert not blocked.any()
    with pytest.raises(ValueError, match='r_forearm_link'):
        unpadded.frame_in_collision(ARM.fk(q, 'r_forearm_link'), 0.0, 0.0, 'r_forearm_link')


class UntolerantIK:
    """An IK without `pose_tolerance`: the planners then solve every target."""

    def __init__(self, inner: NumericIK | None = None) -> None:
        self.inner = inner if inner is not None else NumericIK()
        self.targets = 0

    def solutions(
        self,
        target: Pose,
        frame: str,
        rng: np.random.Generator,
        seed_q: NDArray[np.float64] | None,
        max_solutions: int,
    ) -> list[NDArray[np.float64]]:
        self.targets += 1
        return list(self.inner.solutions(target, frame, rng, seed_q, max_solutions))


class CountingIK(NumericIK):
    """The project's IK, counting the targets it is asked to solve."""

    def __init__(self, solver: IKSolver | None = None) -> None:
        super().__init__(solver)
        self.targets = 0

    def solutions(self, target, frame, rng, seed_q, max_solutions):  # type: ignore[no-untyped-def]  # a test double; the port's Protocol gives the types
        self.targets += 1
        return super().solutions(target, frame, rng, seed_q, max_solutions)

    def solutions_many(  # type: ignore[no-untyped-def]  # a test double; the port's Protocol gives the types
        self, targets: Sequence[Pose], frame, rngs, max_solutions, seed_q=None
    ):
        self.targets += len(targets)
        return super().solutions_many(targets, frame, rngs, max_solutions, seed_q)


def test_gripper_gate_needs_a_frame_checker_and_ik_tolerances() -> None:
    scene = load_reference_scene('200001')
    checker = ArmCollisionWorld().checker(scene, _every_object(scene), None)
    assert gripper_gate(checker, UntolerantIK(), GRASP_FRAME) is None
    sphere = ArmCollisionWorld(kind='sphere').checker(scene, _every_object(scene), None)
    assert gripper_gate(sphere, NumericIK(), GRASP_FRAME) is None
    assert gripper_gate(checker, NumericIK(), GRASP_FRAME) is not None


def test_the_gate_leaves_the_grasps_the_same_from_fewer_ik_targets() -> None:
    # Level-2 problem 200001 with every object an obstacle: a third of the heights have the
    # gripper in a movable object.
    scene = load_reference_scene('200001')
    checker = ArmCollisionWorld().checker(scene, _every_object(scene), None)
    options = GraspOptions(height_samples=6, offset_height_samples=3, ik_solutions=3)
    found = []
    solvers = (CountingIK(), UntolerantIK())
    for ik in solvers:
        grasps = sample_grasps(
            scene, ARM, ik, checker, Deadline(60.0), np.random.default_rng(0), options
        )
        found.append(list(grasps))
    gated, ungated = found
    assert gated and gated == ungated
    assert solvers[0].targets < solvers[1].targets


def test_the_gate_leaves_a_push_the_same_from_fewer_ik_targets() -> None:
    # Level-3 problem 300004, object 20 pushed 4 cm deeper: at most push points the gripper
    # at every preferred pitch is in a neighbour.
    scene = load_reference_scene('300004')
    x, y, _ = scene[20].pose.position
    path = [(x, y), (x + 0.04, y)]
    ports = default_push_ports()
    assert isinstance(ports.ik, NumericIK)
    gated_ik, ungated_ik = CountingIK(ports.ik.solver), UntolerantIK(ports.ik)
    candidates = []
    for ik in (gated_ik, ungated_ik):
        for seed in range(4):
            result = plan_push(
                scene,
                20,
                path,
                np.array(HOME_ARM_POSITIONS),
                replace(ports, ik=ik),
                PushOptions(),
                np.random.default_rng(seed),
                Deadline(60.0),
            )
            candidates.append(result.candidate)
    gated, ungated = candidates[:4], candidates[4:]
    for a, b in zip(gated, ungated, strict=True):
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            assert np.array_equal(a.waypoints, b.waypoints)
    assert any(c is not None for c in gated)
    assert gated_ik.targets < ungated_ik.targets
