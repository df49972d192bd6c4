"""Grasp sampling on reference level-0 scenes, checked against the kinematics independently."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pytest

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.planning.grasp_memo import GraspMemo
from m4m_core.planning.grasp_options import GraspOptions
from m4m_core.planning.grasp_poses import approach_geometry, available_lift
from m4m_core.planning.grasps import GraspCandidate, GripperOpening, sample_grasps
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import ArmCollisionChecker, BatchIKSolver
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import Scene
from m4m_core.scene.shelf import FLOOR_TOP_Z, INTERIOR_MAX
from m4m_core.wiring import ArmCollisionWorld, NumericIK

WORLD = ArmCollisionWorld()


def first_grasps(scene_id: str, count: int = 2, seed: int = 0):  # type: ignore[no-untyped-def]  # the return type is sample_grasps' own
    scene = load_reference_scene(scene_id)
    checker = WORLD.checker(scene, frozenset(o.id for o in scene.obstacles), None)
    grasps = sample_grasps(
        scene, default_arm(), NumericIK(), checker, Deadline(20.0), np.random.default_rng(seed)
    )
    out = []
    for grasp in grasps:
        out.append(grasp)
        if len(out) == count:
            break
    return scene, checker, out


@pytest.mark.parametrize('scene_id', ['000000', '000003'])
def test_grasp_geometry_matches_the_reference_rules(scene_id: str) -> None:
    scene, checker, grasps = first_grasps(scene_id)
    assert grasps
    kin, space = default_arm(), JointSpace.pr2_right_arm()
    ooi = np.asarray(scene.ooi.pose.position)
    assert scene.pregrasp is not None
    gx, gy, _ = scene.pregrasp.position
    yaw = math.atan2(ooi[1] - gy, ooi[0] - gx)
    options = GraspOptions()
    for grasp in grasps:
        assert grasp.yaw == pytest.approx(yaw)
        at_grasp = kin.fk(grasp.q_grasp, GRASP_FRAME)
        expected = ooi[:2] + options.beyond_centre * np.array([math.cos(yaw), math.sin(yaw)])
        np.testing.assert_allclose(at_grasp[:2, 3], expected, atol=2e-3)
        low, high = (FLOOR_TOP_Z + h for h in options.height_range)
        assert low - 2e-3 <= at_grasp[2, 3] <= high + 2e-3
        # Horizontal side grasp: gripper x axis level and along the yaw.
        np.testing.assert_allclose(at_grasp[:3, 0], [math.cos(yaw), math.sin(yaw), 0], atol=0.02)
        at_pre = kin.fk(grasp.q_pregrasp, GRASP_FRAME)
        np.testing.assert_allclose(at_pre[:2, 3], [gx, gy], atol=2e-3)
        # The straight move in stays on the segment pre-grasp -> grasp.
        line = kin.fk(np.asarray(grasp.approach), GRASP_FRAME)[:, :3, 3]
        direction = at_grasp[:3, 3] - at_pre[:3, 3]
        offsets = line - at_pre[:3, 3]
        off_line = np.linalg.norm(np.cross(offsets, direction / np.linalg.norm(direction)), axis=1)
        assert off_line.max() < 3e-3
        lifted = kin.fk(grasp.q_lift, GRASP_FRAME)[:3, 3]
        assert lifted[2] - at_grasp[2, 3] == pytest.approx(
            available_lift(scene, options), abs=2e-3
        )
        every = np.vstack([grasp.approach, grasp.lift])
        assert space.within_limits(every)
        assert not checker.in_collision(every).any()


def test_same_seed_gives_same_grasps() -> None:
    _, _, first = first_grasps('000001', count=1, seed=3)
    _, _, again = first_grasps('000001', count=1, seed=3)
    assert first == again


def test_lift_is_capped_under_the_shelf_top_and_no_room_means_no_grasp() -> None:
    scene = load_reference_scene('000000')
    ooi = scene.ooi
    top = INTERIOR_MAX[2] - 0.005
    half = (top - FLOOR_TOP_Z) / 2
    x, y, _ = ooi.pose.position
    tall = replace(
        ooi,
        half_extents=(ooi.half_extents[0], ooi.half_extents[1], half),
        pose=ooi.pose.with_position(x, y, FLOOR_TOP_Z + half),
    )
    tall_scene = scene.with_objects([o if o.id != ooi.id else tall for o in scene.objects])
    options = GraspOptions()
    assert available_lift(tall_scene, options) < options.min_lift_height
    checker = WORLD.checker(tall_scene, frozenset(), None)
    grasps = sample_grasps(
        tall_scene, default_arm(), NumericIK(), checker, Deadline(5.0), np.random.default_rng(0)
    )
    assert list(grasps) == []


def test_options_are_validated() -> None:
    with pytest.raises(ValueError, match='height_range'):
        GraspOptions(height_range=(0.1, 0.05))
    with pytest.raises(ValueError, match='min_lift_height'):
        GraspOptions(min_lift_height=0.1, lift_height=0.05)


class _Band:
    """Toy checker: a state collides where its first joint lies in one of the bands (rad)."""

    def __init__(self, *bands: tuple[float, float]) -> None:
        self.bands = bands

    def in_collision(self, q_batch: np.ndarray) -> np.ndarray:
        q0 = np.atleast_2d(q_batch)[:, 0]
        out = np.zeros(len(q0), dtype=bool)
        for low, high in self.bands:
            out |= (q0 >= low) & (q0 <= high)
        return out

    def colliding_objects(self, q: np.ndarray) -> frozenset[int]:
        return frozenset({1}) if self.in_collision(q)[0] else frozenset()


def move_in(count: int = 11) -> np.ndarray:
    """States whose first joint goes 0 → 1 rad (pre-grasp first, grasp last)."""
    states = np.zeros((count, 7))
    states[:, 0] = np.linspace(0.0, 1.0, count)
    states[:, 1] = 0.5  # inside the soft limits
    states[:, 3] = -1.0
    states[:, 5] = -1.0
    return states


def test_gripper_opens_at_the_last_state_clear_of_the_ooi_with_a_free_segment() -> None:
    space = JointSpace.pr2_right_arm()
    states = move_in()
    # The closed gripper meets the OoI from q0 = 0.65 on: it opens at the state before.
    opening = GripperOpening(_Band((0.65, 9.0)), _Band())
    assert opening.opening_index(states, space) == 6  # q0 = 0.6
    # Where the open gripper is blocked at that state, every earlier state's way in crosses it.
    blocked_there = GripperOpening(_Band((0.65, 9.0)), _Band((0.58, 0.62)))
    assert blocked_there.opening_index(states, space) is None
    # Something the open gripper would hit on its way in leaves no opening state.
    crossing = GripperOpening(_Band((0.65, 9.0)), _Band((0.82, 0.84)))
    assert crossing.opening_index(states, space) is None
    # A closed-gripper contact early on the move in leaves only the states before it.
    early = GripperOpening(_Band((0.15, 0.25), (0.65, 9.0)), _Band())
    assert early.opening_index(states, space) == 1
    touching = GripperOpening(_Band((0.0, 9.0)), _Band())
    assert touching.opening_index(states, space) is None


def test_yaw_offsets_turn_the_pregrasp_about_the_ooi() -> None:
    scene = load_reference_scene('000000')
    options = GraspOptions()
    rng = np.random.default_rng(0)
    yaw, (gx, gy) = approach_geometry(scene, options, rng)
    assert scene.pregrasp is not None
    assert (gx, gy) == scene.pregrasp.position[:2]
    cx, cy, _ = scene.ooi.pose.position
    turned, (tx, ty) = approach_geometry(scene, options, rng, math.radians(20.0))
    assert turned == pytest.approx(yaw + math.radians(20.0))
    assert math.hypot(tx - cx, ty - cy) == pytest.approx(math.hypot(gx - cx, gy - cy))
    assert math.atan2(cy - ty, cx - tx) == pytest.approx(turned)
    with pytest.raises(ValueError, match='yaw_offsets'):
        GraspOptions(yaw_offsets=(0.1, 0.0))


def test_tight_room_centres_the_lifted_object_between_floor_and_top() -> None:
    scene = load_reference_scene('000000')
    ooi = scene.ooi
    room = 0.012
    half = (INTERIOR_MAX[2] - room - FLOOR_TOP_Z) / 2
    x, y, _ = ooi.pose.position
    tall = replace(
        ooi,
        half_extents=(ooi.half_extents[0], ooi.half_extents[1], half),
        pose=ooi.pose.with_position(x, y, FLOOR_TOP_Z + half),
    )
    tall_scene = scene.with_objects([o if o.id != ooi.id else tall for o in scene.objects])
    options = GraspOptions()
    assert room < 2 * options.top_clearance
    assert available_lift(tall_scene, options) == pytest.approx(room / 2)
    # With room to spare, the lift is the wanted one.
    assert available_lift(scene, options) == pytest.approx(options.lift_height)


def _grasp_list(
    scene: Scene, checker: ArmCollisionChecker, memo: GraspMemo, seed: int = 0, count: int = 3
) -> list[GraspCandidate]:
    grasps = sample_grasps(
        scene,
        default_arm(),
        NumericIK(),
        checker,
        Deadline(30.0),
        np.random.default_rng(seed),
        memo=memo,
    )
    return [g for _, g in zip(range(count), grasps, strict=False)]


def test_a_grasp_memo_changes_the_speed_not_the_grasps() -> None:
    scene = load_reference_scene('000000')
    free = WORLD.checker(scene, frozenset(o.id for o in scene.obstacles), None)

    class Everything:
        def in_collision(self, q_batch):  # type: ignore[no-untyped-def]  # a test double; the port's Protocol gives the types
            return np.ones(len(np.atleast_2d(q_batch)), dtype=bool)

        def colliding_objects(self, q):  # type: ignore[no-untyped-def]  # a test double; the port's Protocol gives the types
            return frozenset()

    memo = GraspMemo(7)
    # A checker that rejects everything fills the memo with kinematics but yields nothing ...
    assert _grasp_list(scene, Everything(), memo) == []
    # ... and the memo then gives, for another checker, exactly what a fresh memo of the same
    # seed gives with the same generator.
    reused = _grasp_list(scene, free, memo, seed=1)
    fresh = _grasp_list(scene, free, GraspMemo(7), seed=1)
    assert reused and reused == fresh
    assert reused != _grasp_list(scene, free, GraspMemo(8), seed=1)
    # Another generator starts elsewhere in the same samples.
    other = _grasp_list(scene, free, memo, seed=2)
    assert other and other != reused


class _Everything:
    """Toy checker: every state collides."""

    def in_collision(self, q_batch: np.ndarray) -> np.ndarray:
        return np.ones(len(np.atleast_2d(q_batch)), dtype=bool)

    def colliding_objects(self, q: np.ndarray) -> frozenset[int]:
        return frozenset({1})


class _MoveLog(GraspMemo):
    """A grasp memo recording which straight moves are computed (True for a lift)."""

    def __init__(self) -> None:
        super().__init__(7)
        self.lifts: list[bool] = []

    def move(self, key, index, to_lift, *args):  # type: ignore[no-untyped-def]  # a test double; the port's Protocol gives the types
        self.lifts.append(to_lift)
        return super().move(key, index, to_lift, *args)


def _sample_with(opening: GripperOpening, memo: GraspMemo) -> list[GraspCandidate]:
    scene = load_reference_scene('000000')
    checker = WORLD.checker(scene, frozenset(o.id for o in scene.obstacles), None)
    options = GraspOptions(height_samples=6, yaw_offsets=(0.0,), ik_solutions=4)
    grasps = sample_grasps(
        scene,
        default_arm(),
        NumericIK(),
        checker,
        Deadline(30.0),
        np.random.default_rng(0),
        options,
        opening=opening,
        memo=memo,
    )
    return list(grasps)


def test_an_open_gripper_that_collides_at_the_grasp_state_costs_no_straight_move() -> None:
    # Every open segment ends at the grasp state: the solution is dropped before its moves.
    memo = _MoveLog()
    opening = GripperOpening(_Band(), _Everything())
    assert _sample_with(opening, memo) == []
    assert memo.lifts == []


def test_the_lift_is_computed_only_for_a_move_in_with_an_opening_state() -> None:
    # The closed gripper touches the OoI all along the move in: no opening state, no lift.
    memo = _MoveLog()
    assert _sample_with(GripperOpening(_Everything(), _Band()), memo) == []
    assert memo.lifts and not any(memo.lifts)
    # With every test passing, each grasp had both moves computed, the move in first.
    memo = _MoveLog()
    grasps = _sample_with(GripperOpening(_Band(), _Band()), memo)
    assert grasps
    assert memo.lifts[:2] == [False, True]
    assert memo.lifts.count(True) == len(grasps)


class _TogetherIK(NumericIK):
    """The IK port with `BatchIKSolver.solutions_many`, recording the targets of each call."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[int] = []

    def solutions_many(
        self,
        targets: Sequence[Pose],
        frame: str,
        rngs: Sequence[np.random.Generator],
        max_solutions: int,
        seed_q: np.ndarray | None = None,
    ) -> list[Sequence[np.ndarray]]:
        self.calls.append(len(targets))
        return super().solutions_many(targets, frame, rngs, max_solutions, seed_q)


class _OneAtATimeIK:
    """The IK port without `solutions_many`: every target is solved alone."""

    def __init__(self) -> None:
        self.inner = NumericIK()

    def solutions(
        self,
        target: Pose,
        frame: str,
        rng: np.random.Generator,
        seed_q: np.ndarray | None,
        max_solutions: int,
    ) -> list[np.ndarray]:
        return list(self.inner.solutions(target, frame, rng, seed_q, max_solutions))


def test_height_samples_solved_together_give_the_same_grasps() -> None:
    scene = load_reference_scene('000003')
    checker = WORLD.checker(scene, frozenset(o.id for o in scene.obstacles), None)
    options = GraspOptions(
        height_samples=5, offset_height_samples=3, yaw_offsets=(0.0, 0.2), ik_solutions=3
    )
    together = _TogetherIK()
    assert isinstance(together, BatchIKSolver)
    alone = _OneAtATimeIK()
    assert not isinstance(alone, BatchIKSolver)
    found = []
    for ik in (alone, together):
        grasps = sample_grasps(
            scene, default_arm(), ik, checker, Deadline(30.0), np.random.default_rng(5), options
        )
        found.append(list(grasps))
    assert found[0] and found[0] == found[1]
    # Per yaw, the first height sample alone, then the others together.
    assert together.calls == [1, 4, 1, 2]


def test_the_project_ik_solves_targets_together_with_the_same_results() -> None:
    ik = NumericIK()
    assert isinstance(ik, BatchIKSolver)
    scene = load_reference_scene('100000')
    x, y, z = scene.ooi.pose.position
    assert scene.pregrasp is not None
    targets = [
        Pose((x - 0.02, y + dy, z + dz), scene.pregrasp.orientation)
        for dy, dz in ((0.0, 0.0), (0.01, 0.02), (-0.01, -0.02))
    ]
    together = ik.solutions_many(
        targets, GRASP_FRAME, [np.random.default_rng(k) for k in range(3)], 2
    )
    for k, target in enumerate(targets):
        alone = ik.solutions(target, GRASP_FRAME, np.random.default_rng(k), None, 2)
        assert len(alone) == len(together[k]) > 0
        for a, b in zip(alone, together[k], strict=True):
            assert np.array_equal(a, b)
