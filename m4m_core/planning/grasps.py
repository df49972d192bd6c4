"""Grasp sampling for the object of interest (reference notes §3.4, §11.1, §12.9).

A grasp is a horizontal side grasp: the grasp frame (``r_gripper_finger_dummy_planning_link``,
0.20 m ahead of the wrist) sits `beyond_centre` past the OoI centre along the approach yaw, at a
height sampled in `height_range` above the shelf floor, with zero roll and pitch. The approach
yaw and the pre-grasp position come from the scene's published pre-grasp (it points at the OoI);
without one, yaws are sampled in `yaw_range` and the pre-grasp put `pregrasp_distance_range`
back from the centre. Each height sample gets IK with several random starts; each solution is
kept if it is within the soft limits and collision-free, and if the straight moves pre-grasp →
grasp and grasp → lift exist (continuous Cartesian IK stepping) and are collision-free. The lift
is the reference's 7.5 cm, lowered where the shelf top leaves less room above the OoI.

The published yaw is tried first (all height samples); once its grasps are used up, the yaws
of `yaw_offsets` around it follow in order (fewer heights each), the pre-grasp rotated about
the OoI centre at the same distance (an extension of the reference, which only used the
published pre-grasp).

With a `GripperOpening`, a grasp also needs an **opening state** on the straight move in
(`GraspCandidate.open_index`): the state closest to the grasp where the closed gripper (and
every state before it) and the open gripper are clear of the OoI and the obstacles, and from
which the open gripper's single joint-space segment to the grasp state is free of the
obstacles. The executor opens the gripper there and moves in open: a closed gripper moved all
the way in would shove the OoI, since the grasp frame ends past its centre.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.planning.cartesian import CartesianOptions, straight_line
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import ArmCollisionChecker, ArmKinematics, IKSolver
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.scene.model import Scene
from m4m_core.scene.shelf import FLOOR_TOP_Z, INTERIOR_MAX

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class GraspOptions:
    """Options of `sample_grasps`.

    Attributes:
        height_range: grasp-frame height above the shelf floor (0.77 m), (low, high) in metres
            (reference U[0.025, 0.075]).
        beyond_centre: grasp-frame offset past the OoI centre along the approach yaw, metres.
        height_samples: grasp heights tried (reference 20; >= 1).
        ik_solutions: IK solutions requested per height (reference: 5 seeds; >= 1).
        lift_height: wanted lift of the grasped object, metres (reference 0.075; > 0).
        min_lift_height: smallest acceptable lift, metres (> 0); a grasp whose object cannot be
            lifted this far under the shelf top is rejected.
        top_clearance: gap kept between the lifted object's top and the shelf top, metres.
        yaw_range: approach yaws sampled when the scene has no pre-grasp, (low, high) in rad
            (about [-70°, 80°], the range of the benchmark's pre-grasps).
        pregrasp_distance_range: pre-grasp distance back from the OoI centre when the scene has
            no pre-grasp, (low, high) in metres (benchmark 0.075-0.125).
        yaw_offsets: offsets in rad added to the approach yaw, tried in order; the first must
            be 0 (the published yaw, `height_samples` heights), each within ±π/2.
        offset_height_samples: heights tried at each yaw after the first (>= 1).
        cartesian: step sizes and tolerances of the straight moves.
    """

    height_range: tuple[float, float] = (0.07, 0.10)
    beyond_centre: float = 0.025
    height_samples: int = 20
    ik_solutions: int = 10
    lift_height: float = 0.075
    min_lift_height: float = 0.004
    top_clearance: float = 0.008
    yaw_range: tuple[float, float] = (math.radians(-70.0), math.radians(80.0))
    pregrasp_distance_range: tuple[float, float] = (0.075, 0.125)
    yaw_offsets: tuple[float, ...] = tuple(
        math.radians(d) for d in (0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0)
    )
    offset_height_samples: int = 10
    cartesian: CartesianOptions = field(default_factory=CartesianOptions)

    def __post_init__(self) -> None:
        for name in ('height_range', 'yaw_range', 'pregrasp_distance_range'):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                msg = f'{name} must be finite (low, high) with low <= high'
                raise ValueError(msg)
        if min(self.height_samples, self.offset_height_samples, self.ik_solutions) < 1:
            msg = 'height_samples, offset_height_samples and ik_solutions must be >= 1'
            raise ValueError(msg)
        if not 0 < self.min_lift_height <= self.lift_height:
            msg = 'need 0 < min_lift_height <= lift_height (metres)'
            raise ValueError(msg)
        if not self.yaw_offsets or self.yaw_offsets[0] != 0.0:
            msg = 'yaw_offsets must start with 0 (the published yaw)'
            raise ValueError(msg)
        if not all(abs(d) <= math.pi / 2 for d in self.yaw_offsets):
            msg = f'yaw_offsets must be within ±π/2 rad, got {self.yaw_offsets}'
            raise ValueError(msg)
        if self.top_clearance < 0 or self.pregrasp_distance_range[0] <= 0:
            msg = 'top_clearance must be >= 0 and pre-grasp distances > 0 (metres)'
            raise ValueError(msg)


@dataclass(frozen=True, slots=True)
class GraspCandidate:
    """A reachable, collision-free grasp of the OoI with its straight moves.

    Attributes:
        yaw: approach yaw in rad (the gripper's x axis heading).
        grasp_pose: grasp-frame pose at the grasp.
        pregrasp_pose: grasp-frame pose before the straight move in.
        lift_pose: grasp-frame pose after the lift.
        approach: joint states of the straight move, pre-grasp first, grasp last (rad).
        lift: joint states of the lift, grasp first, lifted last (rad).
        open_index: index in `approach` of the state where the gripper opens (see the module
            docstring); without a `GripperOpening`, the state before the grasp.
    """

    yaw: float
    grasp_pose: Pose
    pregrasp_pose: Pose
    lift_pose: Pose
    approach: tuple[tuple[float, ...], ...]
    lift: tuple[tuple[float, ...], ...]
    open_index: int = -1

    def __post_init__(self) -> None:
        if self.open_index == -1:
            object.__setattr__(self, 'open_index', len(self.approach) - 2)
        if not 0 <= self.open_index < len(self.approach) - 1:
            msg = f'open_index must be in [0, {len(self.approach) - 2}], got {self.open_index}'
            raise ValueError(msg)

    @property
    def q_pregrasp(self) -> FloatArray:
        """(7,) pre-grasp joint state in rad."""
        return np.asarray(self.approach[0], dtype=np.float64)

    @property
    def q_grasp(self) -> FloatArray:
        """(7,) grasp joint state in rad."""
        return np.asarray(self.approach[-1], dtype=np.float64)

    @property
    def q_lift(self) -> FloatArray:
        """(7,) lifted joint state in rad."""
        return np.asarray(self.lift[-1], dtype=np.float64)

    @property
    def lift_height(self) -> float:
        """Lift in metres."""
        return self.lift_pose.position[2] - self.grasp_pose.position[2]


@dataclass(frozen=True, slots=True)
class GripperOpening:
    """Checkers for choosing where the gripper opens on the move in.

    Attributes:
        closed_with_ooi: fingers closed, against the obstacles and the OoI.
        open_with_ooi: fingers open, against the obstacles and the OoI.
        open_without_ooi: fingers open, against the obstacles only.
        collision_step: largest joint change between checked states of the open segment, rad
            (> 0).
    """

    closed_with_ooi: ArmCollisionChecker
    open_with_ooi: ArmCollisionChecker
    open_without_ooi: ArmCollisionChecker
    collision_step: float = math.radians(1.0)

    def __post_init__(self) -> None:
        if not self.collision_step > 0:
            msg = f'collision_step must be > 0 rad, got {self.collision_step}'
            raise ValueError(msg)

    def opening_index(self, move_in: FloatArray, space: JointSpace) -> int | None:
        """Index of the opening state of a (N, 7) move in (pre-grasp first), or None."""
        hits = np.flatnonzero(self.closed_with_ooi.in_collision(move_in))
        reach = min(int(hits[0]) if hits.size else len(move_in), len(move_in) - 1)
        if reach == 0:
            return None
        clear = ~self.open_with_ooi.in_collision(move_in[:reach])
        for k in np.flatnonzero(clear)[::-1].tolist():
            segment = space.interpolate(move_in[k], move_in[-1], self.collision_step)
            if not self.open_without_ooi.in_collision(segment).any():
                return int(k)
        return None


def available_lift(scene: Scene, options: GraspOptions) -> float:
    """The lift in metres the OoI gets: the wanted lift, capped by the room under the top.

    The lifted object keeps `top_clearance` under the shelf top; where the room above the
    object is less than twice that, the object is lifted to the middle of the room instead
    (equal gaps above and below).
    """
    room = INTERIOR_MAX[2] - float(scene.ooi.world_aabb()[1][2])
    return min(options.lift_height, max(room - options.top_clearance, room / 2))


def approach_geometry(
    scene: Scene, options: GraspOptions, rng: np.random.Generator, yaw_offset: float = 0.0
) -> tuple[float, tuple[float, float]]:
    """(approach yaw in rad, pre-grasp xy in metres): the scene's, or sampled toward the OoI.

    `yaw_offset` (rad) turns the approach about the OoI centre, the pre-grasp distance kept.
    """
    cx, cy, _ = scene.ooi.pose.position
    if scene.pregrasp is not None:
        gx, gy, _ = scene.pregrasp.position
        yaw = math.atan2(cy - gy, cx - gx)
        if yaw_offset == 0.0:
            return yaw, (gx, gy)
        distance = math.hypot(cx - gx, cy - gy)
    else:
        yaw = float(rng.uniform(*options.yaw_range))
        distance = float(rng.uniform(*options.pregrasp_distance_range))
    yaw += yaw_offset
    return yaw, (cx - distance * math.cos(yaw), cy - distance * math.sin(yaw))


def sample_grasps(
    scene: Scene,
    kinematics: ArmKinematics,
    ik: IKSolver,
    checker: ArmCollisionChecker,
    deadline: Deadline,
    rng: np.random.Generator,
    options: GraspOptions | None = None,
    space: JointSpace | None = None,
    opening: GripperOpening | None = None,
) -> Iterator[GraspCandidate]:
    """Yield feasible grasps of ``scene.ooi``, lazily, in sampling order.

    Args:
        scene: the scene; its OoI is grasped.
        kinematics: forward kinematics and Jacobians.
        ik: the IK solver for the grasp poses.
        checker: collision test against the obstacles, **without** the OoI.
        deadline: sampling stops when it expires.
        rng: the only source of randomness.
        options: grasp options.
        space: joint limits (default the PR2 right arm's soft limits).
        opening: if given, each grasp also needs an opening state (module docstring).
    """
    options = options if options is not None else GraspOptions()
    space = space if space is not None else JointSpace.pr2_right_arm()
    lift = available_lift(scene, options)
    if lift < options.min_lift_height:
        return
    for offset in options.yaw_offsets:
        heights = options.height_samples if offset == 0.0 else options.offset_height_samples
        yield from _grasps_at_yaw(
            scene,
            kinematics,
            ik,
            checker,
            deadline,
            rng,
            options,
            space,
            opening,
            offset,
            lift,
            heights,
        )


def _grasps_at_yaw(
    scene: Scene,
    kinematics: ArmKinematics,
    ik: IKSolver,
    checker: ArmCollisionChecker,
    deadline: Deadline,
    rng: np.random.Generator,
    options: GraspOptions,
    space: JointSpace,
    opening: GripperOpening | None,
    yaw_offset: float,
    lift: float,
    heights: int,
) -> Iterator[GraspCandidate]:
    cx, cy, _ = scene.ooi.pose.position
    for _ in range(heights):
        if deadline.expired:
            return
        yaw, (gx, gy) = approach_geometry(scene, options, rng, yaw_offset)
        z = FLOOR_TOP_Z + float(rng.uniform(*options.height_range))
        ahead = options.beyond_centre
        grasp = Pose.from_xyz_rpy(
            cx + ahead * math.cos(yaw), cy + ahead * math.sin(yaw), z, 0, 0, yaw
        )
        pregrasp = grasp.with_position(gx, gy, z)
        lifted = grasp.with_position(grasp.position[0], grasp.position[1], z + lift)
        found = ik.solutions(grasp, GRASP_FRAME, rng, None, options.ik_solutions)
        solutions = [np.asarray(q, dtype=np.float64) for q in found]
        solutions = [q for q in solutions if space.within_limits(q)]
        if not solutions:
            continue
        free = ~checker.in_collision(np.stack(solutions))
        for q_grasp, ok in zip(solutions, free, strict=True):
            if not ok or deadline.expired:
                continue
            candidate = _straight_moves(
                kinematics,
                checker,
                space,
                options,
                opening,
                q_grasp,
                yaw,
                (grasp, pregrasp, lifted),
            )
            if candidate is not None:
                yield candidate


def _straight_moves(
    kinematics: ArmKinematics,
    checker: ArmCollisionChecker,
    space: JointSpace,
    options: GraspOptions,
    opening: GripperOpening | None,
    q_grasp: FloatArray,
    yaw: float,
    poses: tuple[Pose, Pose, Pose],
) -> GraspCandidate | None:
    grasp, pregrasp, lifted = poses
    back = straight_line(
        kinematics, q_grasp, pregrasp.matrix(), GRASP_FRAME, space, options.cartesian
    )
    if not back.reached or checker.in_collision(back.states[1:]).any():
        return None
    up = straight_line(kinematics, q_grasp, lifted.matrix(), GRASP_FRAME, space, options.cartesian)
    if not up.reached or checker.in_collision(up.states[1:]).any():
        return None
    approach = space.unwrap(back.states[::-1])
    open_index = len(approach) - 2
    if opening is not None:
        index = opening.opening_index(approach, space)
        if index is None:
            return None
        open_index = index
    return GraspCandidate(
        yaw=yaw,
        grasp_pose=grasp,
        pregrasp_pose=pregrasp,
        lift_pose=lifted,
        approach=_rows(approach),
        lift=_rows(approach[-1] + (up.states - up.states[0])),
        open_index=open_index,
    )


def _rows(states: FloatArray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in states)
