"""The MAPF abstraction of a shelf rearrangement problem (paper §IV-A; docs/reference.md §5.1).

Every movable object is an agent. Agents move on a 1 cm grid anchored at the world origin, on
the shelf's (x, y) plane: each action takes one time step and is either a wait or a 1 cm move
along x or y (4-connected plus wait). An agent's z, roll, pitch and yaw stay at their start
values, so its pose at a cell is its start pose translated to the cell centre
(x = i · 0.01 m, y = j · 0.01 m).

The start state keeps the exact continuous start pose; every later state snaps to a cell, even
a wait on the start cell. A *location* is therefore either a cell or `START` (the exact start
pose, only ever at t = 0 or for an agent that never leaves it). A path is the sequence of cells
an agent occupies at t = 0, 1, ...; its first cell is the start cell, and after its last time
step the agent stays at its final location for ever.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Final

from m4m_core.geometry import Pose
from m4m_core.mapf.errors import InvalidProblemError
from m4m_core.scene.model import Scene

GRID_RESOLUTION: Final = 0.01
"""Grid cell size in metres (reference ``mapf/res``)."""

Cell = tuple[int, int]
"""Grid cell (i, j): the cell centre is at x = i · `GRID_RESOLUTION`, y = j · `GRID_RESOLUTION`."""

START: Final = None
"""The location 'at the exact start pose' (as opposed to a grid cell)."""

Location = Cell | None
"""A grid cell, or `START` (None) for the exact start pose."""

MOVES: Final[tuple[Cell, ...]] = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))
"""The actions as cell offsets: wait first, then the four 1-cell moves."""


def cell_of(x: float, y: float) -> Cell:
    """The cell containing the point (x, y) in metres; indices round half away from zero."""

    def index(v: float) -> int:
        return int(math.copysign(math.floor(abs(v) / GRID_RESOLUTION + 0.5), v))

    return index(x), index(y)


def cell_centre(cell: Cell) -> tuple[float, float]:
    """(x, y) in metres of a cell centre."""
    return cell[0] * GRID_RESOLUTION, cell[1] * GRID_RESOLUTION


@dataclass(frozen=True, slots=True)
class FloorBounds:
    """The rectangle an agent's centre must stay strictly inside, in metres (x, y open intervals).

    Attributes:
        x_min: lower x bound in metres.
        x_max: upper x bound in metres (> x_min).
        y_min: lower y bound in metres.
        y_max: upper y bound in metres (> y_min).
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __post_init__(self) -> None:
        values = (self.x_min, self.x_max, self.y_min, self.y_max)
        if not all(math.isfinite(v) for v in values):
            msg = f'floor bounds must be finite, got {values}'
            raise InvalidProblemError(msg)
        if not (self.x_min < self.x_max and self.y_min < self.y_max):
            msg = f'floor bounds must have min < max, got {values}'
            raise InvalidProblemError(msg)

    def contains(self, x: float, y: float) -> bool:
        """True if (x, y) in metres is strictly inside the rectangle."""
        return self.x_min < x < self.x_max and self.y_min < y < self.y_max

    def contains_cell(self, cell: Cell) -> bool:
        """True if the cell centre is strictly inside the rectangle."""
        return self.contains(*cell_centre(cell))


FLOOR_BOUNDS: Final = FloorBounds(0.48, 1.08, -0.90, -0.10)
"""The shelf floor rectangle of the reference (docs/reference.md §5.1): centres strictly inside
it."""


@dataclass(frozen=True, slots=True)
class Agent:
    """One MAPF agent: a movable object and its start pose.

    Attributes:
        id: the object's scene id.
        start: the exact SE(3) start pose (planning frame).
    """

    id: int
    start: Pose

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (*self.start.position, *self.start.orientation)):
            msg = f'agent {self.id}: start pose must be finite'
            raise InvalidProblemError(msg)

    @property
    def start_cell(self) -> Cell:
        """The grid cell containing the start position."""
        return cell_of(self.start.position[0], self.start.position[1])

    def pose_at(self, location: Location) -> Pose:
        """The agent's pose at a location: the start pose, or it translated to a cell centre."""
        if location is START:
            return self.start
        x, y = cell_centre(location)
        return self.start.with_position(x, y, self.start.position[2])


@dataclass(frozen=True, slots=True)
class MapfProblem:
    """A MAPF instance: agents with start poses, and the rectangle their centres must stay in.

    The goal of every agent (end outside the NGR) and the obstacles come from the ports
    (`m4m_core.mapf.ports`), not from this value.

    Attributes:
        agents: the agents, in a fixed order (CBS is deterministic for a fixed order).
        bounds: rectangle for the agents' centres at every state after the start.
    """

    agents: tuple[Agent, ...]
    bounds: FloorBounds = FLOOR_BOUNDS
    _by_id: dict[int, Agent] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        by_id: dict[int, Agent] = {}
        for agent in self.agents:
            if agent.id in by_id:
                msg = f'duplicate agent id {agent.id}'
                raise InvalidProblemError(msg)
            by_id[agent.id] = agent
        object.__setattr__(self, '_by_id', by_id)

    @classmethod
    def from_scene(cls, scene: Scene, bounds: FloorBounds = FLOOR_BOUNDS) -> MapfProblem:
        """Agents = the scene's movable objects at their current poses (paper §IV-A)."""
        return cls(tuple(Agent(o.id, o.pose) for o in scene.movables), bounds)

    @classmethod
    def of(
        cls, agents: Iterable[tuple[int, Pose]], bounds: FloorBounds = FLOOR_BOUNDS
    ) -> MapfProblem:
        """A problem from (agent id, start pose) pairs."""
        return cls(tuple(Agent(i, p) for i, p in agents), bounds)

    def agent(self, agent_id: int) -> Agent:
        """The agent with this id; `KeyError` if there is none."""
        return self._by_id[agent_id]

    @property
    def agent_ids(self) -> tuple[int, ...]:
        """Agent ids in problem order."""
        return tuple(a.id for a in self.agents)


@dataclass(frozen=True, slots=True)
class AgentPath:
    """One agent's MAPF path.

    Attributes:
        agent_id: the agent.
        start: the agent's exact start pose.
        cells: the cell occupied at t = 0, 1, ..., T (``cells[0]`` is the start cell; at t = 0
            the agent is at the exact start pose). After T it stays at its final location.
        cost: sum of the path's step costs (0 for a one-state path).
    """

    agent_id: int
    start: Pose
    cells: tuple[Cell, ...]
    cost: float = 0.0

    def __post_init__(self) -> None:
        if not self.cells:
            msg = f'agent {self.agent_id}: a path needs at least one state'
            raise InvalidProblemError(msg)

    @property
    def duration(self) -> int:
        """T, the last time step of the path (number of actions)."""
        return len(self.cells) - 1

    @property
    def moved(self) -> bool:
        """True if the first and last cells differ (the agent has to be rearranged)."""
        return self.cells[0] != self.cells[-1]

    def location(self, t: int) -> Location:
        """The location at time step t >= 0 (the final one after the path ends)."""
        if t == 0 or len(self.cells) == 1:
            return START
        return self.cells[min(t, len(self.cells) - 1)]

    def pose(self, t: int) -> Pose:
        """The SE(3) pose at time step t >= 0."""
        location = self.location(t)
        if location is START:
            return self.start
        x, y = cell_centre(location)
        return self.start.with_position(x, y, self.start.position[2])

    @property
    def final_pose(self) -> Pose:
        """The pose the agent ends at (its MAPF goal)."""
        return self.pose(len(self.cells) - 1)


def midpoint_pose(a: Pose, b: Pose) -> Pose:
    """The pose halfway between two poses of equal orientation (positions averaged)."""
    pa, pb = a.position, b.position
    return a.with_position((pa[0] + pb[0]) / 2, (pa[1] + pb[1]) / 2, (pa[2] + pb[2]) / 2)
