"""The MAPF goal test's room to push (m4m_core.planning.push_room).

Scene 300001 (level 3) is the case that motivated it: movable 24 stands right behind the object
of interest 7, seen from the robot, so pushing 24 away from the robot needs the gripper where 7
is.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.planning.m4m.stages import CbsRearrangement
from m4m_core.planning.push_path import aabb_exit_point
from m4m_core.planning.push_room import ForbiddenDirections, PushRoomGoalRegion, PushRoomOptions
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import Scene
from m4m_core.scene.shelf import FLOOR_TOP_Z

SCENE = load_reference_scene('300001')
BEHIND_OOI = 24


class Ring:
    """A toy NGR: ``agent`` must end at least ``radius`` metres from its start; others are out."""

    def __init__(self, scene: Scene, agent: int, radius: float) -> None:
        self.scene = scene
        self.agent = agent
        self.radius = radius

    def is_outside(self, agent_id: int, pose: Pose) -> bool:
        if agent_id != self.agent:
            return True
        start = self.scene[agent_id].pose.position
        return math.dist(start[:2], pose.position[:2]) >= self.radius


def moved(scene: Scene, object_id: int, dx: float, dy: float) -> Pose:
    x, y, z = scene[object_id].pose.position
    return scene[object_id].pose.with_position(x + dx, y + dy, z)


def push_start(
    scene: Scene, object_id: int, goal: Pose, options: PushRoomOptions
) -> tuple[float, ...]:
    """The noise-free push start of PlanPush for a straight move to ``goal`` (paper Fig. 3)."""
    obj = scene[object_id]
    x, y, _ = obj.pose.position
    distance = math.dist((x, y), goal.position[:2])
    ux, uy = (goal.position[0] - x) / distance, (goal.position[1] - y) / distance
    lower, upper = obj.world_aabb()
    far_x, far_y = aabb_exit_point(lower, upper, (x, y), (-ux, -uy))
    return (
        far_x - options.standoff * ux,
        far_y - options.standoff * uy,
        FLOOR_TOP_Z + options.height,
    )


def inside_an_immovable(scene: Scene, point: tuple[float, ...]) -> bool:
    """Is the point inside the tight AABB of an immovable (the OoI included)? An oracle."""
    for obj in scene.immovables:
        lower, upper = obj.world_aabb()
        if all(lo < p < hi for p, lo, hi in zip(point, lower, upper, strict=True)):
            return True
    return False


def test_a_move_whose_push_start_is_inside_the_ooi_has_no_room() -> None:
    region = PushRoomGoalRegion(Ring(SCENE, BEHIND_OOI, 0.015), SCENE, PushRoomOptions())
    away = moved(SCENE, BEHIND_OOI, 0.016, 0.0)
    assert inside_an_immovable(SCENE, push_start(SCENE, BEHIND_OOI, away, region.options))
    assert not region.has_room(BEHIND_OOI, away)
    assert not region.is_outside(BEHIND_OOI, away)
    for dx, dy in ((0.0, 0.016), (0.0, -0.016), (-0.016, 0.0)):
        sideways = moved(SCENE, BEHIND_OOI, dx, dy)
        assert region.has_room(BEHIND_OOI, sideways), (dx, dy)
        assert region.is_outside(BEHIND_OOI, sideways), (dx, dy)


def test_the_ngr_test_still_decides_and_a_start_needs_no_room() -> None:
    region = PushRoomGoalRegion(Ring(SCENE, BEHIND_OOI, 0.015), SCENE, PushRoomOptions())
    assert not region.is_outside(BEHIND_OOI, moved(SCENE, BEHIND_OOI, 0.0, 0.01))
    assert region.has_room(BEHIND_OOI, SCENE[BEHIND_OOI].pose)
    disabled = PushRoomGoalRegion(
        Ring(SCENE, BEHIND_OOI, 0.015), SCENE, PushRoomOptions(enabled=False)
    )
    assert disabled.is_outside(BEHIND_OOI, moved(SCENE, BEHIND_OOI, 0.016, 0.0))


@settings(max_examples=60, deadline=None)
@given(
    object_id=st.sampled_from([o.id for o in SCENE.movables]),
    angle=st.floats(-math.pi, math.pi),
    distance=st.floats(0.01, 0.2),
)
def test_a_push_start_inside_an_immovable_never_has_room(
    object_id: int, angle: float, distance: float
) -> None:
    options = PushRoomOptions()
    region = PushRoomGoalRegion(Ring(SCENE, object_id, 0.0), SCENE, options)
    goal = moved(SCENE, object_id, distance * math.cos(angle), distance * math.sin(angle))
    if inside_an_immovable(SCENE, push_start(SCENE, object_id, goal, options)):
        assert not region.has_room(object_id, goal)


def test_cbs_picks_a_goal_with_room_where_the_paper_goal_test_does_not() -> None:
    ring = Ring(SCENE, BEHIND_OOI, 0.015)
    checker = PushRoomGoalRegion(ring, SCENE, PushRoomOptions())
    paper = CbsRearrangement(push_room=PushRoomOptions(enabled=False))
    ours = CbsRearrangement()
    without = paper.solve(SCENE, ring, Deadline(30.0))
    with_room = ours.solve(SCENE, ring, Deadline(30.0))
    assert without and with_room
    # The cheapest goal (away from the OoI, where the proximity cost is lowest) has no room.
    assert not checker.has_room(BEHIND_OOI, without.path(BEHIND_OOI).final_pose)
    final = with_room.path(BEHIND_OOI).final_pose
    assert checker.has_room(BEHIND_OOI, final)
    assert ring.is_outside(BEHIND_OOI, final)


@pytest.mark.parametrize(
    ('field', 'value'),
    [('standoff', -0.01), ('height', 0.0), ('width', math.nan), ('thickness', -1.0)],
)
def test_options_are_validated(field: str, value: float) -> None:
    changed: dict[str, Any] = {field: value}
    with pytest.raises(ValueError, match=f'PushRoomOptions.{field}'):
        PushRoomOptions(**changed)


def test_forbidden_directions_reject_goals_in_their_cone_only() -> None:
    ring = Ring(SCENE, BEHIND_OOI, 0.015)
    region = ForbiddenDirections(ring, SCENE, {BEHIND_OOI: [0.0]}, math.radians(45))
    for angle, allowed in (
        (0.0, False),
        (40.0, False),
        (-40.0, False),
        (50.0, True),
        (180.0, True),
    ):
        goal = moved(
            SCENE,
            BEHIND_OOI,
            0.02 * math.cos(math.radians(angle)),
            0.02 * math.sin(math.radians(angle)),
        )
        assert region.is_outside(BEHIND_OOI, goal) is allowed, angle
    # Other agents, the start itself and the underlying test are untouched.
    other = next(o.id for o in SCENE.movables if o.id != BEHIND_OOI)
    assert region.is_outside(other, moved(SCENE, other, 0.02, 0.0))
    assert not region.is_outside(BEHIND_OOI, moved(SCENE, BEHIND_OOI, -0.005, 0.0))
    with pytest.raises(ValueError, match='half_angle'):
        ForbiddenDirections(ring, SCENE, {}, 0.0)
