"""Numeric IK of the PR2 right arm: solutions reach the target within limits, several of them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from m4m_core.geometry import Pose
from m4m_core.robot.ik import IKOptions, IKSolver, IKStatus, solve
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import ARM_LIMITS, GRASP_FRAME, HOME_ARM_POSITIONS, TOOL_FRAME

FloatArray = NDArray[np.float64]


def reachable_configurations(rng: np.random.Generator, count: int) -> FloatArray:
    lower = np.array([-math.pi if lim.continuous else lim.soft_lower for lim in ARM_LIMITS])
    upper = np.array([math.pi if lim.continuous else lim.soft_upper for lim in ARM_LIMITS])
    return rng.uniform(lower, upper, size=(count, 7))


def assert_reaches(
    q: tuple[float, ...], target: FloatArray, frame: str, options: IKOptions
) -> None:
    pose = default_arm().fk(np.array(q), frame, torso=options.torso)
    assert np.linalg.norm(pose[:3, 3] - target[:3, 3]) <= options.position_tolerance + 1e-12
    cosine = (np.trace(pose[:3, :3].T @ target[:3, :3]) - 1) / 2
    assert math.acos(min(1.0, cosine)) <= options.orientation_tolerance + 1e-9
    for value, limit in zip(q, ARM_LIMITS, strict=True):
        lower, upper = (
            (limit.soft_lower, limit.soft_upper)
            if options.limits == 'soft'
            else (limit.lower, limit.upper)
        )
        assert lower <= value <= upper


@pytest.mark.parametrize('frame', [GRASP_FRAME, TOOL_FRAME])
def test_solutions_reach_reachable_targets_within_limits(frame: str) -> None:
    rng = np.random.default_rng(11)
    solver = IKSolver()
    targets = default_arm().fk(reachable_configurations(rng, 20), frame)
    for target in targets:
        result = solver.solve(target, rng, frame)
        assert result.status is IKStatus.SUCCESS
        assert result.best is not None
        assert_reaches(result.best.positions, target, frame, solver.options)


def test_hard_limits_and_another_torso_height_are_respected() -> None:
    rng = np.random.default_rng(12)
    options = IKOptions(limits='hard', torso=0.25)
    solver = IKSolver(options=options)
    targets = default_arm().fk(reachable_configurations(rng, 8), GRASP_FRAME, torso=0.25)
    for target in targets:
        result = solver.solve(target, rng, max_solutions=2)
        assert result.status is IKStatus.SUCCESS
        for solution in result.solutions:
            assert_reaches(solution.positions, target, GRASP_FRAME, options)


def test_several_distinct_solutions_for_a_generic_target() -> None:
    options = IKOptions()
    target = Pose.from_xyz_rpy(0.65, -0.45, 0.92, yaw=math.radians(20)).matrix()
    result = solve(target, np.random.default_rng(13), max_solutions=5, options=options)
    assert result.status is IKStatus.SUCCESS
    assert len(result.solutions) >= 3
    configurations = np.array([s.positions for s in result.solutions])
    for i in range(len(configurations)):
        assert_reaches(result.solutions[i].positions, target, GRASP_FRAME, options)
        for j in range(i):
            difference = np.abs(configurations[i] - configurations[j])
            assert difference.max() > options.distinct_tolerance
    elbows = default_arm().fk(configurations, 'r_elbow_flex_link')[:, :3, 3]
    assert np.ptp(elbows, axis=0).max() > 0.02  # the redundancy is really explored


def test_solutions_are_sorted_by_distance_to_the_seed() -> None:
    seed = np.array(HOME_ARM_POSITIONS)
    target = default_arm().fk(seed + 0.05)
    result = solve(target, np.random.default_rng(14), seed_q=seed, max_solutions=4)
    assert result.status is IKStatus.SUCCESS
    distances = [np.linalg.norm(np.array(s.positions) - seed) for s in result.solutions]
    assert distances == sorted(distances)
    assert distances[0] < 0.5  # the seed start converges to the nearby solution


def test_unreachable_target_has_no_solution() -> None:
    options = IKOptions(restarts=32)
    far = Pose.from_xyz_rpy(2.0, -0.5, 0.9)
    result = solve(far, np.random.default_rng(15), options=options)
    assert result.status is IKStatus.NO_SOLUTION
    assert result.solutions == ()
    assert result.best is None
    assert result.starts == 32


def test_same_seed_gives_the_same_solutions() -> None:
    target = Pose.from_xyz_rpy(0.7, -0.3, 0.85, yaw=math.radians(-30))
    first = solve(target, np.random.default_rng(16), max_solutions=3)
    second = solve(target, np.random.default_rng(16), max_solutions=3)
    assert first.status is IKStatus.SUCCESS
    assert first == second


@pytest.mark.parametrize(
    ('field', 'value', 'message'),
    [
        ('position_tolerance', 0.0, 'position_tolerance'),
        ('restarts', 0, 'restarts'),
        ('limits', 'loose', 'limits'),
        ('torso', 0.5, 'torso'),
    ],
)
def test_invalid_options_are_rejected(field: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        IKOptions(**{field: value})  # type: ignore[arg-type]  # a deliberately invalid value, of any type


def test_invalid_queries_are_rejected() -> None:
    rng = np.random.default_rng(17)
    with pytest.raises(ValueError, match='IK frame'):
        solve(Pose(), rng, frame='r_elbow_flex_link')
    with pytest.raises(ValueError, match='4x4'):
        solve(np.eye(3), rng)
    with pytest.raises(ValueError, match='seed_q'):
        solve(Pose(), rng, seed_q=[0.0, 1.0])


@pytest.mark.parametrize('max_solutions', [1, 4, 10])
def test_batches_run_side_by_side_find_what_they_find_one_after_another(
    max_solutions: int,
) -> None:
    # The oracle: one single-batch solver per batch, each asked for the solutions still
    # missing, drawing its starts from the same generator in turn. A distinct tolerance far
    # below the solver's accuracy keeps two batches from ever finding the same solution (the
    # single-batch solvers could not tell).
    options = IKOptions(restarts=40, batch_size=8, distinct_tolerance=1e-9, max_iterations=30)
    one_batch = IKOptions(restarts=8, batch_size=8, distinct_tolerance=1e-9, max_iterations=30)
    rng = np.random.default_rng(18)
    kinematics = default_arm()
    targets = list(kinematics.fk(reachable_configurations(rng, 6), GRASP_FRAME))
    for reach in (0.3, 2.0):  # toward the edge of the workspace, and far out of it
        far = targets[0].copy()
        far[0, 3] += reach
        targets.append(far)
    used = set()
    for k, target in enumerate(targets):
        together, in_turn = np.random.default_rng(k), np.random.default_rng(k)
        result = IKSolver(kinematics, options).solve(target, together, max_solutions=max_solutions)
        found: list[object] = []
        starts = 0
        while starts < options.restarts and len(found) < max_solutions:
            part = IKSolver(kinematics, one_batch).solve(
                target, in_turn, max_solutions=max_solutions - len(found)
            )
            starts += part.starts
            found.extend(part.solutions)
        assert result.solutions == tuple(found)
        assert result.starts == starts
        # The generator is advanced by the starts of the batches used only.
        assert together.bit_generator.state == in_turn.bit_generator.state
        used.add(starts)
    assert len(used) > 1  # some targets needed more batches than others


def test_several_targets_solved_together_get_what_each_gets_alone() -> None:
    rng = np.random.default_rng(19)
    kinematics = default_arm()
    targets = list(kinematics.fk(reachable_configurations(rng, 5), GRASP_FRAME))
    edge = targets[0].copy()
    edge[0, 3] += 0.3
    far = targets[1].copy()
    far[0, 3] += 2.0
    targets += [edge, far]
    seeds = [None, reachable_configurations(rng, 1)[0], None, None, HOME_ARM_POSITIONS, None, None]
    solver = IKSolver(kinematics, IKOptions(restarts=48))
    alone = [np.random.default_rng([20, k]) for k in range(len(targets))]
    together = [np.random.default_rng([20, k]) for k in range(len(targets))]
    expected = [
        solver.solve(target, g, GRASP_FRAME, seed, max_solutions=4)
        for target, g, seed in zip(targets, alone, seeds, strict=True)
    ]
    results = solver.solve_many(targets, together, GRASP_FRAME, seeds, max_solutions=4)
    assert results == expected
    assert [r.status for r in results[-1:]] == [IKStatus.NO_SOLUTION]
    assert {r.starts for r in results} != {48}  # not every target used every start
    for a, b in zip(alone, together, strict=True):
        assert a.bit_generator.state == b.bit_generator.state
    with pytest.raises(ValueError, match='one generator and seed per target'):
        solver.solve_many(targets, together[:2])


@pytest.mark.parametrize('torso', [0.0, 0.3])
def test_the_wrist_never_leaves_its_reach_ball_and_reaches_its_edge(torso: float) -> None:
    arm = default_arm()
    centre, radius = arm.wrist_reach(torso)
    q = reachable_configurations(np.random.default_rng(20), 20000)
    # Straight arms reach farthest: the elbow and the shoulder lift at 0 (fully extended).
    q[:100, 1] = 0.0
    q[:100, 3] = 0.0
    wrist = arm.fk(q, arm.wrist_link, torso=torso)[:, :3, 3]
    distance = np.linalg.norm(wrist - centre, axis=1)
    assert distance.max() <= radius + 1e-12
    assert distance.max() >= radius - 1e-3
    for frame in (GRASP_FRAME, TOOL_FRAME):
        placed = arm.fk(q[:50], frame, torso=torso)
        offset = np.append(arm.wrist_in(frame), 1.0)
        assert np.allclose((placed @ offset)[:, :3], wrist[:50], atol=1e-12)
    with pytest.raises(KeyError):
        arm.wrist_in('r_forearm_link')


def test_targets_beyond_reach_are_not_searched_yet_answered_as_the_search_would() -> None:
    solver = IKSolver(options=IKOptions(restarts=32))
    centre, radius = default_arm().wrist_reach()
    beyond = Pose.from_xyz_rpy(centre[0] + radius + 0.25, centre[1], centre[2])
    reachable = Pose.from_matrix(default_arm().fk(np.array(HOME_ARM_POSITIONS)))
    targets = [beyond, reachable, beyond]
    rngs = [np.random.default_rng(k) for k in range(3)]
    pruned = solver.solve_many(targets, rngs)
    searched_rngs = [np.random.default_rng(k) for k in range(3)]
    goals = [t.matrix() for t in targets]
    searched = solver._solve(goals, searched_rngs, GRASP_FRAME, [None] * 3, 1)
    assert [r.status for r in pruned] == [
        IKStatus.NO_SOLUTION,
        IKStatus.SUCCESS,
        IKStatus.NO_SOLUTION,
    ]
    assert pruned == searched
    # Every generator is left where the full search leaves it.
    for a, b in zip(rngs, searched_rngs, strict=True):
        assert a.bit_generator.state == b.bit_generator.state


def test_every_target_an_arm_state_reaches_is_within_reach() -> None:
    solver = IKSolver()
    options = solver.options
    q = reachable_configurations(np.random.default_rng(21), 4000)
    rng = np.random.default_rng(22)
    for frame in (GRASP_FRAME, TOOL_FRAME):
        for pose in default_arm().fk(q, frame):
            # Off by just under the tolerances, as a solution may be.
            nudged = pose.copy()
            shift = rng.normal(size=3)
            nudged[:3, 3] += 0.99 * options.position_tolerance * shift / np.linalg.norm(shift)
            assert solver._within_reach(nudged, frame)
