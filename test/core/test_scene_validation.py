"""Whole-scene validation: containment, resting, interpenetration, shelf, pre-grasp."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from m4m_core.geometry import Pose
from m4m_core.scene import ObjectKind, Scene, SceneError, SceneObject, Shape
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.validation import (
    PENETRATION_TOLERANCE,
    containment_problem,
    objects_collide,
    overlapping_pairs,
    reference_shelf_parts,
    validate_scene,
)


def _box(
    object_id: int, x: float, y: float, half: tuple[float, float, float], yaw: float = 0.0
) -> SceneObject:
    return SceneObject(
        id=object_id,
        shape=Shape.BOX,
        kind=ObjectKind.IMMOVABLE,
        pose=Pose.from_xyz_rpy(x, y, 0.77 + half[2], yaw=yaw),
        half_extents=half,
        mass=0.2,
        friction=1.0,
    )


def _cylinder(object_id: int, x: float, y: float, radius: float, height: float) -> SceneObject:
    return SceneObject(
        id=object_id,
        shape=Shape.CYLINDER,
        kind=ObjectKind.MOVABLE,
        pose=Pose.from_xyz_rpy(x, y, 0.77 + height / 2),
        half_extents=(radius, radius, height / 2),
        mass=0.2,
        friction=1.0,
    )


def _scene(*objects: SceneObject) -> Scene:
    return Scene((*reference_shelf_parts(), *objects), ooi_id=objects[0].id)


def test_a_small_valid_scene_passes() -> None:
    validate_scene(
        _scene(_box(6, 0.8, -0.5, (0.05, 0.03, 0.09)), _cylinder(7, 0.8, -0.7, 0.04, 0.15))
    )


@pytest.mark.parametrize('gap', [0.002, 0.0, -0.0008])
def test_touching_or_slightly_overlapping_neighbours_pass(gap: float) -> None:
    """Two boxes side by side along y; an overlap below 1 mm is tolerated."""
    a = _box(6, 0.8, -0.5, (0.05, 0.03, 0.09))
    b = _box(7, 0.8, -0.5 + 0.06 + gap, (0.05, 0.03, 0.09))
    validate_scene(_scene(a, b))


def test_overlap_beyond_the_tolerance_is_an_error_naming_both_objects() -> None:
    a = _box(6, 0.8, -0.5, (0.05, 0.03, 0.09))
    b = _box(7, 0.8, -0.5 + 0.06 - 2 * PENETRATION_TOLERANCE, (0.05, 0.03, 0.09))
    with pytest.raises(SceneError, match=r'scene.yaml:object 6: interpenetrates object 7 by more'):
        validate_scene(_scene(a, b), 'scene.yaml')


def test_a_rotated_box_overlapping_only_by_its_corner_is_found() -> None:
    """Axis-aligned footprints would not overlap here; the 45° box's corner reaches in.

    Box a spans x <= 0.85. Box b (half 0.03, yaw 45°) reaches 0.03·√2 = 0.0424 from its centre
    along x, so with its centre at x 0.888 the corner is at 0.8456 < 0.85: 4 mm deep.
    """
    a = _box(6, 0.8, -0.5, (0.05, 0.05, 0.09))
    b = _box(7, 0.888, -0.5, (0.03, 0.03, 0.09), yaw=math.pi / 4)
    assert objects_collide(a, b, margin=-PENETRATION_TOLERANCE)
    assert not objects_collide(a, b.moved_to(b.pose.with_position(0.895, -0.5, 0.86)))
    assert [(p.id, q.id) for p, q in overlapping_pairs((a, b))] == [(6, 7)]


def test_a_cylinder_and_box_collide_only_when_closer_than_the_radius() -> None:
    box = _box(6, 0.8, -0.5, (0.05, 0.05, 0.09))
    for distance, expected in ((0.05 + 0.03 - 0.003, True), (0.05 + 0.03 + 0.003, False)):
        cylinder = _cylinder(7, 0.8 + distance, -0.5, 0.03, 0.15)
        assert objects_collide(box, cylinder) is expected


def test_a_margin_demands_clearance() -> None:
    a = _box(6, 0.8, -0.5, (0.05, 0.03, 0.09))
    b = _box(7, 0.8, -0.5 + 0.06 + 0.01, (0.05, 0.03, 0.09))
    assert not objects_collide(a, b, margin=0.009)
    assert objects_collide(a, b, margin=0.011)


def test_front_overhang_is_allowed_but_not_a_centre_off_the_floor() -> None:
    overhang = _box(6, 0.49, -0.5, (0.05, 0.03, 0.09))
    assert containment_problem(overhang) == ''
    off = _box(6, 0.47, -0.5, (0.05, 0.03, 0.09))
    assert 'outside the shelf: centre' in containment_problem(off)


@pytest.mark.parametrize(
    ('x', 'y', 'wall'),
    [(0.8, -0.88, 'right wall'), (0.8, -0.12, 'left wall'), (1.06, -0.5, 'back wall')],
)
def test_crossing_a_wall_is_named(x: float, y: float, wall: str) -> None:
    obj = _box(6, x, y, (0.05, 0.03, 0.09))
    with pytest.raises(SceneError, match=f'object 6: outside the shelf: crosses the {wall}'):
        validate_scene(_scene(obj))


def test_an_object_too_tall_for_the_shelf_reaches_into_the_top() -> None:
    with pytest.raises(SceneError, match='reaches into the top board'):
        validate_scene(_scene(_box(6, 0.8, -0.5, (0.05, 0.03, 0.17))))


@pytest.mark.parametrize('dz', [0.003, -0.003])
def test_floating_or_sunk_objects_do_not_rest_on_the_floor(dz: float) -> None:
    obj = _box(6, 0.8, -0.5, (0.05, 0.03, 0.09))
    lifted = obj.moved_to(obj.pose.with_position(0.8, -0.5, obj.pose.position[2] + dz))
    with pytest.raises(SceneError, match='object 6: does not rest on the floor'):
        validate_scene(_scene(lifted))
    validate_scene(_scene(lifted), check_geometry=False)


def test_object_locations_prefix_errors() -> None:
    a = _box(6, 0.8, -0.5, (0.05, 0.03, 0.09))
    b = _box(7, 0.8, -0.48, (0.05, 0.03, 0.09))
    with pytest.raises(SceneError, match=r'^f.txt:line 9 object 6: interpenetrates'):
        validate_scene(_scene(a, b), 'f.txt', object_locations={6: 'line 9'})


def test_a_modified_shelf_is_rejected() -> None:
    floor, *rest = reference_shelf_parts()
    wider = replace(floor, half_extents=(0.35, 0.4, 0.02))
    scene = Scene((wider, *rest, _box(6, 0.8, -0.5, (0.05, 0.03, 0.09))), ooi_id=6)
    with pytest.raises(SceneError, match='object 1: shelf part differs from the reference floor'):
        validate_scene(scene)
    with pytest.raises(SceneError, match='shelf: a scene needs the 5 reference shelf parts'):
        validate_scene(Scene((*rest, _box(6, 0.8, -0.5, (0.05, 0.03, 0.09))), ooi_id=6))


def test_a_bad_pregrasp_is_rejected() -> None:
    scene = replace(
        _scene(_box(6, 0.8, -0.5, (0.05, 0.03, 0.09))), pregrasp=Pose((math.nan, 0, 0.85))
    )
    with pytest.raises(SceneError, match='pregrasp: the pre-grasp must be finite'):
        validate_scene(scene)
    tilted = replace(scene, pregrasp=Pose((0.6, -0.5, 0.85), (0.0, 0.0, 0.5, 0.5)))
    with pytest.raises(SceneError, match=r'pregrasp orientation: quaternion has norm 0\.707107'):
        validate_scene(tilted)


def test_moving_a_reference_object_into_a_neighbour_is_caught() -> None:
    scene = load_reference_scene(300000)
    neighbour = scene[12]
    x, y, _ = neighbour.pose.position
    moved = scene.with_poses({11: scene[11].pose.with_position(x, y, scene[11].pose.position[2])})
    with pytest.raises(SceneError, match='interpenetrates'):
        validate_scene(moved)
    validate_scene(scene)


def test_repeated_validation_reuses_its_fcl_objects() -> None:
    """python-fcl 0.7 leaks every CollisionObject it frees: validation must not build new ones."""
    from m4m_core.scene import validation

    scene = load_reference_scene('100013')
    validation.validate_scene(scene)
    pooled = dict(validation._POOL.objects)
    for _ in range(20):
        validation.validate_scene(scene)
    assert validation._POOL.objects.keys() == pooled.keys()
    assert all(validation._POOL.objects[k] is v for k, v in pooled.items())
