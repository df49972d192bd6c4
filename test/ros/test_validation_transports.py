"""Push validation on the in-process pool and on sim_validator nodes gives the same plan.

`PushValidation` decides what is simulated and what is chosen; only the `SimulatorPool` differs:
`ProcessSimulatorPool` in this process, `ValidatorNodePool` over two sim_validator processes on
real DDS. Level-3 problem 300004 (three pushes with seed 0) is planned with both, and the plan
files must be identical byte for byte; so must 100000's with robust validation in two perturbed
worlds, simulated by the sim_validators as scenes of their own. A further test sends a batch of
two candidates side by side to both instances, after a committed push, and checks the outcomes
equal the in-process ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from m4m_msgs.srv import ValidateTrajectories
from node_processes import SpinningNode, start_node, stop_node

from m4m_core.deadline import Deadline
from m4m_core.plan.io import plan_to_json
from m4m_core.plan.model import PlanStep, StepKind
from m4m_core.planning.m4m.loop import plan_m4m
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.push import PushCandidate
from m4m_core.planning.push_validation import PushValidation
from m4m_core.planning.robustness import robustness_for
from m4m_core.planning.simulator_pool import ProcessSimulatorPool
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.validator import Validator
from m4m_core.wiring import default_ports
from m4m_ros.remote import Progress, Remote
from m4m_ros.validator_pool import ValidatorNodePool

DOMAIN_ID = 23  # distinct per ROS test module (see test/ros/README.md)
VALIDATORS = ('sim_validator_0', 'sim_validator_1')
SCENE = '300004'
"""Level 3, 15 movables: M4M commits three pushes (objects 11, 20, 14) with seed 0."""


@pytest.fixture(scope='module')
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[SpinningNode, list[Any]]]:
    tmp = tmp_path_factory.mktemp('validation_transports')
    processes = [start_node('sim_validator', tmp, DOMAIN_ID, name=n) for n in VALIDATORS]
    node = SpinningNode('transport_test_client', DOMAIN_ID)
    clients = [
        node.node.create_client(ValidateTrajectories, f'/{name}/validate') for name in VALIDATORS
    ]
    node.start()
    try:
        for c in clients:
            assert c.wait_for_service(timeout_sec=60.0), c.srv_name
        yield node, clients
    finally:
        node.close()
        for process in processes:
            stop_node(process)


def _node_pool(
    client: tuple[SpinningNode, list[Any]], scene: Scene, executor: ThreadPoolExecutor
) -> ValidatorNodePool:
    node, clients = client
    remote = Remote(node.node, Progress(), margin=10.0, discovery=30.0)
    return ValidatorNodePool(remote, scene, clients, 120.0, executor)


def test_a_level_3_plan_is_the_same_byte_for_byte_on_both_transports(
    client: tuple[SpinningNode, list[Any]], tmp_path: Path
) -> None:
    scene = load_reference_scene(SCENE)
    options = M4MOptions(budget=120.0, seed=0)
    ports, validation = default_ports(scene, options)
    with validation:
        local = plan_m4m(scene, ports, options)
    assert local.succeeded, local.message

    ports, unused = default_ports(scene, options)
    unused.close()
    with ThreadPoolExecutor(4) as executor:
        pool = _node_pool(client, scene, executor)
        remote = PushValidation(pool, options.selection)
        over_ros = plan_m4m(scene, dataclasses.replace(ports, push_validation=remote), options)
    assert over_ros.succeeded, over_ros.message
    assert pool.lost == []
    assert pool.answered[f'/{VALIDATORS[0]}/validate'] >= over_ros.stats.pushes_simulated
    pushes = [s.object_id for s in local.plan.steps if s.kind is StepKind.PUSH]
    assert len(pushes) >= 3, pushes
    (tmp_path / 'local.json').write_text(plan_to_json(local.plan))
    (tmp_path / 'ros.json').write_text(plan_to_json(over_ros.plan))
    assert (tmp_path / 'ros.json').read_bytes() == (tmp_path / 'local.json').read_bytes()


def test_robust_validation_over_ros_gives_the_in_process_plan(
    client: tuple[SpinningNode, list[Any]], tmp_path: Path
) -> None:
    scene = load_reference_scene('100000')
    options = M4MOptions(budget=120.0, seed=0, robust_worlds=2)
    ports, validation = default_ports(scene, options)
    assert validation.robustness is not None
    with validation:
        local = plan_m4m(scene, ports, options)
    assert local.succeeded, local.message

    worlds, robustness = robustness_for(scene, options.uncertainty, 0, 2, 1.0)
    ports, unused = default_ports(scene, options)
    unused.close()
    with ThreadPoolExecutor(4) as executor:
        node, clients = client
        remote = Remote(node.node, Progress(), margin=10.0, discovery=30.0)
        pool = ValidatorNodePool(remote, scene, clients, 120.0, executor, worlds)
        over_ros = plan_m4m(
            scene,
            dataclasses.replace(
                ports, push_validation=PushValidation(pool, 'first', robustness=robustness)
            ),
            options,
        )
    assert over_ros.succeeded, over_ros.message
    # Each push and the final plan went to the two perturbed worlds as well.
    assert over_ros.stats.pushes_simulated > 2 * sum(
        1 for s in over_ros.plan.steps if s.kind is StepKind.PUSH
    )
    assert plan_to_json(over_ros.plan) == plan_to_json(local.plan)


def _pushes(scene: Scene, q: np.ndarray, count: int) -> list[PushCandidate]:
    """7 cm pushes (deeper into the shelf, else sideways) of the first movables that have one."""
    ports, validation = default_ports(scene, M4MOptions())
    validation.close()
    rng = np.random.default_rng(0)
    found: list[PushCandidate] = []
    for obj in scene.movables:
        x, y, _ = obj.pose.position
        for dx, dy in ((0.01, 0.0), (0.0, 0.01), (0.0, -0.01)):
            path = [(x + dx * k, y + dy * k) for k in range(8)]
            planned = ports.push_planner.plan_push(scene, obj.id, path, q, rng, Deadline(30))
            if planned.candidate is not None:
                found.append(planned.candidate)
                break
        if len(found) == count:
            return found
    pytest.fail(f'only {len(found)} of {count} pushes found on {scene.name}')


def test_a_batch_side_by_side_after_a_committed_push_gets_the_in_process_outcomes(
    client: tuple[SpinningNode, list[Any]],
) -> None:
    scene = load_reference_scene('100000')
    poses = {o.id: o.pose for o in scene.objects if o.kind is not ObjectKind.SHELF}
    with PushValidation(ProcessSimulatorPool(lambda: Validator(scene)), 'closest') as local:
        (first,) = _pushes(scene, np.asarray(HOME_ARM_POSITIONS), 1)
        committed = local.validate([first], (), poses, Deadline(120))
        assert committed.outcome is not None, committed.describe()
        step = PlanStep(StepKind.PUSH, first.trajectory, object_id=first.object_id)
        after = scene.with_poses(dict(committed.outcome.poses))
        later = _pushes(after, first.final_configuration, 2)
        now = {o.id: o.pose for o in after.objects if o.kind is not ObjectKind.SHELF}
        expected = local.validate(later, [step], now, Deadline(120))
        expected_plan = local.simulate([step], Deadline(120))

    with ThreadPoolExecutor(4) as executor:
        pool = _node_pool(client, scene, executor)
        over_ros = PushValidation(pool, 'closest')
        first_over_ros = over_ros.validate([first], (), poses, Deadline(120))
        result = over_ros.validate(later, [step], now, Deadline(120))
        plan = over_ros.simulate([step], Deadline(120))
    # 'closest' needs every outcome, so both candidates went out, one to each instance.
    assert all(count > 0 for count in pool.answered.values()), pool.answered
    assert first_over_ros.chosen == committed.chosen
    assert first_over_ros.outcome is not None
    assert first_over_ros.outcome.poses == committed.outcome.poses
    assert result.chosen == expected.chosen
    assert sorted(result.outcomes) == sorted(expected.outcomes) == [0, 1]
    for index, outcome in expected.outcomes.items():
        assert result.outcomes[index].status is outcome.status
        assert result.outcomes[index].poses == outcome.poses
        assert result.outcomes[index].displacement == outcome.displacement
    assert expected_plan is not None and plan is not None
    assert plan.final_poses == expected_plan.final_poses
    assert plan.violations == expected_plan.violations
