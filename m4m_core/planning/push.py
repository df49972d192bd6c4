"""PlanPush: a non-prehensile push of one movable object along its MAPF path (paper §IV-B).

Given the path of a movable object from the MAPF solution, the planner

1. shortcuts the path against the immovable world (immovable obstacles, the object of interest
   and the shelf) into straight segments with corners x^1 = start, ..., x^n = end (the paper); with
   ``shortcut=False`` only the start and end are kept (the reference code, docs/reference.md §6.1);
2. intersects the ray from x^1 along the direction from x^2 to x^1 (behind the object, opposite
   the motion) with the object's tight axis-aligned bounding box, giving x^aabb;
3. samples the push points x_push^i ~ N(x^i, σ² I) in (x, y), σ = 2.5 cm, with x^0 = x^aabb moved
   a stand-off further back (reference: 5 cm) so the gripper starts clear of the object; z is fixed
   3 cm above the shelf floor for the whole push (paper footnote);
4. plans a collision-free approach in joint space, with every object as an obstacle, from the
   current arm state to an IK solution at x_push^0;
5. follows each segment (x_push^{i-1}, x_push^i) in Cartesian steps of ~1 cm, each solved by damped
   least squares from the previous configuration with the tool's orientation held (the
   reference's Jacobian controller), checking only the immovable world (touching movables is
   the point of a push); where the arm cannot follow it to the end, the paper has no push, and
   with ``partial_pushes`` (our addition) the longest prefix it can follow is kept if it goes
   far enough past the stand-off to move the object;
6. appends the retreat, the push configurations in reverse, so the tool backs out to x_push^0.

The tool frame (`m4m_core.robot.pr2.TOOL_FRAME`) keeps one orientation during the push. The paper
fixes none; the reference aimed at yaw along the push with a 30° downward pitch
(docs/reference.md §6.3), but its approach goal constrained only the position, so it pushed with
whatever orientation the arm arrived at. Here full-pose IK is tried first at yaw = push
direction and the pitches of `PushOptions.tool_pitches` (30°, 45°, 60°), then position-only
solutions within `PushOptions.max_tool_deviation` of the reference orientation, closest first;
the first collision-free start whose push passes every check is used. (Measured on the
benchmark's clutter: at 3 cm above the floor few reachable starts are collision-free, whatever
the orientation.) A preferred orientation at which the gripper alone touches an object
(`m4m_core.planning.gripper_gate`) is not solved: none of its solutions would be free.

This module holds the options, the results and the sampling loop; the steps live in
`m4m_core.planning.push_path` (1-3), `m4m_core.planning.push_start` (the push start of 4),
`m4m_core.planning.push_follow` (5) and the ports in `m4m_core.planning.push_ports`.

All randomness comes from the injected generator; the planner never reads the clock except
through the deadline, so with a deadline that does not expire the result is a function of the
inputs and the generator state.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from m4m_core.deadline import Deadline
from m4m_core.geometry import quaternion_from_rpy, rotation_matrix
from m4m_core.options import bound, check_options
from m4m_core.plan.model import JointTrajectory
from m4m_core.planning.gripper_gate import gripper_gate
from m4m_core.planning.push_follow import FollowedPush, follow_segments, touches_object
from m4m_core.planning.push_path import (
    XY,
    clear_push_points,
    deduplicate_path,
    shortcut_path,
    unit_vector,
)
from m4m_core.planning.push_ports import JointArray, PushPorts
from m4m_core.planning.push_start import free_starts, preferred_starts, push_start_configurations
from m4m_core.planning.status import PlanningStatus
from m4m_core.planning.trajectory import profile
from m4m_core.robot.pr2 import TOOL_FRAME
from m4m_core.scene.model import Scene


@dataclass(frozen=True, slots=True)
class PushOptions:
    """Parameters of `plan_push`.

    Attributes:
        sigma: standard deviation of the push-point noise per axis, metres (>= 0; paper 0.025).
        push_height: height of the tool frame above the shelf floor during the push, metres
            (> 0; paper 0.03).
        standoff: distance x_push^0 is moved back from x^aabb along the push direction so the
            gripper starts clear of the object, metres (>= 0; reference 0.05).
        overshoot: extra distance beyond the last push point along the last segment, metres
            (>= 0). The push points already sit on the path corners, so the tool ends where the
            object's centre should be; the reference's 5 cm extension compensated for its
            stand-off, which x_push^0 already includes here.
        shortcut: shortcut the MAPF path into several straight segments (paper); False keeps only
            start and end (one straight push, as the reference code).
        shortcut_resolution: spacing of the object poses checked along a shortcut, metres (> 0).
        cartesian_step: spacing of the IK targets along each push segment, metres (> 0).
        max_joint_step: largest change of any joint between consecutive push configurations,
            radians (> 0); a larger jump means IK changed branch and the push is rejected.
        tool_pitches: preferred downward pitches of the tool frame, radians, each in
            [0, π/2] (reference π/6); the preferred yaw is the push direction, roll 0. Full-pose
            IK at these orientations is tried first, in order.
        ik_solutions: IK solutions requested per preferred orientation (>= 1).
        max_tool_deviation: largest rotation between the push-start orientation and the
            preferred one, radians, in (0, π].
        start_seeds: position-only damped least-squares starts for the push-start
            configuration, tried after the preferred orientations (>= 1): the current arm
            state, then uniform samples within the joint limits.
        start_iterations: damped least-squares iterations per start (>= 1).
        start_candidates: collision-free push-start configurations tried per sample, best
            orientation first (>= 1).
        approach_speed_fraction: fraction of the joint velocity limits the approach is timed
            at, in (0, 1]. The approach touches nothing (planned with every object as an
            obstacle), so it runs faster than the push, which is timed by `PushPorts.timing`
            (10 %, the reference's single speed): 0.3 cuts the simulated time, and so the
            validation time, of a typical push by about a third.
        retreat_speed_fraction: fraction of the joint velocity limits the retreat is timed at,
            in (0, 1]. The retreat backs the tool out along the push line, away from the pushed
            object, through configurations the push itself went through, so it need not be as
            slow as the push (`PushPorts.timing`, 10 %). The simulation checks it like every
            other motion. (Measured on the 13 level-3 problems of the first 20 solved either
            way: 0.3 instead of 0.1 cut their median simulation time from 4.7 to 3.5 s and
            their median planning time from 7.9 to 6.8 s.)
        approach_iterations: RRT-Connect iterations of the approach planner per attempt (>= 1;
            the reference limited the approach search's time, an iteration limit keeps the
            result a function of the inputs and the generator state).
        samples: push-point samples tried per `plan_push` call before giving up (>= 1; the
            paper's PlanPush returns one ψ, the M4M loop calls it again when time remains).
        start_clearance: a push start (the tool frame) closer than this to any object or
            shelf part is redrawn before any IK, metres (>= 0; the reference rejected starts
            within 1 cm, docs/reference.md §6.3). In clutter most draws fall there: on level-3
            problem 300005, 77 of 140 push starts were within 1 cm of an object, 54 inside
            one, and each cost a failed IK search (about 0.2 s).
        start_draws: push-point draws per sample until one has a clear start (>= 1).
        require_contact: reject pushes whose arm motion never touches the pushed object
            (docs/reference.md §6.7).
        partial_pushes: when no start of a sample can follow the whole push (the arm's reach
            ends, IK changes branch, or the arm would touch the immovable world), keep the
            longest prefix it can follow, if it goes at least ``standoff +
            min_partial_advance`` along the push points (our addition; the paper and the
            reference reject such a push). A push the arm can follow to its end is always
            preferred. The M4M loop replans from wherever the partial push leaves the objects.
        min_partial_advance: how far a partial push's tool must go beyond the stand-off, so
            that it moves the object, metres (> 0). The simulation still requires the object
            to move (`m4m_core.sim.execution_options.ExecutionOptions.min_push_displacement`).
    """

    sigma: float = field(default=0.025, metadata=bound(unit='m', min=0.0))
    push_height: float = field(default=0.03, metadata=bound(unit='m', min=0.0, min_exclusive=True))
    standoff: float = field(default=0.05, metadata=bound(unit='m', min=0.0))
    overshoot: float = field(default=0.0, metadata=bound(unit='m', min=0.0))
    shortcut: bool = True
    shortcut_resolution: float = field(
        default=0.01, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    cartesian_step: float = field(
        default=0.01, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    max_joint_step: float = field(
        default=0.3, metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    tool_pitches: tuple[float, ...] = field(
        default=(math.pi / 6, math.pi / 4, math.pi / 3),
        metadata=bound(unit='rad', min=0.0, max=math.pi / 2, min_length=1),
    )
    ik_solutions: int = field(default=4, metadata=bound(min=1))
    max_tool_deviation: float = field(
        default=math.pi / 2, metadata=bound(unit='rad', min=0.0, max=math.pi, min_exclusive=True)
    )
    start_seeds: int = field(default=64, metadata=bound(min=1))
    start_iterations: int = field(default=50, metadata=bound(min=1))
    start_candidates: int = field(default=3, metadata=bound(min=1))
    approach_speed_fraction: float = field(
        default=0.3, metadata=bound(min=0.0, max=1.0, min_exclusive=True)
    )
    retreat_speed_fraction: float = field(
        default=0.3, metadata=bound(min=0.0, max=1.0, min_exclusive=True)
    )
    approach_iterations: int = field(default=300, metadata=bound(min=1))
    samples: int = field(default=1, metadata=bound(min=1))
    start_clearance: float = field(default=0.01, metadata=bound(unit='m', min=0.0))
    start_draws: int = field(default=20, metadata=bound(min=1))
    require_contact: bool = True
    partial_pushes: bool = True
    min_partial_advance: float = field(
        default=0.03, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )

    def __post_init__(self) -> None:
        check_options(self)


class PushFailure(enum.Enum):
    """Why a push sample produced no candidate."""

    DEGENERATE_PATH = 'the MAPF path does not move the object'
    START_BLOCKED = 'every push start drawn is within start_clearance of an object'
    START_IK = 'no collision-free IK solution at the push start'
    APPROACH = 'no collision-free approach to the push start'
    PUSH_IK = 'IK failed along the push (unreachable, branch jump or immovable contact)'
    NO_CONTACT = 'the push never touches the object'
    TIMEOUT = 'the time budget ran out'


@dataclass(frozen=True, slots=True)
class PushCandidate:
    """A kinematically valid push, not yet simulated.

    Attributes:
        object_id: the pushed object.
        trajectory: approach, push and retreat as one timed trajectory.
        waypoints: the same configurations as an (n, 7) array, radians.
        approach_end: index of the push-start configuration in ``waypoints``.
        push_end: index of the last push configuration (the retreat follows).
        push_points: tool positions x_push^0..x_push^n in the planning frame, metres.
        goal_xy: where the MAPF path wants the object's centre, metres.
        complete: the tool reaches the last push point; False for a partial push
            (`PushOptions.partial_pushes`), which stops short.
    """

    object_id: int
    trajectory: JointTrajectory
    waypoints: JointArray
    approach_end: int
    push_end: int
    push_points: tuple[tuple[float, float, float], ...]
    goal_xy: XY
    complete: bool = True

    @property
    def final_configuration(self) -> JointArray:
        """The arm configuration at the end of the trajectory (after the retreat), radians."""
        return np.asarray(self.waypoints[-1], dtype=np.float64)


@dataclass(frozen=True, slots=True)
class PushPlanResult:
    """Outcome of `plan_push`.

    Attributes:
        object_id: the object the push is for.
        candidate: the push found, or None.
        failures: the reason each unsuccessful sample failed, in sample order.
    """

    object_id: int
    candidate: PushCandidate | None
    failures: tuple[PushFailure, ...] = ()

    @property
    def found(self) -> bool:
        """True if a candidate was produced."""
        return self.candidate is not None

    def describe(self) -> str:
        """A one-line reason for a failure (or 'found')."""
        if self.candidate is not None:
            return 'found'
        if not self.failures:
            return 'no sample tried'
        counts = {f: self.failures.count(f) for f in dict.fromkeys(self.failures)}
        return '; '.join(f'{f.value} ({n}x)' for f, n in counts.items())


def plan_push(
    scene: Scene,
    object_id: int,
    path: Sequence[XY],
    q_start: JointArray,
    ports: PushPorts,
    options: PushOptions,
    rng: np.random.Generator,
    deadline: Deadline,
) -> PushPlanResult:
    """PlanPush (paper §IV-B, Fig. 3): a push of ``object_id`` along its MAPF ``path``.

    Tries up to ``options.samples`` noisy push-point samples and returns the first that is
    kinematically valid and collision-free against the immovable world.

    Args:
        scene: the scene with the objects' latest poses.
        object_id: the movable object to push.
        path: the object's MAPF path as centre positions (x, y), metres, start first.
        q_start: the arm's current configuration, radians (7,).
        ports: kinematics, collision checking, approach planner and time profiler.
        options: push parameters.
        rng: the only source of randomness.
        deadline: the shared time budget.

    Returns:
        The candidate found, or the failure reason of every sample.
    """
    if options.shortcut:
        corners = shortcut_path(
            scene, object_id, path, ports.object_collision, options.shortcut_resolution
        )
    else:
        points = deduplicate_path(path)
        corners = (points[0], points[-1]) if len(points) >= 2 else points
    if len(corners) < 2:
        return PushPlanResult(object_id, None, (PushFailure.DEGENERATE_PATH,))
    failures: list[PushFailure] = []
    for _ in range(options.samples):
        if deadline.expired:
            failures.append(PushFailure.TIMEOUT)
            break
        outcome = _sample_push(scene, object_id, corners, q_start, ports, options, rng, deadline)
        if isinstance(outcome, PushCandidate):
            return PushPlanResult(object_id, outcome, tuple(failures))
        failures.append(outcome)
    return PushPlanResult(object_id, None, tuple(failures))


def _sample_push(
    scene: Scene,
    object_id: int,
    corners: Sequence[XY],
    q_start: JointArray,
    ports: PushPorts,
    options: PushOptions,
    rng: np.random.Generator,
    deadline: Deadline,
) -> PushCandidate | PushFailure:
    """One push sample: push points, push-start configurations, push IK, contact, approach."""
    points = clear_push_points(scene, object_id, corners, options, rng)
    if points is None:
        return PushFailure.START_BLOCKED
    first_dir = unit_vector(corners[0], corners[1])
    yaw = math.atan2(first_dir[1], first_dir[0])
    world = ports.collision_world
    every_id = frozenset(o.id for o in scene.objects)
    all_objects = world.checker(scene, every_id, None)
    closed = (
        None if ports.closed_world is None else ports.closed_world.checker(scene, every_id, None)
    )
    immovable = world.checker(scene, frozenset(o.id for o in scene.immovables), None)
    q_now = np.asarray(q_start, dtype=np.float64)
    gate = gripper_gate(all_objects, ports.ik, TOOL_FRAME)
    starts = [
        np.asarray(q, dtype=np.float64)
        for found in preferred_starts(ports, points[0], yaw, q_now, options, rng, gate)
        for q in found
    ]
    preferred = rotation_matrix(quaternion_from_rpy(0.0, options.tool_pitches[0], yaw))
    starts += push_start_configurations(
        ports, np.asarray(points[0]), preferred, q_now, options, rng
    )
    failure = PushFailure.START_IK
    free = free_starts(starts, all_objects, closed)
    chosen: FollowedPush | None = None
    for q_push0 in free[: options.start_candidates]:
        followed = follow_segments(points, q_push0, immovable, ports, options)
        if followed is None:
            failure = PushFailure.PUSH_IK
            continue
        if options.require_contact and not touches_object(
            scene, object_id, followed.states, world
        ):
            failure = PushFailure.NO_CONTACT
            continue
        if followed.complete:
            chosen = followed
            break
        if chosen is None or followed.travelled > chosen.travelled:
            chosen = followed
    if chosen is None:
        return failure
    # The first complete push is planned to, else the longest partial one; others are not.
    if deadline.expired:
        return PushFailure.TIMEOUT
    start = np.asarray(q_start, dtype=np.float64)
    q_push0 = chosen.states[0]
    approach = ports.joint_planner.plan(
        start, q_push0, all_objects, deadline, rng, options.approach_iterations
    )
    if approach.status is not PlanningStatus.SUCCESS:
        return PushFailure.TIMEOUT if deadline.expired else PushFailure.APPROACH
    approach_states = approach.as_array()
    # The planner may shift continuous joints by 2π at the goal; push from where it ends.
    push = chosen.states + (approach_states[-1] - q_push0)
    waypoints = np.vstack([approach_states, push[1:], push[-2::-1]])
    approach_end = len(approach_states) - 1
    fractions = [options.approach_speed_fraction] * approach_end
    fractions += [ports.timing.speed_fraction] * (len(push) - 1)
    fractions += [options.retreat_speed_fraction] * (len(push) - 1)
    trajectory, _ = profile(waypoints, ports.timing, fractions)
    return PushCandidate(
        object_id=object_id,
        trajectory=trajectory,
        waypoints=waypoints,
        approach_end=approach_end,
        push_end=approach_end + len(push) - 1,
        push_points=points,
        goal_xy=corners[-1],
        complete=chosen.complete,
    )


@dataclass(frozen=True, slots=True)
class PushPlanner:
    """PlanPush as a port of the M4M loop: `plan_push` with fixed ports and options.

    Attributes:
        ports: kinematics, collision checking, approach planner, timing.
        options: push parameters.
    """

    ports: PushPorts
    options: PushOptions = field(default_factory=PushOptions)

    def plan_push(
        self,
        scene: Scene,
        object_id: int,
        path: Sequence[XY],
        q_start: JointArray,
        rng: np.random.Generator,
        deadline: Deadline,
    ) -> PushPlanResult:
        """See `plan_push`."""
        return plan_push(scene, object_id, path, q_start, self.ports, self.options, rng, deadline)
