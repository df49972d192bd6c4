"""``m4m demo``: the offline pieces end to end on a reference scene.

Loads a reference scene, draws it (top-down and 3-D), drives the arm through a push in PyBullet
and reports what the validator saw: a check of the drawing and simulation pieces with no
planner and no ROS. ``make demo`` runs the whole system instead (``python -m m4m_ros.demo``: the
ROS node suite plans and executes a retrieval from a replayed perception bag).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from m4m_core.plan.model import PlanStep, StepKind
from m4m_core.render.snapshot import render_snapshot
from m4m_core.render.topdown import render_topdown
from m4m_core.scene.errors import SceneError
from m4m_core.scene.library import load_scene
from m4m_core.sim.scripted import sweep_push
from m4m_core.sim.validator import Validator

DEFAULT_SCENE = '200000'
PUSH_LANE_Y = -0.5
"""y of the demonstration push, metres (the middle of the shelf)."""
PUSH_SPEED = 0.1
"""Tool speed of the demonstration push, m/s."""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``demo`` command."""
    parser = subparsers.add_parser(
        'demo', help='render a reference scene and simulate a push in PyBullet'
    )
    parser.add_argument('--scene', default=DEFAULT_SCENE, help='scene file or reference id')
    parser.add_argument('--seed', type=int, default=0, help='seed of the IK restarts')
    parser.add_argument('--out', type=Path, default=Path('out/demo'), help='output folder')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the demo; exit 0 when every step behaved as reported."""
    try:
        scene = load_scene(args.scene)
    except SceneError as err:
        print(f'm4m demo: {err}', file=sys.stderr)
        return 2
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    print(f'scene {scene.name}: {scene.level} movables, object of interest {scene.ooi_id}')
    topdown = render_topdown(scene, out / f'{scene.name}_topdown.png', title=f'scene {scene.name}')
    snapshot = render_snapshot(scene, out / f'{scene.name}_snapshot.png')
    print(f'pictures: {topdown} {snapshot}')
    push = sweep_push(PUSH_LANE_Y, speed=PUSH_SPEED, rng=np.random.default_rng(args.seed))
    pushed = min(scene.movables, key=lambda o: abs(o.pose.position[1] - PUSH_LANE_Y), default=None)
    step = PlanStep(StepKind.PUSH, push, object_id=pushed.id if pushed else None)
    with Validator(scene) as validator:
        report = validator.run([step])
    moved = {
        obj.id: float(
            np.linalg.norm(np.subtract(report.final_poses[obj.id].position, obj.pose.position))
        )
        for obj in scene.objects
        if obj.id in report.final_poses
    }
    summary = {
        'scene': scene.name,
        'simulated_time': report.simulated_time,
        'wall_time': report.wall_time,
        'violations': [
            v.kind.name.lower() + f' (object {v.object_id})' for v in report.violations
        ],
        'objects_moved_over_1cm': sorted(i for i, d in moved.items() if d > 0.01),
    }
    (out / 'report.json').write_text(report.to_json())
    print(json.dumps(summary, indent=2))
    print('(offline pieces only: `make demo` plans and executes a retrieval with the ROS suite)')
    return 0
