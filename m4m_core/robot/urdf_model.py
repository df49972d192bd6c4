"""A small URDF reader: the joints, limits and primitive collision shapes of a robot description.

Reads only what kinematics and collision checking need (joint tree, origins, axes, limits, mimic
relations, and box/cylinder/sphere collision elements), with no mesh loading, so it is fast and
works from any working directory. Angles in radians, lengths in metres.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal, cast

from m4m_core.geometry import Pose, Vector3
from m4m_core.robot.errors import UrdfError

JointKind = Literal['fixed', 'revolute', 'continuous', 'prismatic']
ShapeKind = Literal['box', 'cylinder', 'sphere']

_JOINT_KINDS: tuple[JointKind, ...] = ('fixed', 'revolute', 'continuous', 'prismatic')


def project_urdf_path(name: str = 'pr2.urdf') -> Path:
    """Path of a description in the project's ``urdf/`` folder (next to the ``m4m_core`` package).

    Args:
        name: file name inside ``urdf/``.

    Raises:
        FileNotFoundError: the file is not there.
    """
    package_root = Path(str(resources.files('m4m_core'))).parent
    path = package_root / 'urdf' / name
    if not path.is_file():
        message = f'robot description {name!r} not found at {path}'
        raise FileNotFoundError(message)
    return path


@dataclass(frozen=True, slots=True)
class Mimic:
    """A joint that follows another: ``q = multiplier * q_leader + offset``.

    Attributes:
        joint: name of the leading joint.
        multiplier: gain, dimensionless.
        offset: offset in rad (m for prismatic joints).
    """

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, slots=True)
class UrdfJoint:
    """One joint of the tree.

    Attributes:
        name: joint name.
        kind: 'fixed', 'revolute', 'continuous' or 'prismatic'.
        parent: parent link name.
        child: child link name.
        origin: pose of the joint frame (and of the child link at q = 0) in the parent link.
        axis: unit joint axis in the joint frame.
        lower: hard lower position limit in rad or m (-inf when unlimited).
        upper: hard upper position limit in rad or m (+inf when unlimited).
        soft_lower: safety-controller lower limit (equal to `lower` when absent).
        soft_upper: safety-controller upper limit (equal to `upper` when absent).
        velocity: velocity limit in rad/s or m/s (inf when absent).
        effort: effort limit in N m or N (inf when absent).
        damping: viscous damping from ``<dynamics>`` (0 when absent).
        mimic: the leading joint if this joint mimics another, else None.
    """

    name: str
    kind: JointKind
    parent: str
    child: str
    origin: Pose
    axis: Vector3
    lower: float
    upper: float
    soft_lower: float
    soft_upper: float
    velocity: float
    effort: float
    damping: float
    mimic: Mimic | None

    @property
    def moves(self) -> bool:
        """True for joints with a degree of freedom."""
        return self.kind != 'fixed'


@dataclass(frozen=True, slots=True)
class UrdfCollision:
    """A primitive collision element of a link.

    Attributes:
        kind: 'box', 'cylinder' (axis along the element's z) or 'sphere'.
        size: box full sizes (x, y, z); cylinder (radius, length); sphere (radius,); metres.
        origin: pose of the element in its link frame.
    """

    kind: ShapeKind
    size: tuple[float, ...]
    origin: Pose


@dataclass(frozen=True, slots=True)
class UrdfModel:
    """The parsed robot: links with their collision primitives and joints keyed by name.

    Attributes:
        name: robot name.
        root: name of the root link.
        joints: every joint, in file order.
        collisions: (link name, collision elements) in file order, one entry per link.
        source: where the description came from (for error messages).
    """

    name: str
    root: str
    joints: tuple[UrdfJoint, ...]
    collisions: tuple[tuple[str, tuple[UrdfCollision, ...]], ...]
    source: str

    def joint(self, name: str) -> UrdfJoint:
        """The joint called `name`.

        Raises:
            KeyError: no such joint.
        """
        for joint in self.joints:
            if joint.name == name:
                return joint
        message = f'{self.source}: no joint {name!r}'
        raise KeyError(message)

    def parent_joint(self, link: str) -> UrdfJoint | None:
        """The joint whose child is `link`, or None for the root."""
        for joint in self.joints:
            if joint.child == link:
                return joint
        return None

    def chain(self, base: str, tip: str) -> tuple[UrdfJoint, ...]:
        """Joints from link `base` down to link `tip`, base first.

        Raises:
            KeyError: `tip` is not a descendant of `base`.
        """
        joints: list[UrdfJoint] = []
        link = tip
        while link != base:
            joint = self.parent_joint(link)
            if joint is None:
                message = f'{self.source}: link {tip!r} is not below {base!r}'
                raise KeyError(message)
            joints.append(joint)
            link = joint.parent
        return tuple(reversed(joints))

    def link_collisions(self, link: str) -> tuple[UrdfCollision, ...]:
        """Collision primitives of `link` (empty when it has none or does not exist)."""
        for name, shapes in self.collisions:
            if name == link:
                return shapes
        return ()


def load_urdf(path: str | Path) -> UrdfModel:
    """Parse a URDF file.

    Args:
        path: the ``.urdf`` file.

    Raises:
        UrdfError: malformed XML, a missing attribute, an unknown joint type, a mesh collision
            element (only primitives are supported) or a tree that is not a tree.
    """
    source = str(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as error:
        msg = f'not valid XML ({error})'
        raise UrdfError(msg, source) from error
    return parse_urdf(root, source)


def parse_urdf(root: ET.Element, source: str) -> UrdfModel:
    """Build a `UrdfModel` from a parsed ``<robot>`` element; `source` names it in errors."""
    if root.tag != 'robot':
        msg = f'root element is <{root.tag}>, expected <robot>'
        raise UrdfError(msg, source)
    link_names = [_required(link, 'name', source) for link in root.findall('link')]
    joints = tuple(_parse_joint(element, source) for element in root.findall('joint'))
    children = [joint.child for joint in joints]
    for joint in joints:
        for link in (joint.parent, joint.child):
            if link not in link_names:
                msg = f'joint {joint.name!r} names unknown link {link!r}'
                raise UrdfError(msg, source)
    if len(set(children)) != len(children):
        msg = 'a link has more than one parent joint'
        raise UrdfError(msg, source)
    roots = [name for name in link_names if name not in children]
    if len(roots) != 1:
        msg = f'expected exactly one root link, found {roots}'
        raise UrdfError(msg, source)
    collisions = tuple(
        (
            _required(link, 'name', source),
            tuple(
                _parse_collision(c, link.get('name', ''), source)
                for c in link.findall('collision')
            ),
        )
        for link in root.findall('link')
    )
    return UrdfModel(root.get('name', ''), roots[0], joints, collisions, source)


def _required(element: ET.Element, attribute: str, source: str) -> str:
    value = element.get(attribute)
    if value is None:
        msg = f'<{element.tag}> lacks attribute {attribute!r}'
        raise UrdfError(msg, source)
    return value


def _floats(text: str, count: int, what: str, source: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError as error:
        msg = f'{what}: {text!r} is not a list of numbers'
        raise UrdfError(msg, source) from error
    if len(values) != count:
        msg = f'{what}: expected {count} numbers, got {text!r}'
        raise UrdfError(msg, source)
    return values


def _origin(parent: ET.Element, what: str, source: str) -> Pose:
    element = parent.find('origin')
    if element is None:
        return Pose()
    x, y, z = _floats(element.get('xyz', '0 0 0'), 3, f'{what} origin xyz', source)
    roll, pitch, yaw = _floats(element.get('rpy', '0 0 0'), 3, f'{what} origin rpy', source)
    return Pose.from_xyz_rpy(x, y, z, roll, pitch, yaw)


def _optional_float(element: ET.Element | None, attribute: str, default: float) -> float:
    if element is None or element.get(attribute) is None:
        return default
    return float(element.get(attribute, default))


def _parse_joint(element: ET.Element, source: str) -> UrdfJoint:
    name = _required(element, 'name', source)
    what = f'joint {name!r}'
    kind = element.get('type', '')
    if kind not in _JOINT_KINDS:
        msg = f'{what}: unsupported type {kind!r}'
        raise UrdfError(msg, source)
    parent, child = element.find('parent'), element.find('child')
    if parent is None or child is None:
        msg = f'{what}: needs <parent> and <child>'
        raise UrdfError(msg, source)
    axis_element = element.find('axis')
    axis: tuple[float, ...] = (1.0, 0.0, 0.0)
    if axis_element is not None:
        axis = _floats(axis_element.get('xyz', '1 0 0'), 3, f'{what} axis', source)
    norm = math.sqrt(sum(a * a for a in axis))
    if kind != 'fixed' and norm < 1e-9:
        msg = f'{what}: zero axis'
        raise UrdfError(msg, source)
    unit_axis = (axis[0] / norm, axis[1] / norm, axis[2] / norm) if norm > 0 else (1.0, 0.0, 0.0)
    limit = element.find('limit')
    bounded = kind in ('revolute', 'prismatic')
    if bounded and limit is None:
        msg = f'{what}: a {kind} joint needs <limit>'
        raise UrdfError(msg, source)
    lower = _optional_float(limit, 'lower', 0.0) if bounded else -math.inf
    upper = _optional_float(limit, 'upper', 0.0) if bounded else math.inf
    if lower > upper:
        msg = f'{what}: lower limit {lower} above upper limit {upper}'
        raise UrdfError(msg, source)
    safety = element.find('safety_controller')
    mimic_element = element.find('mimic')
    mimic = None
    if mimic_element is not None:
        mimic = Mimic(
            _required(mimic_element, 'joint', source),
            _optional_float(mimic_element, 'multiplier', 1.0),
            _optional_float(mimic_element, 'offset', 0.0),
        )
    return UrdfJoint(
        name=name,
        kind=kind,
        parent=_required(parent, 'link', source),
        child=_required(child, 'link', source),
        origin=_origin(element, what, source),
        axis=unit_axis,
        lower=lower,
        upper=upper,
        soft_lower=_optional_float(safety, 'soft_lower_limit', lower),
        soft_upper=_optional_float(safety, 'soft_upper_limit', upper),
        velocity=_optional_float(limit, 'velocity', math.inf),
        effort=_optional_float(limit, 'effort', math.inf),
        damping=_optional_float(element.find('dynamics'), 'damping', 0.0),
        mimic=mimic,
    )


def _parse_collision(element: ET.Element, link: str, source: str) -> UrdfCollision:
    what = f'link {link!r} collision'
    geometry = element.find('geometry')
    if geometry is None or len(geometry) != 1:
        msg = f'{what}: needs exactly one shape in <geometry>'
        raise UrdfError(msg, source)
    shape = geometry[0]
    size: tuple[float, ...]
    if shape.tag == 'box':
        size = _floats(_required(shape, 'size', source), 3, f'{what} box size', source)
    elif shape.tag == 'cylinder':
        size = (
            float(_required(shape, 'radius', source)),
            float(_required(shape, 'length', source)),
        )
    elif shape.tag == 'sphere':
        size = (float(_required(shape, 'radius', source)),)
    else:
        msg = f'{what}: <{shape.tag}> is not a supported primitive'
        raise UrdfError(msg, source)
    if any(not v > 0 for v in size):
        msg = f'{what}: sizes must be positive, got {size}'
        raise UrdfError(msg, source)
    return UrdfCollision(cast(ShapeKind, shape.tag), size, _origin(element, what, source))
