"""The planner node's push validation judges a push after committed ones as in-process does.

Both replay the committed pushes before the candidate and take that replay's outcome (the node
in its own validator, `RemoteValidation`; in-process `PushValidation`), so the node's plans
stay those of `m4m plan`. The pushes are real: planned by the project's push planner on
reference scene 100000, the first committed by in-process push validation.
"""

from __future__ import annotations

import types
from concurrent.futures import ThreadPoolExecutor
from functools import partial

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from m4m_core.deadline import Deadline
from m4m_core.plan.model import PlanStep, StepKind
from m4m_core.planning.m4m import M4MOptions, default_ports
from m4m_core.planning.push import PushCandidate
from m4m_core.planning.push_validation import MIN_DISPLACEMENT, PushValidation
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.model import ObjectKind, Scene
from m4m_core.sim.validator import Validator
from m4m_ros.nodes.planner import Progress, RemoteValidation


def _candidates(scene: Scene, q: np.ndarray, count: int) -> list[PushCandidate]:
    """7 cm pushes (deeper into the shelf, else sideways) of the first movables that have one."""
    ports, _ = default_ports(scene, M4MOptions())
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


def test_a_push_after_a_committed_one_is_judged_by_its_replay_as_in_process() -> None:
    scene = load_reference_scene('100000')
    factory = partial(Validator, scene)
    poses = {o.id: o.pose for o in scene.objects if o.kind is not ObjectKind.SHELF}
    with PushValidation(factory) as in_process:
        (first,) = _candidates(scene, np.asarray(HOME_ARM_POSITIONS), 1)
        committed = in_process.validate([first], (), poses, Deadline(120))
        assert committed.outcome is not None, committed.describe()
        step = PlanStep(StepKind.PUSH, first.trajectory, object_id=first.object_id)
        after = scene.with_poses(dict(committed.outcome.poses))
        later = _candidates(after, first.final_configuration, 2)
        now = {o.id: o.pose for o in after.objects if o.kind is not ObjectKind.SHELF}
        expected = in_process.validate(later, [step], now, Deadline(120))

        local = Validator(scene)
        remote = types.SimpleNamespace(progress=Progress())
        with ThreadPoolExecutor(1) as pool:
            node = RemoteValidation(
                remote,  # type: ignore[arg-type]  # a stand-in with only the progress the class reads
                scene,
                [],  # no sim_validator: a later push never needs one
                60.0,
                MIN_DISPLACEMENT,
                lambda: local,
                pool,
            )
            result = node.validate(later, [step], now, Deadline(120))
            final = node.simulate([step], Deadline(120))
        local.close()
    assert result.chosen == expected.chosen
    assert sorted(result.outcomes) == sorted(expected.outcomes)
    for index, outcome in expected.outcomes.items():
        assert result.outcomes[index].status is outcome.status
        assert result.outcomes[index].poses == outcome.poses
    # The plan of the committed push alone, simulated in the node's validator, resumes after
    # the push its replays began with, and ends where in-process validation left the objects.
    assert final is not None and final.resumed_time > 0
    assert final.final_poses == committed.outcome.poses
