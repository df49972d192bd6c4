"""A plan executed again in PyBullet, filmed from behind the PR2: an animated GIF and the scenes.

`replay_plan` runs a plan on `m4m_core.sim.live.LiveSim` (the physics of ``sim_pr2``) in the
order the ROS executor runs it: a push step opens the fingers to the push angle and follows its
trajectory; a retrieval closes the fingers, follows its trajectory to the waypoint
``grasp_index``, opens the gripper, moves on into the grasp pose, closes the gripper on the
object and follows the rest; every step ends with a settle. The arm starts at the first
waypoint. Every ``frame_period`` simulated seconds the scene is rendered with PyBullet's
TinyRenderer (no GPU) from the camera of `m4m_core.render.snapshot` (behind and above the robot,
looking into the shelf; the top board is drawn see-through, which leaves the physics alone);
after every step the objects' poses are kept as a scene (the Figure 2 stages). `write_gif`
stores the frames as a looping GIF.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pybullet
from PIL import Image

from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind
from m4m_core.render.snapshot import CAMERA_EYE, CAMERA_TARGET, FIELD_OF_VIEW
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.constraints import Violation
from m4m_core.sim.live import LiveSim
from m4m_core.sim.world import STEPS_PER_SECOND

PUSH_FINGERS = 0.2
"""Finger angle during pushes, radians (the executor's ``push_gripper_position``)."""
OPEN_FINGERS = 0.5
"""Finger angle of the opened gripper, radians (the executor's ``gripper_open_position``)."""
GRIPPER_DURATION = 1.0
"""Duration of the grasp's opening and closing, seconds."""
FINGER_SPEED = 0.5
"""Speed of the other finger moves, rad/s."""
SETTLE = 2.0
"""Wait after each plan step, seconds."""


@dataclass(frozen=True, slots=True)
class ReplayOptions:
    """How the replay is filmed.

    Attributes:
        frame_period: simulated seconds between frames (> 0); 0.5 at 4 frames a second plays
            the execution at twice its speed.
        width: image width in pixels (>= 16).
        height: image height in pixels (>= 16).
        film: render frames at all (False: only the stage scenes and violations).
    """

    frame_period: float = 0.5
    width: int = 480
    height: int = 360
    film: bool = True

    def __post_init__(self) -> None:
        if not self.frame_period > 0.0:
            msg = f'frame_period must be > 0 s, got {self.frame_period}'
            raise ValueError(msg)
        if self.width < 16 or self.height < 16:
            msg = f'the image must be at least 16 x 16 pixels, got {self.width} x {self.height}'
            raise ValueError(msg)


@dataclass(slots=True)
class Replay:
    """What a replay produced.

    Attributes:
        frames: RGB images, (height, width, 3) uint8 each, in time order.
        stages: the scene before the plan and after each of its steps.
        violations: every constraint violation the simulation reported.
        retrieved: the object of interest was carried out of the shelf.
        simulated_time: simulated seconds.
    """

    frames: list[np.ndarray] = field(default_factory=list)
    stages: list[Scene] = field(default_factory=list)
    violations: list[Violation] = field(default_factory=list)
    retrieved: bool = False
    simulated_time: float = 0.0


class _Film:
    """Steps a `LiveSim` and renders a frame every ``frame_period`` simulated seconds."""

    def __init__(self, sim: LiveSim, options: ReplayOptions, replay: Replay) -> None:
        self.sim = sim
        self.options = options
        self.replay = replay
        self.frame_steps = max(round(options.frame_period * STEPS_PER_SECOND), 1)
        self.next_frame = 0
        world = sim.world
        client = world.client
        if sim.scene.shelf_parts:  # the top board is drawn see-through: the camera looks in
            top = max(sim.scene.shelf_parts, key=lambda o: o.pose.position[2])
            client.changeVisualShape(world.body_of[top.id], -1, rgbaColor=[0.0, 0.0, 0.0, 0.0])
        self.view = client.computeViewMatrix(
            cameraEyePosition=CAMERA_EYE,
            cameraTargetPosition=CAMERA_TARGET,
            cameraUpVector=[0, 0, 1],
        )
        self.projection = client.computeProjectionMatrixFOV(
            fov=FIELD_OF_VIEW, aspect=options.width / options.height, nearVal=0.05, farVal=10.0
        )

    def frame(self) -> None:
        """Render the world as it is now."""
        width, height = self.options.width, self.options.height
        image = self.sim.world.client.getCameraImage(
            width,
            height,
            self.view,
            self.projection,
            renderer=pybullet.ER_TINY_RENDERER,
            lightDirection=[-1.0, 1.0, 3.0],
            shadow=0,
        )
        rgba = np.reshape(np.asarray(image[2], dtype=np.uint8), (height, width, 4))
        self.replay.frames.append(np.ascontiguousarray(rgba[:, :, :3]))

    def advance(self, duration: float) -> None:
        """Advance ``duration`` simulated seconds (whole physics steps), filming on the way."""
        sim, film = self.sim, self.options.film
        left = round(duration * STEPS_PER_SECOND)
        while left > 0:
            if film and sim.steps >= self.next_frame:
                self.frame()
                self.next_frame += self.frame_steps
            chunk = min(left, self.next_frame - sim.steps) if film else left
            sim.step(chunk)
            left -= chunk

    def follow(self, trajectory: JointTrajectory | None) -> None:
        """Follow ``trajectory`` to its end (None: nothing to do)."""
        if trajectory is None:
            return
        self.sim.follow(trajectory)
        self.advance(trajectory.duration)

    def grip(self, position: float, duration: float | None) -> None:
        """Move the fingers to ``position`` in ``duration`` s (None: at `FINGER_SPEED`, if off)."""
        if duration is None:
            gap = abs(self.sim.world.finger_positions()[0] - position)
            if gap < 0.01:
                return
            duration = gap / FINGER_SPEED
        self.sim.command_gripper(position, duration)
        self.advance(duration + 0.05)


def _execute(film: _Film, step: PlanStep) -> None:
    """One plan step, in the executor's order, then the settle."""
    trajectory = step.trajectory
    if step.kind is StepKind.PUSH:
        film.grip(PUSH_FINGERS, None)
        film.follow(trajectory)
    else:
        assert step.grasp_index is not None  # PlanStep guarantees it for retrievals
        grasp, last = step.grasp_index, len(trajectory.points) - 1
        film.grip(0.0, None)
        film.follow(trajectory.span(0, grasp))
        film.grip(OPEN_FINGERS, GRIPPER_DURATION)
        film.follow(trajectory.span(grasp, grasp + 1))
        film.grip(0.0, GRIPPER_DURATION)
        film.follow(trajectory.span(grasp + 1, last))
    film.advance(SETTLE)


def _scene_now(scene: Scene, sim: LiveSim) -> Scene:
    poses = sim.object_poses()
    objects = tuple(
        replace(o, pose=poses[o.id]) if o.kind is not ObjectKind.SHELF and o.id in poses else o
        for o in scene.objects
    )
    return replace(scene, objects=objects)


def replay_plan(scene: Scene, plan: Plan, options: ReplayOptions | None = None) -> Replay:
    """Execute ``plan`` in ``scene`` again in PyBullet, filming it (see the module docstring)."""
    options = options or ReplayOptions()
    replay = Replay(stages=[scene])
    with LiveSim(scene) as sim:
        if plan.steps:
            sim.reset(plan.steps[0].trajectory.arm_positions(0))
        film = _Film(sim, options, replay)
        for step in plan.steps:
            _execute(film, step)
            replay.stages.append(_scene_now(scene, sim))
        if options.film and sim.steps > film.next_frame - film.frame_steps:
            film.frame()  # the end, unless a frame was just taken
        replay.violations = list(sim.violations)
        replay.retrieved = sim.status().retrieved
        replay.simulated_time = sim.time
    return replay


def write_gif(frames: Sequence[np.ndarray], path: str | Path, *, fps: float = 4.0) -> Path:
    """Write RGB frames as a looping animated GIF at ``fps`` frames a second.

    Raises:
        ValueError: no frames, or ``fps`` not > 0.
    """
    if not frames:
        msg = 'a GIF needs at least one frame'
        raise ValueError(msg)
    if not fps > 0.0:
        msg = f'fps must be > 0, got {fps}'
        raise ValueError(msg)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    images = [
        Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT) for f in frames
    ]
    images[0].save(
        out,
        save_all=True,
        append_images=images[1:],
        duration=round(1000.0 / fps),
        loop=0,
        optimize=True,
    )
    return out
