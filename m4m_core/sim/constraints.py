"""Interaction constraints checked at every simulation step (docs/validator.md).

docs/reference.md §2.4 and §12.6: an object may not tilt more than 25° from its spawn orientation,
move faster than 1 m/s (the paper; the reference code instead bounds the angular speed about x
and y by 2 rad/s, and both are checked here), or fall off the shelf. Nothing may touch an
immovable obstacle, neither the robot nor another object; the robot may not touch the shelf.
During pushes the object of interest (OoI) counts as immovable; once the retrieval grasps it, it
is exempt, and during the settle after the retrieval any robot contact with another object means
the wrong object was grasped.

"Fell off the shelf" differs from the reference on purpose: the reference flags a centre below
z = 0.5 m (the object reached the ground); here it is a centre below the shelf floor's top minus
a margin (`ConstraintOptions.fall_margin`), which flags an object as soon as it drops over an
edge rather than when it lands. An object resting on the shelf always has its centre above the
floor top (by at least its smallest half-size), so the test cannot fire for a resting object.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import pybullet

from m4m_core.geometry import Quaternion, rotation_matrix
from m4m_core.options import bound, check_options
from m4m_core.scene.model import ObjectKind
from m4m_core.scene.shelf import FLOOR_TOP_Z
from m4m_core.sim.world import TIME_STEP, SimWorld

_ANY_BODY = -1
_ANY_LINK = -2
"""``getContactPoints`` filter values meaning any body / any link (positional arguments are
parsed faster than keywords in the per-step queries)."""


_ACOS_ROUNDING = 1e-6
"""Radians taken off an object's room to tilt when it is measured (``acos`` near 1 is accurate
to about 1e-8 rad)."""
_STEP_ROUNDING = 1e-9
"""Metres and radians taken off an object's rooms to fall and to tilt at each step, for the
rounding of the summed bounds."""


class ViolationKind(enum.IntEnum):
    """The kinds of constraint violation (mirrored constant for constant in the ROS messages)."""

    TILT = 1
    """An object tilted more than the limit from its spawn orientation."""
    SPEED = 2
    """An object's linear speed exceeded the limit."""
    ANGULAR_SPEED = 3
    """An object's angular speed about world x or y exceeded the limit."""
    FELL_OFF_SHELF = 4
    """An object's centre dropped below the shelf floor."""
    IMMOVABLE_CONTACT = 5
    """The robot touched an immovable object, or an immovable touched a non-shelf object."""
    SHELF_CONTACT = 6
    """The robot touched the shelf."""
    WRONG_OBJECT_GRASPED = 7
    """After the grasp, the robot touched an object other than the OoI (reference code 99)."""
    GRASP_FAILED = 8
    """The gripper closed but the OoI was not between the fingers."""
    DISCONTINUOUS_TRAJECTORY = 9
    """A trajectory's first waypoint is far from where the arm is."""


@dataclass(frozen=True, slots=True)
class Violation:
    """One violated constraint.

    Attributes:
        kind: what was violated.
        object_id: the object concerned (the immovable or shelf part touched, the object that
            tilted, ...), or None for robot-only violations (discontinuous trajectory).
        time: simulated time since the start of the run, in seconds.
        step_index: index of the plan step (trajectory) during which it happened.
        detail: human-readable specifics (values, the other body).
    """

    kind: ViolationKind
    object_id: int | None
    time: float
    step_index: int
    detail: str

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dictionary (``kind`` as its lower-case name)."""
        return {
            'kind': self.kind.name.lower(),
            'object_id': self.object_id,
            'time': self.time,
            'step_index': self.step_index,
            'detail': self.detail,
        }


@dataclass(frozen=True, slots=True)
class ConstraintOptions:
    """Thresholds of the interaction constraints (design defaults; docs/reference.md §2.4).

    Attributes:
        max_tilt: largest tilt of an object's z axis from its spawn orientation, radians,
            in (0, π]; default 25°.
        check_linear_speed: check `max_linear_speed` (the paper's constraint).
        max_linear_speed: largest linear speed of an object's centre, m/s, > 0; default 1.
        check_angular_speed: check `max_angular_speed` (the reference code's constraint).
        max_angular_speed: largest |ω_x| and |ω_y| of an object, rad/s, > 0; default 2.
        fall_margin: an object has fallen off when its centre is below the shelf floor top
            (0.77 m) minus this margin, metres, >= 0; default 0.05.
        contact_distance: a contact point counts as touching when its signed distance is below
            this, metres, in [-0.01, 0.01]; default 1e-9 (reference ``CONTACT_THRESH``).
    """

    max_tilt: float = field(
        default=math.radians(25.0),
        metadata=bound(unit='rad', min=0.0, max=math.pi, min_exclusive=True),
    )
    check_linear_speed: bool = True
    max_linear_speed: float = field(
        default=1.0, metadata=bound(unit='m/s', min=0.0, min_exclusive=True)
    )
    check_angular_speed: bool = True
    max_angular_speed: float = field(
        default=2.0, metadata=bound(unit='rad/s', min=0.0, min_exclusive=True)
    )
    fall_margin: float = field(default=0.05, metadata=bound(unit='m', min=0.0))
    contact_distance: float = field(default=1e-9, metadata=bound(unit='m', min=-0.01, max=0.01))

    def __post_init__(self) -> None:
        check_options(self)

    @property
    def fall_height(self) -> float:
        """Centre height below which an object counts as fallen off, in metres."""
        return FLOOR_TOP_Z - self.fall_margin


class ConstraintChecker:
    """Checks the interaction constraints on a `SimWorld` after each step.

    Each (kind, object) is reported at most once per plan step, at its first occurrence.

    Args:
        world: the simulated world.
        options: the thresholds.
        spawn_orientations: the orientation each object's tilt is measured from (the scene's
            original poses, docs/reference.md §2.4), by object id.
    """

    def __init__(
        self,
        world: SimWorld,
        options: ConstraintOptions,
        spawn_orientations: Mapping[int, Quaternion],
    ) -> None:
        self._world = world
        self._options = options
        scene = world.scene
        self._objects = tuple(o.id for o in scene.objects if o.kind is not ObjectKind.SHELF)
        self._spawn_z: dict[int, tuple[float, float, float]] = {}
        for oid in self._objects:
            zx, zy, zz = (float(v) for v in rotation_matrix(spawn_orientations[oid])[:, 2])
            self._spawn_z[oid] = (zx, zy, zz)
        self._immovable_ids = frozenset(o.id for o in scene.immovables)
        self._cos_tilt = math.cos(options.max_tilt)
        self._reported: set[tuple[ViolationKind, int | None]] = set()
        self._step_index = 0
        self._exempt: int | None = None
        self._immovable_bodies: frozenset[int] = frozenset()
        self._immovable_order: tuple[int, ...] = ()
        self._checked: tuple[tuple[int, int, float, float, float], ...] = ()
        # Per checked object, lower bounds on how far its centre can still drop (m) and how
        # much more it can tilt (rad) before a threshold; its pose is read once one is used up.
        self._fall_room: list[float] = []
        self._tilt_room: list[float] = []
        self._clock = (-1, -1)
        self._flag_other_contacts = False
        # (body, body) -> the two in the order of their PyBullet contact pair, which Bullet
        # keeps for the life of the world.
        self._pair_order: dict[tuple[int, int], tuple[int, int]] = {}
        self.reset()

    def reset(self) -> None:
        """Start a new run: forget what was reported and check from plan step 0."""
        self._reported.clear()
        self.configure(step_index=0, exempt=None, flag_other_robot_contacts=False)

    def configure(
        self, *, step_index: int, exempt: int | None, flag_other_robot_contacts: bool
    ) -> None:
        """Set the phase of the plan being checked.

        Args:
            step_index: index of the current plan step; a new index resets the
                once-per-step de-duplication.
            exempt: an object excluded from tilt, speed and immovable checks (the grasped OoI),
                or None.
            flag_other_robot_contacts: report robot contact with any object other than
                ``exempt`` as `ViolationKind.WRONG_OBJECT_GRASPED` (the post-grasp settle).
        """
        if step_index != self._step_index:
            self._reported.clear()
        self._step_index = step_index
        self._exempt = exempt
        self._flag_other_contacts = flag_other_robot_contacts
        body_of = self._world.body_of
        self._immovable_order = tuple(
            sorted(body_of[oid] for oid in self._immovable_ids if oid != exempt)
        )
        self._immovable_bodies = frozenset(self._immovable_order)
        self._checked = tuple(
            (oid, body_of[oid], *self._spawn_z[oid]) for oid in self._objects if oid != exempt
        )
        self._fall_room = [0.0] * len(self._checked)
        self._tilt_room = [0.0] * len(self._checked)
        self._clock = (-1, -1)  # read every pose at the next check

    def check(self, time: float) -> list[Violation]:
        """Violations in the world's current state not yet reported for this step.

        Args:
            time: the simulated time to stamp them with, seconds.
        """
        found: list[Violation] = []
        self._check_objects(time, found)
        self._check_contacts(time, found)
        return found

    def _report(
        self, found: list[Violation], kind: ViolationKind, oid: int | None, time: float, text: str
    ) -> None:
        key = (kind, oid)
        if key not in self._reported:
            self._reported.add(key)
            found.append(Violation(kind, oid, time, self._step_index, text))

    def _check_objects(self, time: float, found: list[Violation]) -> None:
        """Speed, tilt and fall checks of every object but the exempt one.

        The hot loop of a simulation: plain float arithmetic, one velocity query per object, and
        a pose query only when the object may have crossed the tilt or fall threshold. PyBullet
        moves a body by exactly its velocity after the step times the step (``p += v dt``;
        measured: within 6e-17 m), and turns it by at most its angular speed times the step, so
        from the last pose read, the summed ``v_z dt`` bounds the drop and the summed
        ``|ω| dt`` the added tilt. The pose is read, and the thresholds tested on it, when one
        of those rooms is used up; the violations found are those of reading it every step.
        The bounds hold only from one step to the next: after anything else (a first check, a
        teleport, several steps between checks) every pose is read.
        """
        world, options = self._world, self._options
        cid = world.client_id
        clock = (world.teleports, world.steps_taken)
        known = clock == (self._clock[0], self._clock[1] + 1)
        self._clock = clock
        velocity_of = pybullet.getBaseVelocity
        pose_of = pybullet.getBasePositionAndOrientation
        max_v2 = options.max_linear_speed**2 if options.check_linear_speed else math.inf
        max_w = options.max_angular_speed if options.check_angular_speed else math.inf
        fall_z = options.fall_height
        max_tilt = options.max_tilt
        cos_limit = self._cos_tilt
        fall_room, tilt_room = self._fall_room, self._tilt_room
        dt = TIME_STEP
        sqrt = math.sqrt
        for index, (oid, body, sx, sy, sz) in enumerate(self._checked):
            (vx, vy, vz), (wx, wy, wz) = velocity_of(body, cid)
            v2 = vx * vx + vy * vy + vz * vz
            if v2 > max_v2:
                text = f'linear speed {sqrt(v2):.3f} m/s > {options.max_linear_speed}'
                self._report(found, ViolationKind.SPEED, oid, time, text)
            if wx > max_w or wx < -max_w or wy > max_w or wy < -max_w:
                text = f'angular speed (x, y) ({wx:.3f}, {wy:.3f}) rad/s > {max_w}'
                self._report(found, ViolationKind.ANGULAR_SPEED, oid, time, text)
            if known:
                drop_room = fall_room[index] + vz * dt - _STEP_ROUNDING
                turn_room = tilt_room[index] - sqrt(wx * wx + wy * wy + wz * wz) * dt
                turn_room -= _STEP_ROUNDING
                if drop_room > 0.0 and turn_room > 0.0:
                    fall_room[index] = drop_room
                    tilt_room[index] = turn_room
                    continue
            (_, _, pz), (x, y, z, w) = pose_of(body, cid)
            if pz < fall_z:
                text = f'centre at z {pz:.3f} m < {fall_z:.3f} m'
                self._report(found, ViolationKind.FELL_OFF_SHELF, oid, time, text)
            # Current body z axis (third column of the rotation matrix) against the spawn one.
            cos_tilt = 2 * (x * z + y * w) * sx + 2 * (y * z - x * w) * sy
            cos_tilt += (1 - 2 * (x * x + y * y)) * sz
            angle = math.acos(max(-1.0, min(1.0, cos_tilt)))
            if cos_tilt < cos_limit:
                limit = math.degrees(max_tilt)
                text = (
                    f'tilted {math.degrees(angle):.1f} deg from its spawn orientation '
                    f'(> {limit:.1f} deg)'
                )
                self._report(found, ViolationKind.TILT, oid, time, text)
            fall_room[index] = pz - fall_z
            tilt_room[index] = max_tilt - angle - _ACOS_ROUNDING

    def _check_contacts(self, time: float, found: list[Violation]) -> None:
        """Robot and immovable contacts, from per-body contact queries.

        Querying the robot's and each immovable's contacts skips the many contacts of objects
        resting on the shelf. Those queries lose the order of PyBullet's contact list, which
        decides, when one step has several new contact violations (or the same one with
        different details, or two immovables touching), which is found first; only then is the
        whole list scanned, so the result is always that of `_scan_all_contacts`.
        """
        world = self._world
        cid = world.client_id
        robot = world.robot.body
        shelf = world.shelf_bodies
        immovable = self._immovable_bodies
        object_of = world.object_of
        reported = self._reported
        threshold = self._options.contact_distance
        contacts_of = pybullet.getContactPoints
        candidates: list[tuple[ViolationKind, int, str]] = []
        for point in contacts_of(robot, _ANY_BODY, _ANY_LINK, _ANY_LINK, cid):
            if point[8] >= threshold:
                continue
            other = object_of.get(point[2])
            if other is None:
                continue  # the ground plane
            if point[2] in shelf:
                kind, text = ViolationKind.SHELF_CONTACT, 'robot touched the shelf'
            elif point[2] in immovable:
                kind, text = ViolationKind.IMMOVABLE_CONTACT, 'robot touched an immovable object'
            elif self._flag_other_contacts and other != self._exempt:
                kind = ViolationKind.WRONG_OBJECT_GRASPED
                text = 'robot touched another object after the grasp'
            else:
                continue
            if (kind, other) not in reported:
                candidates.append((kind, other, text))
        for body in self._immovable_order:
            for point in contacts_of(body, _ANY_BODY, _ANY_LINK, _ANY_LINK, cid):
                b = point[2]
                if point[8] >= threshold or b == robot or b in shelf or b not in object_of:
                    continue
                if b in immovable:
                    # Which of two touching immovables is reported depends on their order in
                    # PyBullet's contact pair, which only the whole list shows.
                    pair = self._pair_order.get((body, b))
                    if pair is None:
                        self._scan_all_contacts(time, found)
                        return
                    toucher, touched = pair
                else:
                    toucher, touched = b, body
                key = (ViolationKind.IMMOVABLE_CONTACT, object_of[touched])
                if key not in reported:
                    candidates.append((*key, f'touched by object {object_of[toucher]}'))
        if len(set(candidates)) > 1:
            self._scan_all_contacts(time, found)
        elif candidates:
            kind, oid, text = candidates[0]
            self._report(found, kind, oid, time, text)

    def _scan_all_contacts(self, time: float, found: list[Violation]) -> None:
        """Contact violations from PyBullet's whole contact list, in its order."""
        world = self._world
        robot = world.robot.body
        shelf = world.shelf_bodies
        immovable = self._immovable_bodies
        object_of = world.object_of
        threshold = self._options.contact_distance
        for point in pybullet.getContactPoints(physicsClientId=world.client_id):
            if point[8] >= threshold:
                continue
            a, b = point[1], point[2]
            if b == robot:
                a, b = b, a
            if a == robot:
                other = object_of.get(b)
                if other is None:
                    continue  # the ground plane
                if b in shelf:
                    self._report(
                        found, ViolationKind.SHELF_CONTACT, other, time, 'robot touched the shelf'
                    )
                elif b in immovable:
                    text = 'robot touched an immovable object'
                    self._report(found, ViolationKind.IMMOVABLE_CONTACT, other, time, text)
                elif self._flag_other_contacts and other != self._exempt:
                    text = 'robot touched another object after the grasp'
                    self._report(found, ViolationKind.WRONG_OBJECT_GRASPED, other, time, text)
                continue
            if b in immovable:
                if a in immovable:
                    self._pair_order[a, b] = self._pair_order[b, a] = (a, b)
                a, b = b, a
            if a in immovable and b not in shelf and b in object_of:
                text = f'touched by object {object_of[b]}'
                self._report(found, ViolationKind.IMMOVABLE_CONTACT, object_of[a], time, text)
