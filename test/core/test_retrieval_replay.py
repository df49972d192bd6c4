"""Level-0 retrievals replayed in the PyBullet validator: the OoI comes out, nothing violated.

The planner's collision model and the simulator are independent: the validator drives the real
URDF with velocity control, opens the fingers at ``grasp_index``, closes them at the next point
and attaches the OoI only if it is at the grasp frame, and flags every contact with the other
immovables and the shelf, and any touch of the OoI before the gripper opens.
"""

from __future__ import annotations

import numpy as np
import pytest

from m4m_core.deadline import Deadline
from m4m_core.plan.model import Plan, PlanStep, StepKind
from m4m_core.planning.retrieval import RetrievalPlannerImpl
from m4m_core.robot.kinematics import default_arm
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.library import load_reference_scene
from m4m_core.scene.shelf import FLOOR_TOP_Z, INTERIOR_MIN
from m4m_core.sim.report import SimulationStatus
from m4m_core.sim.validator import Validator
from m4m_core.wiring import ArmCollisionWorld, NumericIK

pytestmark = pytest.mark.slow


@pytest.mark.parametrize('scene_id', ['000000', '000001', '000003'])
def test_planned_retrieval_succeeds_in_simulation(scene_id: str) -> None:
    scene = load_reference_scene(scene_id)
    planner = RetrievalPlannerImpl(default_arm(), NumericIK(), ArmCollisionWorld())
    result = planner.plan_retrieval(
        scene,
        frozenset(o.id for o in scene.immovables),
        np.asarray(HOME_ARM_POSITIONS),
        Deadline(30.0),
        np.random.default_rng(int(scene_id)),
    )
    assert result.succeeded, result.message
    assert result.trajectory is not None
    step = PlanStep(StepKind.RETRIEVE, result.trajectory, grasp_index=result.grasp_index)
    with Validator(scene) as validator:
        report = validator.simulate_plan(Plan(scene_id, (step,)))
    assert report.violations == (), [v.to_dict() for v in report.violations]
    assert report.status is SimulationStatus.OK and report.retrieved
    final = report.final_poses[scene.ooi_id]
    # Carried out in front of the shelf and still held (well above the shelf floor).
    assert final.position[0] < INTERIOR_MIN[0] - 0.05
    assert final.position[2] > FLOOR_TOP_Z
    # The other objects stayed where they were.
    for obstacle in scene.obstacles:
        moved = np.subtract(report.final_poses[obstacle.id].position, obstacle.pose.position)
        assert np.linalg.norm(moved) < 1e-3
