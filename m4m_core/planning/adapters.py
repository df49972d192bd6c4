"""Bindings of the planning ports to the project's kinematics, IK and arm collision checkers.

`NumericIK` adapts `m4m_core.robot.ik.IKSolver` to the `IKSolver` port; `ArmCollisionWorld`
builds `m4m_core.collision.arm` checkers (exact FCL primitives, or the conservative sphere
model) per obstacle set and held object, and caches them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from m4m_core.collision.arm import (
    ArmCollisionOptions,
    ArmSphereModel,
    AttachedObject,
    ExactArmChecker,
)
from m4m_core.geometry import Pose
from m4m_core.options import bound, check_options
from m4m_core.planning.ports import ArmCollisionChecker, Attachment
from m4m_core.robot.ik import IKSolver as NumericIKSolver
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.scene.model import Scene

FloatArray = NDArray[np.float64]
CheckerKind = Literal['exact', 'sphere']


class NumericIK:
    """The `IKSolver` port over `m4m_core.robot.ik.IKSolver`.

    Args:
        solver: the numeric solver (default: the project's PR2 with default options).
    """

    def __init__(self, solver: NumericIKSolver | None = None) -> None:
        self.solver = solver if solver is not None else NumericIKSolver()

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

        Makes this a `m4m_core.planning.grasps.BatchIKSolver`; the results are those of
        `solutions` target by target, every target with the seed ``seed_q``.
        """
        seeds = [seed_q] * len(targets)
        results = self.solver.solve_many(targets, rngs, frame, seeds, max_solutions)
        return [[np.asarray(s.positions, dtype=np.float64) for s in r.solutions] for r in results]


@dataclass(frozen=True, slots=True)
class ArmCollisionWorld:
    """The `CollisionWorld` port over the arm checkers of `m4m_core.collision.arm`.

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
            held = AttachedObject(attached.object, attached.frame_to_object)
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
