"""RViz markers of a planning run: one namespace per layer, latched (docs/ros.md).

`plan_markers` builds one ``visualization_msgs/MarkerArray`` that starts with a DELETEALL (so a
new plan replaces the old one in RViz) followed by the layers, each in its own namespace:

- ``scene``: every object as a box or cylinder (shelf grey, immovables red, the OoI green,
  movables blue), at its initial pose;
- ``ngr``: the negative goal region as a cube list of its occupied voxels (orange);
- ``mapf_paths``: each moving object's last CBS path as a line strip at its height (yellow);
- ``pushes``: one arrow per committed push, from the pushed object's centre before to after;
- ``retrieval``: the grasp frame's path along the retrieval trajectory (green line strip).

All in the planning frame ``base_footprint``; sizes in metres.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Point, Vector3
from m4m_msgs.msg import MapfPath
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from m4m_core.plan.model import StepKind
from m4m_core.planning.m4m.results import M4MResult
from m4m_core.planning.m4m.stages import SceneGoalRegion
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_ros.conversions import PLANNING_FRAME, pose_to_msg

NAMESPACES = ('scene', 'ngr', 'mapf_paths', 'pushes', 'retrieval')
"""The marker namespaces, one per layer."""

_COLOURS = {
    ObjectKind.SHELF: (0.6, 0.6, 0.6, 0.4),
    ObjectKind.IMMOVABLE: (0.85, 0.2, 0.2, 0.9),
    ObjectKind.MOVABLE: (0.2, 0.4, 0.9, 0.9),
}
_OOI = (0.1, 0.8, 0.2, 1.0)
LINE_WIDTH = 0.005
"""Width of line strips, metres."""


def _colour(rgba: tuple[float, float, float, float]) -> ColorRGBA:
    r, g, b, a = rgba
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _marker(namespace: str, marker_id: int, kind: int, rgba: tuple[float, ...]) -> Marker:
    marker = Marker(ns=namespace, id=marker_id, type=kind, action=Marker.ADD)
    marker.header.frame_id = PLANNING_FRAME
    marker.color = _colour(rgba)  # type: ignore[arg-type]  # the palette holds four values per colour; tuple[float, ...] cannot say so
    marker.pose.orientation.w = 1.0
    return marker


def object_marker(obj: SceneObject, ooi_id: int) -> Marker:
    """A box or cylinder marker of one object (namespace ``scene``, id = object id)."""
    shape = Marker.CUBE if obj.shape is Shape.BOX else Marker.CYLINDER
    rgba = _OOI if obj.id == ooi_id else _COLOURS[obj.kind]
    marker = _marker('scene', obj.id, shape, rgba)
    marker.pose = pose_to_msg(obj.pose)
    hx, hy, hz = obj.half_extents
    marker.scale = Vector3(x=2.0 * hx, y=2.0 * hy, z=2.0 * hz)
    return marker


def scene_markers(scene: Scene) -> list[Marker]:
    """The ``scene`` layer."""
    return [object_marker(o, scene.ooi_id) for o in scene.objects]


def _point(x: float, y: float, z: float) -> Point:
    return Point(x=float(x), y=float(y), z=float(z))


def plan_markers(scene: Scene, result: M4MResult, paths: Sequence[MapfPath] = ()) -> MarkerArray:
    """Every layer of a planning run (see the module docstring).

    Args:
        scene: the problem (initial poses).
        result: the planner's result (its trace holds the NGR and the committed pushes).
        paths: the last MAPF paths, as the mapf_planner sent them.
    """
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = PLANNING_FRAME
    markers = [clear, *scene_markers(scene)]
    region = result.trace.goal_region
    if isinstance(region, SceneGoalRegion):
        cubes = _marker('ngr', 0, Marker.CUBE_LIST, (1.0, 0.55, 0.0, 0.35))
        ngr = region.ngr
        size = ngr.resolution
        cubes.scale = Vector3(x=size, y=size, z=size)
        for i, j, k in zip(*ngr.occupancy.nonzero(), strict=True):
            x, y, z = ngr.origin + size * np.array((i, j, k))
            cubes.points.append(_point(x, y, z))
        markers.append(cubes)
    for index, path in enumerate(paths):
        if not path.moved:
            continue
        line = _marker('mapf_paths', index, Marker.LINE_STRIP, (1.0, 0.9, 0.1, 1.0))
        line.scale.x = LINE_WIDTH
        z = scene[path.object_id].pose.position[2] if path.object_id in scene else 0.0
        size = path.cell_size
        line.points = [
            _point(cx * size, cy * size, z)
            for cx, cy in zip(path.cells_x, path.cells_y, strict=True)
        ]
        markers.append(line)
    scenes = result.trace.scenes
    pushes = [s for s in result.plan.steps if s.kind is StepKind.PUSH]
    for index, step in enumerate(pushes):
        if index + 1 >= len(scenes) or step.object_id is None:
            break
        before = scenes[index][step.object_id].pose.position
        after = scenes[index + 1][step.object_id].pose.position
        arrow = _marker('pushes', index, Marker.ARROW, (0.9, 0.2, 0.9, 1.0))
        arrow.scale = Vector3(x=0.01, y=0.02, z=0.02)
        arrow.points = [_point(*before), _point(*after)]
        markers.append(arrow)
    retrieval = [s for s in result.plan.steps if s.kind is StepKind.RETRIEVE]
    if retrieval:
        from m4m_core.robot.kinematics import default_arm
        from m4m_core.robot.pr2 import GRASP_FRAME

        arm = default_arm()
        trajectory = retrieval[0].trajectory
        line = _marker('retrieval', 0, Marker.LINE_STRIP, _OOI)
        line.scale.x = LINE_WIDTH
        for i in range(len(trajectory.points)):
            frame = arm.fk(trajectory.arm_positions(i), GRASP_FRAME)
            line.points.append(_point(*frame[:3, 3]))
        markers.append(line)
    return MarkerArray(markers=markers)


def region_from_markers(
    msg: MarkerArray,
) -> tuple[np.ndarray, float, list[np.ndarray]] | None:
    """The NGR footprint and MAPF paths of `plan_markers` output, for a Figure 4 picture.

    Returns:
        the (M, 2) centres of the NGR's occupied columns and the cell side (metres), and each
        ``mapf_paths`` line strip as (N, 2) points (metres); None without an ``ngr`` layer.
    """
    cubes = [m for m in msg.markers if m.ns == 'ngr' and m.type == Marker.CUBE_LIST]
    if not cubes or not cubes[0].points:
        return None
    size = float(cubes[0].scale.x)
    xy = np.array([(p.x, p.y) for p in cubes[0].points], dtype=np.float64)
    centres = np.unique(np.round(xy, 6), axis=0)  # one per column: the voxels differ in z
    paths = [
        np.array([(p.x, p.y) for p in m.points], dtype=np.float64)
        for m in msg.markers
        if m.ns == 'mapf_paths' and m.type == Marker.LINE_STRIP and m.points
    ]
    return centres, size, paths
