"""The MAPF `CollisionModel` port over a `Scene` and exact FCL geometry (paper §IV-A).

Agents are the scene's movable objects, named by object id. Static obstacles are those of
`m4m_core.collision.objects.ObjectCollisionChecker`: the immovables, the object of interest and
the shelf walls, top and back; never the floor the objects stand on (docs/reference.md §5.1).
"""

from __future__ import annotations

import math

from m4m_core.collision.objects import ObjectCollisionChecker
from m4m_core.geometry import Pose
from m4m_core.scene.model import Scene, SceneObject, Shape


def bounding_radius(obj: SceneObject) -> float:
    """Radius in metres of the smallest sphere about the object's centre that contains it."""
    hx, hy, hz = obj.half_extents
    if obj.shape is Shape.CYLINDER:
        return math.hypot(hx, hz)
    return math.sqrt(hx * hx + hy * hy + hz * hz)


class SceneCollisionModel:
    """`CollisionModel` for the movables of one scene, checked with FCL.

    Args:
        scene: the scene; agent ids are its object ids (shapes and sizes come from it, poses
            from the queries).
        checker: the FCL checker to use (built from `scene` if not given).
    """

    def __init__(self, scene: Scene, checker: ObjectCollisionChecker | None = None) -> None:
        self.scene = scene
        self.checker = ObjectCollisionChecker(scene) if checker is None else checker
        self._radius = {o.id: bounding_radius(o) for o in scene.objects}

    def bounding_radius(self, agent_id: int) -> float:
        """Radius in metres of a sphere about the agent's centre enclosing it."""
        return self._radius[agent_id]

    def agent_vs_static(self, agent_id: int, pose: Pose) -> bool:
        """True if the agent at `pose` touches a static obstacle (floor excluded)."""
        return self.checker.object_against_static(self.scene[agent_id], pose)

    def agents_collide(self, agent_a: int, pose_a: Pose, agent_b: int, pose_b: Pose) -> bool:
        """True if the two agents at their poses touch or overlap."""
        return self.checker.collide(self.scene[agent_a], pose_a, self.scene[agent_b], pose_b)

    def static_clearance(self, agent_id: int, pose: Pose) -> float:
        """Distance in metres to the nearest static obstacle (0 when touching, inf if none)."""
        return max(0.0, self.checker.min_distance_to_static(self.scene[agent_id], pose))
