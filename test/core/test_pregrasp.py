"""The pre-grasp derived for a scene without one: deterministic, clear, reachable, used by M4M."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from m4m_core.scene.generator import GeneratorOptions, IKPregraspCheck, gripper_is_clear
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.pregrasp import (
    DISTANCE,
    SHOULDER_XY,
    YAW_STEP,
    candidate_yaws,
    derive_pregrasp,
    with_pregrasp,
)

PROBLEMS = ['100000', '100013', '200001', '300004', '300013']


@pytest.mark.parametrize('problem', PROBLEMS)
def test_the_derived_pregrasp_points_at_the_ooi_clear_and_reachable(problem: str) -> None:
    scene = dataclasses.replace(load_reference_scene(problem), pregrasp=None)
    pose = derive_pregrasp(scene)
    assert pose is not None
    ox, oy, oz = scene.ooi.pose.position
    x, y, z = pose.position
    assert math.hypot(ox - x, oy - y) == pytest.approx(DISTANCE)
    assert z == pytest.approx(oz)
    approach = pose.rotation()[:, 0]
    assert approach[2] == pytest.approx(0.0, abs=1e-12)  # level
    assert math.atan2(oy - y, ox - x) == pytest.approx(math.atan2(approach[1], approach[0]))
    assert gripper_is_clear(scene, pose)
    assert IKPregraspCheck(np.random.default_rng(5))(scene, pose)
    assert derive_pregrasp(scene) == pose  # deterministic


def test_yaws_start_toward_the_shoulder_and_stay_in_range() -> None:
    scene = load_reference_scene('300004')
    yaws = candidate_yaws(scene)
    low, high = GeneratorOptions().pregrasp_yaw
    ox, oy, _ = scene.ooi.pose.position
    assert yaws[0] == pytest.approx(math.atan2(oy - SHOULDER_XY[1], ox - SHOULDER_XY[0]))
    assert all(low <= yaw <= high for yaw in yaws)
    distances = [abs(yaw - yaws[0]) for yaw in yaws]
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(distances))  # outwards
    assert len(set(np.round(yaws, 9))) == len(yaws)
    assert min(abs(a - b) for a in yaws for b in yaws if a != b) == pytest.approx(YAW_STEP)


def test_a_published_pregrasp_is_kept() -> None:
    scene = load_reference_scene('300004')
    assert with_pregrasp(scene) is scene
    derived = with_pregrasp(dataclasses.replace(scene, pregrasp=None))
    assert derived.pregrasp == derive_pregrasp(scene)


def test_an_ooi_walled_in_by_immovables_has_no_derived_pregrasp() -> None:
    scene = load_reference_scene('000010')
    ooi = scene.ooi
    ox, oy, oz = ooi.pose.position
    # A ring of immovable boxes around the OoI, 12 cm from its centre: no gripper box fits.
    walls = []
    next_id = max(o.id for o in scene.objects) + 1
    for k in range(12):
        angle = 2 * math.pi * k / 12
        pose = dataclasses.replace(
            ooi.pose, position=(ox + 0.12 * math.cos(angle), oy + 0.12 * math.sin(angle), oz)
        )
        walls.append(
            dataclasses.replace(ooi, id=next_id + k, pose=pose, half_extents=(0.03, 0.03, 0.09))
        )
    walled = dataclasses.replace(scene, objects=(*scene.objects, *walls), pregrasp=None)
    assert derive_pregrasp(walled) is None
    assert with_pregrasp(walled).pregrasp is None
