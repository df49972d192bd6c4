"""Pictures of an M4M run, drawn on the top-down scene view (`m4m_core.render.topdown`).

- Figure 2 style (`write_sequence` from a planner result, `write_stages` from any scenes and
  paths, e.g. a replayed execution): the initial scene, the scene after each push (the push's
  tool path as a cyan arrow), and the final scene with the retrieval's grasp-frame path.
- Figure 4 style (`write_ngr_figure` from a planner result, `write_region_figure` from cell
  centres and paths): the NGR's 2-D footprint as gray cells with the first CBS solution's paths
  in pink (paper Fig. 4, right).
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
from m4m_core.scene.model import Scene

NGR_COLOR = (0.6, 0.6, 0.6)
PATH_COLOR = (1.0, 0.4, 0.7)
PUSH_COLOR = (0.0, 0.75, 0.85)
RETRIEVAL_COLOR = (0.1, 0.6, 0.1)
MOVE_COLOR = (0.55, 0.0, 0.55)


class NgrCells:
    """Overlay: grid columns as gray squares.

    Args:
        centres: (M, 2) cell centres, metres.
        resolution: cell side, metres.
    """

    def __init__(self, centres: np.ndarray, resolution: float) -> None:
        self.centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
        self.resolution = resolution

    def __call__(self, ax: Axes) -> None:
        """Draw the cells."""
        res = self.resolution
        for cx, cy in self.centres:
            corner = (cx - res / 2, cy - res / 2)
            cell = Rectangle(corner, res, res, facecolor=NGR_COLOR, edgecolor='none', alpha=0.6)
            cell.set_zorder(Layer.CELLS)
            ax.add_patch(cell)


class MapfPaths:
    """Overlay: each moving agent's path, (N, 2) points in metres, as a pink line and end dot."""

    def __init__(self, paths: Sequence[np.ndarray]) -> None:
        self.paths = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in paths]

    def __call__(self, ax: Axes) -> None:
        """Draw the paths."""
        for xy in self.paths:
            ax.plot(xy[:, 0], xy[:, 1], color=PATH_COLOR, linewidth=2, zorder=Layer.PATHS)
            ax.plot(*xy[-1], 'o', color=PATH_COLOR, markersize=4, zorder=Layer.PATHS)


def ngr_cell_centres(ngr: NGR) -> np.ndarray:
    """(M, 2) centres of the NGR's occupied columns, metres."""
    return np.asarray(ngr.origin[:2] + ngr.footprint_cells() * ngr.resolution, dtype=np.float64)


def mapf_paths(mapf: MapfResult) -> list[np.ndarray]:
    """(N, 2) positions of each moved agent's path, metres."""
    return [
        np.array([path.pose(t).position[:2] for t in range(len(path.cells))])
        for path in mapf.paths
        if path.moved
    ]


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


def write_stages(
    stages: Sequence[Scene],
    pushes: Sequence[tuple[int, np.ndarray]],
    retrieval: np.ndarray | None,
    folder: str | Path,
    *,
    displacements: bool = False,
) -> list[Path]:
    """Figure 2 style: one PNG per stage of a plan; returns the files written, in order.

    Args:
        stages: the initial scene, then the scene after each push (at least ``len(pushes) + 1``
            scenes; the retrieval is drawn on the last).
        pushes: per push, the pushed object's id and the push's (N, 2+) tool path, metres.
        retrieval: the retrieval's (N, 2+) grasp-frame path, metres; None: no retrieval.
        folder: where the files go (created).
        displacements: draw each push's tool path without an arrow head and, as an arrow, the
            pushed object's move from one stage to the next (for tool paths that include the
            approach and the retreat, as a plan step's grasp-frame path does).

    Files: ``00_initial.png``, ``NN_push_<id>.png`` per push (the scene after it), and
    ``NN_retrieval.png`` when there is a retrieval; the retrieval's title counts the pushes.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    if not stages:
        return []
    name = stages[0].name or 'scene'
    written = [render_topdown(stages[0], out / '00_initial.png', title=f'{name}: initial')]
    for index, ((object_id, points), scene) in enumerate(
        zip(pushes, stages[1 : len(pushes) + 1], strict=True), start=1
    ):
        title = f'{name}: after push {index} (object {object_id})'
        overlays = [Polyline(points, PUSH_COLOR, arrow=not displacements)]
        if displacements and object_id in scene and object_id in stages[index - 1]:
            moved = [stages[index - 1][object_id].pose.position, scene[object_id].pose.position]
            overlays.append(Polyline(moved, MOVE_COLOR, arrow=True))
        path = out / f'{index:02d}_push_{object_id}.png'
        written.append(render_topdown(scene, path, title=title, overlays=overlays))
    if retrieval is not None:
        index = len(pushes) + 1
        overlay = Polyline(retrieval, RETRIEVAL_COLOR, arrow=False)
        path = out / f'{index:02d}_retrieval.png'
        last = stages[-1]
        title = f'{name}: {len(pushes)} push(es), then the retrieval of object {last.ooi_id}'
        written.append(render_topdown(last, path, title=title, overlays=[overlay]))
    return written


def write_sequence(result: M4MResult, folder: str | Path) -> list[Path]:
    """Figure 2 style pictures of a planner result (`write_stages` on its trace)."""
    scenes = result.trace.scenes
    pushes = [(push.object_id, np.asarray(push.push_points)) for push in result.trace.pushes]
    retrieval = result.plan.retrieval
    path = None if retrieval is None else grasp_frame_path(retrieval.trajectory, default_arm())
    return write_stages(scenes, pushes, path, folder)


def write_region_figure(
    scene: Scene,
    centres: np.ndarray,
    resolution: float,
    paths: Sequence[np.ndarray],
    path: str | Path,
) -> Path:
    """Figure 4 style: NGR cells (gray, centres and side in metres) and MAPF paths (pink)."""
    overlays: list[NgrCells | MapfPaths] = [NgrCells(centres, resolution)]
    if paths:
        overlays.append(MapfPaths(paths))
    title = f'{scene.name or "scene"}: NGR (gray) and MAPF paths (pink)'
    return render_topdown(scene, path, title=title, overlays=overlays)


def write_ngr_figure(result: M4MResult, path: str | Path) -> Path | None:
    """Figure 4 style: NGR cells and the first CBS solution on the initial scene.

    Returns the file written, or None if the run has no NGR (π̂ failed).
    """
    region = result.trace.goal_region
    if not isinstance(region, SceneGoalRegion) or not result.trace.scenes:
        return None
    first = result.trace.mapf[0] if result.trace.mapf else None
    paths = mapf_paths(first) if first else []
    ngr = region.ngr
    return write_region_figure(
        result.trace.scenes[0], ngr_cell_centres(ngr), ngr.resolution, paths, path
    )
