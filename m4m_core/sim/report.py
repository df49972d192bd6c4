"""What a simulation reports: `SimulationReport` for a plan, `PushOutcome` for a candidate push."""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from m4m_core.geometry import Pose
from m4m_core.sim.constraints import Violation


class SimulationStatus(enum.Enum):
    """Outcome of simulating a plan."""

    OK = 'ok'
    """No violation and, if the plan has a retrieval, the OoI was retrieved."""
    VIOLATION = 'violation'
    """At least one constraint was violated."""
    NOT_RETRIEVED = 'not_retrieved'
    """No violation, but the OoI did not end up grasped and out of the shelf."""


def _pose_to_dict(pose: Pose) -> dict[str, list[float]]:
    return {'position': list(pose.position), 'orientation': list(pose.orientation)}


@dataclass(frozen=True, slots=True)
class SimulationReport:
    """What happened when a sequence of trajectories was simulated.

    Attributes:
        violations: every violated constraint, in the order found (each kind and object at
            most once per step).
        final_poses: every non-shelf object's pose at the end, by object id.
        retrieval_attempted: the sequence ended with a retrieve step.
        retrieved: the OoI was grasped and carried out of the shelf without any violation.
        simulated_time: simulated seconds (a prefix resumed from a snapshot included).
        wall_time: seconds of wall-clock time the simulation took.
        steps_executed: physics steps of the sequence (a prefix resumed from a snapshot
            included, so the same whether or not the run resumed).
        stopped_early: the run stopped at the first violation (remaining steps not simulated).
        fast_forwarded_steps: of ``steps_executed``, those the fast-forward jumped over
            (`ExecutionOptions.fast_forward`).
        resumed_time: of ``simulated_time``, the seconds of the prefix resumed from a snapshot
            rather than simulated by this run.
    """

    violations: tuple[Violation, ...]
    final_poses: Mapping[int, Pose] = field(hash=False)
    retrieval_attempted: bool
    retrieved: bool
    simulated_time: float
    wall_time: float
    steps_executed: int
    stopped_early: bool
    fast_forwarded_steps: int = 0
    resumed_time: float = 0.0

    @property
    def status(self) -> SimulationStatus:
        """OK, VIOLATION or NOT_RETRIEVED."""
        if self.violations:
            return SimulationStatus.VIOLATION
        if self.retrieval_attempted and not self.retrieved:
            return SimulationStatus.NOT_RETRIEVED
        return SimulationStatus.OK

    @property
    def ok(self) -> bool:
        """True if the status is OK."""
        return self.status is SimulationStatus.OK

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dictionary."""
        return {
            'status': self.status.value,
            'ok': self.ok,
            'retrieval_attempted': self.retrieval_attempted,
            'retrieved': self.retrieved,
            'violations': [v.to_dict() for v in self.violations],
            'final_poses': {str(k): _pose_to_dict(p) for k, p in sorted(self.final_poses.items())},
            'simulated_time': self.simulated_time,
            'wall_time': self.wall_time,
            'steps_executed': self.steps_executed,
            'stopped_early': self.stopped_early,
            'fast_forwarded_steps': self.fast_forwarded_steps,
            'resumed_time': self.resumed_time,
        }

    def to_json(self) -> str:
        """The report as indented JSON text."""
        return json.dumps(self.to_dict(), indent=1)


class PushStatus(enum.Enum):
    """Outcome of a candidate push."""

    VALID = 'valid'
    """No violation and the pushed object moved."""
    VIOLATION = 'violation'
    """A constraint was violated."""
    NOT_MOVED = 'not_moved'
    """No violation, but the pushed object moved less than the minimum displacement."""
    NOT_ROBUST = 'not_robust'
    """Valid in the nominal world, but violated constraints in too many perturbed worlds
    (`m4m_core.planning.push_validation`); the violations are those of one such world."""


@dataclass(frozen=True, slots=True)
class PushOutcome:
    """Result of simulating one candidate push (docs/reference.md §2.5).

    Attributes:
        status: valid, violation or not moved.
        violations: the violations found (empty unless status is VIOLATION).
        poses: every non-shelf object's pose after the push and the settle, by object id.
        displacement: how far the pushed object's centre moved, metres.
        simulated_time: simulated seconds.
        wall_time: wall-clock seconds.
        resumed_time: of ``simulated_time``, the seconds resumed from a snapshot
            (`SimulationReport.resumed_time`).
    """

    status: PushStatus
    violations: tuple[Violation, ...]
    poses: Mapping[int, Pose] = field(hash=False)
    displacement: float
    simulated_time: float
    wall_time: float
    resumed_time: float = 0.0

    @property
    def valid(self) -> bool:
        """True if the push is valid."""
        return self.status is PushStatus.VALID

    @classmethod
    def judge(
        cls, report: SimulationReport, object_id: int, before: Pose, min_displacement: float
    ) -> PushOutcome:
        """The outcome of a simulated push (docs/reference.md §2.5).

        Args:
            report: the simulation report of the push (possibly after a committed prefix).
            object_id: the pushed object.
            before: its pose before the push, for the displacement.
            min_displacement: the least displacement of a valid push, metres.
        """
        displacement = math.dist(before.position, report.final_poses[object_id].position)
        if report.violations:
            status = PushStatus.VIOLATION
        elif displacement > min_displacement:
            status = PushStatus.VALID
        else:
            status = PushStatus.NOT_MOVED
        return cls(
            status=status,
            violations=report.violations,
            poses=report.final_poses,
            displacement=displacement,
            simulated_time=report.simulated_time,
            wall_time=report.wall_time,
            resumed_time=report.resumed_time,
        )
