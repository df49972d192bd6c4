"""The pictures of an executed plan: Figure 2 stages, the Figure 4 region, a GIF, the solution.

`write_execution_pictures` replays the plan in PyBullet (`m4m_core.render.replay`) and writes,
into one folder:

- the Figure 2 sequence (`m4m_core.render.figures.write_stages`): ``00_initial.png``, one
  ``NN_push_<id>.png`` per push (the replay's scene after it, the push step's grasp-frame path
  and the pushed object's move as an arrow) and ``NN_retrieval.png`` (the retrieval's path on
  the final scene, its title counting the pushes);
- ``ngr_mapf.png``, the Figure 4 style NGR and MAPF paths, when they are given;
- ``execution.gif``, the replay filmed from behind the PR2;
- ``solution.png``, the grasp frame's path of every plan step on the initial scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

from m4m_core.plan.model import Plan, StepKind
from m4m_core.render.figures import grasp_frame_path, write_region_figure, write_stages
from m4m_core.render.replay import Replay, ReplayOptions, replay_plan, write_gif
from m4m_core.render.topdown import render_topdown
from m4m_core.robot.kinematics import default_arm
from m4m_core.scene.model import Scene

Region = tuple[np.ndarray, float, list[np.ndarray]]
"""NGR column centres (M, 2) and the cell side, and MAPF paths (N, 2) each, metres."""


def write_solution(scene: Scene, plan: Plan, path: str | Path) -> Path:
    """Top-down PNG: the scene and the grasp frame's path of every plan step."""
    arm = default_arm()

    def paths(ax: Axes) -> None:
        for index, step in enumerate(plan.steps):
            xyz = grasp_frame_path(step.trajectory, arm)
            push = step.kind is StepKind.PUSH
            label = f'push {index + 1} (object {step.object_id})' if push else 'retrieval'
            ax.plot(xyz[:, 0], xyz[:, 1], '--' if push else '-', linewidth=1.5, label=label)
        if plan.steps:
            ax.legend(loc='lower left', fontsize=7)

    pushes = sum(1 for s in plan.steps if s.kind is StepKind.PUSH)
    tail = ', then the retrieval' if plan.retrieval is not None else ' (no retrieval found)'
    title = f'{scene.name or "scene"}: {pushes} push(es){tail}'
    return render_topdown(scene, path, title=title, overlays=[paths])


def write_execution_pictures(
    scene: Scene,
    plan: Plan,
    folder: str | Path,
    region: Region | None = None,
    *,
    options: ReplayOptions | None = None,
    fps: float = 4.0,
) -> tuple[list[Path], Replay]:
    """Replay ``plan`` in ``scene`` and write its pictures (see the module docstring).

    Args:
        scene: the scene the plan was executed in.
        plan: the executed plan.
        folder: where the files go (created).
        region: the NGR and MAPF paths to draw, if any.
        options: how the replay is filmed (default `ReplayOptions`: a frame every 0.5 s).
        fps: frames a second of the GIF (> 0).

    Returns:
        the files written, in the order above, and the replay.
    """
    out = Path(folder)
    replay = replay_plan(scene, plan, options)
    arm = default_arm()
    pushes = [
        (s.object_id, grasp_frame_path(s.trajectory, arm))
        for s in plan.steps
        if s.kind is StepKind.PUSH and s.object_id is not None
    ]
    retrieval = plan.retrieval
    path = None if retrieval is None else grasp_frame_path(retrieval.trajectory, arm)
    written = write_stages(replay.stages, pushes, path, out, displacements=True)
    if region is not None:
        centres, resolution, mapf = region
        written.append(write_region_figure(scene, centres, resolution, mapf, out / 'ngr_mapf.png'))
    if replay.frames:
        written.append(write_gif(replay.frames, out / 'execution.gif', fps=fps))
    written.append(write_solution(scene, plan, out / 'solution.png'))
    return written, replay
