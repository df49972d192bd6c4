"""Time profiling of joint paths into `JointTrajectory` values (docs/reference.md §3.3, §12.7).

The reference profiled every path at 10 % of the URDF velocity limits: each segment between two
waypoints lasts max over joints of |Δq| / (speed_fraction × velocity limit). Paths are first
densified so that no joint moves more than `max_waypoint_step` between waypoints, which keeps a
velocity-controlled execution close to the planned straight joint segments.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from m4m_core.options import bound, check_options
from m4m_core.plan.model import JointTrajectory
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.robot.pr2 import ARM_JOINTS, ARM_LIMITS
from m4m_core.sim.world import STEPS_PER_SECOND

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TimingOptions:
    """How joint paths are timed.

    Attributes:
        speed_fraction: fraction of each joint's URDF velocity limit used, in (0, 1]
            (reference default 0.1).
        max_waypoint_step: largest change of any joint between consecutive output waypoints,
            in rad (> 0; default 2°).
        min_segment_duration: duration given to segments that do not move (e.g. the grasp
            dwell), in seconds (> 0). Moving segments last whole physics steps instead
            (`segment_durations`).
    """

    speed_fraction: float = field(
        default=0.1, metadata=bound(min=0.0, max=1.0, min_exclusive=True)
    )
    max_waypoint_step: float = field(
        default=math.radians(2.0), metadata=bound(unit='rad', min=0.0, min_exclusive=True)
    )
    min_segment_duration: float = field(
        default=0.05, metadata=bound(unit='s', min=0.0, min_exclusive=True)
    )

    def __post_init__(self) -> None:
        check_options(self)


def densify(
    waypoints: FloatArray, max_step: float, space: JointSpace | None = None
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Insert states so no joint moves more than `max_step` rad between rows.

    Args:
        waypoints: (N, 7) joint states in rad (continuous joints already unwrapped).
        max_step: largest per-joint change between output rows, in rad.
        space: the joint space (for wrapping); default the PR2 right arm.

    Returns:
        The (M, 7) dense states and, per input waypoint, its row index in the output. Segments
        that do not move are kept as a repeated row.
    """
    space = space if space is not None else JointSpace.pr2_right_arm()
    waypoints = np.asarray(waypoints, dtype=np.float64)
    rows = [waypoints[:1]]
    index = [0]
    count = 1
    for a, b in itertools.pairwise(waypoints):
        if np.allclose(a, b, atol=0.0, rtol=0.0):
            segment = b[None, :]
        else:
            segment = space.interpolate(a, b, max_step)
        rows.append(segment)
        count += len(segment)
        index.append(count - 1)
    return np.vstack(rows), np.asarray(index, dtype=np.int64)


def segment_durations(
    waypoints: FloatArray,
    options: TimingOptions,
    velocity_limits: Sequence[float] | None = None,
    speed_fractions: FloatArray | None = None,
) -> FloatArray:
    """(N-1,) durations in seconds: max_j |Δq_j| / (speed_fraction × v_j), in whole steps.

    A moving segment's duration is rounded up to whole physics steps of the validator
    (`whole_steps`), so its velocity-controlled execution moves exactly its Δq; one that does
    not move lasts ``options.min_segment_duration``.

    Args:
        waypoints: (N, 7) joint states in rad.
        options: timing options.
        velocity_limits: rad/s per joint (default the PR2 arm's URDF limits).
        speed_fractions: (N-1,) fraction of the velocity limits per segment, each in (0, 1]
            (default ``options.speed_fraction`` for all).
    """
    limits = np.asarray(
        velocity_limits if velocity_limits is not None else [lim.velocity for lim in ARM_LIMITS]
    )
    steps = np.abs(np.diff(np.asarray(waypoints, dtype=np.float64), axis=0))
    fractions = (
        np.full(len(steps), options.speed_fraction)
        if speed_fractions is None
        else np.asarray(speed_fractions, dtype=np.float64)
    )
    if fractions.shape != (len(steps),) or not np.all((fractions > 0) & (fractions <= 1)):
        msg = f'speed_fractions must be {len(steps)} values in (0, 1], got {fractions}'
        raise ValueError(msg)
    durations = np.max(steps / (fractions[:, None] * limits), axis=1, initial=0.0)
    return np.where(durations > 0.0, whole_steps(durations), options.min_segment_duration)


def whole_steps(durations: Sequence[float] | FloatArray) -> FloatArray:
    """Durations (s) rounded up to whole physics steps (1/240 s), at least one step each.

    The validator drives each segment at Δq/Δt for round(Δt·240) steps, open loop; with
    whole-step durations every segment moves exactly Δq, so plans of hundreds of short
    segments do not drift from their waypoints.
    """
    steps = np.ceil(np.asarray(durations, dtype=np.float64) * STEPS_PER_SECOND - 1e-9)
    return np.maximum(steps, 1.0) / STEPS_PER_SECOND


def profile(
    waypoints: FloatArray,
    options: TimingOptions | None = None,
    speed_fractions: Sequence[float] | None = None,
) -> tuple[JointTrajectory, NDArray[np.int64]]:
    """A timed, densified `JointTrajectory` (joint names `ARM_JOINTS`) through the waypoints.

    Args:
        waypoints: (N, 7) joint states in rad, N >= 1 (continuous joints already unwrapped).
        options: timing options (default `TimingOptions()`).
        speed_fractions: (N-1,) fraction of the velocity limits for each segment between input
            waypoints, in (0, 1] (default ``options.speed_fraction`` for every segment).

    Returns:
        The trajectory, starting at time 0, and per input waypoint its point index in it.
    """
    options = options if options is not None else TimingOptions()
    dense, index = densify(waypoints, options.max_waypoint_step)
    dense_fractions = None
    if speed_fractions is not None:
        if len(speed_fractions) != len(index) - 1:
            msg = (
                f'speed_fractions needs one value per segment ({len(index) - 1}), '
                f'got {len(speed_fractions)}'
            )
            raise ValueError(msg)
        # Dense segment j lies in input segment i when index[i] <= j < index[i + 1].
        owner = np.searchsorted(index, np.arange(len(dense) - 1), side='right') - 1
        dense_fractions = np.asarray(speed_fractions, dtype=np.float64)[owner]
    durations = segment_durations(dense, options, speed_fractions=dense_fractions)
    times = np.concatenate([[0.0], np.cumsum(durations)])
    return JointTrajectory.from_arrays(times.tolist(), dense.tolist(), ARM_JOINTS), index
