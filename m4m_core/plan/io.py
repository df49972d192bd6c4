"""Reading and writing plans as JSON (format ``m4m-plan``, version 1).

A plan file is one JSON object::

    {"format": "m4m-plan", "version": 1, "scene": "300000", "seed": 7, "algorithm": "m4m",
     "steps": [
       {"kind": "push", "object_id": 12,
        "trajectory": {"joint_names": ["r_shoulder_pan_joint", ...],
                       "points": [{"time_from_start": 0.0, "positions": [...]}, ...]}},
       {"kind": "retrieve", "grasp_index": 14, "trajectory": {...}}]}

``seed`` may be null and ``algorithm`` empty. Times are seconds, positions radians. Floats are
written with full precision, so a plan read back equals the plan written.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, TypeGuard, TypeVar

from m4m_core.plan.errors import PlanError
from m4m_core.plan.model import (
    JointTrajectory,
    Plan,
    PlanStep,
    StepKind,
    TrajectoryPoint,
)

_T = TypeVar('_T')

PLAN_FORMAT = 'm4m-plan'
PLAN_VERSION = 1


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """The JSON-ready dictionary of a plan."""
    steps: list[dict[str, Any]] = []
    for step in plan.steps:
        entry: dict[str, Any] = {'kind': step.kind.value}
        if step.object_id is not None:
            entry['object_id'] = step.object_id
        if step.grasp_index is not None:
            entry['grasp_index'] = step.grasp_index
        entry['trajectory'] = {
            'joint_names': list(step.trajectory.joint_names),
            'points': [
                {'time_from_start': p.time_from_start, 'positions': list(p.positions)}
                for p in step.trajectory.points
            ],
        }
        steps.append(entry)
    return {
        'format': PLAN_FORMAT,
        'version': PLAN_VERSION,
        'scene': plan.scene,
        'seed': plan.seed,
        'algorithm': plan.algorithm,
        'steps': steps,
    }


def plan_to_json(plan: Plan) -> str:
    """The plan as indented JSON text."""
    return json.dumps(plan_to_dict(plan), indent=1) + '\n'


def write_plan(plan: Plan, path: str | Path) -> None:
    """Write a plan file."""
    Path(path).write_text(plan_to_json(plan), encoding='utf-8')


def read_plan(path: str | Path) -> Plan:
    """Read a plan file.

    Raises:
        PlanError: the file cannot be read, is not JSON, or is not a valid plan; the message
            names the file, step, point and field.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as err:
        msg = f'cannot read the plan file ({err.strerror})'
        raise PlanError(msg, source=source) from err
    return plan_from_json(text, source=source)


def plan_from_json(text: str, *, source: str = '') -> Plan:
    """Parse plan JSON text.

    Args:
        text: the JSON document.
        source: a name for error messages (e.g. the file name).

    Raises:
        PlanError: naming the step, point and field that is malformed.
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        msg = f'not valid JSON: {err.msg}'
        raise PlanError(msg, source=source, location=f'line {err.lineno}') from err
    try:
        return plan_from_dict(data)
    except PlanError as err:
        raise err.within(source=source) from err


def plan_from_dict(data: object) -> Plan:
    """A plan from its parsed JSON dictionary.

    Raises:
        PlanError: naming the step, point and field that is malformed.
    """
    root = _mapping(data, '')
    if root.get('format') != PLAN_FORMAT:
        msg = f'expected "{PLAN_FORMAT}", got {root.get("format")!r}'
        raise PlanError(msg, location='field format')
    if root.get('version') != PLAN_VERSION:
        msg = f'unsupported version {root.get("version")!r} (this reader knows {PLAN_VERSION})'
        raise PlanError(msg, location='field version')
    scene = _typed(root, 'scene', str, '')
    seed = root.get('seed')
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
        msg = f'must be an integer or null, got {seed!r}'
        raise PlanError(msg, location='field seed')
    algorithm = root.get('algorithm', '')
    if not isinstance(algorithm, str):
        msg = f'must be a string, got {algorithm!r}'
        raise PlanError(msg, location='field algorithm')
    raw_steps = _typed(root, 'steps', list, '')
    steps = []
    for index, raw in enumerate(raw_steps):
        try:
            steps.append(_step(raw))
        except PlanError as err:
            raise err.within(location=f'step {index}') from err
    return Plan(scene=scene, steps=tuple(steps), seed=seed, algorithm=algorithm)


def _step(raw: object) -> PlanStep:
    entry = _mapping(raw, '')
    kind_text = entry.get('kind')
    kinds = [k.value for k in StepKind]
    if kind_text not in kinds:
        msg = f'must be one of {kinds}, got {kind_text!r}'
        raise PlanError(msg, location='field kind')
    kind = StepKind(kind_text)
    object_id = _optional_int(entry, 'object_id')
    grasp_index = _optional_int(entry, 'grasp_index')
    trajectory = _trajectory(_typed(entry, 'trajectory', dict, ''))
    return PlanStep(kind, trajectory, object_id=object_id, grasp_index=grasp_index)


def _trajectory(raw: dict[str, Any]) -> JointTrajectory:
    names = _typed(raw, 'joint_names', list, 'trajectory ')
    if not all(isinstance(n, str) for n in names):
        msg = f'must be a list of strings, got {names!r}'
        raise PlanError(msg, location='trajectory field joint_names')
    raw_points = _typed(raw, 'points', list, 'trajectory ')
    points = []
    for index, item in enumerate(raw_points):
        where = f'trajectory point {index}'
        point = _mapping(item, where)
        t = point.get('time_from_start')
        if not _is_number(t):
            msg = f'must be a number of seconds, got {t!r}'
            raise PlanError(msg, location=f'{where} field time_from_start')
        positions = point.get('positions')
        if not isinstance(positions, list) or not all(_is_number(v) for v in positions):
            msg = f'must be a list of numbers (radians), got {positions!r}'
            raise PlanError(msg, location=f'{where} field positions')
        try:
            points.append(TrajectoryPoint(float(t), tuple(float(v) for v in positions)))
        except PlanError as err:
            raise err.within(location=where) from err
    try:
        return JointTrajectory(tuple(names), tuple(points))
    except PlanError as err:
        raise err.within(location='trajectory') from err


def _is_number(value: object) -> TypeGuard[float]:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _mapping(value: object, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        msg = f'expected a JSON object, got {type(value).__name__}'
        raise PlanError(msg, location=where)
    return value


def _typed(entry: dict[str, Any], key: str, kind: type[_T], prefix: str) -> _T:
    if key not in entry:
        msg = 'is missing'
        raise PlanError(msg, location=f'{prefix}field {key}')
    value = entry[key]
    if not isinstance(value, kind):
        msg = f'must be a JSON {kind.__name__}, got {type(value).__name__}'
        raise PlanError(msg, location=f'{prefix}field {key}')
    return value


def _optional_int(entry: dict[str, Any], key: str) -> int | None:
    value = entry.get(key)
    if value is None:
        return None
    if not isinstance(value, int) or isinstance(value, bool):
        msg = f'must be an integer, got {value!r}'
        raise PlanError(msg, location=f'field {key}')
    return value
