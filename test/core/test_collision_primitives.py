"""Tests of the primitive geometry: signed distances against FCL and sampling, sphere covers."""

from __future__ import annotations

import math

import fcl
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from m4m_core.collision.primitives import (
    PrimitiveSet,
    cover_box,
    cover_cylinder,
    fcl_geometry,
    fcl_transform_from_matrix,
)
from m4m_core.geometry import Pose
from m4m_core.scene.model import Shape

sizes = st.floats(0.01, 0.3)
coords = st.floats(-0.5, 0.5)
angles = st.floats(-math.pi, math.pi)


def _pose(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    return Pose.from_xyz_rpy(x, y, z, roll, pitch, yaw).matrix()


def _fcl_distance(
    shape: Shape,
    half: tuple[float, float, float],
    matrix: np.ndarray,
    centre: np.ndarray,
    radius: float,
) -> float:
    primitive = fcl.CollisionObject(fcl_geometry(shape, half), fcl_transform_from_matrix(matrix))
    sphere = fcl.CollisionObject(fcl.Sphere(radius), fcl.Transform(centre))
    request = fcl.DistanceRequest(enable_signed_distance=True)
    return float(fcl.distance(primitive, sphere, request, fcl.DistanceResult()))


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    shape=st.sampled_from([Shape.BOX, Shape.CYLINDER]),
    hx=sizes,
    hy=sizes,
    hz=sizes,
    pose=st.tuples(coords, coords, coords, angles, angles, angles),
    centre=st.tuples(coords, coords, coords),
    radius=st.floats(0.005, 0.1),
)
def test_sphere_distance_matches_fcl_when_apart(
    shape: Shape,
    hx: float,
    hy: float,
    hz: float,
    pose: tuple[float, float, float, float, float, float],
    centre: tuple[float, float, float],
    radius: float,
) -> None:
    half = (hx, hx if shape is Shape.CYLINDER else hy, hz)
    matrix = _pose(*pose)
    members = PrimitiveSet.from_primitives([(7, shape, matrix, half)])
    ours = float(members.sphere_distances(np.array(centre), np.array(radius))[0])
    if ours < 1e-3:  # FCL's penetration depth is not exact: compare separated pairs only
        return
    theirs = _fcl_distance(shape, half, matrix, np.array(centre), radius)
    # FCL's GJK stops early and its estimate is an upper bound of the distance; the analytic
    # value is exact. A CI run found FCL 0.88 mm above it for a cylinder of radius 0.147 m
    # (ours 0.061998 m, checked by sampling the cylinder's surface densely), so 1 mm is allowed.
    assert theirs - 1e-3 <= ours <= theirs + 1e-9


def _box_surface_samples(half: np.ndarray, per_side: int = 40) -> np.ndarray:
    u = np.linspace(-1.0, 1.0, per_side)
    a, b = np.meshgrid(u, u, indexing='ij')
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            pts = np.zeros((a.size, 3))
            others = [i for i in range(3) if i != axis]
            pts[:, axis] = sign
            pts[:, others[0]] = a.ravel()
            pts[:, others[1]] = b.ravel()
            faces.append(pts * half)
    return np.concatenate(faces)


def _cylinder_surface_samples(radius: float, half_length: float, n: int = 60) -> np.ndarray:
    theta = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    z = np.linspace(-half_length, half_length, n)
    t, zz = np.meshgrid(theta, z, indexing='ij')
    side = np.stack((radius * np.cos(t.ravel()), radius * np.sin(t.ravel()), zz.ravel()), axis=1)
    rho = np.linspace(0.0, radius, n // 2)
    rr, tt = np.meshgrid(rho, theta, indexing='ij')
    cap = np.stack((rr.ravel() * np.cos(tt.ravel()), rr.ravel() * np.sin(tt.ravel())), axis=1)
    caps = [np.column_stack((cap, np.full(cap.shape[0], s * half_length))) for s in (-1, 1)]
    return np.concatenate([side, *caps])


def _inside(shape: Shape, half: np.ndarray, local: np.ndarray) -> np.ndarray:
    if shape is Shape.BOX:
        inside: np.ndarray = np.all(np.abs(local) <= half, axis=-1)
    else:
        inside = (np.hypot(local[:, 0], local[:, 1]) <= half[0]) & (np.abs(local[:, 2]) <= half[2])
    return inside


@settings(max_examples=60, deadline=None)
@given(
    shape=st.sampled_from([Shape.BOX, Shape.CYLINDER]),
    hx=sizes,
    hy=sizes,
    hz=sizes,
    pose=st.tuples(coords, coords, coords, angles, angles, angles),
    point=st.tuples(coords, coords, coords),
)
def test_point_distance_matches_surface_sampling(
    shape: Shape,
    hx: float,
    hy: float,
    hz: float,
    pose: tuple[float, float, float, float, float, float],
    point: tuple[float, float, float],
) -> None:
    half = np.array((hx, hx if shape is Shape.CYLINDER else hy, hz))
    matrix = _pose(*pose)
    members = PrimitiveSet.from_primitives([(1, shape, matrix, tuple(half))])
    p = np.array(point)
    ours = float(members.point_distances(p)[0])
    if shape is Shape.BOX:
        surface = _box_surface_samples(half)
        spacing = float(np.max(2.0 * half / 39)) * math.sqrt(2.0)
    else:
        surface = _cylinder_surface_samples(half[0], half[2])
        spacing = max(2.0 * math.pi * half[0] / 60, 2.0 * half[2] / 59, half[0] / 29) * 1.5
    world = surface @ matrix[:3, :3].T + matrix[:3, 3]
    nearest = float(np.linalg.norm(world - p, axis=1).min())
    local = (p - matrix[:3, 3]) @ matrix[:3, :3]
    sign = -1.0 if _inside(shape, half, local[None, :])[0] else 1.0
    # The sampled surface distance bounds |d| from above, within the sample spacing.
    assert abs(ours) <= nearest + 1e-9
    assert abs(ours) >= nearest - spacing
    assert math.copysign(1.0, ours) == sign or abs(ours) < 1e-9


def test_rotated_set_reports_members_in_id_order() -> None:
    wall = (3, Shape.BOX, np.eye(4), (0.1, 0.1, 0.1))
    can = (9, Shape.CYLINDER, _pose(1.0, 0.0, 0.0, 0.0, math.pi / 2, 0.0), (0.05, 0.05, 0.2))
    members = PrimitiveSet.from_primitives([wall, can])
    d = members.sphere_distances(np.array([[0.5, 0.0, 0.0], [1.0, 0.0, 0.15]]), np.array(0.01))
    assert list(members.ids) == [3, 9]
    assert d[0] == pytest.approx([0.39, 0.5 - 0.2 - 0.01])
    # The can lies along world x (rotated about y), so a point 0.15 above its axis is 0.1 out.
    assert d[1] == pytest.approx([math.hypot(0.9, 0.05) - 0.01, 0.15 - 0.05 - 0.01])


def _random_points_in(
    shape: Shape, half: np.ndarray, count: int, rng: np.random.Generator
) -> np.ndarray:
    points: np.ndarray = rng.uniform(-half, half, size=(count * 2, 3))
    kept: np.ndarray = points[_inside(shape, half, points)][:count]
    return kept


@settings(max_examples=40, deadline=None)
@given(
    shape=st.sampled_from([Shape.BOX, Shape.CYLINDER]),
    hx=st.floats(0.005, 0.35),
    hy=st.floats(0.005, 0.35),
    hz=st.floats(0.005, 0.35),
    tolerance=st.floats(0.005, 0.05),
    seed=st.integers(0, 2**32 - 1),
)
def test_covers_contain_the_primitive(
    shape: Shape, hx: float, hy: float, hz: float, tolerance: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    half = np.array((hx, hx if shape is Shape.CYLINDER else hy, hz))
    if shape is Shape.BOX:
        cover = cover_box(tuple(half), tolerance)
    else:
        cover = cover_cylinder(half[0], half[2], tolerance)
    surface = (
        _box_surface_samples(half, 15)
        if shape is Shape.BOX
        else _cylinder_surface_samples(half[0], half[2], 24)
    )
    points = np.concatenate([surface, _random_points_in(shape, half, 500, rng)])
    gaps = np.linalg.norm(points[:, None, :] - cover.centres[None], axis=-1) - cover.radii
    assert np.all(gaps.min(axis=1) <= 1e-12)
    # The reported overshoot is how far the union reaches beyond the primitive.
    directions = rng.normal(size=(400, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    reach = cover.centres[:, None, :] + cover.radii[:, None, None] * directions
    members = PrimitiveSet.from_primitives([(0, shape, np.eye(4), tuple(half))])
    beyond = members.point_distances(reach.reshape(-1, 3))[:, 0].max()
    assert beyond <= cover.overshoot + 1e-5


def test_cover_meets_tolerance_with_few_spheres_for_a_finger_box() -> None:
    finger = np.array((0.052, 0.0275, 0.0275))
    cover = cover_box(tuple(finger), 0.012)
    assert cover.overshoot <= 0.012
    # Fewer than a 1 cm grid would use, more than one sphere.
    assert 1 < cover.radii.size < 6 * 3 * 3


@pytest.mark.parametrize(('half', 'tolerance'), [((0.1, -0.1, 0.1), 0.01), ((0.1, 0.1, 0.1), 0.0)])
def test_cover_box_rejects_bad_requests(
    half: tuple[float, float, float], tolerance: float
) -> None:
    with pytest.raises(ValueError, match='bad box cover request'):
        cover_box(half, tolerance)


def test_cover_cylinder_rejects_bad_requests() -> None:
    with pytest.raises(ValueError, match='bad cylinder cover request'):
        cover_cylinder(0.0, 0.1, 0.01)
