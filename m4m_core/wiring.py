"""The project's concrete planners, kinematics, collision checkers and simulator on the ports.

The planners (`m4m_core.planning`, `m4m_core.baselines`) depend only on ports; this module is
where the PR2's kinematics (`m4m_core.robot.kinematics.default_arm`), the numeric IK, the arm
collision checkers and the PyBullet validator (`m4m_core.sim.validator.Validator`) are chosen
for `m4m plan`, the benchmark and the ROS nodes.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.arm_exact import ExactArmChecker
from m4m_core.collision.arm_spheres import ArmSphereModel
from m4m_core.collision.arm_world import ArmCollisionOptions, Attachment
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.planning.ports import ArmCollisionChecker
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.sim.execution_options import ExecutionOptions
from m4m_core.sim.validator import Validator

if TYPE_CHECKING:
    from m4m_core.baselines.dogar import DogarOptions, DogarPorts
    from m4m_core.baselines.ompl_mamo_types import OmplMamoPorts
    from m4m_core.baselines.selsim import SelSimOptions, SelSimPorts
    from m4m_core.planning.m4m.ports import RetrievalPort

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
from m4m_core.planning.push import PushPlanner
from m4m_core.planning.push_ports import FclObjectCollision, PushPorts
from m4m_core.planning.push_validation import PushValidation
from m4m_core.planning.retrieval import RetrievalPlannerImpl
from m4m_core.planning.retrieval_options import RetrievalOptions
from m4m_core.planning.robustness import robustness_for
from m4m_core.planning.simulator_pool import ProcessSimulatorPool
from m4m_core.robot.ik import IKOptions, IKSolver
from m4m_core.robot.kinematics import default_arm
from m4m_core.scene.model import Scene

FloatArray = NDArray[np.float64]
CheckerKind = Literal['exact', 'sphere']


class NumericIK:
    """The `InverseKinematics` port over `m4m_core.robot.ik.IKSolver`.

    Args:
        solver: the numeric solver (default: the project's PR2 with default options).
    """

    def __init__(self, solver: IKSolver | None = None) -> None:
        self.solver = solver if solver is not None else IKSolver()

    @property
    def pose_tolerance(self) -> tuple[float, float]:
        """(position m, orientation rad) by which a solution's frame may miss its target.

        Makes this a `m4m_core.planning.ports.TolerantIK`; the solutions are for the torso
        of the solver's options (the project's `TORSO_POSITION`, as the arm checkers').
        """
        options = self.solver.options
        return options.position_tolerance, options.orientation_tolerance

    def solutions(
        self,
        target: Pose,
        frame: str,
        rng: np.random.Generator,
        seed_q: FloatArray | None,
        max_solutions: int,
    ) -> Sequence[FloatArray]:
        """Up to `max_solutions` configurations (rad) placing `frame` at `target`."""
        result = self.solver.solve(target, rng, frame, seed_q, max_solutions)
        return [np.asarray(s.positions, dtype=np.float64) for s in result.solutions]

    def solutions_many(
        self,
        targets: Sequence[Pose],
        frame: str,
        rngs: Sequence[np.random.Generator],
        max_solutions: int,
        seed_q: FloatArray | None = None,
    ) -> list[Sequence[FloatArray]]:
        """`solutions` for each target (its own generator), solved together (`solve_many`).

        Makes this a `m4m_core.planning.ports.BatchIKSolver`; the results are those of
        `solutions` target by target, every target with the seed ``seed_q``.
        """
        seeds = [seed_q] * len(targets)
        results = self.solver.solve_many(targets, rngs, frame, seeds, max_solutions)
        return [[np.asarray(s.positions, dtype=np.float64) for s in r.solutions] for r in results]


@dataclass(frozen=True, slots=True)
class ArmCollisionWorld:
    """The `CollisionWorld` port over the exact and sphere arm checkers (`m4m_core.collision`).

    Attributes:
        kind: 'exact' (FCL on the URDF primitives) or 'sphere' (the conservative sphere model).
        padding: clearance in metres required between the arm (and held object) and obstacles,
            in [0, 0.2].
        virtual_table: keep the arm above the virtual table in front of the shelf.
        finger_angle: opening of the gripper fingers the checkers model, rad, in [0, 0.548]
            (0 = closed; the validator opens the fingers to 0.5 rad for the grasp).
    """

    kind: CheckerKind = 'exact'
    padding: float = field(default=0.005, metadata=bound(unit='m', min=0.0, max=0.2))
    virtual_table: bool = True
    finger_angle: float = field(default=0.0, metadata=bound(unit='rad', min=0.0, max=0.548))
    _cache: dict[tuple[object, ...], ArmCollisionChecker] = field(
        default_factory=dict, init=False, repr=False, compare=False, hash=False
    )

    def __post_init__(self) -> None:
        check_options(self)

    def with_finger_angle(self, angle: float, padding: float) -> ArmCollisionWorld:
        """This world with the fingers opened to `angle` rad and `padding` m of clearance.

        The copy has its own, empty cache.
        """
        return replace(self, finger_angle=angle, padding=padding)

    def checker(
        self, scene: Scene, obstacle_ids: frozenset[int], attached: Attachment | None
    ) -> ArmCollisionChecker:
        """A checker of the arm (and `attached`) against the shelf and `obstacle_ids`."""
        key = (scene, obstacle_ids, attached)
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        if len(self._cache) > 64:
            self._cache.clear()
        ids = frozenset(o.id for o in scene.shelf_parts) | obstacle_ids
        held = None
        if attached is not None:
            if attached.frame != GRASP_FRAME:
                msg = f'objects can only be attached to {GRASP_FRAME}, not {attached.frame}'
                raise ValueError(msg)
            held = attached
            ids = ids - {attached.object.id}
        options = ArmCollisionOptions(
            object_ids=ids,
            padding=self.padding,
            virtual_table=self.virtual_table,
            attached=held,
            finger_angle=self.finger_angle,
        )
        built: ArmCollisionChecker = (
            ExactArmChecker(scene, options)
            if self.kind == 'exact'
            else ArmSphereModel(scene, options)
        )
        self._cache[key] = built
        return built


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
    worlds, robustness = robustness_for(
        scene,
        options.uncertainty,
        options.seed,
        options.robust_worlds,
        options.robust_min_fraction,
    )
    pool = ProcessSimulatorPool(
        functools.partial(Validator, scene),
        options.workers,
        [functools.partial(Validator, world) for world in worlds],
    )
    validation = PushValidation(pool, options.selection, robustness=robustness)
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


# The baselines ---------------------------------------------------------------------------------


@contextlib.contextmanager
def dogar_ports(scene: Scene, options: DogarOptions) -> Iterator[DogarPorts]:
    """The project's planners bound to Dogar's ports, with a PyBullet validator of ``scene``.

    The validator is closed on exit.
    """
    from m4m_core.baselines.dogar import DogarPorts, RobotSweep

    m4m_ports, validation = default_ports(scene, M4MOptions(push=options.push))
    validation.close()
    with Validator(scene) as simulator:
        yield DogarPorts(
            retrieval=m4m_ports.retrieval,
            regions=RobotSweep(default_arm(), options.ngr),
            push_planner=m4m_ports.push_planner,
            simulator=simulator,
            object_collision=FclObjectCollision(),
        )


def lattice_planner(options: SelSimOptions) -> RetrievalPort:
    """The project's retrieval planner with its joint searches on SelSim's primitive lattice."""
    from m4m_core.baselines.selsim import PrimitiveLattice

    planner = RetrievalPlannerImpl(default_arm(), NumericIK(), ArmCollisionWorld())
    planner.joint_planner = PrimitiveLattice(planner.space, options.lattice)
    return planner


@contextlib.contextmanager
def selsim_ports(scene: Scene, options: SelSimOptions) -> Iterator[SelSimPorts]:
    """SelSim's ports: `lattice_planner` and a PyBullet validator of ``scene``, closed on exit."""
    from m4m_core.baselines.selsim import SelSimPorts

    with Validator(scene) as simulator:
        yield SelSimPorts(lattice_planner(options), simulator)


@contextlib.contextmanager
def ompl_mamo_ports(
    scene: Scene, *, immovable_padding: float = 0.01, movable_padding: float = 0.005
) -> Iterator[OmplMamoPorts]:
    """The project's kinematics, exact FCL checkers, retrieval planner and two validators.

    Args:
        scene: the scene the validators simulate.
        immovable_padding: clearance kept from the shelf and immovables, metres, in [0, 0.2]
            (larger than the retrieval planner's 5 mm: the velocity-controlled arm strays
            from the 1° straight segments of long sampled motions).
        movable_padding: distance below which a movable counts as touched (the motion is
            then simulated), metres, in [0, 0.2].

    The validators' PyBullet clients are closed on exit.
    """
    from m4m_core.baselines.ompl_mamo_types import OmplMamoPorts

    kinematics = default_arm()
    immovables = ArmCollisionWorld(kind='exact', padding=immovable_padding)
    movables = ArmCollisionWorld(kind='exact', padding=movable_padding)
    tails = RetrievalPlannerImpl(
        kinematics, NumericIK(), ArmCollisionWorld(), RetrievalOptions(return_home=False)
    )
    closed_fingers = ExecutionOptions(push_finger_position=0.0)
    with Validator(scene, execution=closed_fingers) as motions, Validator(scene) as plans:
        yield OmplMamoPorts(kinematics, immovables, movables, tails, motions, plans)
