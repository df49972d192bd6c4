"""Options of the retrieval planner (`m4m_core.planning.retrieval.RetrievalPlannerImpl`).

PlanRetrieval of the paper's Algorithm 1; the defaults follow docs/reference.md §3.3-3.5.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from m4m_core.options import bound, check_options
from m4m_core.planning.cartesian import CartesianOptions
from m4m_core.planning.grasp_options import GraspOptions
from m4m_core.planning.joint_planner import JointPlannerOptions
from m4m_core.planning.level_planner import LevelPlannerOptions
from m4m_core.planning.trajectory import TimingOptions
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS


@dataclass(frozen=True, slots=True)
class RetrievalOptions:
    """Options of `RetrievalPlannerImpl`.

    Attributes:
        grasp: grasp sampling options.
        joint_planner: RRT-Connect options (approach and return home).
        cartesian: step sizes and tolerances of the straight retreat.
        timing: time profiling of the output trajectory.
        transit_speed_fraction: fraction of the joint velocity limits the two transits are
            timed at, in (0, 1]: the approach (from the start to the pre-grasp) and the return
            home from in front of the shelf (`return_home`). Both are planned clear of the
            obstacles the call is given, so they run faster than the move in, the grasp, the
            lift and the extraction, which are timed by `timing` (10 %, the reference's single
            speed), as the push planner's approach does (`PushOptions.approach_speed_fraction`).
        max_grasps: grasp candidates tried before giving up (>= 1; reference 20 retries).
        approach_iterations: RRT-Connect iterations of each approach search (>= 1; the
            staging search and the direct one each get this many). The reference limited the
            search time (2 s); an iteration limit keeps the result a function of the scene and
            the seed only.
        home_iterations: RRT-Connect iterations of each return-home search (>= 1; the
            reference limited it to 4 s). A tall held box leaves few free states (level-0
            problem 000033: a 31 cm box, about 6 mm of room above and below it in the shelf),
            and 600 iterations found no path with any of its 20 grasps; 1200 find one.
        reuse_grasps: compute the grasp kinematics (IK solutions and straight moves) of an OoI
            placement once per planner and reuse them in later calls, from a generator seeded
            by `grasp_seed` (`m4m_core.planning.grasp_memo.GraspMemo`); the collision tests still
            run per call, and each call starts at a height drawn from its own generator. The
            memo only stores functions of the OoI placement, so results never depend on
            earlier calls. False (default) samples fresh grasps from each call's generator
            (the reference).
        grasp_seed: seed of the reused grasp kinematics (>= 0).
        ooi_exempt_radius: joint-space distance (Euclidean, rad) from the pre-grasp state
            within which the approach may touch the OoI (>= 0; the reference removed the OoI
            from the whole approach, but the executor flags any touch before the gripper
            opens, so the default is 0).
        finger_opening: finger angle the executor opens the gripper to, rad, in (0, 0.548]
            (the validator: 0.5 rad/s for 1 s).
        open_finger_padding: clearance required of the open gripper (its opening state and
            its move in to the grasp), metres, in [0, 0.2]. The finger boxes already cover the
            finger meshes' extents (docs/reference.md §9.3), and the fingers are open only
            for the grasp; with the motions' 5 mm (`ArmCollisionWorld.padding`) level-0 problem
            000087 has no grasp.
        retreat_clearance: the held object's front-most point must end this far in front of
            the shelf's open face (x < 0.48 m - clearance), metres (>= 0).
        extraction_clearance: the held object's centre must end this far in front of the
            shelf's open face, metres (>= 0): the validator's ``retrieval_clearance`` (5 cm)
            plus 1 cm for how the held object settles.
        staging_clearance: the approach's staging state has the grasp frame this far in
            front of the shelf's open face, metres (>= 0).
        return_home: after the retreat, plan back to `home`, where the held object is free
            and out of the shelf (as after the retreat); elsewhere the retrieval ends where
            the retreat does.
        level_extraction: when no grasp has a free straight retreat, plan the carried path
            from the lift state to `home` in joint space, keeping the held object level
            (`m4m_core.planning.level_planner`), for the grasps where `home` holds the object
            free and out of the shelf, in the order they were tried: the reference's
            extraction (docs/reference.md §3.5: roll and pitch within 5°, yaw free). A
            straight retreat is preferred because it sweeps less of the shelf (a smaller NGR),
            and a grasp with a straight retreat that only movable objects stop is left to the
            pushes that clear them. False keeps to the straight retreat.
        level: the level extraction's tolerance and steps.
        level_iterations: samples of each level extraction search (>= 1).
        home: the home arm state in rad (reference ``problem.yaml``).
    """

    grasp: GraspOptions = field(default_factory=GraspOptions)
    joint_planner: JointPlannerOptions = field(default_factory=JointPlannerOptions)
    cartesian: CartesianOptions = field(default_factory=CartesianOptions)
    timing: TimingOptions = field(default_factory=TimingOptions)
    transit_speed_fraction: float = field(
        default=0.3, metadata=bound(min=0.0, max=1.0, min_exclusive=True)
    )
    max_grasps: int = field(default=20, metadata=bound(min=1))
    approach_iterations: int = field(default=300, metadata=bound(min=1))
    home_iterations: int = field(default=1200, metadata=bound(min=1))
    reuse_grasps: bool = False
    grasp_seed: int = field(default=0, metadata=bound(min=0))
    ooi_exempt_radius: float = field(default=0.0, metadata=bound(unit='rad', min=0.0))
    finger_opening: float = field(
        default=0.5, metadata=bound(unit='rad', min=0.0, max=0.548, min_exclusive=True)
    )
    open_finger_padding: float = field(default=0.0, metadata=bound(unit='m', min=0.0, max=0.2))
    retreat_clearance: float = field(default=0.03, metadata=bound(unit='m', min=0.0))
    extraction_clearance: float = field(default=0.06, metadata=bound(unit='m', min=0.0))
    staging_clearance: float = field(default=0.08, metadata=bound(unit='m', min=0.0))
    return_home: bool = True
    level_extraction: bool = True
    level: LevelPlannerOptions = field(default_factory=LevelPlannerOptions)
    level_iterations: int = field(default=300, metadata=bound(min=1))
    home: tuple[float, ...] = field(
        default=HOME_ARM_POSITIONS, metadata=bound(unit='rad', length=7)
    )

    def __post_init__(self) -> None:
        check_options(self)
