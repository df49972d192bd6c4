"""Top-down view of a shelf scene, like the paper's Figure 3 and the reference images (§1.7).

x (depth, away from the robot) runs horizontally from 0.1 to 1.15 m, y from 0 (top) to -1.1 m
(bottom), equal aspect; the robot stands at the origin, left of the picture. The shelf floor is
outlined, the walls are gray, immovables red, movables blue, the object of interest yellow, each
object carries its id, and the pre-grasp is an arrow along its approach yaw.

Later layers draw on the same axes: pass `Overlay` callables to `render_topdown` /
`topdown_figure`, or build the figure with `topdown_figure` and add to ``figure.axes[0]``
yourself. The z-orders `Layer` keep NGR cells under the objects and paths and arrows above.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrow, Patch, Polygon, Rectangle

from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import INTERIOR_MAX, INTERIOR_MIN

X_LIMITS = (0.1, 1.15)
"""Horizontal range of the view (planning-frame x), in m."""

Y_LIMITS = (-1.1, 0.0)
"""Vertical range of the view (planning-frame y, 0 at the top), in m."""

IMMOVABLE_COLOR = (0.85, 0.15, 0.15)
MOVABLE_COLOR = (0.15, 0.35, 0.85)
OOI_COLOR = (1.0, 0.85, 0.0)
WALL_COLOR = (0.55, 0.55, 0.55)
PREGRASP_COLOR = (0.0, 0.0, 0.0)


class Layer(enum.IntEnum):
    """Drawing order (matplotlib z-order) of the picture's layers, bottom first."""

    FLOOR = 1
    CELLS = 2
    """Grid cells such as the NGR (gray)."""
    OBJECTS = 3
    PATHS = 4
    """Object paths such as MAPF solutions (pink polylines)."""
    ARROWS = 5
    """Pre-grasp and push arrows."""
    LABELS = 6


class Overlay(Protocol):
    """Something drawn on top of the scene (NGR cells, MAPF paths, push arrows...)."""

    def __call__(self, ax: Axes) -> None:
        """Draw on ``ax`` (data coordinates are planning-frame metres); use `Layer` z-orders."""
        ...


def object_color(scene: Scene, obj: SceneObject) -> tuple[float, float, float]:
    """Fill colour of an object: yellow OoI, red immovables, blue movables, gray shelf."""
    if obj.id == scene.ooi_id:
        return OOI_COLOR
    return {
        ObjectKind.IMMOVABLE: IMMOVABLE_COLOR,
        ObjectKind.MOVABLE: MOVABLE_COLOR,
        ObjectKind.SHELF: WALL_COLOR,
    }[obj.kind]


def footprint(obj: SceneObject) -> Patch:
    """The object's outline seen from above (a rotated rectangle or a circle), unstyled."""
    x, y, _ = obj.pose.position
    if obj.shape is Shape.CYLINDER:
        return Circle((x, y), obj.half_extents[0])
    hx, hy, _ = obj.half_extents
    corners = np.array([[-hx, -hy, 0.0], [hx, -hy, 0.0], [hx, hy, 0.0], [-hx, hy, 0.0]])
    world = corners @ obj.pose.rotation().T + np.asarray(obj.pose.position)
    return Polygon(world[:, :2], closed=True)


def draw_scene(ax: Axes, scene: Scene, *, labels: bool = True, pregrasp: bool = True) -> None:
    """Draw the shelf, the objects (with ids) and the pre-grasp arrow on ``ax``.

    Args:
        ax: matplotlib axes in planning-frame metres.
        scene: the scene.
        labels: write each object's id at its centre.
        pregrasp: draw the pre-grasp (if the scene has one) as an arrow along its yaw.
    """
    (x0, y0, _), (x1, y1, _) = INTERIOR_MIN, INTERIOR_MAX
    for part in scene.shelf_parts:
        lower, upper = part.world_aabb()
        if lower[2] <= INTERIOR_MIN[2] and upper[2] >= INTERIOR_MAX[2]:  # a wall, not floor/top
            patch = footprint(part)
            patch.set(facecolor=WALL_COLOR, edgecolor='none', zorder=Layer.FLOOR)
            ax.add_patch(patch)
    floor = Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor='black', linewidth=1.5)
    floor.set_zorder(Layer.FLOOR)
    ax.add_patch(floor)
    for obj in scene.objects:
        if obj.kind is ObjectKind.SHELF:
            continue
        patch = footprint(obj)
        patch.set(
            facecolor=object_color(scene, obj),
            edgecolor='black',
            linewidth=0.6,
            zorder=Layer.OBJECTS,
        )
        ax.add_patch(patch)
        if labels:
            x, y, _ = obj.pose.position
            ax.text(x, y, str(obj.id), ha='center', va='center', fontsize=7, zorder=Layer.LABELS)
    if pregrasp and scene.pregrasp is not None:
        draw_pose_arrow(ax, scene.pregrasp.position[:2], scene.pregrasp.yaw)


def draw_pose_arrow(
    ax: Axes,
    start: Sequence[float],
    yaw: float,
    *,
    length: float = 0.06,
    color: tuple[float, float, float] = PREGRASP_COLOR,
) -> None:
    """An arrow from ``start`` (x, y in m) along ``yaw`` (rad), ``length`` m long."""
    dx, dy = length * math.cos(yaw), length * math.sin(yaw)
    arrow = FancyArrow(
        float(start[0]),
        float(start[1]),
        dx,
        dy,
        width=0.006,
        head_width=0.02,
        head_length=0.02,
        length_includes_head=True,
        color=color,
        zorder=Layer.ARROWS,
    )
    ax.add_patch(arrow)
    ax.plot([start[0]], [start[1]], 'o', color=color, markersize=3, zorder=Layer.ARROWS)


def topdown_figure(
    scene: Scene,
    *,
    title: str | None = None,
    overlays: Sequence[Overlay] = (),
    size_inches: tuple[float, float] = (6.0, 6.0),
    dpi: int = 100,
) -> Figure:
    """A figure (Agg canvas, no display) with the scene drawn on its single axes.

    Args:
        scene: the scene.
        title: axes title; default ``'<name>: <level> movables'``.
        overlays: drawn after the scene, in order.
        size_inches: figure size (width, height) in inches.
        dpi: resolution in dots per inch.
    """
    figure = Figure(figsize=size_inches, dpi=dpi)
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(1, 1, 1)
    ax.set_xlim(*X_LIMITS)
    ax.set_ylim(*Y_LIMITS)
    ax.set_aspect('equal', adjustable='box')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    default_title = f'{scene.name or "scene"}: {scene.level} movables, OoI {scene.ooi_id}'
    ax.set_title(title if title is not None else default_title, fontsize=10)
    draw_scene(ax, scene)
    for overlay in overlays:
        overlay(ax)
    legend = [
        Patch(facecolor=OOI_COLOR, edgecolor='black', label='object of interest'),
        Patch(facecolor=IMMOVABLE_COLOR, edgecolor='black', label='immovable'),
        Patch(facecolor=MOVABLE_COLOR, edgecolor='black', label='movable'),
    ]
    ax.legend(handles=legend, loc='upper left', fontsize=7, framealpha=0.9)
    return figure


def render_topdown(
    scene: Scene,
    path: str | Path,
    *,
    title: str | None = None,
    overlays: Sequence[Overlay] = (),
    size_inches: tuple[float, float] = (6.0, 6.0),
    dpi: int = 100,
) -> Path:
    """Write the top-down picture of ``scene`` as a PNG; returns the path written.

    Args:
        scene: the scene.
        path: the PNG file (its folder must exist).
        title: axes title; see `topdown_figure`.
        overlays: extra layers drawn after the scene.
        size_inches: figure size (width, height) in inches; the PNG is size × dpi pixels.
        dpi: resolution in dots per inch.
    """
    path = Path(path)
    figure = topdown_figure(
        scene, title=title, overlays=overlays, size_inches=size_inches, dpi=dpi
    )
    figure.savefig(path, format='png', dpi=dpi)
    return path
