"""Random shelf scenes like the benchmark's (docs/reference.md §1.5, §1.6, §12.3).

The procedure follows the reference code and what the 400 published scenes show:

1. Place the immovables (5, the OoI among them), then nothing else yet. Each object is a box or
   a cylinder with probability ½; half-sizes max(0.03, U·0.08) m (cylinders: radius), box
   half-height max(0.09, U·0.2) m, cylinder height max(0.15, U·0.2) m; the centre is uniform
   over the floor shrunk by the unrotated half-size, yaw U[0, 2π), resting exactly on the floor
   (z = 0.77 + half-height). Mass U[0, 0.5) kg, clamped to at least `min_mass` (a mass of 0
   would make the body static), μ U[0.8, 1.2]. An object that does not fit inside the shelf or
   comes closer than `object_clearance` to a placed one (exact test, python-fcl) is re-drawn.
2. Choose the OoI: the immovables are tried in order (as the dataset's OoI statistics suggest),
   each with up to `pregrasp_samples` pre-grasps 0.075-0.125 m from its centre at its centre
   height, yaw in [-70°, 80°] pointing at it. A pre-grasp is accepted if a gripper-sized box behind
   it is clear of the shelf and the other immovables and the injected `PregraspCheck` (by default:
   the arm's IK reaches it) agrees. The published pre-grasps pass the same clearance test (all 400)
   while 188 of them are blocked by movables: movables are placed after the pre-grasp and may block
   it, which is what makes rearrangement necessary. The default check also asks IK for the grasp
   and lift poses that follow (docs/reference.md §3.4).
3. Place the movables as in step 1.

If an object cannot be placed or no OoI has a feasible pre-grasp, the whole scene is drawn again.
Every number comes from the injected generator: the same seed gives the same scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from m4m_core.errors import OptionsError
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.robot.ik import IKOptions, IKSolver, IKStatus
from m4m_core.scene.errors import SceneError
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape
from m4m_core.scene.shelf import FLOOR_TOP_Z, INTERIOR_MAX, INTERIOR_MIN
from m4m_core.scene.validation import (
    containment_problem,
    objects_collide,
    reference_shelf_parts,
)

FIRST_OBJECT_ID = 6
"""Ids 1-5 are the shelf parts; objects follow, immovables first (as in the benchmark)."""


class PregraspCheck(Protocol):
    """Decides whether the robot can take a pre-grasp pose (e.g. IK reachability)."""

    def __call__(self, scene: Scene, pregrasp: Pose) -> bool:
        """True if ``pregrasp`` is feasible.

        Args:
            scene: the shelf with the immovables placed so far; ``scene.ooi`` is the candidate
                object of interest, movables are not placed yet.
            pregrasp: the candidate pose of the gripper's planning frame.
        """
        ...


class IKPregraspCheck:
    """A `PregraspCheck` asking the right arm's IK for the pre-grasp, grasp and lift poses.

    The grasp and lift follow the reference planner (docs/reference.md §3.4): the grasp frame at
    the OoI centre plus `GRASP_ADVANCE` along the approach yaw, at the pre-grasp height and
    orientation, and the lift `LIFT_HEIGHT` above the grasp. Joint limits only: arm
    collisions are the planner's concern (the clutter is meant to be in the way).

    Args:
        rng: random starts for the IK solver (keep it separate from the scene's generator).
        solver: the IK solver (default: the project's PR2 model with `IK_RESTARTS` starts).
    """

    IK_RESTARTS = 32
    """Random starts of the default solver (fewer than `IKOptions`' default: a candidate that
    fails costs a full search, and another candidate is cheap)."""
    GRASP_ADVANCE = 0.025
    """Grasp position beyond the OoI centre along the approach, in m."""
    LIFT_HEIGHT = 0.075
    """Lift of the grasped OoI, in m."""

    def __init__(self, rng: np.random.Generator, solver: IKSolver | None = None) -> None:
        self._rng = rng
        default = IKSolver(options=IKOptions(restarts=self.IK_RESTARTS))
        self._solver = solver if solver is not None else default

    def __call__(self, scene: Scene, pregrasp: Pose) -> bool:
        """True if IK finds solutions for the pre-grasp, the grasp and the lift."""
        approach = pregrasp.rotation()[:, 0]
        ox, oy, _ = scene.ooi.pose.position
        z = pregrasp.position[2]
        gx, gy = ox + self.GRASP_ADVANCE * approach[0], oy + self.GRASP_ADVANCE * approach[1]
        targets = (
            pregrasp,
            pregrasp.with_position(float(gx), float(gy), z),
            pregrasp.with_position(float(gx), float(gy), z + self.LIFT_HEIGHT),
        )
        return all(
            self._solver.solve(target, self._rng).status is IKStatus.SUCCESS for target in targets
        )


@dataclass(frozen=True, slots=True)
class GeneratorOptions:
    """Parameters of the random scene generator (defaults: docs/reference.md §1.6, §12.3).

    Attributes:
        immovables: immovable objects including the OoI (>= 1).
        min_half_size: lower clamp of box half-sizes and cylinder radii, in m (> 0).
        max_half_size: scale of the uniform half-size draw, in m (>= min_half_size).
        box_min_half_height: lower clamp of box half-heights, in m (> 0).
        cylinder_min_height: lower clamp of cylinder (full) heights, in m (> 0).
        max_height: scale of the uniform draws of box half-height and cylinder height, in m
            (> 0).
        max_mass: scale of the uniform mass draw, in kg (> min_mass).
        min_mass: lower clamp of the mass, in kg (> 0).
        friction_range: (low, high) of the uniform friction draw, dimensionless (0 <= low <=
            high).
        object_clearance: smallest gap between two objects, in m (>= 0).
        placement_attempts: draws per object before the scene is restarted (>= 1).
        scene_attempts: restarts before giving up with a `SceneError` (>= 1).
        pregrasp_distance: (min, max) distance of the pre-grasp from the OoI centre, in m
            (0 < min <= max).
        pregrasp_yaw: (min, max) approach yaw of the pre-grasp, in rad (min <= max).
        pregrasp_samples: pre-grasp candidates tried per immovable (>= 1).
        gripper_length: length of the gripper box behind the planning frame, in m (> 0): the
            PR2 palm and open fingers span about 0.17 m (docs/reference.md §9.3).
        gripper_half_width: half width of the gripper box across the approach, in m (> 0).
        gripper_half_height: half height of the gripper box, in m (> 0).
    """

    immovables: int = field(default=5, metadata=bound(min=1))
    min_half_size: float = field(
        default=0.03, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    max_half_size: float = field(default=0.08, metadata=bound(unit='m'))
    box_min_half_height: float = field(
        default=0.09, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    cylinder_min_height: float = field(
        default=0.15, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    max_height: float = field(default=0.2, metadata=bound(unit='m', min=0.0, min_exclusive=True))
    max_mass: float = field(default=0.5, metadata=bound(unit='kg'))
    min_mass: float = field(default=0.01, metadata=bound(unit='kg', min=0.0, min_exclusive=True))
    friction_range: tuple[float, float] = field(default=(0.8, 1.2), metadata=bound(min=0.0))
    object_clearance: float = field(default=0.001, metadata=bound(unit='m', min=0.0))
    placement_attempts: int = field(default=500, metadata=bound(min=1))
    scene_attempts: int = field(default=50, metadata=bound(min=1))
    pregrasp_distance: tuple[float, float] = field(
        default=(0.075, 0.125), metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    pregrasp_yaw: tuple[float, float] = field(
        default=(math.radians(-70.0), math.radians(80.0)), metadata=bound(unit='rad')
    )
    pregrasp_samples: int = field(default=30, metadata=bound(min=1))
    gripper_length: float = field(
        default=0.17, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    gripper_half_width: float = field(
        default=0.06, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    gripper_half_height: float = field(
        default=0.03, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )

    def __post_init__(self) -> None:
        check_options(self)
        # (low, high) pairs, which per-field bounds cannot relate
        ranges = {
            'half sizes (min_half_size, max_half_size)': (self.min_half_size, self.max_half_size),
            'masses (min_mass, max_mass)': (self.min_mass, self.max_mass),
            'friction_range': self.friction_range,
            'pregrasp_distance': self.pregrasp_distance,
            'pregrasp_yaw': self.pregrasp_yaw,
        }
        for name, (low, high) in ranges.items():
            if not low <= high:
                msg = f'GeneratorOptions {name} must have low <= high, got {low, high}'
                raise OptionsError(msg)


def generate_scene(
    level: int,
    rng: np.random.Generator,
    options: GeneratorOptions | None = None,
    pregrasp_check: PregraspCheck | None = None,
    name: str = '',
) -> Scene:
    """A random benchmark-like scene with ``level`` movables.

    Args:
        level: number of movable objects (the benchmark uses 0, 5, 10, 15; >= 0).
        rng: the only source of randomness.
        options: generator parameters (default `GeneratorOptions()`).
        pregrasp_check: feasibility test of pre-grasps; default `IKPregraspCheck` with a
            generator spawned from ``rng``.
        name: the scene's name.

    Returns:
        A scene that passes `validate_scene`, with the OoI and its pre-grasp set.

    Raises:
        SceneError: if no scene was found within ``options.scene_attempts`` restarts.
        ValueError: for a negative level.
    """
    if level < 0:
        msg = f'level must be a number of movables >= 0, got {level}'
        raise ValueError(msg)
    options = options if options is not None else GeneratorOptions()
    check = pregrasp_check if pregrasp_check is not None else IKPregraspCheck(rng.spawn(1)[0])
    for _ in range(options.scene_attempts):
        scene = _attempt(level, rng, options, check, name)
        if scene is not None:
            return scene
    msg = f'no valid scene with {level} movables after {options.scene_attempts} attempts'
    raise SceneError(msg, location='generator')


def _attempt(
    level: int,
    rng: np.random.Generator,
    options: GeneratorOptions,
    check: PregraspCheck,
    name: str,
) -> Scene | None:
    placed: list[SceneObject] = list(reference_shelf_parts())
    next_id = FIRST_OBJECT_ID
    for _ in range(options.immovables):
        obj = _place(next_id, ObjectKind.IMMOVABLE, placed, rng, options)
        if obj is None:
            return None
        placed.append(obj)
        next_id += 1
    chosen = _choose_ooi(placed, rng, options, check)
    if chosen is None:
        return None
    ooi_id, pregrasp = chosen
    for _ in range(level):
        obj = _place(next_id, ObjectKind.MOVABLE, placed, rng, options)
        if obj is None:
            return None
        placed.append(obj)
        next_id += 1
    return Scene(tuple(placed), ooi_id, pregrasp, name)


def _place(
    object_id: int,
    kind: ObjectKind,
    placed: list[SceneObject],
    rng: np.random.Generator,
    options: GeneratorOptions,
) -> SceneObject | None:
    for _ in range(options.placement_attempts):
        obj = _draw_object(object_id, kind, rng, options)
        if containment_problem(obj):
            continue
        others = (o for o in placed if o.kind is not ObjectKind.SHELF)
        if not any(objects_collide(obj, o, margin=options.object_clearance) for o in others):
            return obj
    return None


def _draw_object(
    object_id: int, kind: ObjectKind, rng: np.random.Generator, options: GeneratorOptions
) -> SceneObject:
    shape = Shape.BOX if rng.random() < 0.5 else Shape.CYLINDER
    hx = max(options.min_half_size, rng.random() * options.max_half_size)
    hy = max(options.min_half_size, rng.random() * options.max_half_size)
    if shape is Shape.BOX:
        hz = max(options.box_min_half_height, rng.random() * options.max_height)
    else:
        hy = hx
        hz = max(options.cylinder_min_height, rng.random() * options.max_height) / 2.0
    (x0, y0, _), (x1, y1, _) = INTERIOR_MIN, INTERIOR_MAX
    x = float(rng.uniform(x0 + hx, x1 - hx))
    y = float(rng.uniform(y0 + hy, y1 - hy))
    yaw = float(rng.uniform(0.0, 2.0 * math.pi))
    mass = max(options.min_mass, rng.random() * options.max_mass)
    friction = float(rng.uniform(*options.friction_range))
    return SceneObject(
        id=object_id,
        shape=shape,
        kind=kind,
        pose=Pose.from_xyz_rpy(x, y, FLOOR_TOP_Z + hz, yaw=yaw),
        half_extents=(hx, hy, hz),
        mass=mass,
        friction=friction,
    )


def _choose_ooi(
    placed: list[SceneObject],
    rng: np.random.Generator,
    options: GeneratorOptions,
    check: PregraspCheck,
) -> tuple[int, Pose] | None:
    for candidate in (o for o in placed if o.kind is ObjectKind.IMMOVABLE):
        scene = Scene(tuple(placed), candidate.id)
        for _ in range(options.pregrasp_samples):
            pregrasp = _draw_pregrasp(candidate, rng, options)
            if gripper_is_clear(scene, pregrasp, options) and check(scene, pregrasp):
                return candidate.id, pregrasp
    return None


def _draw_pregrasp(ooi: SceneObject, rng: np.random.Generator, options: GeneratorOptions) -> Pose:
    yaw = float(rng.uniform(*options.pregrasp_yaw))
    distance = float(rng.uniform(*options.pregrasp_distance))
    ox, oy, oz = ooi.pose.position
    return Pose.from_xyz_rpy(
        ox - distance * math.cos(yaw), oy - distance * math.sin(yaw), oz, yaw=yaw
    )


def gripper_box(pregrasp: Pose, options: GeneratorOptions | None = None) -> SceneObject:
    """The box standing in for the gripper behind a pre-grasp (for clearance tests and plots).

    Args:
        pregrasp: pose of the gripper's planning frame; its x axis is the approach direction.
        options: the gripper box dimensions (default `GeneratorOptions()`).
    """
    options = options if options is not None else GeneratorOptions()
    half_length = options.gripper_length / 2.0
    centre = np.asarray(pregrasp.position) - pregrasp.rotation()[:, 0] * half_length
    return SceneObject(
        id=0,
        shape=Shape.BOX,
        kind=ObjectKind.IMMOVABLE,
        pose=Pose((float(centre[0]), float(centre[1]), float(centre[2])), pregrasp.orientation),
        half_extents=(half_length, options.gripper_half_width, options.gripper_half_height),
        mass=1.0,
        friction=1.0,
        name='gripper',
    )


def gripper_is_clear(
    scene: Scene, pregrasp: Pose, options: GeneratorOptions | None = None
) -> bool:
    """True if the gripper box behind ``pregrasp`` is clear of the shelf and the immovables.

    The object of interest is ignored (the fingers open around it) and so are movables.
    """
    box = gripper_box(pregrasp, options)
    obstacles = (*scene.shelf_parts, *scene.obstacles)
    return not any(objects_collide(box, o) for o in obstacles)
