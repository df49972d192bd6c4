"""Grasp sampling for the object of interest (docs/reference.md §3.4, §11.1, §12.9).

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

This module holds the sampling loop, its tests and the grasp it yields; the options are in
`m4m_core.planning.grasp_options`, the grasp poses in `m4m_core.planning.grasp_poses` and the
kinematics of the height samples (poses, IK solutions, straight moves) in
`m4m_core.planning.grasp_memo`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.planning.grasp_depth import GraspDepth
from m4m_core.planning.grasp_memo import GraspMemo, HeightSample
from m4m_core.planning.grasp_options import GraspOptions
from m4m_core.planning.grasp_poses import available_lift
from m4m_core.planning.gripper_gate import gripper_gate
from m4m_core.planning.joint_planner import JointSpace, as_rows
from m4m_core.planning.ports import (
    ArmCollisionChecker,
    BatchIKSolver,
    BoolArray,
    ForwardKinematics,
    InverseKinematics,
)
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.scene.model import Scene

FloatArray = NDArray[np.float64]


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
    sample: HeightSample,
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


@dataclass(frozen=True, slots=True)
class _Tests:
    """What turns one collision-free IK solution into a grasp (`_Tests.candidate`)."""

    kinematics: ForwardKinematics
    space: JointSpace
    options: GraspOptions
    checker: ArmCollisionChecker
    opening: GripperOpening | None

    def candidate(
        self, memo: GraspMemo, key: tuple[object, ...], sample: HeightSample, index: int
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
