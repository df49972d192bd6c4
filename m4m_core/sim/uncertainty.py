"""The uncertainty a plan meets: perturbed copies of a scene that are still valid scenes.

Perception places objects to a few millimetres, and masses and friction coefficients are
estimates; the paper's own PR2 runs failed where the model and the world differed (§V-D). The
model here perturbs every object but the shelf independently:

- its x and y by N(0, `UncertaintyOptions.position_sigma`) each, its yaw about its own z axis by
  N(0, `yaw_sigma`) (it stays resting on the floor: its height and tilt do not change);
- its mass by a factor U(`mass_scale`) and its friction coefficient by a factor
  U(`friction_scale`).

A perturbed scene is always a valid scene (`m4m_core.scene.validation.validate_scene`): an
object whose perturbed pose leaves the shelf or overlaps another object by more than the
validation tolerance is drawn again, up to `max_redraws` times, and keeps its nominal pose if no
draw fits (the other objects keep theirs). `perturbed_worlds` draws a run's worlds from its seed,
one generator per world, so world k is the same whatever number of worlds is asked for.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from m4m_core.errors import OptionsError
from m4m_core.geometry import Pose, quaternion_from_matrix
from m4m_core.options import bound, check_options
from m4m_core.scene.model import ObjectKind, Scene, SceneObject
from m4m_core.scene.validation import (
    PENETRATION_TOLERANCE,
    containment_problem,
    objects_collide,
    validate_scene,
)

WORLD_STREAM = 0x6D346D
"""Mixed into each world's seed, so that the worlds' generators differ from the planner's."""


@dataclass(frozen=True, slots=True)
class UncertaintyOptions:
    """The uncertainty model (module docstring).

    Attributes:
        position_sigma: standard deviation of each of x and y, metres, in [0, 0.05].
        yaw_sigma: standard deviation of the yaw about the object's z axis, radians, in
            [0, 0.5].
        mass_scale: (low, high) of the uniform factor on each mass, each in (0, 10], low <= high.
        friction_scale: (low, high) of the uniform factor on each friction coefficient, each in
            (0, 10], low <= high.
        max_redraws: draws of an object's pose before it keeps its nominal one (>= 1).
    """

    position_sigma: float = field(default=0.003, metadata=bound(unit='m', min=0.0, max=0.05))
    yaw_sigma: float = field(default=0.03, metadata=bound(unit='rad', min=0.0, max=0.5))
    mass_scale: tuple[float, float] = field(
        default=(0.7, 1.3), metadata=bound(min=0.0, min_exclusive=True, max=10.0, length=2)
    )
    friction_scale: tuple[float, float] = field(
        default=(0.8, 1.2), metadata=bound(min=0.0, min_exclusive=True, max=10.0, length=2)
    )
    max_redraws: int = field(default=20, metadata=bound(min=1, max=1000))

    def __post_init__(self) -> None:
        check_options(self)
        for name in ('mass_scale', 'friction_scale'):  # relates a tuple's two elements
            low, high = getattr(self, name)
            if low > high:
                msg = f'UncertaintyOptions.{name} must have low <= high, got ({low}, {high})'
                raise OptionsError(msg)


def perturb_scene(scene: Scene, options: UncertaintyOptions, rng: np.random.Generator) -> Scene:
    """One perturbed copy of ``scene`` (module docstring); the name gains a ``~`` suffix.

    Args:
        scene: the nominal scene (valid).
        options: the uncertainty model.
        rng: the world's generator; every draw comes from it, in object id order.
    """
    objects = list(scene.objects)
    for index, obj in enumerate(objects):
        if obj.kind is ObjectKind.SHELF:
            continue
        mass = obj.mass * float(rng.uniform(*options.mass_scale))
        friction = obj.friction * float(rng.uniform(*options.friction_scale))
        pose = obj.pose
        for _ in range(options.max_redraws):
            dx, dy = rng.normal(0.0, options.position_sigma, size=2)
            candidate = obj.moved_to(_shifted(obj.pose, float(dx), float(dy), rng, options))
            others = objects[:index] + objects[index + 1 :]
            if _fits(candidate, others):
                pose = candidate.pose
                break
        objects[index] = dataclasses.replace(obj, pose=pose, mass=mass, friction=friction)
    perturbed = dataclasses.replace(scene.with_objects(objects), name=f'{scene.name}~')
    validate_scene(perturbed)  # by construction; a failure here is a bug, not bad input
    return perturbed


def perturbed_worlds(
    scene: Scene, options: UncertaintyOptions, seed: int, count: int
) -> tuple[Scene, ...]:
    """The ``count`` perturbed worlds of a run with ``seed`` (world k from its own generator)."""
    return tuple(
        perturb_scene(scene, options, np.random.default_rng([seed, WORLD_STREAM, k]))
        for k in range(count)
    )


def _shifted(
    pose: Pose, dx: float, dy: float, rng: np.random.Generator, options: UncertaintyOptions
) -> Pose:
    """``pose`` moved by (dx, dy) and turned by a drawn yaw about its own z axis."""
    yaw = float(rng.normal(0.0, options.yaw_sigma))
    x, y, z = pose.position
    c, s = math.cos(yaw), math.sin(yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Pose((x + dx, y + dy, z), quaternion_from_matrix(pose.rotation() @ turn))


def _fits(obj: SceneObject, others: list[SceneObject]) -> bool:
    """True if ``obj`` is inside the shelf and overlaps no other object beyond the tolerance."""
    if containment_problem(obj):
        return False
    return not any(
        objects_collide(obj, other, margin=-PENETRATION_TOLERANCE)
        for other in others
        if math.dist(obj.pose.position[:2], other.pose.position[:2]) < _reach(obj) + _reach(other)
        or other.kind is ObjectKind.SHELF
    )


def _reach(obj: SceneObject) -> float:
    """A radius in the plane that contains the object whatever its yaw, metres."""
    hx, hy, _ = obj.half_extents
    return math.hypot(hx, hy)
