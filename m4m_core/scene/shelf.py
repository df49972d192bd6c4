"""The shelf ("fridge") of the reference scenes, in the robot's ``base_footprint`` frame.

Numbers from the reference implementation's ``tabletop.env`` (docs/reference.md §1.2): five static
boxes, the open side facing the robot (-x). All lengths in metres.
"""

from __future__ import annotations

from m4m_core.geometry import Pose, Vector3

FLOOR_TOP_Z = 0.77
"""Height of the support surface (the top of the shelf floor box), in metres."""

INTERIOR_MIN: Vector3 = (0.48, -0.90, 0.77)
"""Lower corner of the free interior (x depth, y width, z height), in metres."""

INTERIOR_MAX: Vector3 = (1.08, -0.10, 1.09)
"""Upper corner of the free interior, in metres (top board underside at z 1.09)."""

SHELF_FRICTION = 0.8
"""Lateral friction coefficient of every shelf part (docs/reference.md §2.2)."""

SHELF_PART_NAMES = ('floor', 'back', 'top', 'right', 'left')

# (centre, half-extents) per part, ids 1..5 in this order.
SHELF_BOXES: tuple[tuple[Vector3, Vector3], ...] = (
    ((0.78, -0.50, 0.75), (0.30, 0.40, 0.02)),
    ((1.10, -0.50, 0.93), (0.02, 0.40, 0.20)),
    ((0.78, -0.50, 1.11), (0.30, 0.40, 0.02)),
    ((0.80, -0.92, 0.93), (0.32, 0.02, 0.20)),
    ((0.80, -0.08, 0.93), (0.32, 0.02, 0.20)),
)


def shelf_part_poses() -> tuple[tuple[int, str, Pose, Vector3], ...]:
    """(id, name, pose, half-extents) of the five shelf parts, ids 1 to 5."""
    return tuple(
        (i + 1, name, Pose(centre), half)
        for i, (name, (centre, half)) in enumerate(zip(SHELF_PART_NAMES, SHELF_BOXES, strict=True))
    )
