"""The filmed replay of a plan (`m4m_core.render.replay`) and the pictures drawn from it
(`m4m_core.render.execution`).

A small plan in a lane scene of `sim_scenes`: the tool pushes a cylinder 5 cm deeper into the
shelf, comes back along the lane (a second push step), then a retrieval approaches, opens,
closes and lifts out of the shelf.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from sim_scenes import LANE_Y, cylinder, lane_configurations, lane_grasp_lines, lane_scene

from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind
from m4m_core.render.execution import write_execution_pictures
from m4m_core.render.replay import Replay, ReplayOptions, replay_plan, write_gif
from m4m_core.scene.model import ObjectKind, Scene

PUSHED = 7
LANE_END = 0.60
GRASP_X = 0.57
"""x of the lane grasp, metres: in front of the pushed cylinder (the OoI stays at the back)."""
MAX_GIF_BYTES = 5_000_000


def _timed(configurations: list[tuple[float, ...]], durations: list[float]) -> JointTrajectory:
    times = [0.0, *np.cumsum(durations).tolist()]
    return JointTrajectory.from_arrays(times, configurations)


@pytest.fixture(scope='module')
def scene() -> Scene:
    pushed = cylinder(PUSHED, ObjectKind.MOVABLE, 0.55, LANE_Y, 0.05, 0.15)
    return lane_scene(replace(pushed, friction=0.4))


@pytest.fixture(scope='module')
def plan() -> Plan:
    line = list(lane_configurations(LANE_END))
    segment = 0.01 / 0.1  # 1 cm waypoints at 0.1 m/s
    forth = _timed(line, [segment] * (len(line) - 1))
    back = _timed(line[::-1], [segment] * (len(line) - 1))
    pre, grasp, lift, out = lane_grasp_lines(GRASP_X)
    configurations = [line[0], pre[0], grasp[0], *lift[1:], *out[1:]]
    durations = [1.0, 1.0] + [0.1] * (len(configurations) - 3)
    retrieval = _timed(configurations, durations)
    return Plan(
        'lane',
        (
            PlanStep(StepKind.PUSH, forth, object_id=PUSHED),
            PlanStep(StepKind.PUSH, back, object_id=PUSHED),
            PlanStep(StepKind.RETRIEVE, retrieval, grasp_index=1),
        ),
    )


@pytest.fixture(scope='module')
def replay(scene: Scene, plan: Plan) -> Replay:
    return replay_plan(scene, plan, ReplayOptions(frame_period=0.5, width=240, height=180))


def test_the_replay_keeps_a_scene_per_stage_and_films_every_half_second(
    scene: Scene, plan: Plan, replay: Replay
) -> None:
    assert len(replay.stages) == len(plan.steps) + 1
    assert replay.stages[0] == scene
    before = replay.stages[0][PUSHED].pose.position
    after = replay.stages[1][PUSHED].pose.position
    assert after[0] - before[0] > 0.02  # pushed deeper into the shelf
    assert math.isclose(after[1], LANE_Y, abs_tol=0.02)
    assert replay.stages[2][PUSHED].pose.position == pytest.approx(after, abs=0.005)  # left
    frames = replay.frames
    assert len(frames) == math.ceil(replay.simulated_time / 0.5 - 1e-9) + 1
    assert all(f.shape == (180, 240, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[len(frames) // 2])  # the arm moved


def test_the_execution_pictures_are_the_stages_the_region_the_gif_and_the_solution(
    scene: Scene, plan: Plan, tmp_path: Path
) -> None:
    region = (np.array([[0.5, -0.5], [0.52, -0.5]]), 0.02, [np.array([[0.55, -0.5], [0.6, -0.4]])])
    options = ReplayOptions(frame_period=0.5, width=240, height=180)
    files, replay = write_execution_pictures(scene, plan, tmp_path, region, options=options)
    names = [f.name for f in files]
    assert names == [
        '00_initial.png',
        '01_push_7.png',
        '02_push_7.png',
        '03_retrieval.png',
        'ngr_mapf.png',
        'execution.gif',
        'solution.png',
    ]
    pushes = sum(1 for step in plan.steps if step.kind is StepKind.PUSH)
    assert len([n for n in names if n[:2].isdigit()]) == pushes + 2
    assert all(f.is_file() and f.stat().st_size > 0 for f in files)
    assert all(f.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' for f in files if f.suffix == '.png')
    gif = tmp_path / 'execution.gif'
    assert gif.stat().st_size < MAX_GIF_BYTES
    with Image.open(gif) as image:
        assert image.format == 'GIF'
        count = int(getattr(image, 'n_frames', 1))
        assert 1 < count <= len(replay.frames)  # still frames are merged
        durations = []
        for index in range(count):
            image.seek(index)
            durations.append(image.info['duration'])
    assert sum(durations) == 250 * len(replay.frames)  # 4 frames a second


def test_gif_arguments_are_checked(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='at least one frame'):
        write_gif([], tmp_path / 'x.gif')
    with pytest.raises(ValueError, match='fps'):
        write_gif([np.zeros((16, 16, 3), np.uint8)], tmp_path / 'x.gif', fps=0.0)
    with pytest.raises(ValueError, match='frame_period'):
        ReplayOptions(frame_period=0.0)
