"""``PlanRetrieval`` of the paper's Algorithm 1: approach, grasp, lift and extract the OoI.

Given the objects to treat as obstacles (the immovables for π̂, every object for the final plan)
and the arm's current state, the planner (docs/reference.md §3.4-3.5, §11.1, §12.8-12.9):

1. samples grasps (`m4m_core.planning.grasps`): a horizontal side grasp with its straight
   pre-grasp → grasp move and lift, all collision-free against the obstacles other than the OoI;
   each grasp also has an **opening state** on the straight move in (`GripperOpening`: the
   closed gripper is clear of the OoI up to it, the open gripper there too, and the open
   gripper's single joint-space segment from it to the grasp state is free). The executor
   (docs/reference.md §2.3) keeps the fingers closed until `grasp_index`, opens them there,
   moves along that one segment and closes them on the OoI at ``grasp_index + 1``, the grasp
   state; a closed gripper moved all the way in would shove the OoI (the grasp frame ends
   past its centre);
2. plans the **approach** from the current state to the pre-grasp joint state with RRT-Connect
   (`m4m_core.planning.joint_planner`); the OoI is an obstacle except within
   `ooi_exempt_radius` (joint space) of the pre-grasp (0 by default: the executor counts any
   touch of the OoI before the gripper opens as a violation);
3. appends the straight move in up to the opening state, the open-gripper segment to the grasp
   state and the lift;
4. plans the **extraction** with the OoI attached: a straight Cartesian retreat, orientation
   held (so roll and pitch stay within the reference's 5°), out of the shelf until the held
   object is `retreat_clearance` in front of the shelf's open face, then optionally a
   joint-space plan back to the home state (which also finishes a retreat cut short by the
   arm's reach; that part holds no orientation constraint). When no grasp has a free straight
   retreat (toward -x or back along the approach), the carried path from the lift state to the
   home state is searched in joint space with the held object level, grasp by grasp, where
   an immovable, the shelf or the arm's reach stops them (`level_extraction`: the reference's
   extraction, roll and pitch within 5°; movables in the way are left to the pushes). Every
   carried state is checked with the OoI held.

Every search is bounded by iterations (`approach_iterations`, `home_iterations`) and sample
counts (`max_grasps`, the grasp options), never by a wall-clock sub-budget, so the result is a
function of the inputs and the generator state (the deadline only ends a call as TIMEOUT). With
`reuse_grasps` the grasp kinematics of an OoI placement are computed once per planner and
reused: the final retrievals of the M4M loop, called after every push with the OoI where it
was, then mostly redo the collision tests only (measured: the second retrieval of 100001 in
1.2 s instead of 3-4 s). It is off by default: the fixed grasp pool gives less variety than
fresh samples, and on 100002 the final retrieval then found no grasp where fresh samples did.

The trajectory is then densified and time-profiled (`m4m_core.planning.trajectory`), except
the open-gripper segment, which stays one segment. The reference searched each phase with MHA*
on a 1° lattice; this is a sampling-based equivalent (faster, not resolution-complete). Shelf
parts are always obstacles.

This module holds the planner and its result; its options are in
`m4m_core.planning.retrieval_options`, the checkers it composes in
`m4m_core.planning.retrieval_checkers` and the straight moves out of the shelf (staging and
retreat) in `m4m_core.planning.retrieval_exit`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.arm_world import Attachment
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.plan.model import JointTrajectory
from m4m_core.planning.grasp_depth import GraspDepth, GripperGeometry
from m4m_core.planning.grasp_memo import GraspMemo
from m4m_core.planning.grasps import GraspCandidate, GripperOpening, sample_grasps
from m4m_core.planning.joint_planner import JointPlanner, JointSpace
from m4m_core.planning.level_planner import LevelPlanner
from m4m_core.planning.ports import (
    ArmCollisionChecker,
    CollisionWorld,
    ForwardKinematics,
    InverseKinematics,
)
from m4m_core.planning.retrieval_checkers import (
    ApproachChecker,
    BothCheckers,
    FingerAwareCollisionWorld,
)
from m4m_core.planning.retrieval_exit import ShelfExit, StageFailure
from m4m_core.planning.retrieval_options import RetrievalOptions
from m4m_core.planning.status import PlanningStatus
from m4m_core.planning.trajectory import densify, segment_durations
from m4m_core.robot.pr2 import ARM_JOINTS, GRASP_FRAME
from m4m_core.scene.model import Scene

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RetrievalResult:
    """Outcome of `plan_retrieval`.

    Attributes:
        status: SUCCESS, TIMEOUT, NO_GRASP, NO_RETRIEVAL_PATH or INVALID_INPUT.
        message: what happened; on failure it names the stage (and blocking objects if known).
        trajectory: the timed trajectory (joint names `ARM_JOINTS`), None unless SUCCESS.
        grasp_index: point index at which the gripper opens, on the straight move in, clear
            of the OoI; the next point, ``grasp_index + 1`` (`attach_index`), is the grasp
            state, reached by one segment with the gripper open, where the gripper closes and
            the OoI is attached. -1 unless SUCCESS.
        grasp: the grasp used.
        planning_time: wall time of the call in seconds.
        obstacle_ids: the objects treated as obstacles (shelf parts always are).
        grasps_tried: how many grasp candidates were planned for.
    """

    status: PlanningStatus
    message: str
    trajectory: JointTrajectory | None = None
    grasp_index: int = -1
    grasp: GraspCandidate | None = None
    planning_time: float = 0.0
    obstacle_ids: frozenset[int] = frozenset()
    grasps_tried: int = 0

    @property
    def attach_index(self) -> int:
        """Index of the grasp state, where the OoI is attached (-1 unless SUCCESS).

        The OoI moves with the gripper from this point on; the grasp frame's pose here fixes
        the held object's pose in the grasp frame.
        """
        return self.grasp_index + 1 if self.grasp_index >= 0 else -1

    @property
    def succeeded(self) -> bool:
        """True on SUCCESS."""
        return self.status is PlanningStatus.SUCCESS


@dataclass(frozen=True, slots=True)
class _LevelCandidate:
    """A grasp whose straight retreats failed where `home` holds the object free and out.

    Its level extraction (`RetrievalOptions.level_extraction`) is searched only once no grasp
    has a straight one: a straight retreat sweeps less of the shelf, so π̂ and its NGR stay as
    small as they were.

    Attributes:
        number: the grasp's position among the grasps tried, from 1.
        grasp: the grasp.
        closed: the approach and the move in up to the opening state, rad (n, 7).
        approach_end: index in `closed` of the approach's last state (the pre-grasp).
        carry: the checker of the carried states.
        failure: why the straight retreats failed.
    """

    number: int
    grasp: GraspCandidate
    closed: FloatArray
    approach_end: int
    carry: ArmCollisionChecker
    failure: StageFailure


class RetrievalPlannerImpl:
    """The retrieval planner (the M4M loop's `m4m_core.planning.m4m.ports.RetrievalPort`).

    Args:
        kinematics: forward kinematics and Jacobians of the arm.
        ik: IK for the grasp poses.
        collision: builds the collision checkers (fingers closed) per obstacle set and held
            object.
        options: planner options.
        space: joint limits (default the PR2 right arm's soft limits).
        open_collision: builds the checkers with the fingers open (`finger_opening`); default
            ``collision.with_finger_angle(options.finger_opening, options.open_finger_padding)``
            if `collision` is a
            `FingerAwareCollisionWorld`, else `collision` itself.
    """

    def __init__(
        self,
        kinematics: ForwardKinematics,
        ik: InverseKinematics,
        collision: CollisionWorld,
        options: RetrievalOptions | None = None,
        space: JointSpace | None = None,
        open_collision: CollisionWorld | None = None,
    ) -> None:
        self.kinematics = kinematics
        self.ik = ik
        self.collision = collision
        self.options = options if options is not None else RetrievalOptions()
        if open_collision is None:
            open_collision = (
                collision.with_finger_angle(
                    self.options.finger_opening, self.options.open_finger_padding
                )
                if isinstance(collision, FingerAwareCollisionWorld)
                else collision
            )
        self.open_collision = open_collision
        self.space = space if space is not None else JointSpace.pr2_right_arm()
        self.shelf_exit = ShelfExit(kinematics, self.space, self.options)
        self.joint_planner = JointPlanner(self.space, self.options.joint_planner)
        self.level_planner = LevelPlanner(
            kinematics, GRASP_FRAME, self.space, self.options.level, self.joint_planner
        )
        self.grasp_memo = GraspMemo(self.options.grasp_seed) if self.options.reuse_grasps else None
        self.grasp_depth = (
            GraspDepth.from_robot(kinematics, self.options.finger_opening)
            if isinstance(kinematics, GripperGeometry)
            else None
        )
        """Keeps the gripper off the OoI on the way in; None for kinematics without geometry."""
        self._held_worlds: dict[float, CollisionWorld] = {}
        """`_carry_checker`'s worlds by finger angle (the angles are `FINGER_SAMPLES` values)."""

    def plan_retrieval(
        self,
        scene: Scene,
        obstacle_ids: frozenset[int],
        start_q: FloatArray,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> RetrievalResult:
        """Plan the retrieval of ``scene.ooi`` from `start_q`; see the module docstring.

        Args:
            scene: the scene at its current object poses.
            obstacle_ids: objects treated as obstacles; the OoI is handled separately and
                may be included; unknown ids give INVALID_INPUT.
            start_q: (7,) current arm state in rad.
            deadline: the time budget.
            rng: the only source of randomness.
        """
        began = time.perf_counter()
        obstacles = frozenset(obstacle_ids) - {scene.ooi_id}
        obstacles -= {o.id for o in scene.shelf_parts}
        q_start = np.asarray(start_q, dtype=np.float64)

        def result(status: PlanningStatus, message: str, **kw: object) -> RetrievalResult:
            return RetrievalResult(
                status,
                message,
                planning_time=time.perf_counter() - began,
                obstacle_ids=obstacles,
                **kw,  # type: ignore[arg-type]  # the keyword values' types are RetrievalResult's own
            )

        unknown = sorted(i for i in obstacles if i not in scene)
        if unknown:
            return result(PlanningStatus.INVALID_INPUT, f'unknown obstacle ids {unknown}')
        if q_start.shape != (7,) or not np.all(np.isfinite(q_start)):
            msg = f'start state must be 7 finite joint positions, got shape {q_start.shape}'
            return result(PlanningStatus.INVALID_INPUT, msg)
        if not self.space.within_limits(q_start):
            return result(PlanningStatus.INVALID_INPUT, 'start state is outside the soft limits')
        without_ooi = self.collision.checker(scene, obstacles, None)
        with_ooi = self.collision.checker(scene, obstacles | {scene.ooi_id}, None)
        if with_ooi.in_collision(q_start[None, :])[0]:
            hit = sorted(with_ooi.colliding_objects(q_start))
            return result(PlanningStatus.INVALID_INPUT, f'start state collides with {hit}')
        failures: list[StageFailure] = []
        tried = 0
        opening = GripperOpening(
            with_ooi,
            self.open_collision.checker(scene, obstacles | {scene.ooi_id}, None),
            self.options.joint_planner.collision_step,
        )
        grasps = sample_grasps(
            scene,
            self.kinematics,
            self.ik,
            without_ooi,
            deadline,
            rng,
            self.options.grasp,
            self.space,
            opening,
            self.grasp_memo,
            self.grasp_depth,
        )
        level_candidates: list[_LevelCandidate] = []
        level_failures: list[StageFailure] = []
        for grasp in grasps:
            if tried >= self.options.max_grasps:
                break
            tried += 1
            outcome = self._plan_with_grasp(
                scene, obstacles, q_start, grasp, without_ooi, with_ooi, deadline, rng, tried
            )
            if isinstance(outcome, _LevelCandidate):
                level_candidates.append(outcome)
                outcome = outcome.failure
            if isinstance(outcome, StageFailure):
                failures.append(outcome)
                continue
            trajectory, grasp_index = outcome
            msg = f'retrieval of object {scene.ooi_id} with grasp {tried}'
            return result(
                PlanningStatus.SUCCESS,
                msg,
                trajectory=trajectory,
                grasp_index=grasp_index,
                grasp=grasp,
                grasps_tried=tried,
            )
        for candidate in level_candidates:
            level = self._level_extraction(candidate, deadline, rng)
            if isinstance(level, StageFailure):
                level_failures.append(level)
                continue
            trajectory, grasp_index = level
            msg = (
                f'retrieval of object {scene.ooi_id} with grasp {candidate.number}, '
                'extracted level in joint space'
            )
            return result(
                PlanningStatus.SUCCESS,
                msg,
                trajectory=trajectory,
                grasp_index=grasp_index,
                grasp=candidate.grasp,
                grasps_tried=tried,
            )
        shown = failures[:3] + level_failures[:1]
        summary = '; '.join(f'{f.stage}: {f.detail}' for f in shown)
        if deadline.expired:
            msg = f'time budget exhausted after {tried} grasps of object {scene.ooi_id}'
            return result(
                PlanningStatus.TIMEOUT,
                f'{msg} ({summary})' if summary else msg,
                grasps_tried=tried,
            )
        if tried == 0:
            msg = (
                f'no reachable, collision-free grasp of object {scene.ooi_id} (with pre-grasp, '
                f'gripper opening and lift) at {len(self.options.grasp.yaw_offsets)} approach '
                'yaws'
            )
            return result(PlanningStatus.NO_GRASP, msg)
        msg = f'no retrieval path for object {scene.ooi_id} with {tried} grasps ({summary})'
        return result(PlanningStatus.NO_RETRIEVAL_PATH, msg, grasps_tried=tried)

    def _plan_with_grasp(
        self,
        scene: Scene,
        obstacles: frozenset[int],
        q_start: FloatArray,
        grasp: GraspCandidate,
        without_ooi: ArmCollisionChecker,
        with_ooi: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
        number: int,
    ) -> tuple[JointTrajectory, int] | StageFailure | _LevelCandidate:
        """The retrieval with `grasp`, the `number`-th tried, or why it failed.

        A grasp whose straight retreats fail where home holds the object free and out comes
        back as a `_LevelCandidate`.
        """
        options = self.options
        approach_checker = ApproachChecker(
            without_ooi, with_ooi, grasp.q_pregrasp, options.ooi_exempt_radius, self.space
        )
        approach = self._approach(q_start, grasp, approach_checker, deadline, rng)
        if isinstance(approach, StageFailure):
            return approach
        q_grasp = grasp.q_grasp
        held_at = Pose.from_matrix(
            np.linalg.inv(self.kinematics.fk(q_grasp, GRASP_FRAME)) @ scene.ooi.pose.matrix()
        )
        carry = self._carry_checker(
            scene, obstacles, grasp, Attachment(scene.ooi, GRASP_FRAME, held_at)
        )
        lifted = grasp.q_lift
        if carry.in_collision(lifted[None, :])[0]:
            hit = sorted(carry.colliding_objects(lifted))
            return StageFailure('lift', f'the lifted object collides with {hit}')
        home = np.asarray(options.home)
        ends_home = (
            options.return_home
            and self.shelf_exit.extracted(scene, home, held_at)
            and not carry.in_collision(home[None, :])[0]
        )
        move_in = np.asarray(grasp.approach)
        closed = np.vstack([approach, move_in[1 : grasp.open_index + 1]])
        retreat = self.shelf_exit.retreat(scene, grasp, carry, held_at, finish_at_home=ends_home)
        if isinstance(retreat, StageFailure):
            if ends_home and options.level_extraction and not retreat.movables_in_the_way:
                return _LevelCandidate(number, grasp, closed, len(approach) - 1, carry, retreat)
            return retreat
        carried = [move_in[-1:], np.asarray(grasp.lift)[1:], retreat[1:]]
        home_start = sum(len(part) for part in carried) - 1
        if ends_home:
            to_home = self.joint_planner.plan(
                retreat[-1], home, carry, deadline, rng, options.home_iterations
            )
            if to_home.status is not PlanningStatus.SUCCESS:
                return StageFailure('return home with the object', to_home.message)
            carried.append(to_home.as_array()[1:])
        return self._timed(closed, len(approach) - 1, np.vstack(carried), home_start)

    def _level_extraction(
        self, candidate: _LevelCandidate, deadline: Deadline, rng: np.random.Generator
    ) -> tuple[JointTrajectory, int] | StageFailure:
        """The retrieval with the candidate's grasp, extracted level from the lift to home."""
        grasp = candidate.grasp
        home = np.asarray(self.options.home)
        level = self.level_planner.plan(
            grasp.q_lift, home, candidate.carry, deadline, rng, self.options.level_iterations
        )
        if level.status is not PlanningStatus.SUCCESS:
            return StageFailure('level extraction home', level.message)
        move_in = np.asarray(grasp.approach)
        carried = np.vstack([move_in[-1:], np.asarray(grasp.lift)[1:], level.as_array()[1:]])
        return self._timed(candidate.closed, candidate.approach_end, carried, len(carried) - 1)

    def _carry_checker(
        self, scene: Scene, obstacles: frozenset[int], grasp: GraspCandidate, held: Attachment
    ) -> ArmCollisionChecker:
        """The checker of the carried states.

        The closed gripper with the usual padding, and, with the grasp depth's gripper model
        and a world that can open the fingers, also the fingers where they stop on the OoI
        (`GraspDepth.held_finger_angle`), unpadded like the open gripper (their boxes already
        cover the meshes).
        """
        closed = self.collision.checker(scene, obstacles, held)
        collision = self.collision
        if self.grasp_depth is None or not isinstance(collision, FingerAwareCollisionWorld):
            return closed
        angle = self.grasp_depth.held_finger_angle(scene.ooi, grasp.grasp_pose)
        if angle == 0.0:
            return closed
        world = self._held_worlds.get(angle)
        if world is None:
            world = self._held_worlds[angle] = collision.with_finger_angle(angle, 0.0)
        return BothCheckers(closed, world.checker(scene, obstacles, held))

    def _timed(
        self, closed: FloatArray, approach_end: int, carried: FloatArray, home_start: int
    ) -> tuple[JointTrajectory, int]:
        """The timed trajectory and its opening index.

        `closed` (approach up to its state `approach_end`, then the move in up to the opening
        state) and `carried` (grasp state, lift, extraction, from its state `home_start` the
        return home) are unwrapped together and densified separately; the open-gripper
        segment between them stays one segment. The approach and the return home are timed
        at `RetrievalOptions.transit_speed_fraction`, the rest by `timing`.
        """
        waypoints = self.space.unwrap(np.vstack([closed, carried]))
        closed, carried = waypoints[: len(closed)], waypoints[len(closed) :]
        timing = self.options.timing
        before, index = densify(closed, timing.max_waypoint_step, self.space)
        after, after_index = densify(carried, timing.max_waypoint_step, self.space)
        dense = np.vstack([before, after])
        fractions = np.full(len(dense) - 1, timing.speed_fraction)
        fractions[: index[approach_end]] = self.options.transit_speed_fraction
        fractions[len(before) + after_index[home_start] :] = self.options.transit_speed_fraction
        durations = segment_durations(dense, timing, speed_fractions=fractions)
        times = np.concatenate([[0.0], np.cumsum(durations)])
        trajectory = JointTrajectory.from_arrays(times.tolist(), dense.tolist(), ARM_JOINTS)
        return trajectory, len(before) - 1

    def _approach(
        self,
        q_start: FloatArray,
        grasp: GraspCandidate,
        checker: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
    ) -> FloatArray | StageFailure:
        """Joint states from the start to the pre-grasp.

        First through a staging state in front of the shelf, reached from the pre-grasp by a
        straight move out (toward -x, else back along the approach yaw), so the search only
        has to reach free space; then, if that fails, by a direct search to the pre-grasp.
        """
        iterations = self.options.approach_iterations
        staging = self.shelf_exit.straight_out(
            grasp, grasp.q_pregrasp, grasp.pregrasp_pose, checker
        )
        if staging is not None:
            outside = self.joint_planner.plan(
                q_start, staging[-1], checker, deadline, rng, iterations
            )
            if outside.status is PlanningStatus.SUCCESS:
                return np.vstack([outside.as_array(), staging[::-1][1:]])
        direct = self.joint_planner.plan(
            q_start, grasp.q_pregrasp, checker, deadline, rng, iterations
        )
        if direct.status is not PlanningStatus.SUCCESS:
            return StageFailure('approach to the pre-grasp', direct.message)
        return direct.as_array()
