"""Time profiling of joint paths (m4m_core.planning.trajectory), per-segment speeds included."""

from __future__ import annotations

import math

import numpy as np
import pytest

from m4m_core.planning.trajectory import TimingOptions, profile, segment_durations, whole_steps
from m4m_core.robot.pr2 import ARM_LIMITS
from m4m_core.sim.world import STEPS_PER_SECOND

VELOCITY = np.array([lim.velocity for lim in ARM_LIMITS])


def three_waypoints() -> np.ndarray:
    start = np.zeros(7)
    middle = start.copy()
    middle[0] = 0.5  # shoulder pan only
    end = middle.copy()
    end[3] = -0.4  # elbow flex only
    return np.vstack([start, middle, end])


def test_each_segment_takes_its_slowest_joint_at_its_own_speed() -> None:
    waypoints = three_waypoints()
    trajectory, index = profile(waypoints, TimingOptions(), speed_fractions=[0.3, 0.1])
    times = [p.time_from_start for p in trajectory.points]
    first = times[index[1]] - times[index[0]]
    second = times[index[2]] - times[index[1]]
    # Each dense segment is rounded up to whole physics steps: at most one step longer.
    first_segments, second_segments = index[1] - index[0], index[2] - index[1]
    assert 0.5 / (0.3 * VELOCITY[0]) <= first < 0.5 / (0.3 * VELOCITY[0]) + first_segments / 240
    assert 0.4 / (0.1 * VELOCITY[3]) <= second < 0.4 / (0.1 * VELOCITY[3]) + second_segments / 240
    for k, i in enumerate(index):
        assert trajectory.arm_positions(int(i)) == pytest.approx(tuple(waypoints[k]))


def test_the_default_is_one_speed_for_every_segment() -> None:
    waypoints = three_waypoints()
    plain, _ = profile(waypoints, TimingOptions(speed_fraction=0.2))
    explicit, _ = profile(waypoints, TimingOptions(speed_fraction=0.2), speed_fractions=[0.2, 0.2])
    assert plain == explicit
    nominal = 0.5 / (0.2 * VELOCITY[0]) + 0.4 / (0.2 * VELOCITY[3])
    assert nominal <= plain.duration < nominal + (len(plain.points) - 1) / 240


def test_moving_segments_last_whole_physics_steps_and_still_ones_the_dwell() -> None:
    options = TimingOptions(speed_fraction=0.3, min_segment_duration=0.05)
    step = math.radians(2.0)
    waypoints = np.zeros((4, 7))
    waypoints[1, 4] = step  # forearm roll, the fastest joint: 2 deg at 30 % takes 0.032 s
    waypoints[2, 4] = step  # still
    waypoints[3, 4] = 2 * step
    durations = segment_durations(waypoints, options)
    nominal = step / (0.3 * VELOCITY[4])
    assert nominal < 0.05  # not floored to the dwell any more ...
    assert durations[0] == durations[2] == math.ceil(nominal * STEPS_PER_SECOND) / STEPS_PER_SECOND
    assert durations[1] == 0.05  # ... which still lasts the dwell


def test_whole_steps_round_up_to_physics_steps() -> None:
    durations = [0.0, 0.001, 1 / 240, 0.0836, 2.5]
    rounded = whole_steps(durations)
    for given, got in zip(durations, rounded, strict=True):
        steps = got * STEPS_PER_SECOND
        assert steps == pytest.approx(round(steps))
        assert got >= given
        assert got < max(given, 0) + 1 / STEPS_PER_SECOND + 1e-12
        assert round(steps) >= 1


@pytest.mark.parametrize('fractions', [[0.3], [0.3, 0.0], [0.3, math.nan], [1.5, 0.1]])
def test_bad_speed_fractions_are_rejected(fractions: list[float]) -> None:
    with pytest.raises(ValueError, match='speed_fractions'):
        profile(three_waypoints(), TimingOptions(), speed_fractions=fractions)
