"""The plan Ψ: an ordered list of arm trajectories (pushes, then the retrieval).

Every value is frozen and hashable and checked on construction; a bad value raises `PlanError`
naming the step, point and field. Joint trajectories follow ``trajectory_msgs/JointTrajectory``:
joint names, and points with a time from the start of the trajectory and one position per joint.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from m4m_core.plan.errors import PlanError
from m4m_core.robot.pr2 import ARM_JOINTS


@dataclass(frozen=True, slots=True)
class TrajectoryPoint:
    """One waypoint of a joint trajectory.

    Attributes:
        time_from_start: in seconds from the start of the trajectory, finite and >= 0.
        positions: joint positions in radians, one per joint name of the trajectory.
    """

    time_from_start: float
    positions: tuple[float, ...]

    def __post_init__(self) -> None:
        if not math.isfinite(self.time_from_start) or self.time_from_start < 0:
            msg = f'must be a finite number of seconds >= 0, got {self.time_from_start}'
            raise PlanError(msg, location='field time_from_start')
        if not all(math.isfinite(v) for v in self.positions):
            msg = f'must be finite numbers of radians, got {list(self.positions)}'
            raise PlanError(msg, location='field positions')


@dataclass(frozen=True, slots=True)
class JointTrajectory:
    """A right-arm joint trajectory.

    Attributes:
        joint_names: the seven arm joints (`m4m_core.robot.pr2.ARM_JOINTS`), in any order.
        points: at least one waypoint; times strictly increasing.
    """

    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPoint, ...]

    def __post_init__(self) -> None:
        unknown = [n for n in self.joint_names if n not in ARM_JOINTS]
        if unknown:
            msg = f'unknown joint names {unknown}; expected the arm joints {list(ARM_JOINTS)}'
            raise PlanError(msg, location='field joint_names')
        if len(set(self.joint_names)) != len(self.joint_names):
            msg = f'duplicate joint names in {list(self.joint_names)}'
            raise PlanError(msg, location='field joint_names')
        missing = [n for n in ARM_JOINTS if n not in self.joint_names]
        if missing:
            msg = f'missing arm joints {missing}'
            raise PlanError(msg, location='field joint_names')
        if not self.points:
            msg = 'a trajectory needs at least one point'
            raise PlanError(msg, location='field points')
        previous = -math.inf
        for index, point in enumerate(self.points):
            where = f'point {index} field'
            if len(point.positions) != len(self.joint_names):
                msg = (
                    f'has {len(point.positions)} positions for {len(self.joint_names)} joint names'
                )
                raise PlanError(msg, location=f'{where} positions')
            if point.time_from_start <= previous:
                msg = (
                    f'times must strictly increase: {point.time_from_start} s follows {previous} s'
                )
                raise PlanError(msg, location=f'{where} time_from_start')
            previous = point.time_from_start

    @classmethod
    def from_arrays(
        cls,
        times: Sequence[float],
        positions: Sequence[Sequence[float]],
        joint_names: Sequence[str] = ARM_JOINTS,
    ) -> JointTrajectory:
        """A trajectory from parallel lists of times (s) and position rows (rad).

        Raises:
            PlanError: naming the point and field that is invalid.
        """
        if len(times) != len(positions):
            msg = f'{len(times)} times for {len(positions)} position rows'
            raise PlanError(msg, location='field points')
        points = []
        for index, (t, row) in enumerate(zip(times, positions, strict=True)):
            try:
                points.append(TrajectoryPoint(float(t), tuple(float(v) for v in row)))
            except PlanError as err:
                raise err.within(location=f'point {index}') from err
        return cls(tuple(joint_names), tuple(points))

    @property
    def duration(self) -> float:
        """Time from start of the last point, in seconds."""
        return self.points[-1].time_from_start

    def arm_positions(self, index: int) -> tuple[float, ...]:
        """Positions of point ``index`` in `ARM_JOINTS` order, in radians."""
        by_name = dict(zip(self.joint_names, self.points[index].positions, strict=True))
        return tuple(by_name[name] for name in ARM_JOINTS)

    def span(self, first: int, last: int) -> JointTrajectory | None:
        """Points ``first..last`` (inclusive) re-timed to start at 0; None for a single point.

        A retrieval runs in three spans (approach, the grasp, extraction), with the gripper
        moved between them.
        """
        if last <= first:
            return None
        start = self.points[first].time_from_start
        points = tuple(
            TrajectoryPoint(p.time_from_start - start, p.positions)
            for p in self.points[first : last + 1]
        )
        return JointTrajectory(self.joint_names, points)


class StepKind(enum.Enum):
    """What a plan step does."""

    PUSH = 'push'
    """A non-prehensile push of one movable object (approach, push, retreat)."""
    RETRIEVE = 'retrieve'
    """The final retrieval: approach, grasp the object of interest, extract it."""


@dataclass(frozen=True, slots=True)
class PlanStep:
    """One trajectory of the plan.

    Attributes:
        kind: push or retrieve.
        trajectory: the arm trajectory.
        object_id: id of the pushed object (push steps only).
        grasp_index: index of the waypoint at which the gripper opens; it closes on the object
            at the next waypoint (retrieve steps only; 0 <= grasp_index < points - 1).
    """

    kind: StepKind
    trajectory: JointTrajectory
    object_id: int | None = None
    grasp_index: int | None = None

    def __post_init__(self) -> None:
        if self.kind is StepKind.PUSH:
            if self.object_id is None:
                msg = 'a push step needs the pushed object id'
                raise PlanError(msg, location='field object_id')
            if self.grasp_index is not None:
                msg = 'only a retrieve step has a grasp index'
                raise PlanError(msg, location='field grasp_index')
            return
        if self.object_id is not None:
            msg = 'only a push step has an object id'
            raise PlanError(msg, location='field object_id')
        last = len(self.trajectory.points) - 2
        if self.grasp_index is None or not 0 <= self.grasp_index <= last:
            msg = (
                f'a retrieve step needs a grasp index in [0, {last}] (the gripper closes at '
                f'the next point), got {self.grasp_index}'
            )
            raise PlanError(msg, location='field grasp_index')


@dataclass(frozen=True, slots=True)
class Plan:
    """The plan Ψ for one scene: pushes in order, optionally ending with the retrieval.

    Attributes:
        scene: name of the scene the plan is for (e.g. the benchmark id ``'300000'``).
        steps: the trajectories in execution order; at most one retrieve step, and only last.
        seed: the seed the planner ran with, if any.
        algorithm: the planner that produced the plan (e.g. ``'m4m'``), or ''.
    """

    scene: str
    steps: tuple[PlanStep, ...]
    seed: int | None = None
    algorithm: str = ''

    def __post_init__(self) -> None:
        for index, step in enumerate(self.steps[:-1]):
            if step.kind is StepKind.RETRIEVE:
                msg = 'the retrieve step must be the last step of a plan'
                raise PlanError(msg, location=f'step {index} field kind')

    @property
    def retrieval(self) -> PlanStep | None:
        """The final retrieve step, if the plan has one."""
        if self.steps and self.steps[-1].kind is StepKind.RETRIEVE:
            return self.steps[-1]
        return None
