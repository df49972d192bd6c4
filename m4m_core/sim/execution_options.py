"""How plans are executed in simulation (`ExecutionOptions`).

Arm and finger motors, settling, the success tests and the physics settings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from m4m_core.options import bound, check_options
from m4m_core.sim.world import (
    DEFAULT_SOLVER_ITERATIONS,
    DEFAULT_SOLVER_RESIDUAL_THRESHOLD,
    MAX_SOLVER_ITERATIONS,
    MAX_SOLVER_RESIDUAL_THRESHOLD,
    STEPS_PER_SECOND,
)


@dataclass(frozen=True, slots=True)
class ExecutionOptions:
    """How trajectories are executed (docs/reference.md §2.3, §12.5).

    Attributes:
        settle_duration: settling time after each trajectory, seconds, in [0, 60]; default 2.
        arm_max_force: largest torque of each arm joint motor, N m, > 0; default 1e5 (PyBullet's
            default, which the reference used: the arm follows its trajectory regardless of
            what it pushes).
        push_finger_position: finger joint angle during pushes, radians, in [0, 0.548].
        finger_speed: finger opening/closing speed during the grasp, rad/s, > 0; default 0.5.
        finger_motion_duration: duration of the opening and of the closing, seconds, > 0.
        finger_max_force: largest torque of each finger motor, N m, > 0; default 10 (finite, so
            closing fingers squeeze the OoI instead of crushing through it).
        grasp_tolerance: the grasp succeeds if the grasp frame is within this distance of the
            OoI's surface (or inside it) after closing, metres, >= 0; default 0.03.
        continuity_tolerance: largest per-joint gap between the arm's state and the first
            waypoint of a trajectory, radians, >= 0; default 2°. A run whose last step is a
            push without other violations also checks the settled arm against that push's
            last waypoint, where the plan's next trajectory will start
            (DISCONTINUOUS_TRAJECTORY).
        retrieval_clearance: the OoI counts as retrieved when its centre ends at least this far
            in front of the shelf opening (x < 0.48 m - clearance), metres, >= 0; default 0.05.
        min_push_displacement: a candidate push is valid only if the pushed object's centre
            moved more than this, metres, >= 0; default 0.01 (docs/reference.md §2.5).
        solver_iterations: PyBullet constraint-solver iterations per physics step, in
            [1, 1000]; default 50 (PyBullet's default, which the reference used). Fewer are
            faster (20: about 1.5x) but change the physics, so rollouts and their violations
            differ from the reference's (`SimWorld`).
        sleeping: let objects that have rested for 2 s fall asleep until touched, so the
            solver skips their contacts; default False (PyBullet's default, the reference's
            physics). Faster, but changes the physics (`SimWorld`).
        solver_residual_threshold: the solver stops iterating once its residual is below
            this, in (0, 1]; default 1e-7 (PyBullet's default, the reference's physics).
            Larger values are faster but change the physics (`SimWorld`).
        maximal_coordinates: simulate the ground and the scene's objects as rigid bodies
            (PyBullet's maximal coordinates) rather than one-body multibodies; default True
            (ours: a level-3 step at rest is about 1.7x faster). False gives the reference's
            physics (PyBullet's default for created bodies), with other rollouts
            (`m4m_core.sim.world`).
        fast_forward: jump over quiescent stretches instead of simulating them step by step
            (`m4m_core.sim.fast_forward`, our addition; the reference steps through them);
            default True.
        fast_forward_clearance: smallest distance the arm and the held object keep from every
            other body during a jumped stretch, metres, > 0; default 0.02 (PyBullet creates
            contact points from 0.02 m on).
        rest_linear_speed: objects count as at rest below this speed, m/s, > 0; default 1e-3
            (resting objects creep at about 5e-5 m/s).
        rest_angular_speed: objects count as at rest below this angular speed, rad/s, > 0;
            default 1e-2 (resting objects: about 1e-3 rad/s).
        rest_duration: how long every object must have rested before a jump, seconds, in
            [1/240, 60] (at least one physics step); default 0.25.
    """

    settle_duration: float = field(default=2.0, metadata=bound(unit='s', min=0.0, max=60.0))
    arm_max_force: float = field(
        default=1e5, metadata=bound(unit='N m', min=0.0, min_exclusive=True)
    )
    push_finger_position: float = field(
        default=0.2, metadata=bound(unit='rad', min=0.0, max=0.548)
    )
    finger_speed: float = field(
        default=0.5, metadata=bound(unit='rad/s', min=0.0, min_exclusive=True)
    )
    finger_motion_duration: float = field(
        default=1.0, metadata=bound(unit='s', min=0.0, min_exclusive=True)
    )
    finger_max_force: float = field(
        default=10.0, metadata=bound(unit='N m', min=0.0, min_exclusive=True)
    )
    grasp_tolerance: float = field(default=0.03, metadata=bound(unit='m', min=0.0))
    continuity_tolerance: float = field(
        default=math.radians(2.0), metadata=bound(unit='rad', min=0.0)
    )
    retrieval_clearance: float = field(default=0.05, metadata=bound(unit='m', min=0.0))
    min_push_displacement: float = field(default=0.01, metadata=bound(unit='m', min=0.0))
    solver_iterations: int = field(
        default=DEFAULT_SOLVER_ITERATIONS, metadata=bound(min=1, max=MAX_SOLVER_ITERATIONS)
    )
    sleeping: bool = False
    solver_residual_threshold: float = field(
        default=DEFAULT_SOLVER_RESIDUAL_THRESHOLD,
        metadata=bound(min=0.0, max=MAX_SOLVER_RESIDUAL_THRESHOLD, min_exclusive=True),
    )
    maximal_coordinates: bool = True
    fast_forward: bool = True
    fast_forward_clearance: float = field(
        default=0.02, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    rest_linear_speed: float = field(
        default=1e-3, metadata=bound(unit='m/s', min=0.0, min_exclusive=True)
    )
    rest_angular_speed: float = field(
        default=1e-2, metadata=bound(unit='rad/s', min=0.0, min_exclusive=True)
    )
    rest_duration: float = field(
        default=0.25, metadata=bound(unit='s', min=1.0 / STEPS_PER_SECOND, max=60.0)
    )

    def __post_init__(self) -> None:
        check_options(self)

    @property
    def settle_steps(self) -> int:
        """Number of physics steps of the settle."""
        return round(self.settle_duration * STEPS_PER_SECOND)

    @property
    def rest_steps(self) -> int:
        """Physics steps every object must have rested before a jump (`fast_forward`)."""
        return max(1, round(self.rest_duration * STEPS_PER_SECOND))

    @property
    def finger_steps(self) -> int:
        """Number of physics steps of the gripper opening (and of the closing)."""
        return max(1, round(self.finger_motion_duration * STEPS_PER_SECOND))
