"""Reference forward-kinematics values of the PR2 from the original ``pr2_description`` URDF.

The project's ``urdf/pr2.urdf`` is a simplified copy of the reference PR2 URDF (docs/reference.md
§9). To check that the simplification kept the kinematics, this module evaluates the *original*
URDF with yourdfpy (an implementation independent of `m4m_core.robot.kinematics`) at seeded
random configurations and stores the poses of the tool and grasp frames in
``m4m_core/data/pr2_reference_fk.npz``. The original URDF lives only on development machines
(``/work/shared/reference/pr2_description/pr2.urdf``), so the values are generated once and
checked in; the tests compare against the file. Regenerate with::

    python -m m4m_core.robot.reference_fk /work/shared/reference/pr2_description/pr2.urdf
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np
import yourdfpy
from numpy.typing import NDArray

from m4m_core.robot.pr2 import (
    ARM_JOINTS,
    ARM_LIMITS,
    BASE_FRAME,
    GRASP_FRAME,
    TOOL_FRAME,
    TORSO_JOINT,
    TORSO_POSITION,
)

REFERENCE_FK_SEED = 20240611
"""Seed of the configurations stored in the reference file."""

REFERENCE_FK_COUNT = 1000
"""Number of stored configurations; the first half at torso 0.1 m, the rest at random lifts."""

TORSO_RANGE = (0.0, 0.33)
"""Hard limits of the torso lift in metres (docs/reference.md §9.1)."""

FRAMES = (TOOL_FRAME, GRASP_FRAME)


def reference_fk_path() -> Path:
    """Location of the stored reference values inside the package."""
    return Path(str(resources.files('m4m_core'))) / 'data' / 'pr2_reference_fk.npz'


def sample_configurations(
    rng: np.random.Generator, count: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Random arm configurations within the hard limits and torso lifts.

    Continuous joints are drawn from [-pi, pi]. The first half of the torso values is
    `TORSO_POSITION`, the rest uniform within `TORSO_RANGE`.

    Returns:
        (count, 7) arm positions in rad and (count,) torso lifts in metres.
    """
    lower = np.array([-math.pi if lim.continuous else lim.lower for lim in ARM_LIMITS])
    upper = np.array([math.pi if lim.continuous else lim.upper for lim in ARM_LIMITS])
    q = rng.uniform(lower, upper, size=(count, len(ARM_JOINTS)))
    torso = np.full(count, TORSO_POSITION)
    half = count // 2
    torso[half:] = rng.uniform(*TORSO_RANGE, size=count - half)
    return q, torso


def reference_poses(
    urdf_path: str | Path, q: NDArray[np.float64], torso: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Poses of `FRAMES` in ``base_footprint`` computed by yourdfpy from a URDF.

    Args:
        urdf_path: the URDF to evaluate (meshes are not loaded).
        q: (N, 7) arm positions in rad, `ARM_JOINTS` order.
        torso: (N,) torso lifts in metres.

    Returns:
        (N, 2, 4, 4): per configuration, the tool frame then the grasp frame.
    """
    robot = yourdfpy.URDF.load(
        str(urdf_path),
        load_meshes=False,
        build_scene_graph=True,
        build_collision_scene_graph=False,
        load_collision_meshes=False,
    )
    out = np.empty((q.shape[0], len(FRAMES), 4, 4))
    for i, (arm, lift) in enumerate(zip(q, torso, strict=True)):
        configuration = dict(zip(ARM_JOINTS, (float(v) for v in arm), strict=True))
        configuration[TORSO_JOINT] = float(lift)
        robot.update_cfg(configuration)
        for j, frame in enumerate(FRAMES):
            out[i, j] = robot.get_transform(frame_to=frame, frame_from=BASE_FRAME)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Write the reference file from the URDF given on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('urdf', type=Path, help='the original pr2_description pr2.urdf')
    parser.add_argument('--out', type=Path, default=reference_fk_path())
    args = parser.parse_args(argv)
    rng = np.random.default_rng(REFERENCE_FK_SEED)
    q, torso = sample_configurations(rng, REFERENCE_FK_COUNT)
    poses = reference_poses(args.urdf, q, torso)
    np.savez_compressed(
        args.out,
        q=q,
        torso=torso,
        tool=poses[:, 0],
        grasp=poses[:, 1],
        seed=np.int64(REFERENCE_FK_SEED),
        provenance=np.str_(
            'Poses (base_footprint frame) of r_gripper_tool_frame and '
            'r_gripper_finger_dummy_planning_link computed with yourdfpy '
            f'{yourdfpy.__version__} from the original pr2_description pr2.urdf (BSD) shipped '
            'with the M4M reference implementation; configurations from '
            'm4m_core.robot.reference_fk.sample_configurations with numpy '
            f'default_rng({REFERENCE_FK_SEED}).'
        ),
    )
    print(f'wrote {len(q)} configurations to {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
