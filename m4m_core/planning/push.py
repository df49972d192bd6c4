"""PlanPush: a non-prehensile push of one movable object along its MAPF path (paper §IV-B).

Given the path of a movable object from the MAPF solution, the planner

1. shortcuts the path against the immovable world (immovable obstacles, the object of interest
   and the shelf) into straight segments with corners x^1 = start, ..., x^n = end (the paper); with
   ``shortcut=False`` only the start and end are kept (the reference code, notes §6.1);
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
fixes none; the reference aimed at yaw along the push with a 30° downward pitch (notes §6.3), but
its approach goal constrained only the position, so it pushed with whatever orientation the arm
arrived at. Here full-pose IK is tried first at yaw = push direction and the pitches of
`PushOptions.tool_pitches` (30°, 45°, 60°), then position-only solutions within
`PushOptions.max_tool_deviation` of the reference orientation, closest first; the first
collision-free start whose push passes every check is used. (Measured on the benchmark's
clutter: at 3 cm above the floor few reachable starts are collision-free, whatever the
orientation.) A preferred orientation at which the gripper alone touches an object
(`m4m_core.planning.gripper_gate`) is not solved: none of its solutions would be free.

All randomness comes from the injected generator; the planner never reads the clock except
through the deadline, so with a deadline that does not expire the result is a function of the
inputs and the generator state.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.objects import ObjectCollisionChecker
from m4m_core.collision.primitives import point_signed_distance
from m4m_core.deadline import Deadline
from m4m_core.geometry import Pose, quaternion_from_rpy, rotation_matrix
from m4m_core.options import bound, check_options
from m4m_core.plan.model import JointTrajectory
from m4m_core.planning.cartesian import CartesianOptions, PoseJacobianKinematics, straight_line
from m4m_core.planning.grasps import BatchIKSolver
from m4m_core.planning.gripper_gate import GripperGate, gripper_gate
from m4m_core.planning.joint_planner import JointPath, JointSpace
from m4m_core.planning.ports import (
    ArmCollisionChecker,
    CollisionWorld,
    ForwardKinematics,
    InverseKinematics,
    WristReach,
)
from m4m_core.planning.status import PlanningStatus
from m4m_core.planning.trajectory import TimingOptions, profile
from m4m_core.robot.pr2 import TOOL_FRAME
from m4m_core.scene.model import Scene
from m4m_core.scene.shelf import FLOOR_TOP_Z

JointArray = NDArray[np.float64]
"""Joint positions in radians: shape (7,) for one configuration, (n, 7) for a path."""

XY = tuple[float, float]

START_REACHED = 1e-3
"""Largest distance in metres between the tool and a push start it reaches."""


class ObjectCollision(Protocol):
    """Collision checks of one object, moved, against the immovable world."""

    def object_collides(self, scene: Scene, object_id: int, pose: Pose) -> bool:
        """Would object ``object_id`` at ``pose`` touch an immovable obstacle or the shelf?

        Immovable obstacles include the object of interest; other movables are ignored.
        """
        ...


class JointPathPlanner(Protocol):
    """A collision-free joint-space path planner (`m4m_core.planning.joint_planner`)."""

    def plan(
        self,
        start: JointArray,
        goal: JointArray,
        checker: ArmCollisionChecker,
        deadline: Deadline,
        rng: np.random.Generator,
        max_iterations: int | None = None,
    ) -> JointPath:
        """A path from ``start`` to ``goal`` whose states ``checker`` finds free.

        The search stops after ``max_iterations`` iterations (None: the planner's default).
        """
        ...


@dataclass(frozen=True, slots=True)
class PushPorts:
    """Everything the push planner needs from the robot and the world.

    Attributes:
        kinematics: forward kinematics and Jacobians of the tool frame (push start and
            Cartesian push segments).
        ik: full-pose inverse kinematics of the tool frame (push start at the preferred
            orientations).
        collision_world: arm checkers against a chosen set of scene objects (shelf always).
        object_collision: moved-object-versus-immovable-world checks (for shortcutting).
        joint_planner: the approach planner.
        space: the joint limits the push configurations must respect.
        timing: how the joint waypoints are timed (default 10 % of the velocity limits).
        closed_world: the arm checkers with the fingers closed, as the retrieval planner models
            them (None: not checked). The push ends back at its start configuration, and the
            next step, often the retrieval, starts there and closes the fingers; so the push
            start must be clear with closed fingers too. (Level-2 problem 200003: after the
            third push the closed fingertips were within the 5 mm padding of the shelf floor,
            the final retrievals all refused their start state, and the run failed.)
    """

    kinematics: ForwardKinematics
    ik: InverseKinematics
    collision_world: CollisionWorld
    object_collision: ObjectCollision
    joint_planner: JointPathPlanner
    space: JointSpace = field(default_factory=JointSpace.pr2_right_arm)
    timing: TimingOptions = field(default_factory=TimingOptions)
    closed_world: CollisionWorld | None = None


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
            within 1 cm, notes §6.3). In clutter most draws fall there: on level-3 problem
            300005, 77 of 140 push starts were within 1 cm of an object, 54 inside one, and
            each cost a failed IK search (about 0.2 s).
        start_draws: push-point draws per sample until one has a clear start (>= 1).
        require_contact: reject pushes whose arm motion never touches the pushed object
            (reference §6.7).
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


def deduplicate_path(path: Sequence[XY]) -> tuple[XY, ...]:
    """The path without consecutive repeats (MAPF wait actions), as float pairs in metres."""
    out: list[XY] = []
    for x, y in path:
        point = (float(x), float(y))
        if not out or math.dist(out[-1], point) > 1e-9:
            out.append(point)
    return tuple(out)


def shortcut_path(
    scene: Scene,
    object_id: int,
    path: Sequence[XY],
    object_collision: ObjectCollision,
    resolution: float,
) -> tuple[XY, ...]:
    """Shortcut an object path into straight segments that avoid the immovable world (§IV-B).

    Greedy: from the current corner, jump to the furthest later path point whose straight segment
    is free for the object (checked every ``resolution`` metres, orientation and height kept);
    consecutive path points are always joinable since the MAPF path itself is collision-free.

    Args:
        scene: the current scene (the object's pose gives its orientation and height).
        object_id: the moving object.
        path: the object's centre positions (x, y) in metres, start first.
        object_collision: moved-object checks against immovables and the shelf.
        resolution: check spacing along a segment, metres.

    Returns:
        The corners x^1 = start, ..., x^n = end (at least two if the path moves).
    """
    points = deduplicate_path(path)
    if len(points) <= 2:
        return points
    pose = scene[object_id].pose

    def segment_free(a: XY, b: XY) -> bool:
        steps = max(1, math.ceil(math.dist(a, b) / resolution))
        for k in range(1, steps):
            s = k / steps
            x, y = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])
            if object_collision.object_collides(
                scene, object_id, pose.with_position(x, y, pose.position[2])
            ):
                return False
        return True

    corners = [points[0]]
    current = 0
    last = len(points) - 1
    while current < last:
        nxt = last
        while nxt > current + 1 and not segment_free(points[current], points[nxt]):
            nxt -= 1
        corners.append(points[nxt])
        current = nxt
    return tuple(corners)


def aabb_exit_point(
    lower: NDArray[np.float64], upper: NDArray[np.float64], origin: XY, direction: XY
) -> XY:
    """Where the ray from ``origin`` (inside the box) along ``direction`` leaves the xy box.

    Args:
        lower: the box's lower corner (x, y, ...), metres.
        upper: the box's upper corner, metres.
        origin: a point inside the box's xy footprint, metres.
        direction: a non-zero xy direction.
    """
    dx, dy = direction
    t = math.inf
    for o, d, lo, hi in ((origin[0], dx, lower[0], upper[0]), (origin[1], dy, lower[1], upper[1])):
        if abs(d) > 1e-12:
            bound = hi if d > 0 else lo
            t = min(t, (bound - o) / d)
    t = max(t, 0.0)
    return origin[0] + t * dx, origin[1] + t * dy


def _unit(a: XY, b: XY) -> XY:
    """Unit vector from a to b."""
    length = math.dist(a, b)
    return (b[0] - a[0]) / length, (b[1] - a[1]) / length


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


def sample_push_points(
    scene: Scene,
    object_id: int,
    corners: Sequence[XY],
    options: PushOptions,
    rng: np.random.Generator,
) -> tuple[tuple[float, float, float], ...]:
    """The push points x_push^0..x_push^n for shortcut corners x^1..x^n (paper Fig. 3).

    x_push^0 ~ N(x^aabb, σ² I) moved ``standoff`` back along the first segment's reverse;
    x_push^i ~ N(x^i, σ² I); the last point is extended by ``overshoot`` along the last segment.
    All at z = shelf floor + ``push_height``.
    """
    z = FLOOR_TOP_Z + options.push_height
    first_dir = _unit(corners[0], corners[1])
    lower, upper = scene[object_id].world_aabb()
    hit = aabb_exit_point(lower, upper, corners[0], (-first_dir[0], -first_dir[1]))
    noise = rng.normal(0.0, 1.0, size=(len(corners), 2)) * options.sigma
    x0 = (
        hit[0] + float(noise[0, 0]) - options.standoff * first_dir[0],
        hit[1] + float(noise[0, 1]) - options.standoff * first_dir[1],
        z,
    )
    points = [x0]
    for i, corner in enumerate(corners[1:], start=1):
        points.append((corner[0] + float(noise[i, 0]), corner[1] + float(noise[i, 1]), z))
    if options.overshoot > 0:
        last_dir = _unit(corners[-2], corners[-1])
        x, y, _ = points[-1]
        points[-1] = (x + options.overshoot * last_dir[0], y + options.overshoot * last_dir[1], z)
    return tuple(points)


def point_clearance(scene: Scene, point: Sequence[float]) -> float:
    """Signed distance in metres from `point` to the nearest object or shelf part of `scene`."""
    return min(point_signed_distance(point, obj, obj.pose) for obj in scene.objects)


def _clear_push_points(
    scene: Scene,
    object_id: int,
    corners: Sequence[XY],
    options: PushOptions,
    rng: np.random.Generator,
) -> tuple[tuple[float, float, float], ...] | None:
    """The first of `start_draws` draws of push points whose start is clear, or None."""
    for _ in range(options.start_draws):
        points = sample_push_points(scene, object_id, corners, options, rng)
        if point_clearance(scene, points[0]) >= options.start_clearance:
            return points
    return None


def push_start_configurations(
    ports: PushPorts,
    target: JointArray,
    preferred: JointArray,
    q_start: JointArray,
    options: PushOptions,
    rng: np.random.Generator,
) -> list[JointArray]:
    """Arm configurations placing the tool at ``target`` (3,), best orientation first.

    Position-only damped least squares from ``options.start_seeds`` starts (the current arm
    state first), like the reference, whose approach goal constrained only the position. The
    solutions within ``max_tool_deviation`` of the ``preferred`` tool rotation (3, 3) are
    returned sorted by that deviation (ties by start order).
    """
    lower = np.asarray(ports.space.lower)
    upper = np.asarray(ports.space.upper)
    continuous = np.asarray(ports.space.continuous)
    lo = np.where(continuous, -math.pi, lower)
    hi = np.where(continuous, math.pi, upper)
    q = rng.uniform(lo, hi, size=(options.start_seeds, len(lo)))
    q[0] = q_start
    kinematics = ports.kinematics
    if _beyond_reach(kinematics, target):
        return []
    damping2 = 0.02**2
    joint = kinematics if isinstance(kinematics, PoseJacobianKinematics) else None
    for _ in range(options.start_iterations):
        if joint is not None:  # one pass down the chain for both (the same values)
            pose, full = joint.pose_and_jacobian(q, TOOL_FRAME)
        else:
            pose, full = kinematics.fk(q, TOOL_FRAME), kinematics.jacobian(q, TOOL_FRAME)
        error = target[None, :] - pose[:, :3, 3]
        jac = full[:, :3, :]
        gram = jac @ jac.transpose(0, 2, 1) + damping2 * np.eye(3)
        step = (jac.transpose(0, 2, 1) @ np.linalg.solve(gram, error[:, :, None]))[:, :, 0]
        scale = np.maximum(1.0, np.max(np.abs(step), axis=1) / 0.3)
        q = np.clip(
            q + step / scale[:, None],
            np.where(continuous, -np.inf, lower),
            np.where(continuous, np.inf, upper),
        )
    poses = ports.kinematics.fk(q, TOOL_FRAME)
    reached = np.linalg.norm(poses[:, :3, 3] - target[None, :], axis=1) <= START_REACHED
    cosine = (np.trace(preferred.T[None] @ poses[:, :3, :3], axis1=1, axis2=2) - 1.0) / 2.0
    deviation = np.arccos(np.clip(cosine, -1.0, 1.0))
    keep = np.flatnonzero(reached & (deviation <= options.max_tool_deviation))
    order = keep[np.argsort(deviation[keep], kind='stable')]
    # Continuous joints are taken nearest the current state so the approach does not spin.
    wrapped = q_start + np.where(
        continuous, np.mod(q - q_start + math.pi, 2 * math.pi) - math.pi, q - q_start
    )
    return [np.asarray(wrapped[i], dtype=np.float64) for i in order]


def _beyond_reach(kinematics: ForwardKinematics, target: JointArray) -> bool:
    """Is the tool position ``target`` (3,) out of the arm's reach (no start can reach it)?

    The wrist lies within `WristReach.wrist_reach` of its centre, and the tool a fixed
    distance from the wrist, so a target farther away than both (and `START_REACHED`) is out
    of reach whatever the orientation. (Measured on level-3 problem 300004: 61 of the 63 push
    starts without a full-pose IK solution were that far.)
    """
    if not isinstance(kinematics, WristReach):
        return False
    centre, radius = kinematics.wrist_reach()
    offset = float(np.linalg.norm(kinematics.wrist_in(TOOL_FRAME)))
    return float(np.linalg.norm(target - centre)) > radius + offset + START_REACHED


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
    points = _clear_push_points(scene, object_id, corners, options, rng)
    if points is None:
        return PushFailure.START_BLOCKED
    first_dir = _unit(corners[0], corners[1])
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
        for found in _preferred_starts(ports, points[0], yaw, q_now, options, rng, gate)
        for q in found
    ]
    preferred = rotation_matrix(quaternion_from_rpy(0.0, options.tool_pitches[0], yaw))
    starts += push_start_configurations(
        ports, np.asarray(points[0]), preferred, q_now, options, rng
    )
    failure = PushFailure.START_IK
    free = _free_starts(starts, all_objects, closed)
    chosen: _FollowedPush | None = None
    for q_push0 in free[: options.start_candidates]:
        followed = _follow_segments(points, q_push0, immovable, ports, options)
        if followed is None:
            failure = PushFailure.PUSH_IK
            continue
        if options.require_contact and not _touches(scene, object_id, followed.states, world):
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


def _preferred_starts(
    ports: PushPorts,
    point: tuple[float, float, float],
    yaw: float,
    q_now: JointArray,
    options: PushOptions,
    rng: np.random.Generator,
    gate: GripperGate | None = None,
) -> list[Sequence[JointArray]]:
    """Full-pose IK of the tool at ``point`` with each preferred pitch, yaw ``yaw``.

    Each pitch has its own generator, spawned from ``rng``; a `BatchIKSolver` solves them
    together, with the same solutions as one at a time. (Measured on level-3 problem 300019:
    the three IK calls of each push attempt were 60 % of the push planning time.) The pitches
    `gate` blocks (`m4m_core.planning.gripper_gate`: the gripper there touches an object, so
    every solution would fail `_free_starts`) get no solutions and are not solved.
    """
    targets = [Pose(point, quaternion_from_rpy(0.0, pitch, yaw)) for pitch in options.tool_pitches]
    rngs = rng.spawn(len(targets))
    blocked = [False] * len(targets) if gate is None else gate(targets).tolist()
    wanted = [k for k, hit in enumerate(blocked) if not hit]
    found: dict[int, Sequence[JointArray]] = {k: [] for k, hit in enumerate(blocked) if hit}
    if isinstance(ports.ik, BatchIKSolver):
        solved = ports.ik.solutions_many(
            [targets[k] for k in wanted],
            TOOL_FRAME,
            [rngs[k] for k in wanted],
            options.ik_solutions,
            seed_q=q_now,
        )
    else:
        solved = [
            ports.ik.solutions(targets[k], TOOL_FRAME, rngs[k], q_now, options.ik_solutions)
            for k in wanted
        ]
    found.update(zip(wanted, solved, strict=True))
    return [found[k] for k in range(len(targets))]


def _free_starts(
    starts: Sequence[JointArray],
    checker: ArmCollisionChecker,
    closed: ArmCollisionChecker | None,
) -> list[JointArray]:
    """The `starts` free under `checker` (and `closed`, if given), in order; one batch each."""
    if not starts:
        return []
    batch = np.stack(starts)
    free = ~np.asarray(checker.in_collision(batch), dtype=bool)
    if closed is not None and free.any():
        free[free] = ~np.asarray(closed.in_collision(batch[free]), dtype=bool)
    return [starts[i] for i in np.flatnonzero(free).tolist()]


def _touches(scene: Scene, object_id: int, push: JointArray, world: CollisionWorld) -> bool:
    """Does the arm touch the pushed object anywhere along the push configurations?"""
    target_only = world.checker(scene, frozenset({object_id}), None)
    return bool(np.any(target_only.in_collision(push)))


@dataclass(frozen=True, slots=True)
class _FollowedPush:
    """The push configurations an arm can follow from a push start.

    Attributes:
        states: (m, 7) configurations from the push start, radians.
        travelled: the tool's path length along them, metres.
        complete: they reach the last push point.
    """

    states: JointArray
    travelled: float
    complete: bool


def _follow_segments(
    points: Sequence[tuple[float, float, float]],
    q_push0: JointArray,
    immovable: ArmCollisionChecker,
    ports: PushPorts,
    options: PushOptions,
) -> _FollowedPush | None:
    """Cartesian straight lines through the push points, as far as the arm can follow them.

    The tool keeps its push-start orientation; each step (at most ``cartesian_step``) is
    solved by damped least squares from the previous configuration (the reference's
    Jacobian-based controller, notes §6.6). The push may touch movables but not the immovable
    world (immovables, the object of interest, the shelf): it ends before the first
    configuration that does, or where IK stops. Such a partial push is returned only with
    `PushOptions.partial_pushes` and when the tool goes at least ``standoff +
    min_partial_advance``; None otherwise.
    """
    cartesian = CartesianOptions(
        position_step=options.cartesian_step, max_joint_step=options.max_joint_step
    )
    orientation = ports.kinematics.fk(q_push0, TOOL_FRAME)[:3, :3]
    states = [q_push0[None, :]]
    q = q_push0
    complete = True
    for point in points[1:]:
        target = np.eye(4)
        target[:3, :3] = orientation
        target[:3, 3] = point
        line = straight_line(ports.kinematics, q, target, TOOL_FRAME, ports.space, cartesian)
        states.append(line.states[1:])
        if not line.reached:
            complete = False
            break
        q = line.states[-1]
    path = np.vstack(states)
    touching = np.asarray(immovable.in_collision(path), dtype=bool)
    if touching.any():
        complete = False
        path = path[: int(np.argmax(touching))]
    if len(path) < 2:
        return None
    tool = ports.kinematics.fk(path, TOOL_FRAME)[:, :3, 3]
    travelled = float(np.sum(np.linalg.norm(np.diff(tool, axis=0), axis=1)))
    if not complete and not (
        options.partial_pushes and travelled >= options.standoff + options.min_partial_advance
    ):
        return None
    return _FollowedPush(path, travelled, complete)


class FclObjectCollision:
    """The `ObjectCollision` port over `m4m_core.collision.objects.ObjectCollisionChecker`.

    Static bodies are the immovables (the object of interest included) and the shelf walls,
    top and back (not the floor the objects stand on); one checker is kept per scene.
    """

    def __init__(self) -> None:
        self._scene: Scene | None = None
        self._checker: ObjectCollisionChecker | None = None

    def object_collides(self, scene: Scene, object_id: int, pose: Pose) -> bool:
        """True if object ``object_id`` at ``pose`` touches a static body of ``scene``."""
        if self._checker is None or self._scene is not scene:
            self._scene = scene
            self._checker = ObjectCollisionChecker(scene)
        return self._checker.object_against_static(scene[object_id], pose)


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
