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


@dataclass(frozen=True, slots=True)
class _HeightSample:
    """The kinematics of one grasp-height sample: poses and IK solutions, no collision test."""

    yaw: float
    poses: tuple[Pose, Pose, Pose]
    solutions: tuple[FloatArray, ...]


@dataclass(frozen=True, slots=True)
class _Moves:
    """The straight moves from one grasp solution: back to the pre-grasp, up to the lift."""

    back: FloatArray | None
    up: FloatArray | None


class GraspMemo:
    """Grasp kinematics per OoI placement, computed once and reused across calls.

    The poses and IK solutions of height sample ``k`` at yaw offset ``j`` come from a generator
    seeded with ``(seed, j, k)``, and the straight moves from a solution are deterministic, so
    everything stored is a function of the OoI placement (object, pose, scene pre-grasp), the
    options and `seed`: a memo changes how fast `sample_grasps` is, never what it yields. The
    collision tests (which depend on the other objects) are not stored.

    Each yaw has a pool of ``pool_factor`` times its number of height samples; a call of
    `sample_grasps` tries a run of consecutive samples of the pool (cyclically) starting at one
    drawn from its generator, so calls differ in the grasps they try while sharing most of the
    kinematics.

    Args:
        seed: seed of the grasp samples (>= 0).
        pool_factor: size of each yaw's pool of height samples, in calls' worth (>= 1).
        max_entries: stored height samples before the memo is emptied (>= 1).
    """

    def __init__(self, seed: int, pool_factor: int = 4, max_entries: int = 4096) -> None:
        if seed < 0 or pool_factor < 1 or max_entries < 1:
            msg = (
                'need seed >= 0, pool_factor >= 1 and max_entries >= 1, got '
                f'{seed}, {pool_factor} and {max_entries}'
            )
            raise ValueError(msg)
        self.seed = seed
        self.pool_factor = pool_factor
        self.max_entries = max_entries
        self._heights: dict[tuple[object, ...], _HeightSample] = {}
        self._moves: dict[tuple[object, ...], _Moves] = {}

    def _room(self) -> None:
        if len(self._heights) >= self.max_entries:
            self._heights.clear()
            self._moves.clear()

    def height_sample(
        self,
        scene: Scene,
        ik: IKSolver,
        options: GraspOptions,
        space: JointSpace,
        offset_index: int,
        height_index: int,
        lift: float,
    ) -> tuple[tuple[object, ...], _HeightSample]:
        """The (key, kinematics) of one height sample, computed on first use."""
        key = (scene.ooi, scene.pregrasp, options, offset_index, height_index, lift)
        found = self._heights.get(key)
        if found is None:
            self._room()
            rng = np.random.default_rng([self.seed, offset_index, height_index])
            found = _sample_height(
                scene, ik, options, space, rng, options.yaw_offsets[offset_index], lift
            )
            self._heights[key] = found
        return key, found

    def moves(
        self,
        key: tuple[object, ...],
        index: int,
        sample: _HeightSample,
        kinematics: ArmKinematics,
        space: JointSpace,
        options: GraspOptions,
    ) -> _Moves:
        """The straight moves of solution `index` of the height sample stored under `key`."""
        found = self._moves.get((key, index))
        if found is None:
            found = _straight_moves(kinematics, space, options, sample, index)
            self._moves[(key, index)] = found
        return found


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
    memo: GraspMemo | None = None,
) -> Iterator[GraspCandidate]:
    """Yield feasible grasps of ``scene.ooi``, lazily, in sampling order.

    Args:
        scene: the scene; its OoI is grasped.
        kinematics: forward kinematics and Jacobians.
        ik: the IK solver for the grasp poses.
        checker: collision test against the obstacles, **without** the OoI.
        deadline: sampling stops when it expires.
        rng: the only source of randomness: the first height sample of each yaw, and without
            a `memo` the seed of the samples.
        options: grasp options.
        space: joint limits (default the PR2 right arm's soft limits).
        opening: if given, each grasp also needs an opening state (module docstring).
        memo: reuse the grasp kinematics of earlier calls (the samples then come from the
            memo's seed); must be used with one kinematics and IK.

    With a memo, each yaw's height samples are a run of the memo's pool starting at one drawn
    from `rng` (`GraspMemo`), so calls still try different grasps (a retrieval replanned after
    its simulation failed, or after a push, starts from other grasps).
    """
    options = options if options is not None else GraspOptions()
    space = space if space is not None else JointSpace.pr2_right_arm()
    if memo is None:
        memo = GraspMemo(int(rng.integers(2**62)), pool_factor=1)
    lift = available_lift(scene, options)
    if lift < options.min_lift_height:
        return
    for offset_index, offset in enumerate(options.yaw_offsets):
        heights = options.height_samples if offset == 0.0 else options.offset_height_samples
        pool = heights * memo.pool_factor
        first = int(rng.integers(pool))
        for height_index in ((first + k) % pool for k in range(heights)):
            if deadline.expired:
                return
            key, sample = memo.height_sample(
                scene, ik, options, space, offset_index, height_index, lift
            )
            if not sample.solutions:
                continue
            free = ~checker.in_collision(np.stack(sample.solutions))
            for index in np.flatnonzero(free).tolist():
                if deadline.expired:
                    return
                moves = memo.moves(key, index, sample, kinematics, space, options)
                candidate = _candidate(checker, space, opening, sample, index, moves)
                if candidate is not None:
                    yield candidate


def _sample_height(
    scene: Scene,
    ik: IKSolver,
    options: GraspOptions,
    space: JointSpace,
    rng: np.random.Generator,
    yaw_offset: float,
    lift: float,
) -> _HeightSample:
    cx, cy, _ = scene.ooi.pose.position
    yaw, (gx, gy) = approach_geometry(scene, options, rng, yaw_offset)
    z = FLOOR_TOP_Z + float(rng.uniform(*options.height_range))
    ahead = options.beyond_centre
    grasp = Pose.from_xyz_rpy(cx + ahead * math.cos(yaw), cy + ahead * math.sin(yaw), z, 0, 0, yaw)
    pregrasp = grasp.with_position(gx, gy, z)
    lifted = grasp.with_position(grasp.position[0], grasp.position[1], z + lift)
    found = ik.solutions(grasp, GRASP_FRAME, rng, None, options.ik_solutions)
    solutions = [np.asarray(q, dtype=np.float64) for q in found]
    return _HeightSample(
        yaw, (grasp, pregrasp, lifted), tuple(q for q in solutions if space.within_limits(q))
    )


def _straight_moves(
    kinematics: ArmKinematics,
    space: JointSpace,
    options: GraspOptions,
    sample: _HeightSample,
    index: int,
) -> _Moves:
    _, pregrasp, lifted = sample.poses
    q_grasp = sample.solutions[index]
    back = straight_line(
        kinematics, q_grasp, pregrasp.matrix(), GRASP_FRAME, space, options.cartesian
    )
    if not back.reached:
        return _Moves(None, None)
    up = straight_line(kinematics, q_grasp, lifted.matrix(), GRASP_FRAME, space, options.cartesian)
    return _Moves(back.states, up.states if up.reached else None)


def _candidate(
    checker: ArmCollisionChecker,
    space: JointSpace,
    opening: GripperOpening | None,
    sample: _HeightSample,
    index: int,
    moves: _Moves,
) -> GraspCandidate | None:
    """The grasp of one solution if its straight moves are free (and it has an opening)."""
    back, up = moves.back, moves.up
    if back is None or up is None:
        return None
    if checker.in_collision(back[1:]).any() or checker.in_collision(up[1:]).any():
        return None
    approach = space.unwrap(back[::-1])
    open_index = len(approach) - 2
    if opening is not None:
        found = opening.opening_index(approach, space)
        if found is None:
            return None
        open_index = found
    grasp, pregrasp, lifted = sample.poses
    return GraspCandidate(
        yaw=sample.yaw,
        grasp_pose=grasp,
        pregrasp_pose=pregrasp,
        lift_pose=lifted,
        approach=_rows(approach),
        lift=_rows(approach[-1] + (up - up[0])),
        open_index=open_index,
    )


def _rows(states: FloatArray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in states)
