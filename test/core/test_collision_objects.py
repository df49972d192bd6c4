"""Tests of the object-object FCL checks used by the MAPF layer."""

from __future__ import annotations

import math

import fcl
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from m4m_core.collision.objects import ObjectCollisionChecker, default_static_ids, support_ids
from m4m_core.geometry import Pose
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, SceneObject, Shape

SCENE = load_reference_scene(100000)
CHECKER = ObjectCollisionChecker(SCENE)


def _object(shape: Shape, half: tuple[float, float, float], object_id: int = 1) -> SceneObject:
    return SceneObject(object_id, shape, ObjectKind.MOVABLE, Pose(), half, 0.2, 0.5)


halves = st.tuples(st.floats(0.01, 0.2), st.floats(0.01, 0.2), st.floats(0.01, 0.2))
offsets = st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))


@settings(max_examples=200, deadline=None)
@given(half_a=halves, half_b=halves, offset=offsets)
def test_axis_aligned_boxes_agree_with_interval_overlap(
    half_a: tuple[float, float, float],
    half_b: tuple[float, float, float],
    offset: tuple[float, float, float],
) -> None:
    a, b = _object(Shape.BOX, half_a), _object(Shape.BOX, half_b, 2)
    gaps = [abs(o) - ha - hb for o, ha, hb in zip(offset, half_a, half_b, strict=True)]
    if min(abs(g) for g in gaps) < 1e-6:  # exact contact is a tie; skip it
        return
    expected = all(g < 0 for g in gaps)
    pose_b = Pose(offset)
    assert CHECKER.collide(a, Pose(), b, pose_b) is expected
    if not expected:
        separation = math.sqrt(sum(max(g, 0.0) ** 2 for g in gaps))
        assert CHECKER.distance(a, Pose(), b, pose_b) == pytest.approx(separation, abs=1e-4)


@settings(max_examples=200, deadline=None)
@given(
    radius=st.floats(0.01, 0.15),
    half_height=st.floats(0.01, 0.2),
    half_box=halves,
    offset=offsets,
)
def test_upright_cylinder_and_box_agree_with_analytic_test(
    radius: float,
    half_height: float,
    half_box: tuple[float, float, float],
    offset: tuple[float, float, float],
) -> None:
    can = _object(Shape.CYLINDER, (radius, radius, half_height))
    box = _object(Shape.BOX, half_box, 2)
    # Upright cylinder vs axis-aligned box: the disc meets the rectangle and z intervals overlap.
    dx = max(abs(offset[0]) - half_box[0], 0.0)
    dy = max(abs(offset[1]) - half_box[1], 0.0)
    planar = math.hypot(dx, dy) - radius
    vertical = abs(offset[2]) - half_height - half_box[2]
    if abs(planar) < 1e-6 or abs(vertical) < 1e-6:
        return
    expected = planar < 0 and vertical < 0
    assert CHECKER.collide(can, Pose(), box, Pose(offset)) is expected


def test_tilted_box_collides_where_the_upright_one_does_not() -> None:
    a = _object(Shape.BOX, (0.1, 0.02, 0.1))
    b = _object(Shape.BOX, (0.1, 0.02, 0.1), 2)
    beside = Pose((0.0, 0.05, 0.0))
    assert not CHECKER.collide(a, Pose(), b, beside)
    tilted = Pose.from_xyz_rpy(0.0, 0.05, 0.0, roll=math.radians(40))
    assert CHECKER.collide(a, Pose(), b, tilted)


def test_floor_is_the_only_support_and_not_a_static_obstacle() -> None:
    assert support_ids(SCENE) == frozenset({1})
    static = default_static_ids(SCENE)
    assert static == frozenset({2, 3, 4, 5} | {o.id for o in SCENE.immovables})
    assert SCENE.ooi_id in static


def test_resting_objects_do_not_collide_with_static_bodies() -> None:
    for obj in SCENE.movables:
        assert not CHECKER.object_against_static(obj, obj.pose), obj.id
        # Sunk 5 mm into the floor: still fine, the floor is not checked.
        x, y, z = obj.pose.position
        assert not CHECKER.object_against_static(obj, obj.pose.with_position(x, y, z - 0.005))


def test_objects_pushed_into_walls_or_obstacles_collide() -> None:
    obj = SCENE.movables[0]
    x, _, z = obj.pose.position
    left_wall = SCENE[5]
    inside_wall = obj.pose.with_position(x, left_wall.pose.position[1], z)
    assert CHECKER.colliding_static(obj, inside_wall) == frozenset({5})
    ooi = SCENE.ooi
    on_ooi = obj.pose.with_position(ooi.pose.position[0], ooi.pose.position[1], z)
    assert SCENE.ooi_id in CHECKER.colliding_static(obj, on_ooi)
    assert CHECKER.object_against_static(obj, on_ooi)


def test_a_static_object_is_not_checked_against_itself() -> None:
    ooi = SCENE.ooi
    assert SCENE.ooi_id not in CHECKER.colliding_static(ooi, ooi.pose)


def test_min_distance_to_static_matches_brute_force_fcl() -> None:
    rng = np.random.default_rng(3)
    request = fcl.DistanceRequest(enable_signed_distance=True)
    for obj in SCENE.movables:
        for _ in range(10):
            x = rng.uniform(0.5, 1.06)
            y = rng.uniform(-0.88, -0.12)
            pose = obj.pose.with_position(x, y, obj.pose.position[2])
            moved = fcl.CollisionObject(
                fcl.Box(*(2 * h for h in obj.half_extents))
                if obj.shape is Shape.BOX
                else fcl.Cylinder(obj.half_extents[0], 2 * obj.half_extents[2]),
                fcl.Transform(pose.rotation(), np.array(pose.position)),
            )
            brute = min(
                fcl.distance(
                    moved,
                    fcl.CollisionObject(
                        fcl.Box(*(2 * h for h in SCENE[i].half_extents))
                        if SCENE[i].shape is Shape.BOX
                        else fcl.Cylinder(SCENE[i].half_extents[0], 2 * SCENE[i].half_extents[2]),
                        fcl.Transform(SCENE[i].pose.rotation(), np.array(SCENE[i].pose.position)),
                    ),
                    request,
                    fcl.DistanceResult(),
                )
                for i in default_static_ids(SCENE)
            )
            assert CHECKER.min_distance_to_static(obj, pose) == pytest.approx(brute, abs=1e-6)


def test_unknown_static_ids_are_rejected() -> None:
    with pytest.raises(KeyError, match=r'static ids \[77\]'):
        ObjectCollisionChecker(SCENE, static_ids=[2, 77])


def test_distance_of_boxes_in_line_is_exact_where_fcl_is_not() -> None:
    a = _object(Shape.BOX, (0.125, 0.125, 0.125))
    b = _object(Shape.BOX, (0.125, 0.125, 0.0625), 2)
    in_line = Pose((-0.5, 0.0, 0.0))
    assert CHECKER.distance(a, Pose(), b, in_line) == pytest.approx(0.25)
    # A slightly yawed box goes through FCL, which is right again away from the degeneracy.
    yawed = Pose.from_xyz_rpy(-0.5, 0.0, 0.0, yaw=1e-3)
    assert CHECKER.distance(a, Pose(), b, yawed) == pytest.approx(0.25, abs=2e-4)
