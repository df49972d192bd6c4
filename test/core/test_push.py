"""PlanPush (paper §IV-B) against toy ports: a point 'arm' whose first three joints are the tool
position, box-shaped objects, a straight-line approach planner."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.typing import NDArray

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.planning.joint_planner import JointPath, JointSpace
from m4m_core.planning.ports import ArmCollisionChecker, BatchIKSolver, WristReach
from m4m_core.planning.push import PushCandidate, PushFailure, PushOptions, plan_push
from m4m_core.planning.push_path import (
    aabb_exit_point,
    point_clearance,
    sample_push_points,
    shortcut_path,
)
from m4m_core.planning.push_ports import PushPorts
from m4m_core.planning.push_start import push_start_configurations
from m4m_core.planning.status import PlanningStatus
from m4m_core.planning.trajectory import TimingOptions, profile
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS, TOOL_FRAME
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import FLOOR_TOP_Z, shelf_part_poses
from m4m_core.sim.validator import Validator
from m4m_core.wiring import NumericIK, default_push_ports

TOOL_RADIUS = 0.02


def box(oid: int, kind: ObjectKind, x: float, y: float, half: float = 0.04) -> SceneObject:
    return SceneObject(
        oid,
        Shape.BOX,
        kind,
        Pose((x, y, FLOOR_TOP_Z + 0.08)),
        (half, half, 0.08),
        0.3,
        1.0,
    )


def toy_scene(*extra: SceneObject) -> Scene:
    shelf = [
        SceneObject(i, Shape.BOX, ObjectKind.SHELF, pose, half, 0.0, 0.8)
        for i, _, pose, half in shelf_part_poses()
    ]
    ooi = box(6, ObjectKind.IMMOVABLE, 1.0, -0.8)
    movable = box(10, ObjectKind.MOVABLE, 0.75, -0.5)
    return Scene((*shelf, ooi, movable, *extra), ooi_id=6, name='toy')


def _inside(obj: SceneObject, point: NDArray[np.float64], margin: float) -> bool:
    lower, upper = obj.world_aabb()
    return bool(np.all(point >= lower - margin) and np.all(point <= upper + margin))


class PointIK:
    """Full-pose IK that never finds a solution: starts come from position-only solving.

    It counts its calls.
    """

    def __init__(self) -> None:
        self.calls = 0

    def solutions(
        self,
        target: Pose,
        frame: str,
        rng: np.random.Generator,
        seed_q: NDArray[np.float64] | None,
        max_solutions: int,
    ) -> list[NDArray[np.float64]]:
        assert frame == TOOL_FRAME
        self.calls += 1
        return []


class PointKinematics:
    """Tool position = q[0:3], orientation fixed (identity)."""

    def fk(self, q: NDArray[np.float64], frame: str) -> NDArray[np.float64]:
        batch = np.atleast_2d(q)
        out = np.tile(np.eye(4), (len(batch), 1, 1))
        out[:, :3, 3] = batch[:, :3]
        return out if np.ndim(q) == 2 else out[0]

    def jacobian(self, q: NDArray[np.float64], frame: str) -> NDArray[np.float64]:
        batch = np.atleast_2d(q)
        out = np.zeros((len(batch), 6, 7))
        out[:, :3, :3] = np.eye(3)
        return out if np.ndim(q) == 2 else out[0]


# The toy arm reaches 0.3 <= x <= 1.0 (joint 0 is the tool's x).
TOY_SPACE = JointSpace(
    (0.3, -1.0, 0.7, -1.0, -1.0, -1.0, -1.0), (1.0, 0.0, 1.1, 1.0, 1.0, 1.0, 1.0), (False,) * 7
)


class PointChecker:
    """The arm is a sphere of `radius` (m) at the tool; objects are their AABBs."""

    def __init__(
        self, scene: Scene, obstacle_ids: frozenset[int], radius: float = TOOL_RADIUS
    ) -> None:
        self.objects = [scene[i] for i in sorted(obstacle_ids)]
        self.objects += [o for o in scene.shelf_parts if o.id not in obstacle_ids]
        self.radius = radius

    def in_collision(self, q_batch: NDArray[np.float64]) -> NDArray[np.bool_]:
        return np.array(
            [any(_inside(o, q[:3], self.radius) for o in self.objects) for q in q_batch],
            dtype=bool,
        )

    def colliding_objects(self, q: NDArray[np.float64]) -> frozenset[int]:
        return frozenset(o.id for o in self.objects if _inside(o, q[:3], self.radius))


@dataclass(frozen=True)
class PointWorld:
    radius: float = TOOL_RADIUS

    def checker(
        self, scene: Scene, obstacle_ids: frozenset[int], attached: object
    ) -> PointChecker:
        return PointChecker(scene, obstacle_ids, self.radius)


class FootprintCollision:
    """A moved object collides if its xy footprint overlaps an immovable's."""

    def object_collides(self, scene: Scene, object_id: int, pose: Pose) -> bool:
        moved = scene[object_id].moved_to(pose)
        lo, hi = moved.world_aabb()
        for other in scene.immovables:
            olo, ohi = other.world_aabb()
            if np.all(lo[:2] < ohi[:2]) and np.all(hi[:2] > olo[:2]):
                return True
        return False


class OverTheTopPlanner:
    """Up to z = 1.05, across, and down, in 1 cm steps; NO_PATH if any step collides."""

    def plan(
        self,
        start: NDArray[np.float64],
        goal: NDArray[np.float64],
        checker: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
        max_iterations: int | None = None,
    ) -> JointPath:
        up, across = start.copy(), goal.copy()
        up[2] = across[2] = 1.05
        legs = [np.linspace(a, b, 30) for a, b in ((start, up), (up, across), (across, goal))]
        path = np.vstack([legs[0], legs[1][1:], legs[2][1:]])
        if np.any(checker.in_collision(path)):
            return JointPath(PlanningStatus.NO_PATH)
        return JointPath(PlanningStatus.SUCCESS, tuple(tuple(float(v) for v in q) for q in path))


HOME = np.array([0.4, -0.5, 0.95, 0.0, 0.0, 0.0, 0.0])


# The toy tool never rotates, so allow any deviation from the preferred orientation.
TOY_OPTIONS = PushOptions(max_tool_deviation=math.pi)


def ports() -> PushPorts:
    return PushPorts(
        PointKinematics(),
        PointIK(),
        PointWorld(),
        FootprintCollision(),
        OverTheTopPlanner(),
        TOY_SPACE,
    )


def straight_path(a: tuple[float, float], b: tuple[float, float]) -> list[tuple[float, float]]:
    n = round(math.dist(a, b) / 0.01)
    return [(a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n) for k in range(n + 1)]


@given(st.floats(-0.9, 0.9), st.floats(-0.9, 0.9), st.floats(0.0, 2 * math.pi, exclude_max=True))
def test_aabb_exit_point_lies_on_the_box_boundary_along_the_ray(
    ox: float, oy: float, angle: float
) -> None:
    lower, upper = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    d = (math.cos(angle), math.sin(angle))
    x, y = aabb_exit_point(lower, upper, (ox, oy), d)
    assert max(abs(x), abs(y)) == pytest.approx(1.0, abs=1e-9)
    t = math.hypot(x - ox, y - oy)
    assert x == pytest.approx(ox + t * d[0], abs=1e-9)
    assert y == pytest.approx(oy + t * d[1], abs=1e-9)


def test_shortcut_of_a_free_path_is_a_single_segment() -> None:
    scene = toy_scene()
    path = [
        *straight_path((0.75, -0.5), (0.75, -0.4)),
        *straight_path((0.75, -0.4), (0.65, -0.4))[1:],
    ]
    corners = shortcut_path(scene, 10, path, FootprintCollision(), 0.01)
    assert corners == ((0.75, -0.5), (0.65, -0.4))


def test_shortcut_bends_around_an_immovable_and_every_segment_is_free() -> None:
    blocker = box(7, ObjectKind.IMMOVABLE, 0.75, -0.3, half=0.03)
    scene = toy_scene(blocker)
    # An L-shaped detour: left around the blocker (x 0.72-0.78) and back to the line.
    path = (
        straight_path((0.75, -0.5), (0.62, -0.5))
        + straight_path((0.62, -0.5), (0.62, -0.15))[1:]
        + straight_path((0.62, -0.15), (0.75, -0.15))[1:]
    )
    corners = shortcut_path(scene, 10, path, FootprintCollision(), 0.01)
    assert corners[0] == (0.75, -0.5)
    assert corners[-1] == pytest.approx((0.75, -0.15))
    assert 3 <= len(corners) < len(path)
    # Checked every 1 cm, a segment may clip an obstacle by at most half that along the motion:
    # the footprint shrunk by 5 mm stays clear everywhere on every segment.
    lo_b, hi_b = blocker.world_aabb()
    half = 0.04 - 0.005
    for a, b in itertools.pairwise(corners):
        for s in np.linspace(0, 1, 200):
            x, y = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])
            overlap_x = x - half < hi_b[0] and x + half > lo_b[0]
            overlap_y = y - half < hi_b[1] and y + half > lo_b[1]
            assert not (overlap_x and overlap_y)


def test_push_points_without_noise_start_behind_the_face_and_follow_the_corners() -> None:
    scene = toy_scene()
    options = PushOptions(sigma=0.0, standoff=0.05)
    corners = ((0.75, -0.5), (0.75, -0.35), (0.65, -0.35))
    points = sample_push_points(scene, 10, corners, options, np.random.default_rng(1))
    # Push direction +y; the object's back face (-y side) is at y = -0.54; 5 cm further back.
    assert points[0] == pytest.approx((0.75, -0.59, FLOOR_TOP_Z + 0.03))
    assert [p[:2] for p in points[1:]] == [pytest.approx(c) for c in corners[1:]]
    assert all(p[2] == pytest.approx(0.80) for p in points)


def test_push_point_noise_has_the_paper_sigma() -> None:
    scene = toy_scene()
    options = PushOptions(standoff=0.0)
    rng = np.random.default_rng(3)
    corners = ((0.75, -0.5), (0.75, -0.3))
    samples = np.array([sample_push_points(scene, 10, corners, options, rng) for _ in range(4000)])
    end = samples[:, 1, :2] - np.array(corners[1])
    assert np.std(end, axis=0) == pytest.approx([0.025, 0.025], rel=0.08)
    assert np.mean(end, axis=0) == pytest.approx([0.0, 0.0], abs=0.003)


def _tool_positions(candidate: PushCandidate) -> NDArray[np.float64]:
    return candidate.waypoints[:, :3]


def test_plan_push_approaches_pushes_through_the_object_and_retreats() -> None:
    scene = toy_scene()
    path = straight_path((0.75, -0.5), (0.75, -0.3))
    result = plan_push(
        scene,
        10,
        path,
        HOME,
        ports(),
        TOY_OPTIONS,
        np.random.default_rng(0),
        Deadline(10),
    )
    assert result.found, result.describe()
    cand = result.candidate
    assert cand is not None
    tool = _tool_positions(cand)
    assert np.allclose(cand.waypoints[0], HOME)
    push = tool[cand.approach_end : cand.push_end + 1]
    # Push at the fixed height, moving +y overall, in steps of about 1 cm.
    assert np.allclose(push[:, 2], FLOOR_TOP_Z + 0.03)
    assert push[-1, 1] - push[0, 1] > 0.15
    assert np.max(np.linalg.norm(np.diff(push, axis=0), axis=1)) <= 0.0105
    # The approach avoids every object; the push touches the movable but no immovable.
    approach = cand.waypoints[: cand.approach_end + 1]
    every = frozenset(o.id for o in scene.objects)
    assert not np.any(PointChecker(scene, every).in_collision(approach))
    immovables = frozenset(o.id for o in scene.immovables)
    assert not np.any(PointChecker(scene, immovables).in_collision(cand.waypoints))
    assert np.any(PointChecker(scene, frozenset({10})).in_collision(cand.waypoints))
    # The retreat is the push reversed: it ends back at the push start.
    assert np.allclose(cand.waypoints[-1], cand.waypoints[cand.approach_end])
    assert cand.goal_xy == pytest.approx((0.75, -0.3))
    times = [p.time_from_start for p in cand.trajectory.points]
    assert times[0] == 0.0 and len(times) >= len(cand.waypoints)


def test_the_push_start_must_be_clear_with_the_fingers_closed_too() -> None:
    # The toy's closed 'fingers' reach 3.5 cm below the tool: at the push height (3 cm above
    # the floor) they touch the floor, so no push start is acceptable.
    scene = toy_scene()
    path = straight_path((0.75, -0.5), (0.75, -0.3))
    closed = replace(ports(), closed_world=PointWorld(radius=0.035))
    result = plan_push(
        scene, 10, path, HOME, closed, TOY_OPTIONS, np.random.default_rng(0), Deadline(10)
    )
    assert not result.found
    assert set(result.failures) == {PushFailure.START_IK}
    assert plan_push(
        scene, 10, path, HOME, ports(), TOY_OPTIONS, np.random.default_rng(0), Deadline(10)
    ).found


@pytest.mark.parametrize('part', ['approach', 'retreat'])
def test_the_approach_and_the_retreat_are_timed_by_their_own_speed(part: str) -> None:
    scene = toy_scene()
    path = straight_path((0.75, -0.5), (0.75, -0.3))
    found = {}
    for fraction in (0.1, 0.3):
        options = (
            replace(TOY_OPTIONS, approach_speed_fraction=fraction)
            if part == 'approach'
            else replace(TOY_OPTIONS, retreat_speed_fraction=fraction)
        )
        result = plan_push(
            scene, 10, path, HOME, ports(), options, np.random.default_rng(0), Deadline(10)
        )
        assert result.candidate is not None, result.describe()
        found[fraction] = result.candidate
    slow, fast = found[0.1], found[0.3]
    assert np.array_equal(slow.waypoints, fast.waypoints)
    # The retreat is the push backwards: the same configurations, in reverse.
    retreat = slow.waypoints[slow.push_end :]
    push = slow.waypoints[slow.approach_end : slow.push_end + 1]
    assert np.array_equal(retreat, push[::-1])
    moved = slow.waypoints[: slow.approach_end + 1] if part == 'approach' else retreat
    at_push_speed = profile(moved, TimingOptions(speed_fraction=0.1))[0].duration
    at_own_speed = profile(moved, TimingOptions(speed_fraction=0.3))[0].duration
    assert at_own_speed < at_push_speed
    expected = slow.trajectory.duration - at_push_speed + at_own_speed
    assert fast.trajectory.duration == pytest.approx(expected, rel=1e-9)


def test_plan_push_is_a_function_of_the_generator_state() -> None:
    scene = toy_scene()
    path = straight_path((0.75, -0.5), (0.6, -0.5))
    runs = [
        plan_push(
            scene, 10, path, HOME, ports(), TOY_OPTIONS, np.random.default_rng(5), Deadline(10)
        )
        for _ in range(2)
    ]
    a, b = (r.candidate for r in runs)
    assert a is not None and b is not None
    assert np.array_equal(a.waypoints, b.waypoints)
    other = plan_push(
        scene, 10, path, HOME, ports(), TOY_OPTIONS, np.random.default_rng(6), Deadline(10)
    ).candidate
    assert other is not None and not np.array_equal(a.waypoints, other.waypoints)


# The paper's and the reference's PlanPush: a push the arm cannot follow to its end is rejected.
WHOLE_PUSHES_ONLY = replace(TOY_OPTIONS, partial_pushes=False)


def test_a_push_through_an_immovable_is_rejected() -> None:
    # An obstacle right behind the target location: the tool would have to pass through it.
    scene = toy_scene(box(7, ObjectKind.IMMOVABLE, 0.75, -0.33, half=0.03))
    path = straight_path((0.75, -0.5), (0.75, -0.3))
    result = plan_push(
        scene,
        10,
        path,
        HOME,
        ports(),
        replace(WHOLE_PUSHES_ONLY, sigma=0.0, shortcut=False),
        np.random.default_rng(0),
        Deadline(10),
    )
    assert not result.found
    assert set(result.failures) == {PushFailure.PUSH_IK}
    assert 'IK failed along the push' in result.describe()


def test_an_unreachable_push_end_is_reported() -> None:
    scene = toy_scene()
    path = straight_path((0.75, -0.5), (1.05, -0.5))  # the toy arm reaches x <= 1.0
    path_back = straight_path((0.75, -0.5), (0.5, -0.5))
    assert plan_push(
        scene,
        10,
        path_back,
        HOME,
        ports(),
        WHOLE_PUSHES_ONLY,
        np.random.default_rng(0),
        Deadline(10),
    ).found
    result = plan_push(
        scene,
        10,
        path,
        HOME,
        ports(),
        replace(WHOLE_PUSHES_ONLY, sigma=0.0),
        np.random.default_rng(0),
        Deadline(10),
    )
    assert not result.found and PushFailure.PUSH_IK in result.failures


def _push_tool_positions(cand: PushCandidate) -> NDArray[np.float64]:
    return _tool_positions(cand)[cand.approach_end : cand.push_end + 1]


def test_a_push_the_arm_can_follow_to_its_end_is_complete() -> None:
    path = straight_path((0.75, -0.5), (0.5, -0.5))
    cand = plan_push(
        toy_scene(), 10, path, HOME, ports(), TOY_OPTIONS, np.random.default_rng(0), Deadline(10)
    ).candidate
    assert cand is not None and cand.complete
    assert _push_tool_positions(cand)[-1] == pytest.approx(cand.push_points[-1], abs=1e-4)


def test_a_push_into_an_immovable_stops_short_of_it_as_a_partial_push() -> None:
    scene = toy_scene(box(7, ObjectKind.IMMOVABLE, 0.75, -0.33, half=0.03))
    path = straight_path((0.75, -0.5), (0.75, -0.3))
    options = replace(TOY_OPTIONS, sigma=0.0, shortcut=False)
    cand = plan_push(
        scene, 10, path, HOME, ports(), options, np.random.default_rng(0), Deadline(10)
    ).candidate
    assert cand is not None and not cand.complete
    # It never touches the immovable, goes as far as the next 1 cm step would not, and pushes
    # the movable on the way; the retreat still brings the tool back to the push start.
    immovables = frozenset(o.id for o in scene.immovables)
    assert not np.any(PointChecker(scene, immovables).in_collision(cand.waypoints))
    push = _push_tool_positions(cand)
    lower_y = scene[7].world_aabb()[0][1]
    assert lower_y - TOOL_RADIUS - 0.0105 <= push[-1, 1] < lower_y - TOOL_RADIUS
    assert np.any(PointChecker(scene, frozenset({10})).in_collision(cand.waypoints))
    assert np.allclose(cand.waypoints[-1], cand.waypoints[cand.approach_end])


def test_a_partial_push_ends_where_the_arm_stops_reaching() -> None:
    path = straight_path((0.75, -0.5), (1.05, -0.5))  # the toy arm reaches x <= 1.0
    options = replace(TOY_OPTIONS, sigma=0.0)
    cand = plan_push(
        toy_scene(), 10, path, HOME, ports(), options, np.random.default_rng(0), Deadline(10)
    ).candidate
    assert cand is not None and not cand.complete
    push = _push_tool_positions(cand)
    assert 1.0 - 0.0105 <= push[-1, 0] <= 1.0
    assert np.all(cand.waypoints[:, 0] <= 1.0)


def test_a_partial_push_must_go_past_the_standoff_by_the_minimum_advance() -> None:
    # The tool starts 5 cm behind the box (x 0.66) and can reach x 1.0: 34 cm of travel.
    path = straight_path((0.75, -0.5), (1.05, -0.5))
    for advance, found in ((0.25, True), (0.30, False)):
        options = replace(TOY_OPTIONS, sigma=0.0, min_partial_advance=advance)
        result = plan_push(
            toy_scene(), 10, path, HOME, ports(), options, np.random.default_rng(0), Deadline(10)
        )
        assert result.found is found, advance
        if not found:
            assert set(result.failures) == {PushFailure.PUSH_IK}


def test_a_path_that_does_not_move_is_degenerate() -> None:
    result = plan_push(
        toy_scene(),
        10,
        [(0.75, -0.5)] * 3,
        HOME,
        ports(),
        TOY_OPTIONS,
        np.random.default_rng(0),
        Deadline(10),
    )
    assert result.failures == (PushFailure.DEGENERATE_PATH,)


def test_an_expired_deadline_stops_sampling() -> None:
    result = plan_push(
        toy_scene(),
        10,
        straight_path((0.75, -0.5), (0.75, -0.3)),
        HOME,
        ports(),
        TOY_OPTIONS,
        np.random.default_rng(0),
        Deadline(0.0),
    )
    assert result.failures == (PushFailure.TIMEOUT,)


@pytest.mark.parametrize(
    ('field', 'value'),
    [
        ('sigma', -0.01),
        ('push_height', 0.0),
        ('samples', 0),
        ('start_draws', 0),
        ('start_clearance', -0.01),
        ('tool_pitches', ()),
        ('standoff', math.nan),
        ('approach_speed_fraction', 0.0),
        ('retreat_speed_fraction', 1.5),
        ('min_partial_advance', 0.0),
    ],
)
def test_bad_options_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        PushOptions(**{field: value})  # type: ignore[arg-type]  # a deliberately invalid value, of any type


def test_push_starts_too_far_from_the_preferred_orientation_are_refused() -> None:
    # The toy tool is level; the preferred pitch is 30° down: a 10° bound excludes every start.
    scene = toy_scene()
    path = straight_path((0.75, -0.5), (0.9, -0.5))  # along +x: preferred yaw 0
    options = replace(TOY_OPTIONS, max_tool_deviation=math.radians(10))
    result = plan_push(
        scene, 10, path, HOME, ports(), options, np.random.default_rng(0), Deadline(10)
    )
    assert result.failures == (PushFailure.START_IK,)
    level = replace(options, tool_pitches=(0.0,))
    assert plan_push(
        scene, 10, path, HOME, ports(), level, np.random.default_rng(0), Deadline(10)
    ).found


def test_point_clearance_is_the_signed_distance_to_the_nearest_object() -> None:
    scene = toy_scene()  # movable 10: a 8 cm box centred at (0.75, -0.5), 16 cm tall
    z = FLOOR_TOP_Z + 0.08
    assert point_clearance(scene, (0.75, -0.5 - 0.04 - 0.03, z)) == pytest.approx(0.03)
    assert point_clearance(scene, (0.75, -0.5 - 0.03, z)) == pytest.approx(-0.01)


def test_a_push_start_inside_another_object_is_refused_before_any_ik() -> None:
    # Pushing object 10 toward +y puts the start 5 cm behind its -y face, at y = -0.59 m: 5 mm
    # from object 11's face.
    scene = toy_scene(box(11, ObjectKind.MOVABLE, 0.75, -0.625, half=0.03))
    path = straight_path((0.75, -0.5), (0.75, -0.3))
    ik = PointIK()
    counted = replace(ports(), ik=ik)
    exact = replace(TOY_OPTIONS, sigma=0.0, shortcut=False)
    result = plan_push(
        scene, 10, path, HOME, counted, exact, np.random.default_rng(0), Deadline(10)
    )
    assert result.failures == (PushFailure.START_BLOCKED,)
    assert ik.calls == 0
    # Without the clearance the same start goes on to IK.
    unchecked = replace(exact, start_clearance=0.0)
    result = plan_push(
        scene, 10, path, HOME, counted, unchecked, np.random.default_rng(0), Deadline(10)
    )
    assert PushFailure.START_BLOCKED not in result.failures
    assert ik.calls > 0


def test_noisy_push_starts_are_redrawn_until_clear() -> None:
    # A neighbour next to the nominal start: some draws land near it, and are drawn again.
    scene = toy_scene(box(11, ObjectKind.MOVABLE, 0.80, -0.61, half=0.03))
    path = straight_path((0.75, -0.5), (0.75, -0.3))
    options = replace(TOY_OPTIONS, shortcut=False)
    found = 0
    for seed in range(10):
        result = plan_push(
            scene, 10, path, HOME, ports(), options, np.random.default_rng(seed), Deadline(10)
        )
        if result.found:
            assert result.candidate is not None
            start = result.candidate.push_points[0]
            assert point_clearance(scene, start) >= options.start_clearance
            found += 1
    assert found > 0


class OneTargetAtATimeIK:
    """The project's IK port without `solutions_many`: each target is solved alone."""

    def __init__(self, inner: NumericIK) -> None:
        self.inner = inner

    def solutions(
        self,
        target: Pose,
        frame: str,
        rng: np.random.Generator,
        seed_q: NDArray[np.float64] | None,
        max_solutions: int,
    ) -> list[NDArray[np.float64]]:
        return list(self.inner.solutions(target, frame, rng, seed_q, max_solutions))


def test_a_pr2_push_is_the_same_with_its_start_ik_solved_together_or_one_at_a_time() -> None:
    # Level-1 problem 100000: object 11, near the shelf's front, pushed 5 cm deeper.
    scene = load_reference_scene('100000')
    together = default_push_ports()
    assert isinstance(together.ik, NumericIK) and isinstance(together.ik, BatchIKSolver)
    alone = replace(together, ik=OneTargetAtATimeIK(together.ik))
    assert not isinstance(alone.ik, BatchIKSolver)
    x, y, _ = scene[11].pose.position
    path = straight_path((x, y), (x + 0.05, y))
    home = np.array(HOME_ARM_POSITIONS)
    found = [
        plan_push(
            scene, 11, path, home, p, PushOptions(), np.random.default_rng(0), Deadline(60)
        ).candidate
        for p in (together, alone)
    ]
    a, b = found
    assert a is not None and b is not None
    assert np.array_equal(a.waypoints, b.waypoints)
    # The push starts at the first push point.
    tool = together.kinematics.fk(a.waypoints[a.approach_end], TOOL_FRAME)
    assert np.allclose(tool[:3, 3], a.push_points[0], atol=1e-3)


def test_a_pr2_push_beyond_reach_is_cut_short_and_still_moves_the_object_in_simulation() -> None:
    # Level-3 problem 300019: CBS sends object 11 (a box at the shelf's right, x 0.63 m) 11 cm
    # deeper, beyond where the right arm reaches at push height; the whole push never exists.
    scene = load_reference_scene('300019')
    x, y, _ = scene[11].pose.position
    path = straight_path((x, y), (x + 0.11, y))
    home = np.array(HOME_ARM_POSITIONS)
    push_ports = default_push_ports()
    whole = PushOptions(partial_pushes=False, samples=6)
    result = plan_push(
        scene, 11, path, home, push_ports, whole, np.random.default_rng(0), Deadline(120)
    )
    assert not result.found
    assert PushFailure.PUSH_IK in result.failures
    partial = replace(whole, partial_pushes=True)
    cand = plan_push(
        scene, 11, path, home, push_ports, partial, np.random.default_rng(0), Deadline(120)
    ).candidate
    assert cand is not None and not cand.complete
    tool = push_ports.kinematics.fk(
        cand.waypoints[cand.approach_end : cand.push_end + 1], TOOL_FRAME
    )
    travelled = np.sum(np.linalg.norm(np.diff(tool[:, :3, 3], axis=0), axis=1))
    assert travelled >= partial.standoff + partial.min_partial_advance
    with Validator(scene) as validator:
        outcome = validator.simulate_push({}, home.tolist(), cand.trajectory, 11)
    assert outcome.valid, outcome.violations
    moved = np.subtract(outcome.poses[11].position, scene[11].pose.position)
    assert moved[0] > 0.01  # deeper into the shelf, the way CBS wanted it


class _NoReachBound:
    """The project's kinematics without its reach bound (fk and jacobian only)."""

    def __init__(self) -> None:
        self.inner = default_push_ports().kinematics

    def fk(self, q: NDArray[np.float64], frame: str) -> NDArray[np.float64]:
        return self.inner.fk(q, frame)

    def jacobian(self, q: NDArray[np.float64], frame: str) -> NDArray[np.float64]:
        return self.inner.jacobian(q, frame)


def test_a_push_start_beyond_reach_is_not_searched_yet_answered_as_the_search_would() -> None:
    ports = default_push_ports()
    assert isinstance(ports.kinematics, WristReach)
    unbounded = replace(ports, kinematics=_NoReachBound())
    assert not isinstance(unbounded.kinematics, WristReach)
    centre, radius = ports.kinematics.wrist_reach()
    reach = radius + float(np.linalg.norm(ports.kinematics.wrist_in(TOOL_FRAME)))
    home = np.array(HOME_ARM_POSITIONS)
    preferred = np.eye(3)
    for distance, reachable in ((reach + 0.01, False), (0.75, True)):
        target = centre + np.array([distance, 0.0, -0.1 if reachable else 0.0])
        found = []
        rngs = [np.random.default_rng(3), np.random.default_rng(3)]
        for p, rng in zip((ports, unbounded), rngs, strict=True):
            found.append(push_start_configurations(p, target, preferred, home, PushOptions(), rng))
        assert len(found[0]) == len(found[1]) and bool(found[0]) is reachable
        assert all(np.array_equal(a, b) for a, b in zip(*found, strict=True))
        assert rngs[0].bit_generator.state == rngs[1].bit_generator.state
