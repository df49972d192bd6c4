"""Snapshots of the world after the first pushes of a run, to resume later runs from.

Push validation replays the committed pushes before every candidate (and the final plan once
more), so a run from the scene's poses keeps a snapshot of the world after each of its pushes
while nothing has been violated: a later run whose steps begin with the same pushes, from the
same arm start, resumes from the longest such prefix instead of simulating it again. A snapshot
is the world's motion state (`SimWorld.motion_state`: every pose and velocity) plus what the run
knew at that point (simulated steps, the arm motors' targets). Resuming restores the state saved
after building the world, which drops PyBullet's contact caches (`SimWorld.restore_state`), then
the motion state and the motors. So that a resumed run is bit-for-bit the run from scratch,
every run resumes like that after each push step but the last, whether or not it keeps or uses
a snapshot: from there on both execute the same PyBullet calls. (PyBullet's own saved states
cannot serve: restoring one written after contacts were computed depends on history,
`SimWorld.save_state`.)
"""

from __future__ import annotations

import struct
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from m4m_core.geometry import Pose
from m4m_core.plan.model import PlanStep
from m4m_core.sim.constraints import Violation
from m4m_core.sim.world import (
    MotionState,
)

DEFAULT_MAX_SNAPSHOTS = 8
"""Snapshots a `Validator` keeps by default. Push validation and the final simulation resume
from the one after the last committed push; the others are kept after candidates' replays (one
of which becomes the next committed push)."""


@dataclass(frozen=True, slots=True)
class Snapshot:
    """The world after a violation-free prefix of push steps of a run from the scene's poses.

    Attributes:
        state: every pose and velocity.
        steps: physics steps simulated up to here.
        skipped: of those, the steps the fast-forward jumped over.
        arm_hold: targets of the arm's position motors, radians
            (`m4m_core.sim.execution.Execution.arm_hold`).
        poses: every non-shelf object's pose, by object id.
        off_plan: the violation a run ending with this push reports because the settled arm
            is away from the push's last waypoint (`Validator.run`), or None.
    """

    state: MotionState
    steps: int
    skipped: int
    arm_hold: tuple[float, ...]
    poses: Mapping[int, Pose] = field(hash=False)
    off_plan: Violation | None = None


def float_bits(values: Sequence[float]) -> bytes:
    """The exact bits of floats (``0.0`` and ``-0.0`` differ, unlike for ``==``)."""
    return struct.pack(f'<{len(values)}d', *values)


def step_key(step: PlanStep) -> bytes:
    """Everything of a step that its simulation depends on, exactly."""
    trajectory = step.trajectory
    head = f'{step.kind.value} {step.object_id} {step.grasp_index} {trajectory.joint_names}'
    values = [v for point in trajectory.points for v in (point.time_from_start, *point.positions)]
    return head.encode() + b'|' + float_bits(values)


class SnapshotCache:
    """Snapshots by the keys of a run's start and first steps, least recently used dropped first.

    Args:
        max_snapshots: snapshots kept, >= 0 (0 keeps none).

    Raises:
        ValueError: ``max_snapshots`` is negative.
    """

    def __init__(self, max_snapshots: int) -> None:
        if max_snapshots < 0:
            msg = f'max_snapshots must be >= 0, got {max_snapshots}'
            raise ValueError(msg)
        self._max_snapshots = max_snapshots
        self._snapshots: OrderedDict[tuple[bytes, ...], Snapshot] = OrderedDict()

    def __len__(self) -> int:
        return len(self._snapshots)

    def clear(self) -> None:
        """Drop every snapshot."""
        self._snapshots.clear()

    def keys(
        self, steps: Sequence[PlanStep], arm_start: Sequence[float] | None
    ) -> tuple[bytes, ...] | None:
        """The snapshot keys of a run's start and steps, or None if none are kept."""
        if self._max_snapshots == 0:
            return None
        start = b'-' if arm_start is None else float_bits([float(v) for v in arm_start])
        return (start, *(step_key(step) for step in steps))

    def longest_prefix(self, keys: tuple[bytes, ...] | None) -> tuple[int, Snapshot | None]:
        """The longest prefix of steps with a snapshot: (its length, the snapshot) or (0, None).

        The snapshot found counts as used (it is dropped last).

        Args:
            keys: the start key, then one key per step (None: the run keeps no snapshots).
        """
        if keys is None:
            return 0, None
        for length in range(len(keys) - 1, 0, -1):
            prefix = keys[: length + 1]
            snapshot = self._snapshots.get(prefix)
            if snapshot is not None:
                self._snapshots.move_to_end(prefix)
                return length, snapshot
        return 0, None

    def keep(self, key: tuple[bytes, ...], snapshot: Snapshot) -> None:
        """Keep ``snapshot`` under ``key``, dropping the least recently used beyond the bound."""
        self._snapshots[key] = snapshot
        while len(self._snapshots) > self._max_snapshots:
            self._snapshots.popitem(last=False)
