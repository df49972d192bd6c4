"""The project's concrete planners, kinematics, collision checkers and simulator on the ports.

The planners (`m4m_core.planning`, `m4m_core.baselines`) depend only on ports; this module is
where the PR2's kinematics (`m4m_core.robot.kinematics.default_arm`), the numeric IK, the arm
collision checkers and the PyBullet validator (`m4m_core.sim.validator.Validator`) are chosen
for `m4m plan`, the benchmark and the ROS nodes.
"""

from __future__ import annotations

import functools

from m4m_core.planning.adapters import ArmCollisionWorld, NumericIK
from m4m_core.planning.joint_planner import JointPlanner, JointSpace
from m4m_core.planning.m4m.loop import plan_m4m
from m4m_core.planning.m4m.options import M4MOptions
from m4m_core.planning.m4m.ports import M4MPorts
from m4m_core.planning.m4m.results import M4MResult
from m4m_core.planning.m4m.stages import (
    CbsRearrangement,
    NgrFromRetrieval,
    ReseededPushPlanner,
    ReseededRetrieval,
)
from m4m_core.planning.push import FclObjectCollision, PushPlanner, PushPorts
from m4m_core.planning.push_validation import PushValidation
from m4m_core.planning.retrieval import RetrievalPlannerImpl
from m4m_core.robot.ik import IKOptions, IKSolver
from m4m_core.robot.kinematics import default_arm
from m4m_core.scene.model import Scene
from m4m_core.sim.validator import ExecutionOptions, Validator

PUSH_IK_RESTARTS = 32
"""IK restarts per push-start orientation of the project's push planner."""


def default_push_ports(ik_restarts: int = PUSH_IK_RESTARTS) -> PushPorts:
    """The project's PlanPush ports (`m4m plan` and the arm_planner node).

    The arm is checked with its fingers at the validator's push opening
    (`ExecutionOptions.push_finger_position`, 0.2 rad): planned with closed fingers, pushes
    passed the planner's checks while the opened fingers touched an immovable in simulation.

    Args:
        ik_restarts: IK restarts per push-start orientation (>= 1).
    """
    kinematics = default_arm()
    return PushPorts(
        kinematics,
        NumericIK(IKSolver(kinematics, IKOptions(restarts=ik_restarts))),
        ArmCollisionWorld(finger_angle=ExecutionOptions().push_finger_position),
        FclObjectCollision(),
        JointPlanner(JointSpace.pr2_right_arm()),
        closed_world=ArmCollisionWorld(),
    )


def default_ports(scene: Scene, options: M4MOptions) -> tuple[M4MPorts, PushValidation]:
    """The project's planners bound to the ports, for one scene.

    Retrieval and push planning get a generator per call (`stage_seed`), as over ROS.

    Returns:
        The ports, and the push validation (close it when done: it may hold a process pool).
    """
    kinematics = default_arm()
    retrieval = RetrievalPlannerImpl(kinematics, NumericIK(), ArmCollisionWorld())
    validation = PushValidation(
        functools.partial(Validator, scene), options.workers, options.selection
    )
    ports = M4MPorts(
        retrieval=ReseededRetrieval(retrieval),
        ngr=NgrFromRetrieval(kinematics),
        mapf=CbsRearrangement(),
        push_planner=ReseededPushPlanner(PushPlanner(default_push_ports(), options.push)),
        push_validation=validation,
    )
    return ports, validation


def plan_scene(scene: Scene, options: M4MOptions | None = None) -> M4MResult:
    """Plan with M4M or M4M-hat using the project's planners (`default_ports`)."""
    options = options or M4MOptions()
    ports, validation = default_ports(scene, options)
    with validation:
        return plan_m4m(scene, ports, options)
