"""Time profiling of joint paths (m4m_core.planning.trajectory), per-segment speeds included."""

from __future__ import annotations

import math

import numpy as np
import pytest

from m4m_core.planning.trajectory import TimingOptions, profile
from m4m_core.robot.pr2 import ARM_LIMITS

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
    assert first == pytest.approx(0.5 / (0.3 * VELOCITY[0]))
    assert second == pytest.approx(0.4 / (0.1 * VELOCITY[3]))
    for k, i in enumerate(index):
        assert trajectory.arm_positions(int(i)) == pytest.approx(tuple(waypoints[k]))


def test_the_default_is_one_speed_for_every_segment() -> None:
    waypoints = three_waypoints()
    plain, _ = profile(waypoints, TimingOptions(speed_fraction=0.2))
    explicit, _ = profile(waypoints, TimingOptions(speed_fraction=0.2), speed_fractions=[0.2, 0.2])
    assert plain == explicit
    assert plain.duration == pytest.approx(0.5 / (0.2 * VELOCITY[0]) + 0.4 / (0.2 * VELOCITY[3]))


@pytest.mark.parametrize('fractions', [[0.3], [0.3, 0.0], [0.3, math.nan], [1.5, 0.1]])
def test_bad_speed_fractions_are_rejected(fractions: list[float]) -> None:
    with pytest.raises(ValueError, match='speed_fractions'):
        profile(three_waypoints(), TimingOptions(), speed_fractions=fractions)
