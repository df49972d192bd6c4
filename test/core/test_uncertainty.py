"""The uncertainty model: seeded, valid perturbed scenes, with the documented spread."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from m4m_core.cli.main import main
from m4m_core.errors import OptionsError
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind
from m4m_core.scene.validation import validate_scene
from m4m_core.sim.uncertainty import UncertaintyOptions, perturb_scene, perturbed_worlds

PROBLEMS = ['100000', '200001', '300004', '300013', '300019']


@pytest.mark.parametrize('problem', PROBLEMS)
def test_perturbed_worlds_are_valid_scenes_with_the_same_objects(problem: str) -> None:
    scene = load_reference_scene(problem)
    for world in perturbed_worlds(scene, UncertaintyOptions(), 0, 4):
        validate_scene(world)
        assert [o.id for o in world.objects] == [o.id for o in scene.objects]
        assert world.ooi_id == scene.ooi_id and world.pregrasp == scene.pregrasp
        for before, after in zip(scene.objects, world.objects, strict=True):
            assert after.shape is before.shape and after.half_extents == before.half_extents
            if before.kind is ObjectKind.SHELF:
                assert after == before
                continue
            assert after.pose.position[2] == before.pose.position[2]  # still on the floor
            assert math.dist(after.pose.position, before.pose.position) < 0.03


def test_the_same_seed_gives_the_same_worlds_and_world_k_does_not_depend_on_the_count() -> None:
    scene = load_reference_scene('300004')
    three = perturbed_worlds(scene, UncertaintyOptions(), 7, 3)
    assert perturbed_worlds(scene, UncertaintyOptions(), 7, 3) == three
    assert perturbed_worlds(scene, UncertaintyOptions(), 7, 5)[:3] == three
    assert perturbed_worlds(scene, UncertaintyOptions(), 8, 3) != three
    assert len(set(three)) == 3


def test_the_draws_follow_the_model() -> None:
    scene = load_reference_scene('000010')  # level 0: objects far apart, nothing is redrawn
    options = UncertaintyOptions(position_sigma=0.004, yaw_sigma=0.05)
    dx, dyaw, mass, friction = [], [], [], []
    for k in range(200):
        world = perturb_scene(scene, options, np.random.default_rng(k))
        for before, after in zip(scene.objects, world.objects, strict=True):
            if before.kind is ObjectKind.SHELF:
                continue
            dx.append(after.pose.position[0] - before.pose.position[0])
            turn = before.pose.rotation().T @ after.pose.rotation()
            dyaw.append(math.atan2(turn[1, 0], turn[0, 0]))
            assert turn[2, 2] == pytest.approx(1.0)  # about the object's own z axis only
            mass.append(after.mass / before.mass)
            friction.append(after.friction / before.friction)
    assert np.mean(dx) == pytest.approx(0.0, abs=0.0006)
    assert np.std(dx) == pytest.approx(0.004, rel=0.1)
    assert np.std(dyaw) == pytest.approx(0.05, rel=0.1)
    assert 0.7 <= min(mass) < 0.72 and 1.28 < max(mass) <= 1.3
    assert 0.8 <= min(friction) < 0.82 and 1.18 < max(friction) <= 1.2


def test_an_object_with_no_room_keeps_its_nominal_pose() -> None:
    scene = load_reference_scene('300004')
    huge = UncertaintyOptions(position_sigma=0.05, max_redraws=1)
    world = perturb_scene(scene, huge, np.random.default_rng(0))
    validate_scene(world)
    kept = [
        o.id
        for o, w in zip(scene.objects, world.objects, strict=True)
        if o.kind is not ObjectKind.SHELF and o.pose == w.pose
    ]
    assert kept  # 5 cm draws cannot all fit in a cluttered shelf


@pytest.mark.parametrize(
    ('field', 'value', 'text'),
    [
        ('position_sigma', -0.001, r'position_sigma must be in \[0(\.0)?, 0\.05\] m'),
        ('position_sigma', math.nan, 'position_sigma'),
        ('yaw_sigma', 1.0, r'yaw_sigma must be in \[0(\.0)?, 0\.5\] rad'),
        ('mass_scale', (0.0, 1.0), 'mass_scale'),
        ('mass_scale', (1.3, 0.7), 'low <= high'),
        ('friction_scale', (0.8,), 'friction_scale'),
        ('max_redraws', 0, r'max_redraws must be in \[1, 1000\], got 0'),
    ],
)
def test_bad_uncertainty_options_are_refused_naming_the_field(
    field: str, value: object, text: str
) -> None:
    with pytest.raises(OptionsError, match=text):
        UncertaintyOptions(**{field: value})  # type: ignore[arg-type]  # deliberately bad values


@pytest.mark.parametrize(
    ('flag', 'value', 'text'),
    [
        ('--robust-worlds', '17', 'robust_worlds must be in [0, 16]'),
        ('--robust-min-fraction', '0', 'robust_min_fraction must be in (0, 1]'),
        ('--position-sigma', 'nan', 'position_sigma must be a number'),
        ('--yaw-sigma', '-1', 'yaw_sigma must be in [0'),
    ],
)
def test_bad_robust_options_exit_with_code_2_naming_the_field(
    flag: str, value: str, text: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'plan.json'
    assert main(['plan', '000010', flag, value, '--out', str(out)]) == 2
    assert text in capsys.readouterr().err
    assert not out.exists()
