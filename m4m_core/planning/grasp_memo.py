"""The grasp kinematics of an OoI placement, computed once and reused (`GraspMemo`).

Used by `m4m_core.planning.grasps.sample_grasps`, and across calls with
`RetrievalOptions.reuse_grasps`: a height sample's poses and IK solutions, and the straight
moves from a solution, depend only on the OoI placement, the options and the memo's seed, so a
memo changes how fast grasps are sampled, never which. Joint states are in radians.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from m4m_core.geometry import Pose
from m4m_core.planning.cartesian import straight_line
from m4m_core.planning.grasp_depth import GraspDepth
from m4m_core.planning.grasp_options import GraspOptions
from m4m_core.planning.grasp_poses import height_sample_poses
from m4m_core.planning.gripper_gate import GripperGate
from m4m_core.planning.joint_planner import JointSpace
from m4m_core.planning.ports import BatchIKSolver, ForwardKinematics, InverseKinematics
from m4m_core.robot.pr2 import GRASP_FRAME
from m4m_core.scene.model import Scene

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class HeightSample:
    """The kinematics of one grasp-height sample: poses and IK solutions, no collision test."""

    yaw: float
    poses: tuple[Pose, Pose, Pose]
    solutions: tuple[FloatArray, ...]


class GraspMemo:
    """Grasp kinematics per OoI placement, computed once and reused across calls.

    The poses and IK solutions of height sample ``k`` at yaw offset ``j`` come from a generator
    seeded with ``(seed, j, k)``, and the straight moves from a solution are deterministic, so
    everything stored is a function of the OoI placement (object, pose, scene pre-grasp), the
    options and `seed`: a memo changes how fast `sample_grasps` is, never what it yields. The
    collision tests (which depend on the other objects) are not stored.

    The straight moves of a solution are computed when first needed (the lift only for a
    solution whose move in passed its tests).

    Each yaw has a pool of ``pool_factor`` times its number of height samples; a call of
    `sample_grasps` tries a run of consecutive samples of the pool (cyclically) starting at one
    drawn from its generator, so calls differ in the grasps they try while sharing most of the
    kinematics.

    Args:
        seed: seed of the grasp samples (>= 0).
        pool_factor: size of each yaw's pool of height samples, in calls' worth (>= 1).
        max_entries: stored height samples before the memo is emptied (>= 1).
    """

    def __init__(self, seed: int, pool_factor: int = 4, max_entries: int = 4096) -> None:
        if seed < 0 or pool_factor < 1 or max_entries < 1:
            msg = (
                'need seed >= 0, pool_factor >= 1 and max_entries >= 1, got '
                f'{seed}, {pool_factor} and {max_entries}'
            )
            raise ValueError(msg)
        self.seed = seed
        self.pool_factor = pool_factor
        self.max_entries = max_entries
        self._heights: dict[tuple[object, ...], HeightSample | None] = {}
        """Height samples by key; None for one without a grasp pose (`height_sample_poses`)."""
        self._moves: dict[tuple[object, ...], FloatArray | None] = {}

    def _room(self) -> None:
        if len(self._heights) >= self.max_entries:
            self._heights.clear()
            self._moves.clear()

    def height_samples(
        self,
        scene: Scene,
        ik: InverseKinematics,
        options: GraspOptions,
        space: JointSpace,
        offset_index: int,
        height_indices: Sequence[int],
        lift: float,
        depth: GraspDepth | None = None,
        gate: GripperGate | None = None,
    ) -> list[tuple[tuple[object, ...], HeightSample]]:
        """The (key, kinematics) of some height samples of one yaw, computed on first use.

        `depth` sets how far past the OoI centre each grasp goes (`GraspOptions.beyond_centre`
        without it).

        The missing ones are solved together if `ik` is a `BatchIKSolver`. Those that `gate`
        blocks (`m4m_core.planning.gripper_gate`: the obstacles of this call leave them no
        grasp) are not solved, nor stored, and are left out.
        """
        keys = [
            (
                scene.ooi,
                scene.immovables,
                scene.pregrasp,
                options,
                offset_index,
                height,
                lift,
                depth,
            )
            for height in height_indices
        ]
        missing = [
            (key, k)
            for key, k in zip(keys, height_indices, strict=True)
            if key not in self._heights
        ]
        if missing:
            self._room()
            rngs = [np.random.default_rng([self.seed, offset_index, k]) for _, k in missing]
            yaw_offset = options.yaw_offsets[offset_index]
            drawn = [
                height_sample_poses(scene, options, rng, yaw_offset, lift, depth) for rng in rngs
            ]
            posed = [(k, g) for k, g in enumerate(drawn) if g is not None]
            gated: set[int] = set()
            if gate is not None and posed:
                blocked = gate([poses[0] for _, (_, poses) in posed])
                gated = {k for (k, _), hit in zip(posed, blocked.tolist(), strict=True) if hit}
                posed = [(k, g) for k, g in posed if k not in gated]
            targets = [poses[0] for _, (_, poses) in posed]
            solve_rngs = [rngs[k] for k, _ in posed]
            if isinstance(ik, BatchIKSolver):
                solved = ik.solutions_many(targets, GRASP_FRAME, solve_rngs, options.ik_solutions)
            else:
                solved = [
                    ik.solutions(target, GRASP_FRAME, rng, None, options.ik_solutions)
                    for target, rng in zip(targets, solve_rngs, strict=True)
                ]
            found: dict[int, Sequence[FloatArray]] = {
                k: sols for (k, _), sols in zip(posed, solved, strict=True)
            }
            for k, ((key, _), geometry) in enumerate(zip(missing, drawn, strict=True)):
                if k in gated:
                    continue
                if geometry is None:
                    self._heights[key] = None
                    continue
                yaw, poses = geometry
                within = [np.asarray(q, dtype=np.float64) for q in found[k]]
                self._heights[key] = HeightSample(
                    yaw, poses, tuple(q for q in within if space.within_limits(q))
                )
        stored = [(key, self._heights.get(key)) for key in keys]
        return [(key, sample) for key, sample in stored if sample is not None]

    def move(
        self,
        key: tuple[object, ...],
        index: int,
        to_lift: bool,
        sample: HeightSample,
        kinematics: ForwardKinematics,
        space: JointSpace,
        options: GraspOptions,
    ) -> FloatArray | None:
        """A straight move of solution `index` of the height sample stored under `key`.

        Returns:
            (N, 7) states from the grasp state to the pre-grasp (`to_lift` False) or to the
            lifted pose (`to_lift` True), in rad; None if the move is kinematically impossible.
        """
        move_key = (key, index, to_lift)
        if move_key not in self._moves:
            _, pregrasp, lifted = sample.poses
            path = straight_line(
                kinematics,
                sample.solutions[index],
                (lifted if to_lift else pregrasp).matrix(),
                GRASP_FRAME,
                space,
                options.cartesian,
            )
            self._moves[move_key] = path.states if path.reached else None
        return self._moves[move_key]
