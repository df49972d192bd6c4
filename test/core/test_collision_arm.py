"""Tests of the arm collision checkers: the sphere model is conservative w.r.t. the exact one."""

from __future__ import annotations

import numpy as np
import pytest

from m4m_core.collision.arm_exact import ExactArmChecker
from m4m_core.collision.arm_spheres import ArmSphereModel, SphereModelOptions
from m4m_core.collision.arm_world import (
    ROBOT_BODY_ID,
    VIRTUAL_TABLE_ID,
    ArmCollisionOptions,
    Attachment,
)
from m4m_core.geometry import Pose
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import ARM_LIMITS, GRASP_FRAME, HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene

ARM = default_arm()
LOWER = np.array([max(limit.soft_lower, -np.pi) for limit in ARM_LIMITS])
UPPER = np.array([min(limit.soft_upper, np.pi) for limit in ARM_LIMITS])
SHELF_INTERIOR = (np.array([0.45, -0.92, 0.77]), np.array([1.10, -0.08, 1.10]))
SHELF_FRONT = (np.array([0.20, -0.95, 0.70]), np.array([0.60, -0.05, 1.20]))


def _grasp_inside(
    rng: np.random.Generator, count: int, box: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """Uniform configurations whose grasp frame lies in a box (rejection sampling)."""
    kept: list[np.ndarray] = []
    while sum(k.shape[0] for k in kept) < count:
        q = rng.uniform(LOWER, UPPER, size=(20000, 7))
        p = ARM.fk(q)[:, :3, 3]
        kept.append(q[np.all((p > box[0]) & (p < box[1]), axis=1)])
    return np.concatenate(kept)[:count]


def _test_configurations(rng: np.random.Generator, count: int) -> np.ndarray:
    """Half uniform within soft limits, half with the gripper in or just in front of the shelf."""
    quarter = count // 4
    return np.concatenate(
        [
            rng.uniform(LOWER, UPPER, size=(count - 2 * quarter, 7)),
            _grasp_inside(rng, quarter, SHELF_INTERIOR),
            _grasp_inside(rng, quarter, SHELF_FRONT),
        ]
    )


@pytest.mark.parametrize('scene_id', [42, 100007, 200050, 300099])
def test_sphere_model_never_calls_an_exact_collision_free(scene_id: int) -> None:
    # 4 scenes x 2500 = 10,000 random configurations in all.
    scene = load_reference_scene(scene_id)
    q = _test_configurations(np.random.default_rng(scene_id), 2500)
    exact = ExactArmChecker(scene).in_collision(q)
    spheres = ArmSphereModel(scene).in_collision(q)
    assert not np.any(exact & ~spheres), np.nonzero(exact & ~spheres)[0][:5]
    # The sample exercises both outcomes, and the model is not uselessly conservative.
    assert 0.1 < exact.mean() < 0.95
    false_alarms = (spheres & ~exact).sum() / (~exact).sum()
    assert false_alarms < 0.25


def test_sphere_model_reports_every_object_the_exact_check_hits() -> None:
    scene = load_reference_scene(300000)
    exact, spheres = ExactArmChecker(scene), ArmSphereModel(scene)
    q = _grasp_inside(np.random.default_rng(5), 150, SHELF_INTERIOR)
    hit_any = 0
    for config in q:
        truth = exact.colliding_objects(config)
        hit_any += bool(truth)
        assert truth <= spheres.colliding_objects(config)
    assert hit_any > 50
    # Among the hits there are scene objects besides the shelf parts.
    assert any(
        exact.colliding_objects(c) - {o.id for o in scene.shelf_parts} - {ROBOT_BODY_ID} for c in q
    )


def test_spheres_contain_the_moving_primitives() -> None:
    scene = load_reference_scene(0)
    model = ArmSphereModel(scene)
    rng = np.random.default_rng(11)
    q = rng.uniform(LOWER, UPPER, size=(5, 7))
    centres = model.sphere_centres(q)
    assert centres.shape == (5, model.sphere_count, 3)
    assert model.radii.shape == (model.sphere_count,)
    transforms = ARM.link_transforms(q)
    for primitive in ARM.collision_primitives():
        if not primitive.moves_with_arm:
            continue
        if primitive.kind == 'box':
            half = np.array(primitive.size) / 2.0
            local = rng.uniform(-half, half, size=(300, 3))
        else:
            radius, length = primitive.size
            r = radius * np.sqrt(rng.uniform(0, 1, 300))
            t = rng.uniform(0, 2 * np.pi, 300)
            local = np.column_stack(
                (r * np.cos(t), r * np.sin(t), rng.uniform(-length / 2, length / 2, 300))
            )
        for n in range(q.shape[0]):
            placed = transforms[primitive.link][n] @ primitive.origin
            world = local @ placed[:3, :3].T + placed[:3, 3]
            gaps = np.linalg.norm(world[:, None] - centres[n][None], axis=-1) - model.radii
            assert np.all(gaps.min(axis=1) <= 1e-9), primitive.link


def test_home_is_free_and_padding_matches_clearance() -> None:
    scene = load_reference_scene(100000)
    home = np.array(HOME_ARM_POSITIONS)
    for checker in (ArmSphereModel(scene), ExactArmChecker(scene)):
        assert not checker.in_collision(home[None])[0]
        assert checker.colliding_objects(home) == frozenset()
    model = ArmSphereModel(scene)
    q = _grasp_inside(np.random.default_rng(2), 200, SHELF_FRONT)
    clearance = model.clearance(q)
    padded = ArmSphereModel(scene, ArmCollisionOptions(padding=0.03)).in_collision(q)
    np.testing.assert_array_equal(padded, clearance < 0.03)
    assert np.any(padded & (clearance > 0.0))


def test_exact_padding_grows_the_collision_set() -> None:
    scene = load_reference_scene(100000)
    q = _grasp_inside(np.random.default_rng(8), 300, SHELF_FRONT)
    plain = ExactArmChecker(scene).in_collision(q)
    padded_exact = ExactArmChecker(scene, ArmCollisionOptions(padding=0.02)).in_collision(q)
    padded_spheres = ArmSphereModel(scene, ArmCollisionOptions(padding=0.02)).in_collision(q)
    assert np.all(padded_exact >= plain)
    assert padded_exact.sum() > plain.sum()
    assert not np.any(padded_exact & ~padded_spheres)


def test_virtual_table_is_an_optional_obstacle() -> None:
    scene = load_reference_scene(0)
    shelf_and_table_free = ArmCollisionOptions(object_ids=frozenset(), virtual_table=True)
    nothing = ArmCollisionOptions(
        object_ids=frozenset(), virtual_table=False, self_collision=False
    )
    q = _grasp_inside(
        np.random.default_rng(4), 400, (np.array([0.2, -0.9, 0.6]), np.array([0.5, -0.1, 0.8]))
    )
    with_table = ExactArmChecker(scene, shelf_and_table_free)
    without = ExactArmChecker(scene, nothing)
    table_hits = [c for c in q if VIRTUAL_TABLE_ID in with_table.colliding_objects(c)]
    assert len(table_hits) > 10
    assert not np.any(without.in_collision(np.array(table_hits)))
    assert np.all(ArmSphereModel(scene, shelf_and_table_free).in_collision(np.array(table_hits)))


def test_self_collision_with_the_torso_is_found_by_both() -> None:
    scene = load_reference_scene(0)
    only_robot = ArmCollisionOptions(object_ids=frozenset(), virtual_table=False)
    exact = ExactArmChecker(scene, only_robot)
    spheres = ArmSphereModel(scene, only_robot)
    q = np.random.default_rng(6).uniform(LOWER, UPPER, size=(3000, 7))
    hits = exact.in_collision(q)
    assert hits.sum() > 30
    assert np.all(spheres.in_collision(q[hits]))
    assert exact.colliding_objects(q[np.nonzero(hits)[0][0]]) == frozenset({ROBOT_BODY_ID})


def test_attached_object_is_checked_but_not_against_itself() -> None:
    scene = load_reference_scene(100000)
    ooi = scene.ooi
    home = np.array(HOME_ARM_POSITIONS)
    grasp = Pose.from_matrix(ARM.fk(home, GRASP_FRAME))
    # Carry the OoI 10 cm ahead of the grasp frame at home: free of the shelf there.
    held = Attachment(ooi, GRASP_FRAME, Pose((0.1, 0.0, 0.0)))
    options = ArmCollisionOptions(attached=held)
    for checker in (ExactArmChecker(scene, options), ArmSphereModel(scene, options)):
        assert ooi.id not in checker.colliding_objects(home)
    # Held where an immovable obstacle stands, it collides with that obstacle.
    obstacle = scene.obstacles[0]
    overlapping = Attachment.from_grasp(ooi.moved_to(obstacle.pose), grasp)
    assert overlapping.object.id == ooi.id
    options = ArmCollisionOptions(attached=overlapping)
    exact_hits = ExactArmChecker(scene, options).colliding_objects(home)
    sphere_model = ArmSphereModel(scene, options)
    assert obstacle.id in exact_hits
    assert exact_hits <= sphere_model.colliding_objects(home)
    assert sphere_model.sphere_count > ArmSphereModel(scene).sphere_count


@pytest.mark.parametrize(
    ('field', 'value', 'message'),
    [('padding', -0.01, 'padding'), ('torso', 0.5, 'torso'), ('finger_angle', 1.0, 'finger')],
)
def test_bad_options_are_rejected(field: str, value: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ArmCollisionOptions(**{field: value})  # type: ignore[arg-type]  # a deliberately invalid value, of any type


def test_bad_sphere_options_and_ids_are_rejected() -> None:
    with pytest.raises(ValueError, match='fine_tolerance'):
        SphereModelOptions(fine_tolerance=0.0)
    scene = load_reference_scene(0)
    with pytest.raises(KeyError, match=r'\[4242\]'):
        ArmSphereModel(scene, ArmCollisionOptions(object_ids=frozenset({4242})))
    with pytest.raises(ValueError, match=r'shape \(N, 7\)'):
        ExactArmChecker(scene).in_collision(np.zeros(7))
