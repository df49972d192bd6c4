"""Toy ports for the MAPF tests: agents are upright discs, obstacles and the NGR rectangles.

Distances are 2-D (the discs are infinitely tall cylinders), which makes expected results easy
to work out by hand. Two bodies collide when they overlap by more than `OVERLAP_TOLERANCE`;
touching is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from m4m_core.geometry import Pose
from m4m_core.mapf import FloorBounds, MapfProblem

OVERLAP_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle in the shelf plane, metres."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def distance(self, x: float, y: float) -> float:
        """Distance in metres from (x, y) to the rectangle (0 inside)."""
        dx = max(self.x_min - x, 0.0, x - self.x_max)
        dy = max(self.y_min - y, 0.0, y - self.y_max)
        return math.hypot(dx, dy)


class DiscWorld:
    """`CollisionModel` and `GoalRegion` for disc agents among rectangular obstacles."""

    def __init__(
        self,
        radii: Mapping[int, float],
        obstacles: Iterable[Rect] = (),
        ngr: Iterable[Rect] = (),
    ) -> None:
        self.radii = dict(radii)
        self.obstacles = tuple(obstacles)
        self.ngr = tuple(ngr)
        self.agent_queries = 0

    def bounding_radius(self, agent_id: int) -> float:
        return self.radii[agent_id]

    def agent_vs_static(self, agent_id: int, pose: Pose) -> bool:
        x, y, _ = pose.position
        r = self.radii[agent_id]
        return any(o.distance(x, y) < r - OVERLAP_TOLERANCE for o in self.obstacles)

    def agents_collide(self, agent_a: int, pose_a: Pose, agent_b: int, pose_b: Pose) -> bool:
        self.agent_queries += 1
        (xa, ya, _), (xb, yb, _) = pose_a.position, pose_b.position
        reach = self.radii[agent_a] + self.radii[agent_b]
        return math.hypot(xa - xb, ya - yb) < reach - OVERLAP_TOLERANCE

    def static_clearance(self, agent_id: int, pose: Pose) -> float:
        x, y, _ = pose.position
        r = self.radii[agent_id]
        return max(0.0, min((o.distance(x, y) - r for o in self.obstacles), default=math.inf))

    def is_outside(self, agent_id: int, pose: Pose) -> bool:
        x, y, _ = pose.position
        r = self.radii[agent_id]
        return all(n.distance(x, y) >= r - OVERLAP_TOLERANCE for n in self.ngr)


Z = 0.85
"""Height of every toy agent's centre, metres."""


def at(x: float, y: float) -> Pose:
    """An upright pose at (x, y) metres."""
    return Pose((x, y, Z))


def problem_of(
    starts: Mapping[int, tuple[float, float]], bounds: FloorBounds | None = None
) -> MapfProblem:
    """A problem with agents at the given (x, y) starts (in id order of the mapping)."""
    agents = [(i, at(x, y)) for i, (x, y) in starts.items()]
    return MapfProblem.of(agents) if bounds is None else MapfProblem.of(agents, bounds)


def grid_bounds(i0: int, j0: int, nx: int, ny: int) -> FloorBounds:
    """Bounds admitting exactly the cells i0..i0+nx-1 x j0..j0+ny-1 (1 cm cells)."""
    return FloorBounds(
        (i0 - 0.5) * 0.01, (i0 + nx - 0.5) * 0.01, (j0 - 0.5) * 0.01, (j0 + ny - 0.5) * 0.01
    )
