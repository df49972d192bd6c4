"""A 3-D snapshot of a scene and the PR2, rendered by PyBullet's TinyRenderer (no GPU, no GUI).

Immovable obstacles are red, movable objects blue, the object of interest yellow (colours of
`m4m_core.sim.world`). The shelf's top board is left out so the camera, above and in front of
the shelf, sees the clutter; the arm is drawn at the given joint positions.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pybullet
from matplotlib import image as mpl_image

from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.model import Scene
from m4m_core.sim.world import SimWorld

CAMERA_EYE = (-0.3, -0.3, 1.8)
"""Camera position in the planning frame, metres: behind and above the robot."""
CAMERA_TARGET = (0.78, -0.5, 0.82)
"""Point the camera looks at: the middle of the shelf floor."""
FIELD_OF_VIEW = 48.0
"""Vertical field of view in degrees."""


def render_snapshot(
    scene: Scene,
    path: str | Path,
    *,
    arm_positions: Sequence[float] | None = None,
    width: int = 960,
    height: int = 720,
) -> Path:
    """Render the scene (and the PR2) to a PNG file.

    Args:
        scene: the scene to draw, at its object poses.
        path: the PNG file to write (parent folders are created).
        arm_positions: right-arm joint positions in `ARM_JOINTS` order, radians (default: home).
        width: image width in pixels (>= 16).
        height: image height in pixels (>= 16).

    Returns:
        The path written.
    """
    if width < 16 or height < 16:
        msg = f'the image must be at least 16 x 16 pixels, got {width} x {height}'
        raise ValueError(msg)
    world = SimWorld(scene)
    try:
        world.reset_arm(arm_positions or HOME_ARM_POSITIONS, fingers=0.2)
        client = world.client
        if scene.shelf_parts:
            top = max(scene.shelf_parts, key=lambda o: o.pose.position[2])
            client.resetBasePositionAndOrientation(
                world.body_of[top.id], [0, 0, -10], [0, 0, 0, 1]
            )
        view = client.computeViewMatrix(
            cameraEyePosition=CAMERA_EYE,
            cameraTargetPosition=CAMERA_TARGET,
            cameraUpVector=[0, 0, 1],
        )
        projection = client.computeProjectionMatrixFOV(
            fov=FIELD_OF_VIEW, aspect=width / height, nearVal=0.05, farVal=10.0
        )
        image = client.getCameraImage(
            width,
            height,
            view,
            projection,
            renderer=pybullet.ER_TINY_RENDERER,
            lightDirection=[-1.0, 1.0, 3.0],
            shadow=0,
        )
    finally:
        world.close()
    rgb = np.reshape(np.asarray(image[2], dtype=np.uint8), (height, width, 4))[:, :, :3]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    mpl_image.imsave(out, rgb, format='png')
    return out
