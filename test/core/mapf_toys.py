"""Toy ports for the MAPF tests: agents are upright discs, obstacles and the NGR rectangles.

Also the toy problems several tests share (`column_world`, `toy_shelf`) and `CorridorNgr`, a
box NGR for real scenes.

Distances are 2-D (the discs are infinitely tall cylinders), which makes expected results easy
to work out by hand. Two bodies collide when they overlap by more than `OVERLAP_TOLERANCE`;
touching is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from m4m_core.geometry import Pose
from m4m_core.mapf import FloorBounds, MapfProblem
from m4m_core.scene.model import Scene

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


def column_world() -> DiscWorld:
    """A closed-bottom column at x = 0.70 one disc wide; the NGR covers y in [-0.53, -0.51].

    Agent 1 at y = -0.52 (inside) must climb 3 cells to y = -0.49; agent 2, 3 cells above it
    (outside), must climb 3 cells too to keep 3 cells (2.4 cm needed) between them.
    """
    walls = [
        Rect(0.4, 0.687, -0.9, -0.1),
        Rect(0.713, 1.2, -0.9, -0.1),
        Rect(0.4, 1.2, -1.0, -0.545),
    ]
    return DiscWorld({1: 0.012, 2: 0.012}, walls, [Rect(0.4, 1.2, -0.53, -0.51)])


def toy_shelf(seed: int, n_agents: int = 15) -> tuple[MapfProblem, DiscWorld]:
    """A level-3-like toy shelf: 15 disc objects (r 3-5 cm) on the 60 x 80 cm floor, 5 static
    discs (boxes) off a corridor NGR 16 cm wide from the front to the OoI at x = 0.95."""
    rng = np.random.default_rng(seed)
    statics: list[tuple[float, float, float]] = [(0.95, -0.5, 0.04)]
    placed: list[tuple[float, float, float]] = []

    def free(x: float, y: float, r: float) -> bool:
        if not (0.48 + r < x < 1.08 - r and -0.9 + r < y < -0.1 - r):
            return False
        return all(math.hypot(x - a, y - b) > r + q + 0.005 for a, b, q in statics + placed)

    while len(statics) < 5:
        r, x, y = rng.uniform(0.03, 0.06), rng.uniform(0.5, 1.06), rng.uniform(-0.88, -0.12)
        if not (abs(y + 0.5) < 0.12 + r and x < 0.9) and free(x, y, r):
            statics.append((x, y, r))
    while len(placed) < n_agents:
        r, x, y = rng.uniform(0.03, 0.05), rng.uniform(0.5, 1.06), rng.uniform(-0.88, -0.12)
        if free(x, y, r):
            placed.append((x, y, r))
    walls = [Rect(0.3, 1.3, -1.0, -0.9), Rect(0.3, 1.3, -0.1, 0.0), Rect(1.08, 1.3, -1.0, 0.0)]
    obstacles = walls + [Rect(x - r, x + r, y - r, y + r) for x, y, r in statics]
    world = DiscWorld(
        {10 + k: r for k, (_, _, r) in enumerate(placed)},
        obstacles,
        [Rect(0.3, 0.92, -0.58, -0.42)],
    )
    return problem_of({10 + k: (x, y) for k, (x, y, _) in enumerate(placed)}), world


class CorridorNgr:
    """A toy NGR: the box the arm would sweep straight from the shelf front to the OoI."""

    def __init__(self, scene: Scene, half_width: float) -> None:
        self.scene = scene
        self.x_max = scene.ooi.pose.position[0]
        y = scene.ooi.pose.position[1]
        self.y_min, self.y_max = y - half_width, y + half_width

    def is_outside(self, agent_id: int, pose: Pose) -> bool:
        lower, upper = self.scene[agent_id].moved_to(pose).world_aabb()
        return bool(lower[0] > self.x_max or upper[1] < self.y_min or lower[1] > self.y_max)
