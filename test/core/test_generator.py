"""The random scene generator: determinism, counts, sizes, placement and pre-grasps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from m4m_core.geometry import Pose
from m4m_core.scene import ObjectKind, Scene, SceneError, SceneObject, Shape
from m4m_core.scene.generator import (
    GeneratorOptions,
    IKPregraspCheck,
    generate_scene,
    gripper_is_clear,
)
from m4m_core.scene.library import REFERENCE_LEVELS, load_reference_scene, reference_scene_ids
from m4m_core.scene.validation import validate_scene

FLOOR = 0.77


def _accept_all(scene: Scene, pregrasp: Pose) -> bool:
    return True


@pytest.fixture(scope='module')
def scenes() -> list[Scene]:
    """Twelve scenes per level, pre-grasps checked for clearance only (fast)."""
    return [
        generate_scene(level, np.random.default_rng(seed), pregrasp_check=_accept_all)
        for level in REFERENCE_LEVELS
        for seed in range(12)
    ]


def _outline(obj: SceneObject) -> np.ndarray:
    """Footprint polygon (cylinders: a circumscribed 90-gon, 0.05 mm from the circle)."""
    x, y, _ = obj.pose.position
    yaw = obj.pose.yaw
    if obj.shape is Shape.CYLINDER:
        n = 90
        r = obj.half_extents[0] / math.cos(math.pi / n)
        angles = np.arange(n) * 2 * math.pi / n
        return np.column_stack([x + r * np.cos(angles), y + r * np.sin(angles)])
    hx, hy, _ = obj.half_extents
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.asarray(local @ np.array([[c, s], [-s, c]]) + np.array([x, y]), dtype=float)


def _separated(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex polygons (independent of fcl)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.column_stack([-edges[:, 1], edges[:, 0]]):
            pa, pb = a @ (nx, ny), b @ (nx, ny)
            if pa.max() < pb.min() or pb.max() < pa.min():
                return True
    return False


def test_the_same_seed_gives_the_same_scene_with_the_default_ik_check() -> None:
    first = generate_scene(5, np.random.default_rng(7))
    again = generate_scene(5, np.random.default_rng(7))
    assert first == again
    assert generate_scene(5, np.random.default_rng(8)) != first


def test_different_seeds_give_different_scenes(scenes: list[Scene]) -> None:
    poses = {
        tuple(o.pose.position for o in s.objects if o.kind is not ObjectKind.SHELF) for s in scenes
    }
    assert len(poses) == len(scenes)


def test_counts_per_level(scenes: list[Scene]) -> None:
    for scene in scenes:
        assert len(scene.immovables) == 5
        assert len(scene.shelf_parts) == 5
        assert scene.ooi.kind is ObjectKind.IMMOVABLE
        ids = [o.id for o in scene.objects]
        assert ids == list(range(1, 11 + scene.level))
    assert sorted({s.level for s in scenes}) == list(REFERENCE_LEVELS)


def test_a_seed_gives_the_same_immovables_at_every_level(scenes: list[Scene]) -> None:
    by_seed: dict[int, set[tuple[SceneObject, ...]]] = {}
    for index, scene in enumerate(scenes):
        by_seed.setdefault(index % 12, set()).add(scene.immovables)
    assert all(len(variants) == 1 for variants in by_seed.values())


def test_sizes_masses_and_friction_follow_the_reference_ranges(scenes: list[Scene]) -> None:
    objects = [o for s in scenes for o in s.objects if o.kind is not ObjectKind.SHELF]
    for obj in objects:
        hx, hy, hz = obj.half_extents
        assert 0.03 <= hx <= 0.08
        assert 0.03 <= hy <= 0.08
        if obj.shape is Shape.BOX:
            assert 0.09 <= hz <= 0.16
        else:
            assert hx == hy
            assert 0.15 <= 2 * hz <= 0.2
        assert 0.01 <= obj.mass < 0.5
        assert 0.8 <= obj.friction <= 1.2
    cylinders = sum(o.shape is Shape.CYLINDER for o in objects)
    assert 0.4 < cylinders / len(objects) < 0.75


def test_every_object_stands_upright_on_the_floor_inside_the_shelf(scenes: list[Scene]) -> None:
    for scene in scenes:
        for obj in scene.objects:
            if obj.kind is ObjectKind.SHELF:
                continue
            assert obj.pose.position[2] - obj.half_extents[2] == pytest.approx(FLOOR, abs=1e-12)
            assert obj.pose.rotation()[:, 2] == pytest.approx([0, 0, 1], abs=1e-12)
            x, y, _ = obj.pose.position
            assert 0.48 <= x <= 1.08
            assert -0.9 <= y <= -0.1
            outline = _outline(obj)
            assert outline[:, 1].min() >= -0.9 - 1e-3
            assert outline[:, 1].max() <= -0.1 + 1e-3
            assert outline[:, 0].max() <= 1.08 + 1e-3


def test_no_two_objects_overlap(scenes: list[Scene]) -> None:
    for scene in scenes:
        objects = [o for o in scene.objects if o.kind is not ObjectKind.SHELF]
        outlines = [_outline(o) for o in objects]
        for i in range(len(objects)):
            for j in range(i + 1, len(objects)):
                assert _separated(outlines[i], outlines[j]), (
                    scene.name,
                    objects[i].id,
                    objects[j].id,
                )


def test_generated_scenes_pass_validation(scenes: list[Scene]) -> None:
    for scene in scenes:
        validate_scene(scene)


def test_pregrasps_are_7_5_to_12_5_cm_away_pointing_at_the_ooi(scenes: list[Scene]) -> None:
    for scene in scenes:
        assert scene.pregrasp is not None
        gx, gy, gz = scene.pregrasp.position
        ox, oy, oz = scene.ooi.pose.position
        assert 0.075 <= math.hypot(ox - gx, oy - gy) <= 0.125
        roll, pitch, yaw = scene.pregrasp.rpy
        assert roll == pytest.approx(0, abs=1e-12)
        assert pitch == pytest.approx(0, abs=1e-12)
        assert math.radians(-70) <= yaw <= math.radians(80)
        assert yaw == pytest.approx(math.atan2(oy - gy, ox - gx), abs=1e-9)
        assert gz == oz
        assert gripper_is_clear(scene, scene.pregrasp)


def test_the_clearance_test_accepts_all_published_pregrasps() -> None:
    """Calibration: the reference scenes' pre-grasps are clear of the shelf and immovables."""
    for level in REFERENCE_LEVELS:
        for scene_id in reference_scene_ids(level):
            scene = load_reference_scene(scene_id)
            assert scene.pregrasp is not None
            assert gripper_is_clear(scene, scene.pregrasp), scene_id


def test_the_clearance_test_rejects_a_gripper_inside_an_obstacle() -> None:
    scene = load_reference_scene(300000)
    obstacle = scene.obstacles[0]
    x, y, z = obstacle.pose.position
    assert not gripper_is_clear(scene, Pose.from_xyz_rpy(x + 0.05, y, z))


def test_default_ik_check_reaches_the_generated_pregrasp() -> None:
    scene = generate_scene(10, np.random.default_rng(11))
    assert scene.pregrasp is not None
    check = IKPregraspCheck(np.random.default_rng(0))
    assert check(scene, scene.pregrasp)
    assert not check(scene, scene.pregrasp.with_position(2.0, -0.5, 0.85))


def test_the_injected_check_decides_and_sees_the_candidate_ooi() -> None:
    seen: list[tuple[int, int]] = []

    def only_the_third(scene: Scene, pregrasp: Pose) -> bool:
        seen.append((scene.ooi_id, scene.level))
        return scene.ooi_id == 8

    scene = generate_scene(5, np.random.default_rng(3), pregrasp_check=only_the_third)
    assert scene.ooi_id == 8
    assert {ooi for ooi, _ in seen} == {6, 7, 8}
    assert all(level == 0 for _, level in seen)  # movables come after the pre-grasp


def test_giving_up_is_a_scene_error() -> None:
    options = GeneratorOptions(scene_attempts=2, pregrasp_samples=2)
    with pytest.raises(SceneError, match='no valid scene with 5 movables after 2 attempts'):
        generate_scene(
            5, np.random.default_rng(0), options, pregrasp_check=lambda scene, pose: False
        )


@pytest.mark.parametrize(
    'changes',
    [
        {'immovables': 0},
        {'min_half_size': 0.0},
        {'min_half_size': 0.1},
        {'min_mass': 0.0},
        {'friction_range': (1.2, 0.8)},
        {'pregrasp_distance': (0.0, 0.1)},
        {'object_clearance': -0.001},
        {'max_height': math.nan},
    ],
)
def test_bad_options_are_rejected(changes: dict[str, object]) -> None:
    with pytest.raises(ValueError, match='GeneratorOptions'):
        GeneratorOptions(**changes)  # type: ignore[arg-type]  # deliberately invalid values, of any type


def test_a_negative_level_is_rejected() -> None:
    with pytest.raises(ValueError, match='level'):
        generate_scene(-1, np.random.default_rng(0))
