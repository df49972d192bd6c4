"""Ports of the MAPF abstraction: what CBS needs to know about geometry (paper §IV-A).

CBS only ever asks these questions, so it runs with toy implementations in tests and with the
real object geometry (`m4m_core.mapf.scene_adapter`) in the planner. Agents are named by their
scene object id; poses are full SE(3) poses in the planning frame.
"""

from __future__ import annotations

from typing import Protocol

from m4m_core.geometry import Pose


class CollisionModel(Protocol):
    """3-D collision questions about agents (movable objects) and the static world.

    "Static" means the immovable obstacles, the object of interest and the shelf walls, top and
    back; the shelf floor is not an obstacle (objects stand on it).
    """

    def bounding_radius(self, agent_id: int) -> float:
        """Radius in metres of a sphere about the agent's pose position enclosing its body.

        Used as a broad phase: two agents whose positions are farther apart than the sum of
        their radii are never asked about in `agents_collide`.
        """
        ...

    def agent_vs_static(self, agent_id: int, pose: Pose) -> bool:
        """True if the agent at `pose` collides with a static obstacle (floor excluded)."""
        ...

    def agents_collide(self, agent_a: int, pose_a: Pose, agent_b: int, pose_b: Pose) -> bool:
        """True if agent `agent_a` at `pose_a` and agent `agent_b` at `pose_b` collide.

        The answer must depend only on the two bodies' relative pose (true of rigid geometry):
        CBS caches it per relative grid offset.
        """
        ...

    def static_clearance(self, agent_id: int, pose: Pose) -> float:
        """Distance in metres from the agent at `pose` to the nearest static obstacle.

        0 when touching or penetrating, ``inf`` when there is no static obstacle.
        """
        ...


class GoalRegion(Protocol):
    """The negative goal region (NGR) test: agents must end outside it (paper §IV-A)."""

    def is_outside(self, agent_id: int, pose: Pose) -> bool:
        """True if the agent at `pose` is outside the NGR (does not touch it)."""
        ...
