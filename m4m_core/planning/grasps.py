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
which the open gripper's single joint-space segment to the grasp state is free of both. The
executor opens the gripper there and moves in open: a closed gripper moved all the way in
would shove the OoI, since the grasp frame ends past its centre. With a `GraspDepth` the grasp
frame goes only as deep as the open gripper stays off the OoI.

The tests of a grasp solution run cheapest first, each only once the earlier ones passed, so that
a rejected solution costs as little as possible while every yielded grasp is the same: the
solution itself, closed and (with a `GripperOpening`) open, against the obstacles; the straight
move back to the pre-grasp and its collisions; the opening state; then the lift and its
collisions. Testing the open gripper at the grasp state already with the IK solutions is what
made the difference: every open segment ends there, and on the cluttered level-3 scene 300001 it
caused every failed opening (97 of the 98 candidates of one final retrieval), each of which had
cost both straight moves (about 20 ms each) before. Cheaper still, before any IK: a height sample
whose gripper, placed by the grasp pose alone, collides (`m4m_core.planning.gripper_gate`) would
have all its solutions rejected by the first test, so it is not solved.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from m4m_core.deadline import Deadline
from m4m_core.errors import OptionsError
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.planning.cartesian import CartesianOptions, straight_line
from m4m_core.planning.grasp_depth import GraspDepth
from m4m_core.planning.gripper_gate import GripperGate, gripper_gate
from m4m_core.planning.joint_planner import JointSpace, as_rows
from m4m_core.planning.ports import (
    ArmCollisionChecker,
    BoolArray,
    ForwardKinematics,
    InverseKinematics,
)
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
        beyond_centre: grasp-frame offset past the OoI centre along the approach yaw, metres;
            with a `GraspDepth`, the deepest offset (less where the gripper would touch the
            OoI). The reference used 2.5 cm, but the fingertip boxes' centres are 2.9 cm
            (closed) to 4.3 cm (open) behind the grasp frame, so at 2.5 cm the closing tips
            meet a cylinder ahead of its axis and squeeze it forward before the validator
            holds it: on the first 40 level-0 problems by a median 1.1 cm (at most 4 cm; 4.8
            cm on level-1 problem 100011, whose carried OoI then knocked a neighbour off the
            shelf); at 4 cm by a median 0.5 cm (at most 2 cm).
        gripper_clearance: with a `GraspDepth`, the distance kept between the gripper and the
            OoI at the grasp, metres (>= 0).
        max_standoff: with a `GraspDepth`, how far in front of the OoI's near side the grasp
            frame may stop, metres (>= 0; the validator's grasp tolerance is 0.03).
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

    height_range: tuple[float, float] = field(default=(0.07, 0.10), metadata=bound(unit='m'))
    beyond_centre: float = 0.04
    gripper_clearance: float = field(default=0.005, metadata=bound(unit='m', min=0.0))
    max_standoff: float = field(default=0.02, metadata=bound(unit='m', min=0.0))
    height_samples: int = field(default=20, metadata=bound(min=1))
    ik_solutions: int = field(default=10, metadata=bound(min=1))
    lift_height: float = field(
        default=0.075, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    min_lift_height: float = field(
        default=0.004, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    top_clearance: float = field(default=0.008, metadata=bound(unit='m', min=0.0))
    yaw_range: tuple[float, float] = field(
        default=(math.radians(-70.0), math.radians(80.0)), metadata=bound(unit='rad')
    )
    pregrasp_distance_range: tuple[float, float] = field(
        default=(0.075, 0.125), metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    yaw_offsets: tuple[float, ...] = field(
        default=tuple(math.radians(d) for d in (0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0)),
        metadata=bound(unit='rad', min=-math.pi / 2, max=math.pi / 2, min_length=1),
    )
    offset_height_samples: int = field(default=10, metadata=bound(min=1))
    cartesian: CartesianOptions = field(default_factory=CartesianOptions)

    def __post_init__(self) -> None:
        check_options(self)
        # Relations between fields and elements, which per-field bounds cannot state.
        for name in ('height_range', 'yaw_range', 'pregrasp_distance_range'):
            low, high = getattr(self, name)
            if not low <= high:
                msg = f'GraspOptions.{name} must be (low, high) with low <= high, got {low, high}'
                raise OptionsError(msg)
        if not self.min_lift_height <= self.lift_height:
            msg = (
                f'GraspOptions.min_lift_height ({self.min_lift_height} m) must be <= lift_height '
                f'({self.lift_height} m)'
            )
            raise OptionsError(msg)
        if self.yaw_offsets[0] != 0.0:
            offsets = self.yaw_offsets
            msg = f'GraspOptions.yaw_offsets must start with 0 (the published yaw), got {offsets}'
            raise OptionsError(msg)


@runtime_checkable
class BatchIKSolver(InverseKinematics, Protocol):
    """An `InverseKinematics` port that also solves several targets in one call.

    `sample_grasps` hands it the height samples of a yaw together: the first alone (a grasp
    is often found at once), then all the others. `m4m_core.robot.ik.IKSolver.solve_many`
    takes the damped least-squares steps of all their starts together, with the solutions of
    one target at a time (measured on the seven final retrievals of the level-2/3 scenes
    200000-200001 and 300000-300002 that found no grasp, which the IK dominates: 46 % of the
    CPU time of solving one target at a time; runs of 1, 2, 4, 8, ... or 1, 4, 16 samples were
    slower).
    """

    def solutions_many(
        self,
        targets: Sequence[Pose],
        frame: str,
        rngs: Sequence[np.random.Generator],
        max_solutions: int,
        seed_q: FloatArray | None = None,
    ) -> list[Sequence[FloatArray]]:
        """``solutions(target, frame, rng, seed_q, max_solutions)`` per target, the same values."""
        ...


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
        open_with_ooi: fingers open, against the obstacles and the OoI: the open gripper
            touches neither on its way to the grasp state, nor there (a gripper that meets
            the OoI on the way in shoves it, `m4m_core.planning.grasp_depth`).
        collision_step: largest joint change between checked states of the open segment, rad
            (> 0).
    """

    closed_with_ooi: ArmCollisionChecker
    open_with_ooi: ArmCollisionChecker
    collision_step: float = field(
        default=math.radians(1.0), metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )

    def __post_init__(self) -> None:
        check_options(self)

    def grasp_clear(self, q_grasp: FloatArray) -> BoolArray:
        """(N,) True where the open gripper at a grasp state of the (N, 7) batch is free.

        Every open segment of `opening_index` ends at the grasp state (up to the rounding of
        the unwrapped move in, about 1e-15 rad), so a grasp state that fails this has no
        opening state; `sample_grasps` applies it to the IK solutions, before any straight move
        is computed.
        """
        return ~np.asarray(self.open_with_ooi.in_collision(q_grasp), dtype=bool)

    def opening_index(self, move_in: FloatArray, space: JointSpace) -> int | None:
        """Index of the opening state of a (N, 7) move in (pre-grasp first), or None."""
        hits = np.flatnonzero(self.closed_with_ooi.in_collision(move_in))
        reach = min(int(hits[0]) if hits.size else len(move_in), len(move_in) - 1)
        if reach == 0:
            return None
        clear = ~self.open_with_ooi.in_collision(move_in[:reach])
        for k in np.flatnonzero(clear)[::-1].tolist():
            segment = space.interpolate(move_in[k], move_in[-1], self.collision_step)
            if not self.open_with_ooi.in_collision(segment).any():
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


class GraspMemo:
    """Grasp kinematics per OoI placement, computed once and reused across calls.

    The poses and IK solutions of height sample ``k`` at yaw offset ``j`` come from a generator
    seeded with ``(seed, j, k)``, and the straight moves from a solution are deterministic, so
    everything stored is a function of the OoI placement (object, pose, scene pre-grasp), the
    options and `seed`: a memo changes how fast `sample_grasps` is, never what it yields. The
    collision tests (which depend on the other objects) are not stored.

    The straight moves of a solution are computed when first needed (the lift only for a
    solution whose move in passed its tests).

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
        self._heights: dict[tuple[object, ...], _HeightSample | None] = {}
        """Height samples by key; None for one without a grasp pose (`_height_geometry`)."""
        self._moves: dict[tuple[object, ...], FloatArray | None] = {}

    def _room(self) -> None:
        if len(self._heights) >= self.max_entries:
            self._heights.clear()
            self._moves.clear()

    def height_samples(
        self,
        scene: Scene,
        ik: InverseKinematics,
        options: GraspOptions,
        space: JointSpace,
        offset_index: int,
        height_indices: Sequence[int],
        lift: float,
        depth: GraspDepth | None = None,
        gate: GripperGate | None = None,
    ) -> list[tuple[tuple[object, ...], _HeightSample]]:
        """The (key, kinematics) of some height samples of one yaw, computed on first use.

        `depth` sets how far past the OoI centre each grasp goes (`GraspOptions.beyond_centre`
        without it).

        The missing ones are solved together if `ik` is a `BatchIKSolver`. Those that `gate`
        blocks (`m4m_core.planning.gripper_gate`: the obstacles of this call leave them no
        grasp) are not solved, nor stored, and are left out.
        """
        keys = [
            (
                scene.ooi,
                scene.immovables,
                scene.pregrasp,
                options,
                offset_index,
                height,
                lift,
                depth,
            )
            for height in height_indices
        ]
        missing = [
            (key, k)
            for key, k in zip(keys, height_indices, strict=True)
            if key not in self._heights
        ]
        if missing:
            self._room()
            rngs = [np.random.default_rng([self.seed, offset_index, k]) for _, k in missing]
            yaw_offset = options.yaw_offsets[offset_index]
            drawn = [
                _height_geometry(scene, options, rng, yaw_offset, lift, depth) for rng in rngs
            ]
            posed = [(k, g) for k, g in enumerate(drawn) if g is not None]
            gated: set[int] = set()
            if gate is not None and posed:
                blocked = gate([poses[0] for _, (_, poses) in posed])
                gated = {k for (k, _), hit in zip(posed, blocked.tolist(), strict=True) if hit}
                posed = [(k, g) for k, g in posed if k not in gated]
            targets = [poses[0] for _, (_, poses) in posed]
            solve_rngs = [rngs[k] for k, _ in posed]
            if isinstance(ik, BatchIKSolver):
                solved = ik.solutions_many(targets, GRASP_FRAME, solve_rngs, options.ik_solutions)
            else:
                solved = [
                    ik.solutions(target, GRASP_FRAME, rng, None, options.ik_solutions)
                    for target, rng in zip(targets, solve_rngs, strict=True)
                ]
            found: dict[int, Sequence[FloatArray]] = {
                k: sols for (k, _), sols in zip(posed, solved, strict=True)
            }
            for k, ((key, _), geometry) in enumerate(zip(missing, drawn, strict=True)):
                if k in gated:
                    continue
                if geometry is None:
                    self._heights[key] = None
                    continue
                yaw, poses = geometry
                within = [np.asarray(q, dtype=np.float64) for q in found[k]]
                self._heights[key] = _HeightSample(
                    yaw, poses, tuple(q for q in within if space.within_limits(q))
                )
        stored = [(key, self._heights.get(key)) for key in keys]
        return [(key, sample) for key, sample in stored if sample is not None]

    def move(
        self,
        key: tuple[object, ...],
        index: int,
        to_lift: bool,
        sample: _HeightSample,
        kinematics: ForwardKinematics,
        space: JointSpace,
        options: GraspOptions,
    ) -> FloatArray | None:
        """A straight move of solution `index` of the height sample stored under `key`.

        Returns:
            (N, 7) states from the grasp state to the pre-grasp (`to_lift` False) or to the
            lifted pose (`to_lift` True), in rad; None if the move is kinematically impossible.
        """
        move_key = (key, index, to_lift)
        if move_key not in self._moves:
            _, pregrasp, lifted = sample.poses
            path = straight_line(
                kinematics,
                sample.solutions[index],
                (lifted if to_lift else pregrasp).matrix(),
                GRASP_FRAME,
                space,
                options.cartesian,
            )
            self._moves[move_key] = path.states if path.reached else None
        return self._moves[move_key]


def sample_grasps(
    scene: Scene,
    kinematics: ForwardKinematics,
    ik: InverseKinematics,
    checker: ArmCollisionChecker,
    deadline: Deadline,
    rng: np.random.Generator,
    options: GraspOptions | None = None,
    space: JointSpace | None = None,
    opening: GripperOpening | None = None,
    memo: GraspMemo | None = None,
    depth: GraspDepth | None = None,
) -> Iterator[GraspCandidate]:
    """Yield feasible grasps of ``scene.ooi``, lazily, in sampling order.

    Args:
        scene: the scene; its OoI is grasped.
        kinematics: forward kinematics and Jacobians.
        ik: the IK solver for the grasp poses; a `BatchIKSolver` solves the height samples of
            a yaw together (the same solutions, faster).
        checker: collision test against the obstacles, **without** the OoI.
        deadline: sampling stops when it expires.
        rng: the only source of randomness: the first height sample of each yaw, and without
            a `memo` the seed of the samples.
        options: grasp options.
        space: joint limits (default the PR2 right arm's soft limits).
        opening: if given, each grasp also needs an opening state (module docstring).
        memo: reuse the grasp kinematics of earlier calls (the samples then come from the
            memo's seed); must be used with one kinematics and IK.
        depth: keeps the gripper off the OoI on the way in (`GraspDepth`); without it the
            grasp frame goes `GraspOptions.beyond_centre` past the centre (the reference).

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
    tests = _Tests(kinematics, space, options, checker, opening)
    gate = gripper_gate(checker, ik, GRASP_FRAME)
    for offset_index, offset in enumerate(options.yaw_offsets):
        heights = options.height_samples if offset == 0.0 else options.offset_height_samples
        pool = heights * memo.pool_factor
        first = int(rng.integers(pool))
        order = [(first + k) % pool for k in range(heights)]
        together = isinstance(ik, BatchIKSolver)
        for run in (order[:1], order[1:]) if together else ([k] for k in order):
            if deadline.expired:
                return
            for key, sample in memo.height_samples(
                scene, ik, options, space, offset_index, run, lift, depth, gate
            ):
                yield from _grasps_of(sample, key, memo, tests, deadline)


def _grasps_of(
    sample: _HeightSample,
    key: tuple[object, ...],
    memo: GraspMemo,
    tests: _Tests,
    deadline: Deadline,
) -> Iterator[GraspCandidate]:
    """The grasps of one height sample, in the order of its IK solutions."""
    if deadline.expired or not sample.solutions:
        return
    solutions = np.stack(sample.solutions)
    free = ~tests.checker.in_collision(solutions)
    if tests.opening is not None and free.any():
        free[free] = tests.opening.grasp_clear(solutions[free])
    for index in np.flatnonzero(free).tolist():
        if deadline.expired:
            return
        candidate = tests.candidate(memo, key, sample, index)
        if candidate is not None:
            yield candidate


def _height_geometry(
    scene: Scene,
    options: GraspOptions,
    rng: np.random.Generator,
    yaw_offset: float,
    lift: float,
    depth: GraspDepth | None,
) -> tuple[float, tuple[Pose, Pose, Pose]] | None:
    """(yaw, (grasp, pre-grasp, lifted poses)) of one height sample, drawn from `rng`.

    With `depth`, the grasp frame goes only as deep as the gripper stays off the OoI, and the
    sample has no grasp (None) where even the shallowest grasp touches it.
    """
    cx, cy, _ = scene.ooi.pose.position
    yaw, (gx, gy) = approach_geometry(scene, options, rng, yaw_offset)
    z = FLOOR_TOP_Z + float(rng.uniform(*options.height_range))
    ahead: float | None = options.beyond_centre
    if depth is not None:
        static = [o for o in (*scene.shelf_parts, *scene.immovables) if o.id != scene.ooi_id]
        ahead = depth.offset(
            scene.ooi,
            yaw,
            z,
            options.beyond_centre,
            options.gripper_clearance,
            options.max_standoff,
            static,
        )
    if ahead is None:
        return None
    grasp = Pose.from_xyz_rpy(cx + ahead * math.cos(yaw), cy + ahead * math.sin(yaw), z, 0, 0, yaw)
    pregrasp = grasp.with_position(gx, gy, z)
    lifted = grasp.with_position(grasp.position[0], grasp.position[1], z + lift)
    return yaw, (grasp, pregrasp, lifted)


@dataclass(frozen=True, slots=True)
class _Tests:
    """What turns one collision-free IK solution into a grasp (`_Tests.candidate`)."""

    kinematics: ForwardKinematics
    space: JointSpace
    options: GraspOptions
    checker: ArmCollisionChecker
    opening: GripperOpening | None

    def candidate(
        self, memo: GraspMemo, key: tuple[object, ...], sample: _HeightSample, index: int
    ) -> GraspCandidate | None:
        """The grasp of solution `index` if its straight moves are free (and it has an opening).

        The tests run in order of cost, each only if the earlier ones passed (module
        docstring): the move back to the pre-grasp, its collisions, the opening state, the
        lift, its collisions.
        """
        kinematics, space, options = self.kinematics, self.space, self.options
        back = memo.move(key, index, False, sample, kinematics, space, options)
        if back is None or self.checker.in_collision(back[1:]).any():
            return None
        approach = space.unwrap(back[::-1])
        open_index = len(approach) - 2
        if self.opening is not None:
            found = self.opening.opening_index(approach, space)
            if found is None:
                return None
            open_index = found
        up = memo.move(key, index, True, sample, kinematics, space, options)
        if up is None or self.checker.in_collision(up[1:]).any():
            return None
        grasp, pregrasp, lifted = sample.poses
        return GraspCandidate(
            yaw=sample.yaw,
            grasp_pose=grasp,
            pregrasp_pose=pregrasp,
            lift_pose=lifted,
            approach=as_rows(approach),
            lift=as_rows(approach[-1] + (up - up[0])),
            open_index=open_index,
        )
