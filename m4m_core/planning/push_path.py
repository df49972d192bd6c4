"""The push line of PlanPush (paper §IV-B, Fig. 3): object-path corners and push points.

The object's MAPF path is shortcut against the immovable world into straight segments with
corners x^1 = start, ..., x^n = end; the ray from x^1 opposite the first segment leaves the
object's axis-aligned bounding box at x^aabb; the push points x_push^i ~ N(x^i, σ² I) follow,
with x_push^0 at x^aabb moved a stand-off further back, all at one height above the shelf floor.
Positions are in metres in the planning frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.primitives import point_signed_distance
from m4m_core.planning.push_ports import ObjectCollision
from m4m_core.scene.model import Scene
from m4m_core.scene.shelf import FLOOR_TOP_Z

if TYPE_CHECKING:
    from m4m_core.planning.push import PushOptions

XY = tuple[float, float]
"""A position (x, y) in the planning frame, metres."""


def deduplicate_path(path: Sequence[XY]) -> tuple[XY, ...]:
    """The path without consecutive repeats (MAPF wait actions), as float pairs in metres."""
    out: list[XY] = []
    for x, y in path:
        point = (float(x), float(y))
        if not out or math.dist(out[-1], point) > 1e-9:
            out.append(point)
    return tuple(out)


def shortcut_path(
    scene: Scene,
    object_id: int,
    path: Sequence[XY],
    object_collision: ObjectCollision,
    resolution: float,
) -> tuple[XY, ...]:
    """Shortcut an object path into straight segments that avoid the immovable world (§IV-B).

    Greedy: from the current corner, jump to the furthest later path point whose straight segment
    is free for the object (checked every ``resolution`` metres, orientation and height kept);
    consecutive path points are always joinable since the MAPF path itself is collision-free.

    Args:
        scene: the current scene (the object's pose gives its orientation and height).
        object_id: the moving object.
        path: the object's centre positions (x, y) in metres, start first.
        object_collision: moved-object checks against immovables and the shelf.
        resolution: check spacing along a segment, metres.

    Returns:
        The corners x^1 = start, ..., x^n = end (at least two if the path moves).
    """
    points = deduplicate_path(path)
    if len(points) <= 2:
        return points
    pose = scene[object_id].pose

    def segment_free(a: XY, b: XY) -> bool:
        steps = max(1, math.ceil(math.dist(a, b) / resolution))
        for k in range(1, steps):
            s = k / steps
            x, y = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])
            if object_collision.object_collides(
                scene, object_id, pose.with_position(x, y, pose.position[2])
            ):
                return False
        return True

    corners = [points[0]]
    current = 0
    last = len(points) - 1
    while current < last:
        nxt = last
        while nxt > current + 1 and not segment_free(points[current], points[nxt]):
            nxt -= 1
        corners.append(points[nxt])
        current = nxt
    return tuple(corners)


def aabb_exit_point(
    lower: NDArray[np.float64], upper: NDArray[np.float64], origin: XY, direction: XY
) -> XY:
    """Where the ray from ``origin`` (inside the box) along ``direction`` leaves the xy box.

    Args:
        lower: the box's lower corner (x, y, ...), metres.
        upper: the box's upper corner, metres.
        origin: a point inside the box's xy footprint, metres.
        direction: a non-zero xy direction.
    """
    dx, dy = direction
    t = math.inf
    for o, d, lo, hi in ((origin[0], dx, lower[0], upper[0]), (origin[1], dy, lower[1], upper[1])):
        if abs(d) > 1e-12:
            bound = hi if d > 0 else lo
            t = min(t, (bound - o) / d)
    t = max(t, 0.0)
    return origin[0] + t * dx, origin[1] + t * dy


def unit_vector(a: XY, b: XY) -> XY:
    """Unit vector from a to b."""
    length = math.dist(a, b)
    return (b[0] - a[0]) / length, (b[1] - a[1]) / length


def sample_push_points(
    scene: Scene,
    object_id: int,
    corners: Sequence[XY],
    options: PushOptions,
    rng: np.random.Generator,
) -> tuple[tuple[float, float, float], ...]:
    """The push points x_push^0..x_push^n for shortcut corners x^1..x^n (paper Fig. 3).

    x_push^0 ~ N(x^aabb, σ² I) moved ``standoff`` back along the first segment's reverse;
    x_push^i ~ N(x^i, σ² I); the last point is extended by ``overshoot`` along the last segment.
    All at z = shelf floor + ``push_height``.
    """
    z = FLOOR_TOP_Z + options.push_height
    first_dir = unit_vector(corners[0], corners[1])
    lower, upper = scene[object_id].world_aabb()
    hit = aabb_exit_point(lower, upper, corners[0], (-first_dir[0], -first_dir[1]))
    noise = rng.normal(0.0, 1.0, size=(len(corners), 2)) * options.sigma
    x0 = (
        hit[0] + float(noise[0, 0]) - options.standoff * first_dir[0],
        hit[1] + float(noise[0, 1]) - options.standoff * first_dir[1],
        z,
    )
    points = [x0]
    for i, corner in enumerate(corners[1:], start=1):
        points.append((corner[0] + float(noise[i, 0]), corner[1] + float(noise[i, 1]), z))
    if options.overshoot > 0:
        last_dir = unit_vector(corners[-2], corners[-1])
        x, y, _ = points[-1]
        points[-1] = (x + options.overshoot * last_dir[0], y + options.overshoot * last_dir[1], z)
    return tuple(points)


def point_clearance(scene: Scene, point: Sequence[float]) -> float:
    """Signed distance in metres from `point` to the nearest object or shelf part of `scene`."""
    return min(point_signed_distance(point, obj, obj.pose) for obj in scene.objects)


def clear_push_points(
    scene: Scene,
    object_id: int,
    corners: Sequence[XY],
    options: PushOptions,
    rng: np.random.Generator,
) -> tuple[tuple[float, float, float], ...] | None:
    """The first of `start_draws` draws of push points whose start is clear, or None."""
    for _ in range(options.start_draws):
        points = sample_push_points(scene, object_id, corners, options, rng)
        if point_clearance(scene, points[0]) >= options.start_clearance:
            return points
    return None
