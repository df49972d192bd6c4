"""Options of grasp sampling (`m4m_core.planning.grasps.sample_grasps`).

The reference's values (docs/reference.md §3.4, §12.9) are given with each option where ours
differ. Lengths are in metres, angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from m4m_core.errors import OptionsError
from m4m_core.options import bound, check_options
from m4m_core.planning.cartesian import CartesianOptions


@dataclass(frozen=True, slots=True)
class GraspOptions:
    """Options of `sample_grasps`.

    Attributes:
        height_range: grasp-frame height above the shelf floor (0.77 m), (low, high) in metres
            (reference U[0.025, 0.075]).
        beyond_centre: grasp-frame offset past the OoI centre along the approach yaw, metres;
            with a `GraspDepth`, the deepest offset (less where the gripper would touch the
            OoI). The reference used 2.5 cm, but the fingertip boxes' centres are 2.9 cm
            (closed) to 4.3 cm (open) behind the grasp frame, so at 2.5 cm the closing tips
            meet a cylinder ahead of its axis and squeeze it forward before the validator
            holds it: on the first 40 level-0 problems by a median 1.1 cm (at most 4 cm; 4.8
            cm on level-1 problem 100011, whose carried OoI then knocked a neighbour off the
            shelf); at 4 cm by a median 0.5 cm (at most 2 cm).
        gripper_clearance: with a `GraspDepth`, the distance kept between the gripper and the
            OoI at the grasp, metres (>= 0).
        max_standoff: with a `GraspDepth`, how far in front of the OoI's near side the grasp
            frame may stop, metres (>= 0; the validator's grasp tolerance is 0.03).
        height_samples: grasp heights tried (reference 20; >= 1).
        ik_solutions: IK solutions requested per height (reference: 5 seeds; >= 1).
        lift_height: wanted lift of the grasped object, metres (reference 0.075; > 0).
        min_lift_height: smallest acceptable lift, metres (> 0); a grasp whose object cannot be
            lifted this far under the shelf top is rejected.
        top_clearance: gap kept between the lifted object's top and the shelf top, metres.
        yaw_range: approach yaws sampled when the scene has no pre-grasp, (low, high) in rad
            (about [-70°, 80°], the range of the benchmark's pre-grasps).
        pregrasp_distance_range: pre-grasp distance back from the OoI centre when the scene has
            no pre-grasp, (low, high) in metres (benchmark 0.075-0.125).
        yaw_offsets: offsets in rad added to the approach yaw, tried in order; the first must
            be 0 (the published yaw, `height_samples` heights), each within ±π/2.
        offset_height_samples: heights tried at each yaw after the first (>= 1).
        cartesian: step sizes and tolerances of the straight moves.
    """

    height_range: tuple[float, float] = field(default=(0.07, 0.10), metadata=bound(unit='m'))
    beyond_centre: float = 0.04
    gripper_clearance: float = field(default=0.005, metadata=bound(unit='m', min=0.0))
    max_standoff: float = field(default=0.02, metadata=bound(unit='m', min=0.0))
    height_samples: int = field(default=20, metadata=bound(min=1))
    ik_solutions: int = field(default=10, metadata=bound(min=1))
    lift_height: float = field(
        default=0.075, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    min_lift_height: float = field(
        default=0.004, metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    top_clearance: float = field(default=0.008, metadata=bound(unit='m', min=0.0))
    yaw_range: tuple[float, float] = field(
        default=(math.radians(-70.0), math.radians(80.0)), metadata=bound(unit='rad')
    )
    pregrasp_distance_range: tuple[float, float] = field(
        default=(0.075, 0.125), metadata=bound(unit='m', min=0.0, min_exclusive=True)
    )
    yaw_offsets: tuple[float, ...] = field(
        default=tuple(math.radians(d) for d in (0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0)),
        metadata=bound(unit='rad', min=-math.pi / 2, max=math.pi / 2, min_length=1),
    )
    offset_height_samples: int = field(default=10, metadata=bound(min=1))
    cartesian: CartesianOptions = field(default_factory=CartesianOptions)

    def __post_init__(self) -> None:
        check_options(self)
        # Relations between fields and elements, which per-field bounds cannot state.
        for name in ('height_range', 'yaw_range', 'pregrasp_distance_range'):
            low, high = getattr(self, name)
            if not low <= high:
                msg = f'GraspOptions.{name} must be (low, high) with low <= high, got {low, high}'
                raise OptionsError(msg)
        if not self.min_lift_height <= self.lift_height:
            msg = (
                f'GraspOptions.min_lift_height ({self.min_lift_height} m) must be <= lift_height '
                f'({self.lift_height} m)'
            )
            raise OptionsError(msg)
        if self.yaw_offsets[0] != 0.0:
            offsets = self.yaw_offsets
            msg = f'GraspOptions.yaw_offsets must start with 0 (the published yaw), got {offsets}'
            raise OptionsError(msg)
