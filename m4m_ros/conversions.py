"""Pure conversions between `m4m_core` values and ROS messages (`m4m_msgs` and standard ones).

Every ``*_to_msg`` function has a ``*_from_msg`` inverse; converting a core value to a message
and back gives an equal value, except where a message cannot carry a core field (said per
function). A malformed message raises `MessageError` naming the field, e.g.
``objects[3].pose.orientation: quaternion has norm 0.5, not 1``.

Times: ``builtin_interfaces/Duration`` holds whole nanoseconds (``sec``, ``nanosec``), core
trajectories hold float seconds. A time goes to the nearest nanosecond on the way to a message
(``round(t * 1e9)``) and comes back as ``ns / 1e9``, correctly rounded. So message → core →
message is exact for any time below about 10⁶ s, and core → message → core is exact for times
that came from a message and within 0.5 ns otherwise. Where a trajectory must come back exactly
as planned (a plan step, a candidate to simulate: the simulator drives each segment at Δq/Δt),
the messages also carry each point's float time (`trajectory_times`, ``times_from_start``), and
`trajectory_from_msg` takes it when given.

Enumerations map by name: `Shape`, `ObjectKind`, `StepKind` and `ViolationKind` members have
message constants of the same names (their numeric values differ: ``ViolationKind.TILT`` is 1,
``Violation.TILT`` is 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, Quaternion, Vector3
from geometry_msgs.msg import Pose as PoseMsg
from m4m_msgs.msg import MapfPath, PlanningStatistics
from m4m_msgs.msg import Plan as PlanMsg
from m4m_msgs.msg import PlanStep as PlanStepMsg
from m4m_msgs.msg import Scene as SceneMsg
from m4m_msgs.msg import SceneObject as SceneObjectMsg
from m4m_msgs.msg import Violation as ViolationMsg
from m4m_msgs.msg import VoxelGrid as VoxelGridMsg
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint

from m4m_core.errors import M4MError
from m4m_core.geometry import UNIT_QUATERNION_TOLERANCE, Pose
from m4m_core.mapf.problem import GRID_RESOLUTION, AgentPath
from m4m_core.plan.errors import PlanError
from m4m_core.plan.model import JointTrajectory, Plan, PlanStep, StepKind
from m4m_core.plan.model import TrajectoryPoint as CoreTrajectoryPoint
from m4m_core.planning.ngr import VoxelGrid
from m4m_core.scene.errors import SceneError
from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape

if TYPE_CHECKING:  # these modules load PyBullet: imported where needed, not at start-up
    from m4m_core.planning.m4m.results import M4MStats
    from m4m_core.sim.constraints import Violation

PLANNING_FRAME = 'base_footprint'
"""The default ``header.frame_id`` of scenes (the PR2's base footprint, REP-105)."""

NANOSECONDS_PER_SECOND = 1_000_000_000

_SHAPE_TO_MSG = {Shape.BOX: SceneObjectMsg.BOX, Shape.CYLINDER: SceneObjectMsg.CYLINDER}
_KIND_TO_MSG = {
    ObjectKind.SHELF: SceneObjectMsg.SHELF,
    ObjectKind.IMMOVABLE: SceneObjectMsg.IMMOVABLE,
    ObjectKind.MOVABLE: SceneObjectMsg.MOVABLE,
}
_STEP_TO_MSG = {StepKind.PUSH: PlanStepMsg.PUSH, StepKind.RETRIEVE: PlanStepMsg.RETRIEVE}


def _inverse(mapping: dict[Any, int]) -> dict[int, Any]:
    return {value: key for key, value in mapping.items()}


_SHAPE_FROM_MSG = _inverse(_SHAPE_TO_MSG)
_KIND_FROM_MSG = _inverse(_KIND_TO_MSG)
_STEP_FROM_MSG = _inverse(_STEP_TO_MSG)


class MessageError(M4MError, ValueError):
    """A message that cannot be converted to a core value.

    The text reads ``<field>: <reason>``.

    Attributes:
        field: the offending field's path in the message, e.g. ``objects[2].half_extents``.
        reason: what is wrong.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f'{field}: {reason}' if field else reason)

    def within(self, outer: str) -> MessageError:
        """The same error with an outer field path (e.g. ``steps[1]``) prepended."""
        return MessageError(
            field=f'{outer}.{self.field}' if self.field else outer, reason=self.reason
        )


def _enum_from_msg(table: dict[int, Any], value: int, field: str) -> Any:
    try:
        return table[value]
    except KeyError:
        msg = f'unknown constant {value} (expected one of {sorted(table)})'
        raise MessageError(field=field, reason=msg) from None


# --- poses and vectors ------------------------------------------------------------------------


def pose_to_msg(pose: Pose) -> PoseMsg:
    """A ``geometry_msgs/Pose`` (metres, unit quaternion x, y, z, w)."""
    (x, y, z), (qx, qy, qz, qw) = pose.position, pose.orientation
    return PoseMsg(
        position=Point(x=float(x), y=float(y), z=float(z)),
        orientation=Quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw)),
    )


def pose_from_msg(msg: PoseMsg, field: str = 'pose') -> Pose:
    """A core `Pose` from a ``geometry_msgs/Pose``.

    Args:
        msg: the pose.
        field: its path, for error messages.

    Raises:
        MessageError: for NaN or infinite numbers, or a quaternion whose norm is not 1.
    """
    p, q = msg.position, msg.orientation
    position = (float(p.x), float(p.y), float(p.z))
    orientation = (float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(v) for v in position):
        raise MessageError(
            field=f'{field}.position', reason=f'must be finite numbers, got {position}'
        )
    if not all(math.isfinite(v) for v in orientation):
        raise MessageError(
            field=f'{field}.orientation', reason=f'must be finite numbers, got {orientation}'
        )
    norm = math.sqrt(sum(v * v for v in orientation))
    if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
        raise MessageError(
            field=f'{field}.orientation', reason=f'quaternion has norm {norm:.6g}, not 1'
        )
    return Pose(position, orientation)


def _vector_to_msg(v: Sequence[float]) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _vector_from_msg(msg: Vector3 | Point) -> tuple[float, float, float]:
    return float(msg.x), float(msg.y), float(msg.z)


# --- scenes -----------------------------------------------------------------------------------


def scene_object_to_msg(obj: SceneObject) -> SceneObjectMsg:
    """An ``m4m_msgs/SceneObject``."""
    return SceneObjectMsg(
        id=obj.id,
        name=obj.name,
        shape=_SHAPE_TO_MSG[obj.shape],
        kind=_KIND_TO_MSG[obj.kind],
        pose=pose_to_msg(obj.pose),
        half_extents=_vector_to_msg(obj.half_extents),
        mass=float(obj.mass),
        friction=float(obj.friction),
    )


def scene_object_from_msg(msg: SceneObjectMsg, field: str = 'object') -> SceneObject:
    """A core `SceneObject`; its own checks (sizes, masses, friction) apply.

    Raises:
        MessageError: naming the field of ``msg`` that is invalid.
    """
    shape = _enum_from_msg(_SHAPE_FROM_MSG, msg.shape, f'{field}.shape')
    kind = _enum_from_msg(_KIND_FROM_MSG, msg.kind, f'{field}.kind')
    pose = pose_from_msg(msg.pose, f'{field}.pose')
    try:
        return SceneObject(
            id=int(msg.id),
            shape=shape,
            kind=kind,
            pose=pose,
            half_extents=_vector_from_msg(msg.half_extents),
            mass=float(msg.mass),
            friction=float(msg.friction),
            name=str(msg.name),
        )
    except SceneError as err:
        raise MessageError(field=_scene_field(field, err.location), reason=err.reason) from err


def _scene_field(field: str, location: str) -> str:
    """Map a `SceneError` location (``object 7 field size``) onto a message field path."""
    names = {'size': 'half_extents', 'orientation': 'pose.orientation'}
    if ' field ' in location:
        name = location.rsplit(' field ', 1)[1]
        return f'{field}.{names.get(name, name)}'
    return field


def scene_to_msg(scene: Scene, frame_id: str = PLANNING_FRAME, stamp: Any = None) -> SceneMsg:
    """An ``m4m_msgs/Scene``.

    Args:
        scene: the scene.
        frame_id: the frame of every pose (default ``base_footprint``).
        stamp: a ``builtin_interfaces/Time`` for the header (default zero).
    """
    msg = SceneMsg(
        name=scene.name,
        objects=[scene_object_to_msg(o) for o in scene.objects],
        ooi_id=scene.ooi_id,
        has_pregrasp=scene.pregrasp is not None,
    )
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    if scene.pregrasp is not None:
        msg.pregrasp = pose_to_msg(scene.pregrasp)
    return msg


def scene_from_msg(msg: SceneMsg) -> Scene:
    """A core `Scene` (per-object and OoI checks; whole-scene geometry is not checked here).

    The header is not part of the core scene: check ``msg.header.frame_id`` before calling.

    Raises:
        MessageError: naming the invalid field, e.g. ``objects[4].mass`` or ``ooi_id``.
    """
    objects = tuple(scene_object_from_msg(o, f'objects[{i}]') for i, o in enumerate(msg.objects))
    pregrasp = pose_from_msg(msg.pregrasp, 'pregrasp') if msg.has_pregrasp else None
    try:
        return Scene(objects=objects, ooi_id=int(msg.ooi_id), pregrasp=pregrasp, name=msg.name)
    except SceneError as err:
        field = 'ooi_id' if err.location == 'ooi' else 'objects'
        raise MessageError(field=field, reason=f'{err.location}: {err.reason}') from err


# --- trajectories and plans -------------------------------------------------------------------


def duration_to_msg(seconds: float) -> Duration:
    """A ``builtin_interfaces/Duration`` holding ``seconds`` rounded to whole nanoseconds."""
    total = round(seconds * NANOSECONDS_PER_SECOND)
    sec, nanosec = divmod(total, NANOSECONDS_PER_SECOND)
    return Duration(sec=sec, nanosec=nanosec)


def duration_from_msg(msg: Duration) -> float:
    """Seconds of a ``builtin_interfaces/Duration`` (correctly rounded ``ns / 1e9``)."""
    return (int(msg.sec) * NANOSECONDS_PER_SECOND + int(msg.nanosec)) / NANOSECONDS_PER_SECOND


def trajectory_to_msg(trajectory: JointTrajectory) -> JointTrajectoryMsg:
    """A ``trajectory_msgs/JointTrajectory`` (positions only; empty header)."""
    return JointTrajectoryMsg(
        joint_names=list(trajectory.joint_names),
        points=[
            JointTrajectoryPoint(
                positions=[float(v) for v in point.positions],
                time_from_start=duration_to_msg(point.time_from_start),
            )
            for point in trajectory.points
        ],
    )


def trajectory_times(trajectory: JointTrajectory) -> list[float]:
    """Each point's time as planned, seconds (sent beside the nanosecond Durations)."""
    return [float(point.time_from_start) for point in trajectory.points]


def trajectory_from_msg(
    msg: JointTrajectoryMsg,
    field: str = 'trajectory',
    times: Sequence[float] = (),
    times_field: str = 'times_from_start',
) -> JointTrajectory:
    """A core `JointTrajectory`; velocities, accelerations and efforts are ignored.

    Args:
        msg: the trajectory.
        field: its path, for error messages.
        times: each point's exact time, seconds (`trajectory_times`); empty: the Durations.
            Each must lie within 1 ns of its point's Duration.
        times_field: the path of ``times``, for error messages.

    Raises:
        MessageError: for wrong joint names, no points, mismatched lengths, non-finite
            positions, times that do not increase or exact times that do not match the
            Durations, naming the point and field.
    """
    if times and len(times) != len(msg.points):
        reason = f'has {len(times)} times for {len(msg.points)} points'
        raise MessageError(field=times_field, reason=reason)
    points = []
    for index, point in enumerate(msg.points):
        seconds = duration_from_msg(point.time_from_start)
        if times:
            exact = float(times[index])
            if not (math.isfinite(exact) and abs(exact - seconds) <= 1e-9):
                reason = f'{exact!r} s is not the time of point {index} ({seconds!r} s)'
                raise MessageError(field=f'{times_field}[{index}]', reason=reason)
            seconds = exact
        try:
            points.append(CoreTrajectoryPoint(seconds, tuple(float(v) for v in point.positions)))
        except PlanError as err:
            raise MessageError(field=f'{field}.points[{index}]', reason=err.reason) from err
    try:
        return JointTrajectory(tuple(msg.joint_names), tuple(points))
    except PlanError as err:
        raise MessageError(
            field=_trajectory_field(field, err.location), reason=err.reason
        ) from err


def _trajectory_field(field: str, location: str) -> str:
    """Map a `PlanError` location (``point 3 field positions``) onto a message field path."""
    words = location.split()
    if len(words) == 4 and words[0] == 'point':
        return f'{field}.points[{words[1]}].{words[3]}'
    if len(words) == 2 and words[0] == 'field':
        return f'{field}.{words[1]}'
    return field


def plan_step_to_msg(step: PlanStep, ooi_id: int = -1, grasp_candidate: int = -1) -> PlanStepMsg:
    """An ``m4m_msgs/PlanStep``.

    The core retrieve step's ``grasp_index`` (the waypoint where the gripper opens; it closes
    at the next one) becomes ``grasp_point_index = grasp_index + 1``.

    Args:
        step: the step.
        ooi_id: ``object_id`` of a retrieve step (core retrieve steps carry no object id).
        grasp_candidate: ``grasp_index`` of a retrieve step (the grasp used; core plans do not
            keep it); push steps always get -1.
    """
    msg = PlanStepMsg(
        kind=_STEP_TO_MSG[step.kind],
        trajectory=trajectory_to_msg(step.trajectory),
        times_from_start=trajectory_times(step.trajectory),
    )
    if step.kind is StepKind.PUSH:
        assert step.object_id is not None  # PlanStep guarantees it for pushes
        msg.object_id = step.object_id
        msg.grasp_index = -1
        msg.grasp_point_index = 0
    else:
        assert step.grasp_index is not None  # PlanStep guarantees it for retrievals
        msg.object_id = ooi_id
        msg.grasp_index = grasp_candidate
        msg.grasp_point_index = step.grasp_index + 1
    return msg


def plan_step_from_msg(msg: PlanStepMsg, field: str = 'step') -> PlanStep:
    """A core `PlanStep` (a retrieve step's ``object_id`` and ``grasp_index`` are dropped).

    Raises:
        MessageError: naming the invalid field.
    """
    kind = _enum_from_msg(_STEP_FROM_MSG, msg.kind, f'{field}.kind')
    trajectory = trajectory_from_msg(
        msg.trajectory,
        f'{field}.trajectory',
        msg.times_from_start,
        f'{field}.times_from_start',
    )
    try:
        if kind is StepKind.PUSH:
            return PlanStep(kind, trajectory, object_id=int(msg.object_id))
        if msg.grasp_point_index < 1:
            reason = (
                f'must be >= 1 (the gripper closes after opening), got {msg.grasp_point_index}'
            )
            raise MessageError(field=f'{field}.grasp_point_index', reason=reason)
        return PlanStep(kind, trajectory, grasp_index=int(msg.grasp_point_index) - 1)
    except PlanError as err:
        name = err.location.removeprefix('field ')
        if name == 'grasp_index':
            name = 'grasp_point_index'
        raise MessageError(field=f'{field}.{name}', reason=err.reason) from err


def plan_to_msg(plan: Plan, ooi_id: int = -1, grasp_candidate: int = -1) -> PlanMsg:
    """An ``m4m_msgs/Plan``; a plan without a seed gets seed 0 (the message has no 'none').

    Args:
        plan: the plan.
        ooi_id: ``object_id`` of the retrieve step, if any.
        grasp_candidate: ``grasp_index`` of the retrieve step, if any.
    """
    return PlanMsg(
        scene_name=plan.scene,
        algorithm=plan.algorithm,
        seed=0 if plan.seed is None else int(plan.seed),
        steps=[plan_step_to_msg(s, ooi_id, grasp_candidate) for s in plan.steps],
    )


def plan_from_msg(msg: PlanMsg) -> Plan:
    """A core `Plan`.

    Raises:
        MessageError: naming the invalid step and field, e.g. ``steps[1].trajectory.points``.
    """
    steps = tuple(plan_step_from_msg(s, f'steps[{i}]') for i, s in enumerate(msg.steps))
    try:
        return Plan(msg.scene_name, steps, seed=int(msg.seed), algorithm=msg.algorithm)
    except PlanError as err:
        raise MessageError(field='steps', reason=f'{err.location}: {err.reason}') from err


# --- violations -------------------------------------------------------------------------------


def violation_to_msg(violation: Violation) -> ViolationMsg:
    """An ``m4m_msgs/Violation`` (``value``, ``limit`` and ``position`` stay zero).

    The core keeps one object id; the message names the robot explicitly: a robot-only
    violation (core ``object_id`` None) has ``object_id = ROBOT``, and a shelf contact (core
    ``object_id`` = the shelf part) has ``object_id = ROBOT`` and ``other_id`` = the part.
    """
    from m4m_core.sim.constraints import ViolationKind

    msg = ViolationMsg(
        kind=getattr(ViolationMsg, violation.kind.name),
        object_id=ViolationMsg.ROBOT if violation.object_id is None else violation.object_id,
        other_id=ViolationMsg.NO_OBJECT,
        time=float(violation.time),
        step_index=violation.step_index,
        detail=violation.detail,
    )
    if violation.kind is ViolationKind.SHELF_CONTACT and violation.object_id is not None:
        msg.object_id = ViolationMsg.ROBOT
        msg.other_id = violation.object_id
    return msg


def violation_from_msg(msg: ViolationMsg, field: str = 'violation') -> Violation:
    """A core `Violation` (the inverse of `violation_to_msg`).

    Raises:
        MessageError: for an unknown kind or a non-finite time.
    """
    from m4m_core.sim.constraints import Violation, ViolationKind

    table = {getattr(ViolationMsg, k.name): k for k in ViolationKind}
    kind = _enum_from_msg(table, msg.kind, f'{field}.kind')
    if not math.isfinite(msg.time):
        raise MessageError(
            field=f'{field}.time', reason=f'must be a finite number of seconds, got {msg.time}'
        )
    object_id: int | None = int(msg.object_id)
    if kind is ViolationKind.SHELF_CONTACT and msg.other_id >= 0:
        object_id = int(msg.other_id)
    elif object_id == ViolationMsg.ROBOT:
        object_id = None
    return Violation(kind, object_id, float(msg.time), int(msg.step_index), msg.detail)


# --- voxel grids ------------------------------------------------------------------------------


def voxel_grid_to_msg(grid: VoxelGrid, frame_id: str = PLANNING_FRAME) -> VoxelGridMsg:
    """An ``m4m_msgs/VoxelGrid``.

    The core grid's origin is the centre of voxel (0, 0, 0) and its flat indices are C order
    (x slowest); the message's origin is that voxel's minimum corner and its index is
    ``i + size_x * (j + size_y * k)``. The origin moves by half a voxel each way, so it
    round-trips to within a few ulps; the occupied cells round-trip exactly.
    """
    nx, ny, nz = grid.shape
    flat = np.asarray(grid.occupied, dtype=np.int64)
    i, j, k = np.unravel_index(flat, (nx, ny, nz), order='C')
    indices = np.sort(i + nx * (j + ny * k))
    half = grid.resolution / 2.0
    msg = VoxelGridMsg(
        origin=Point(x=grid.origin[0] - half, y=grid.origin[1] - half, z=grid.origin[2] - half),
        resolution=float(grid.resolution),
        size_x=nx,
        size_y=ny,
        size_z=nz,
        occupied_indices=[int(v) for v in indices],
    )
    msg.header.frame_id = frame_id
    return msg


def voxel_grid_from_msg(msg: VoxelGridMsg, field: str = 'ngr') -> VoxelGrid:
    """A core `VoxelGrid` (see `voxel_grid_to_msg` for the index and origin conventions).

    Raises:
        MessageError: for a non-positive resolution, a non-finite origin, or indices that are
            out of range, not ascending or repeated.
    """
    resolution = float(msg.resolution)
    if not (math.isfinite(resolution) and resolution > 0):
        raise MessageError(field=f'{field}.resolution', reason=f'must be > 0 m, got {resolution}')
    corner = _vector_from_msg(msg.origin)
    if not all(math.isfinite(v) for v in corner):
        raise MessageError(field=f'{field}.origin', reason=f'must be finite numbers, got {corner}')
    nx, ny, nz = int(msg.size_x), int(msg.size_y), int(msg.size_z)
    indices = np.asarray(msg.occupied_indices, dtype=np.int64)
    if indices.size:
        if np.any(np.diff(indices) <= 0):
            raise MessageError(
                field=f'{field}.occupied_indices', reason='must be ascending without repeats'
            )
        if indices[-1] >= nx * ny * nz:
            reason = f'index {int(indices[-1])} is outside the {nx} x {ny} x {nz} grid'
            raise MessageError(field=f'{field}.occupied_indices', reason=reason)
    i = indices % max(nx, 1)
    j = (indices // max(nx, 1)) % max(ny, 1)
    k = indices // max(nx * ny, 1)
    flat = (
        np.sort(np.ravel_multi_index((i, j, k), (nx, ny, nz), order='C')) if indices.size else ()
    )
    half = resolution / 2.0
    origin = (corner[0] + half, corner[1] + half, corner[2] + half)
    return VoxelGrid(origin, resolution, (nx, ny, nz), tuple(sorted(int(v) for v in flat)))


# --- MAPF paths -------------------------------------------------------------------------------


def mapf_path_to_msg(path: AgentPath) -> MapfPath:
    """An ``m4m_msgs/MapfPath`` on the core grid (`GRID_RESOLUTION`); the cost is not sent."""
    return MapfPath(
        object_id=path.agent_id,
        cell_size=GRID_RESOLUTION,
        cells_x=[int(c[0]) for c in path.cells],
        cells_y=[int(c[1]) for c in path.cells],
        moved=path.moved,
    )


def mapf_path_from_msg(
    msg: MapfPath, start: Pose, cost: float = 0.0, field: str = 'path'
) -> AgentPath:
    """A core `AgentPath`.

    Args:
        msg: the path.
        start: the agent's exact start pose (its scene pose; the message has only cells).
        cost: the path cost to record (the message does not carry it).
        field: the message's path, for error messages.

    Raises:
        MessageError: for another grid size, unequal or empty cell lists, or a ``moved`` flag
            that contradicts the cells.
    """
    if not math.isclose(msg.cell_size, GRID_RESOLUTION, rel_tol=1e-9):
        reason = f'must be the MAPF grid resolution {GRID_RESOLUTION} m, got {msg.cell_size}'
        raise MessageError(field=f'{field}.cell_size', reason=reason)
    if len(msg.cells_x) != len(msg.cells_y) or not len(msg.cells_x):
        reason = f'cells_x and cells_y need the same, non-zero length ({len(msg.cells_x)}, '
        raise MessageError(field=f'{field}.cells_y', reason=f'{reason}{len(msg.cells_y)})')
    cells = tuple((int(x), int(y)) for x, y in zip(msg.cells_x, msg.cells_y, strict=True))
    path = AgentPath(int(msg.object_id), start, cells, cost)
    if path.moved != bool(msg.moved):
        cells_say = 'differ' if path.moved else 'are equal'
        reason = f'is {msg.moved}, but the first and last cells {cells_say}'
        raise MessageError(field=f'{field}.moved', reason=reason)
    return path


# --- statistics -------------------------------------------------------------------------------


_STATISTICS_FIELDS = (
    'planning_time',
    'simulation_time',
    'mapf_time',
    'retrieval_time',
    'push_planning_time',
    'cbs_calls',
    'pushes_simulated',
    'pushes_committed',
    'iterations',
)


def statistics_to_msg(stats: M4MStats) -> PlanningStatistics:
    """An ``m4m_msgs/PlanningStatistics`` (the M4MStats fields the message has)."""
    values = {name: getattr(stats, name) for name in _STATISTICS_FIELDS}
    return PlanningStatistics(
        **{k: float(v) if k.endswith('_time') else int(v) for k, v in values.items()}
    )


def statistics_from_msg(msg: PlanningStatistics) -> M4MStats:
    """Core `M4MStats`; the fields the message lacks are 0.

    Those are ``retrieval_calls``, ``pushes_planned``, ``pushes_probed`` and ``pushes_undone``.
    """
    from m4m_core.planning.m4m.results import M4MStats

    return M4MStats(**{name: getattr(msg, name) for name in _STATISTICS_FIELDS})
