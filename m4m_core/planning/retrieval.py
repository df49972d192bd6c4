"""``PlanRetrieval`` of the paper's Algorithm 1: approach, grasp, lift and extract the OoI.

Given the objects to treat as obstacles (the immovables for π̂, every object for the final plan)
and the arm's current state, the planner (reference notes §3.4-3.5, §11.1, §12.8-12.9):

1. samples grasps (`m4m_core.planning.grasps`): a horizontal side grasp with its straight
   pre-grasp → grasp move and lift, all collision-free against the obstacles other than the OoI;
   each grasp also has an **opening state** on the straight move in (`GripperOpening`: the
   closed gripper is clear of the OoI up to it, the open gripper there too, and the open
   gripper's single joint-space segment from it to the grasp state is free). The executor
   (reference notes §2.3) keeps the fingers closed until `grasp_index`, opens them there,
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
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.arm_world import Attachment
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.plan.model import JointTrajectory
from m4m_core.planning.cartesian import CartesianOptions, straight_line
from m4m_core.planning.grasp_depth import GraspDepth, GripperGeometry
from m4m_core.planning.grasps import (
    GraspCandidate,
    GraspMemo,
    GraspOptions,
    GripperOpening,
    sample_grasps,
)
from m4m_core.planning.joint_planner import JointPlanner, JointPlannerOptions, JointSpace
from m4m_core.planning.level_planner import LevelPlanner, LevelPlannerOptions
from m4m_core.planning.ports import (
    ArmCollisionChecker,
    BoolArray,
    CollisionWorld,
    ForwardKinematics,
    InverseKinematics,
)
from m4m_core.planning.status import PlanningStatus
from m4m_core.planning.trajectory import TimingOptions, densify, segment_durations
from m4m_core.robot.pr2 import ARM_JOINTS, GRASP_FRAME, HOME_ARM_POSITIONS
from m4m_core.scene.model import Scene
from m4m_core.scene.shelf import INTERIOR_MIN

FloatArray = NDArray[np.float64]

SHELF_FRONT_X = INTERIOR_MIN[0]
"""x of the shelf's open face (front edge of the floor), in metres."""


@dataclass(frozen=True, slots=True)
class RetrievalOptions:
    """Options of `RetrievalPlannerImpl`.

    Attributes:
        grasp: grasp sampling options.
        joint_planner: RRT-Connect options (approach and return home).
        cartesian: step sizes and tolerances of the straight retreat.
        timing: time profiling of the output trajectory.
        transit_speed_fraction: fraction of the joint velocity limits the two transits are
            timed at, in (0, 1]: the approach (from the start to the pre-grasp) and the return
            home from in front of the shelf (`return_home`). Both are planned clear of the
            obstacles the call is given, so they run faster than the move in, the grasp, the
            lift and the extraction, which are timed by `timing` (10 %, the reference's single
            speed), as the push planner's approach does (`PushOptions.approach_speed_fraction`).
        max_grasps: grasp candidates tried before giving up (>= 1; reference 20 retries).
        approach_iterations: RRT-Connect iterations of each approach search (>= 1; the
            staging search and the direct one each get this many). The reference limited the
            search time (2 s); an iteration limit keeps the result a function of the scene and
            the seed only.
        home_iterations: RRT-Connect iterations of each return-home search (>= 1; the
            reference limited it to 4 s). A tall held box leaves few free states (level-0
            problem 000033: a 31 cm box, about 6 mm of room above and below it in the shelf),
            and 600 iterations found no path with any of its 20 grasps; 1200 find one.
        reuse_grasps: compute the grasp kinematics (IK solutions and straight moves) of an OoI
            placement once per planner and reuse them in later calls, from a generator seeded
            by `grasp_seed` (`m4m_core.planning.grasps.GraspMemo`); the collision tests still
            run per call, and each call starts at a height drawn from its own generator. The
            memo only stores functions of the OoI placement, so results never depend on
            earlier calls. False (default) samples fresh grasps from each call's generator
            (the reference).
        grasp_seed: seed of the reused grasp kinematics (>= 0).
        ooi_exempt_radius: joint-space distance (Euclidean, rad) from the pre-grasp state
            within which the approach may touch the OoI (>= 0; the reference removed the OoI
            from the whole approach, but the executor flags any touch before the gripper
            opens, so the default is 0).
        finger_opening: finger angle the executor opens the gripper to, rad, in (0, 0.548]
            (the validator: 0.5 rad/s for 1 s).
        open_finger_padding: clearance required of the open gripper (its opening state and
            its move in to the grasp), metres, in [0, 0.2]. The finger boxes already cover the
            finger meshes' extents (reference notes §9.3), and the fingers are open only for
            the grasp; with the motions' 5 mm (`ArmCollisionWorld.padding`) level-0 problem
            000087 has no grasp.
        retreat_clearance: the held object's front-most point must end this far in front of
            the shelf's open face (x < 0.48 m - clearance), metres (>= 0).
        extraction_clearance: the held object's centre must end this far in front of the
            shelf's open face, metres (>= 0): the validator's ``retrieval_clearance`` (5 cm)
            plus 1 cm for how the held object settles.
        staging_clearance: the approach's staging state has the grasp frame this far in
            front of the shelf's open face, metres (>= 0).
        return_home: after the retreat, plan back to `home`, where the held object is free
            and out of the shelf (as after the retreat); elsewhere the retrieval ends where
            the retreat does.
        level_extraction: when no grasp has a free straight retreat, plan the carried path
            from the lift state to `home` in joint space, keeping the held object level
            (`m4m_core.planning.level_planner`), for the grasps where `home` holds the object
            free and out of the shelf, in the order they were tried: the reference's
            extraction (notes §3.5: roll and pitch within 5°, yaw free). A straight retreat
            is preferred because it sweeps less of the shelf (a smaller NGR), and a grasp
            with a straight retreat that only movable objects stop is left to the pushes
            that clear them. False keeps to the straight retreat.
        level: the level extraction's tolerance and steps.
        level_iterations: samples of each level extraction search (>= 1).
        home: the home arm state in rad (reference ``problem.yaml``).
    """

    grasp: GraspOptions = field(default_factory=GraspOptions)
    joint_planner: JointPlannerOptions = field(default_factory=JointPlannerOptions)
    cartesian: CartesianOptions = field(default_factory=CartesianOptions)
    timing: TimingOptions = field(default_factory=TimingOptions)
    transit_speed_fraction: float = field(
        default=0.3, metadata=bound(min=0.0, max=1.0, min_exclusive=True)
    )
    max_grasps: int = field(default=20, metadata=bound(min=1))
    approach_iterations: int = field(default=300, metadata=bound(min=1))
    home_iterations: int = field(default=1200, metadata=bound(min=1))
    reuse_grasps: bool = False
    grasp_seed: int = field(default=0, metadata=bound(min=0))
    ooi_exempt_radius: float = field(default=0.0, metadata=bound(unit='rad', min=0.0))
    finger_opening: float = field(
        default=0.5, metadata=bound(unit='rad', min=0.0, max=0.548, min_exclusive=True)
    )
    open_finger_padding: float = field(default=0.0, metadata=bound(unit='m', min=0.0, max=0.2))
    retreat_clearance: float = field(default=0.03, metadata=bound(unit='m', min=0.0))
    extraction_clearance: float = field(default=0.06, metadata=bound(unit='m', min=0.0))
    staging_clearance: float = field(default=0.08, metadata=bound(unit='m', min=0.0))
    return_home: bool = True
    level_extraction: bool = True
    level: LevelPlannerOptions = field(default_factory=LevelPlannerOptions)
    level_iterations: int = field(default=300, metadata=bound(min=1))
    home: tuple[float, ...] = field(
        default=HOME_ARM_POSITIONS, metadata=bound(unit='rad', length=7)
    )

    def __post_init__(self) -> None:
        check_options(self)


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


@runtime_checkable
class FingerAwareCollisionWorld(Protocol):
    """A `CollisionWorld` that can model the gripper's fingers at a given opening."""

    def checker(
        self, scene: Scene, obstacle_ids: frozenset[int], attached: Attachment | None
    ) -> ArmCollisionChecker:
        """As `CollisionWorld.checker`."""
        ...

    def with_finger_angle(self, angle: float, padding: float) -> CollisionWorld:
        """This world with the fingers opened to `angle` rad (0 = closed), `padding` m clear."""
        ...


class _ApproachChecker:
    """Obstacles plus the OoI, except within a joint-space radius of the pre-grasp."""

    def __init__(
        self,
        without_ooi: ArmCollisionChecker,
        with_ooi: ArmCollisionChecker,
        q_pregrasp: FloatArray,
        radius: float,
        space: JointSpace,
    ) -> None:
        self._without, self._with = without_ooi, with_ooi
        self._pregrasp, self._radius, self._space = q_pregrasp, radius, space

    def _near(self, q: FloatArray) -> BoolArray:
        return np.asarray(self._space.distance(q, self._pregrasp[None, :]) <= self._radius)

    def in_collision(self, q_batch: FloatArray) -> BoolArray:
        q = np.atleast_2d(np.asarray(q_batch, dtype=np.float64))
        near = self._near(q)
        out = np.zeros(len(q), dtype=bool)
        if near.any():
            out[near] = self._without.in_collision(q[near])
        if (~near).any():
            out[~near] = self._with.in_collision(q[~near])
        return out

    def colliding_objects(self, q: FloatArray) -> frozenset[int]:
        near = bool(self._near(np.atleast_2d(q))[0])
        return (self._without if near else self._with).colliding_objects(q)


@dataclass(frozen=True, slots=True)
class _BothCheckers:
    """Collides where either checker does (the carried states' two finger models)."""

    first: ArmCollisionChecker
    second: ArmCollisionChecker

    def in_collision(self, q_batch: FloatArray) -> BoolArray:
        first: BoolArray = np.asarray(self.first.in_collision(q_batch), dtype=bool)
        second: BoolArray = np.asarray(self.second.in_collision(q_batch), dtype=bool)
        return first | second

    def colliding_objects(self, q: FloatArray) -> frozenset[int]:
        return self.first.colliding_objects(q) | self.second.colliding_objects(q)


@dataclass(frozen=True, slots=True)
class _Failure:
    """Why a grasp gave no retrieval.

    Attributes:
        stage: the stage that failed.
        detail: why.
        movables_in_the_way: a straight retreat was stopped by movable objects only, so
            pushing them may free it (the M4M loop's job, not the level extraction's).
    """

    stage: str
    detail: str
    movables_in_the_way: bool = False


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
    failure: _Failure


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
        failures: list[_Failure] = []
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
        level_failures: list[_Failure] = []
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
            if isinstance(outcome, _Failure):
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
            if isinstance(level, _Failure):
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
    ) -> tuple[JointTrajectory, int] | _Failure | _LevelCandidate:
        """The retrieval with `grasp`, the `number`-th tried, or why it failed.

        A grasp whose straight retreats fail where home holds the object free and out comes
        back as a `_LevelCandidate`.
        """
        options = self.options
        approach_checker = _ApproachChecker(
            without_ooi, with_ooi, grasp.q_pregrasp, options.ooi_exempt_radius, self.space
        )
        approach = self._approach(q_start, grasp, approach_checker, deadline, rng)
        if isinstance(approach, _Failure):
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
            return _Failure('lift', f'the lifted object collides with {hit}')
        home = np.asarray(options.home)
        ends_home = (
            options.return_home
            and self._extracted(scene, home, held_at)
            and not carry.in_collision(home[None, :])[0]
        )
        move_in = np.asarray(grasp.approach)
        closed = np.vstack([approach, move_in[1 : grasp.open_index + 1]])
        retreat = self._retreat(scene, grasp, carry, held_at, finish_at_home=ends_home)
        if isinstance(retreat, _Failure):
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
                return _Failure('return home with the object', to_home.message)
            carried.append(to_home.as_array()[1:])
        return self._timed(closed, len(approach) - 1, np.vstack(carried), home_start)

    def _level_extraction(
        self, candidate: _LevelCandidate, deadline: Deadline, rng: np.random.Generator
    ) -> tuple[JointTrajectory, int] | _Failure:
        """The retrieval with the candidate's grasp, extracted level from the lift to home."""
        grasp = candidate.grasp
        home = np.asarray(self.options.home)
        level = self.level_planner.plan(
            grasp.q_lift, home, candidate.carry, deadline, rng, self.options.level_iterations
        )
        if level.status is not PlanningStatus.SUCCESS:
            return _Failure('level extraction home', level.message)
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
        return _BothCheckers(closed, world.checker(scene, obstacles, held))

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
    ) -> FloatArray | _Failure:
        """Joint states from the start to the pre-grasp.

        First through a staging state in front of the shelf, reached from the pre-grasp by a
        straight move out (toward -x, else back along the approach yaw), so the search only
        has to reach free space; then, if that fails, by a direct search to the pre-grasp.
        """
        iterations = self.options.approach_iterations
        staging = self._straight_out(grasp, grasp.q_pregrasp, grasp.pregrasp_pose, checker)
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
            return _Failure('approach to the pre-grasp', direct.message)
        return direct.as_array()

    def _straight_out(
        self,
        grasp: GraspCandidate,
        q_from: FloatArray,
        pose: Pose,
        checker: ArmCollisionChecker,
        front: float | None = None,
    ) -> FloatArray | None:
        """A free straight move of the grasp frame out of the shelf, or None.

        The frame keeps its orientation and moves toward -x (else back along the approach
        yaw) until its x is `front` (default `staging_clearance` in front of the shelf).
        """
        limit = SHELF_FRONT_X - self.options.staging_clearance if front is None else front
        needed = pose.position[0] - limit
        if needed <= 0:
            return q_from[None, :]
        directions = [np.array([-1.0, 0.0, 0.0])]
        back = np.array([-math.cos(grasp.yaw), -math.sin(grasp.yaw), 0.0])
        if back[0] < -0.3:
            directions.append(back)
        for direction in directions:
            target = pose.matrix()
            target[:3, 3] += (needed / -direction[0]) * direction
            path = straight_line(
                self.kinematics, q_from, target, GRASP_FRAME, self.space, self.options.cartesian
            )
            if path.reached and not checker.in_collision(path.states[1:]).any():
                return path.states
        return None

    def _extracted(self, scene: Scene, q: FloatArray, held_at: Pose) -> bool:
        """Is the OoI held at `held_at` (grasp frame) out of the shelf at arm state `q`?

        Out means all of it in front of the shelf's open face, and its centre
        `RetrievalOptions.extraction_clearance` in front of it.
        """
        pose = Pose.from_matrix(self.kinematics.fk(q, GRASP_FRAME) @ held_at.matrix())
        front = float(scene.ooi.moved_to(pose).world_aabb()[1][0])
        centre = pose.position[0]
        return (
            front <= SHELF_FRONT_X and centre <= SHELF_FRONT_X - self.options.extraction_clearance
        )

    def _retreat(
        self,
        scene: Scene,
        grasp: GraspCandidate,
        carry: ArmCollisionChecker,
        held_at: Pose,
        *,
        finish_at_home: bool,
    ) -> FloatArray | _Failure:
        """Straight carried retreat out of the shelf: toward -x, else back along the approach.

        It goes until the object's front-most point is `RetrievalOptions.retreat_clearance`
        and its centre `RetrievalOptions.extraction_clearance` in front of the shelf's open
        face. A retreat cut short by the arm's reach is accepted where it has already
        extracted the object (`_extracted`), or with `finish_at_home`, where the search to home
        finishes it.
        """
        options = self.options
        lift_pose = grasp.lift_pose.matrix()
        needed = max(
            float(scene.ooi.world_aabb()[1][0]) - (SHELF_FRONT_X - options.retreat_clearance),
            scene.ooi.pose.position[0] - (SHELF_FRONT_X - options.extraction_clearance),
        )
        q_lift = grasp.q_lift
        if needed <= 0:
            return q_lift[None, :]
        directions = [np.array([-1.0, 0.0, 0.0])]
        back = np.array([-math.cos(grasp.yaw), -math.sin(grasp.yaw), 0.0])
        if back[0] < -0.3:
            directions.append(back)
        detail = ''
        movables = frozenset(o.id for o in scene.movables)
        movables_in_the_way = False
        for direction in directions:
            distance = needed / -direction[0]
            target = lift_pose.copy()
            target[:3, 3] += distance * direction
            path = straight_line(
                self.kinematics, q_lift, target, GRASP_FRAME, self.space, self.options.cartesian
            )
            short = not path.reached
            if short and not (
                len(path.states) > 1
                and (finish_at_home or self._extracted(scene, path.states[-1], held_at))
            ):
                detail = path.message
                continue
            hits = np.flatnonzero(carry.in_collision(path.states[1:]))
            if hits.size:
                blocking = carry.colliding_objects(path.states[1 + int(hits[0])])
                detail = f'the carried object or arm hits {sorted(blocking)}'
                movables_in_the_way |= bool(blocking) and blocking <= movables
                continue
            return path.states
        return _Failure('extraction out of the shelf', detail, movables_in_the_way)
