"""Pictures of an M4M run, drawn on the top-down scene view (`m4m_core.render.topdown`).

- Figure 2 style (`write_sequence`): the initial scene, the scene after each committed push (the
  push's tool path as a cyan arrow), and the final scene with the retrieval's grasp-frame path.
- Figure 4 style (`write_ngr_figure`): the NGR's 2-D footprint as gray cells with the first CBS
  solution's paths in pink (paper Fig. 4, right).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Rectangle

from m4m_core.mapf.cbs import MapfResult
from m4m_core.plan.model import JointTrajectory
from m4m_core.planning.m4m.results import M4MResult
from m4m_core.planning.m4m.stages import SceneGoalRegion
from m4m_core.planning.ngr import NGR
from m4m_core.render.topdown import Layer, render_topdown
from m4m_core.robot.kinematics import ArmKinematics, default_arm
from m4m_core.robot.pr2 import GRASP_FRAME

NGR_COLOR = (0.6, 0.6, 0.6)
PATH_COLOR = (1.0, 0.4, 0.7)
PUSH_COLOR = (0.0, 0.75, 0.85)
RETRIEVAL_COLOR = (0.1, 0.6, 0.1)


class NgrCells:
    """Overlay: the NGR's occupied columns as gray squares."""

    def __init__(self, ngr: NGR) -> None:
        self.ngr = ngr

    def __call__(self, ax: Axes) -> None:
        """Draw the cells."""
        res = self.ngr.resolution
        for ix, iy in self.ngr.footprint_cells():
            x = self.ngr.origin[0] + ix * res - res / 2
            y = self.ngr.origin[1] + iy * res - res / 2
            cell = Rectangle((x, y), res, res, facecolor=NGR_COLOR, edgecolor='none', alpha=0.6)
            cell.set_zorder(Layer.CELLS)
            ax.add_patch(cell)


class MapfPaths:
    """Overlay: each moving agent's MAPF path as a pink polyline ending in a dot."""

    def __init__(self, mapf: MapfResult) -> None:
        self.mapf = mapf

    def __call__(self, ax: Axes) -> None:
        """Draw the paths."""
        for path in self.mapf.paths:
            if not path.moved:
                continue
            xy = np.array([path.pose(t).position[:2] for t in range(len(path.cells))])
            ax.plot(xy[:, 0], xy[:, 1], color=PATH_COLOR, linewidth=2, zorder=Layer.PATHS)
            ax.plot(*xy[-1], 'o', color=PATH_COLOR, markersize=4, zorder=Layer.PATHS)


class Polyline:
    """Overlay: a polyline of (x, y) points in metres, optionally with an arrow head."""

    def __init__(
        self,
        points: Sequence[Sequence[float]] | np.ndarray,
        color: tuple[float, float, float],
        arrow: bool,
    ) -> None:
        self.points = np.asarray(points, dtype=np.float64)[:, :2]
        self.color = color
        self.arrow = arrow

    def __call__(self, ax: Axes) -> None:
        """Draw the line."""
        xy = self.points
        ax.plot(xy[:, 0], xy[:, 1], color=self.color, linewidth=2, zorder=Layer.ARROWS)
        if self.arrow and len(xy) >= 2:
            ax.annotate(
                '',
                xy=tuple(xy[-1]),
                xytext=tuple(xy[-2]),
                arrowprops={'arrowstyle': '->', 'color': self.color, 'lw': 2},
                zorder=Layer.ARROWS,
            )


def grasp_frame_path(trajectory: JointTrajectory, kinematics: ArmKinematics) -> np.ndarray:
    """(N, 3) grasp-frame positions along a trajectory, metres."""
    states = np.array([trajectory.arm_positions(i) for i in range(len(trajectory.points))])
    return np.asarray(kinematics.fk(states, GRASP_FRAME)[:, :3, 3])


def write_sequence(result: M4MResult, folder: str | Path) -> list[Path]:
    """Figure 2 style: one PNG per stage of the plan; returns the files written, in order.

    Files: ``00_initial.png``, ``NN_push_<id>.png`` per committed push (scene after it), and
    ``NN_retrieval.png`` when the plan retrieves the OoI.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    scenes = result.trace.scenes
    if not scenes:
        return []
    name = scenes[0].name or 'scene'
    written = [render_topdown(scenes[0], out / '00_initial.png', title=f'{name}: initial')]
    for index, (push, scene) in enumerate(
        zip(result.trace.pushes, scenes[1:], strict=True), start=1
    ):
        title = f'{name}: after push {index} (object {push.object_id})'
        overlay = Polyline(push.push_points, PUSH_COLOR, arrow=True)
        path = out / f'{index:02d}_push_{push.object_id}.png'
        written.append(render_topdown(scene, path, title=title, overlays=[overlay]))
    retrieval = result.plan.retrieval
    if retrieval is not None:
        ee = grasp_frame_path(retrieval.trajectory, default_arm())
        index = len(result.trace.pushes) + 1
        overlay = Polyline(ee, RETRIEVAL_COLOR, arrow=False)
        path = out / f'{index:02d}_retrieval.png'
        title = f'{name}: retrieval of object {scenes[-1].ooi_id}'
        written.append(render_topdown(scenes[-1], path, title=title, overlays=[overlay]))
    return written


def write_ngr_figure(result: M4MResult, path: str | Path) -> Path | None:
    """Figure 4 style: NGR cells and the first CBS solution on the initial scene.

    Returns the file written, or None if the run has no NGR (π̂ failed).
    """
    region = result.trace.goal_region
    if not isinstance(region, SceneGoalRegion) or not result.trace.scenes:
        return None
    overlays: list[NgrCells | MapfPaths] = [NgrCells(region.ngr)]
    if result.trace.mapf and result.trace.mapf[0]:
        overlays.append(MapfPaths(result.trace.mapf[0]))
    scene = result.trace.scenes[0]
    title = f'{scene.name or "scene"}: NGR (gray) and MAPF paths (pink)'
    return render_topdown(scene, path, title=title, overlays=overlays)
