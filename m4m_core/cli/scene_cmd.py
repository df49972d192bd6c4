"""``m4m scene``: inspect, draw, generate and convert shelf scenes.

Sub-commands (SCENE is a ``.txt`` benchmark file, a ``.yaml`` m4m scene or a reference id such
as ``300000``):

- ``m4m scene info SCENE [--json]``: name, level, counts, object of interest, pre-grasp.
- ``m4m scene show SCENE --out DIR``: the top-down PNG (and the 3-D snapshot when
  `m4m_core.render.snapshot` is available); prints the paths written.
- ``m4m scene generate --level N --seed S --out FILE [--format yaml|benchmark] [--no-ik]``.
- ``m4m scene convert IN OUT [--format yaml|benchmark]``.
- ``m4m scene database SCENE... [--out FILE]``: the object database scene_ingestion needs for
  the scenes' detections (classes ``ref<scene>_obj<id>``; `m4m_core.scene.object_classes`);
  printed, or written to FILE.

Bad input exits with code 2 and the `SceneError` message (file, line or field, reason) on
stderr.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from m4m_core.geometry import Pose
from m4m_core.render.topdown import render_topdown
from m4m_core.scene.errors import SceneError
from m4m_core.scene.generator import generate_scene, gripper_is_clear
from m4m_core.scene.library import load_scene, save_scene
from m4m_core.scene.model import Scene, SceneObject, Shape
from m4m_core.scene.object_classes import object_database_yaml

EXIT_BAD_INPUT = 2
"""Exit code for an invalid scene, file or argument."""

SNAPSHOT_MODULE = 'm4m_core.render.snapshot'
"""Module providing ``render_snapshot(scene, path)`` (a 3-D PyBullet picture), if installed."""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``scene`` and its sub-commands."""
    parser = subparsers.add_parser(
        'scene',
        help='inspect, draw, generate and convert shelf scenes',
        description='Inspect, draw, generate and convert shelf scenes.',
    )
    commands = parser.add_subparsers(dest='scene_command', required=True, metavar='SUBCOMMAND')
    scene_help = 'a .txt benchmark file, a .yaml m4m scene or a reference id (e.g. 300000)'

    info = commands.add_parser('info', help='summarise a scene')
    info.add_argument('scene', metavar='SCENE', help=scene_help)
    info.add_argument('--json', action='store_true', help='print JSON instead of text')
    info.set_defaults(func=_guarded(_info))

    show = commands.add_parser('show', help='draw a scene (top-down PNG, 3-D snapshot)')
    show.add_argument('scene', metavar='SCENE', help=scene_help)
    show.add_argument('--out', type=Path, required=True, help='output folder')
    show.set_defaults(func=_guarded(_show))

    generate = commands.add_parser('generate', help='generate a random benchmark-like scene')
    generate.add_argument('--level', type=int, required=True, help='number of movables (>= 0)')
    generate.add_argument('--seed', type=int, required=True, help='random seed (>= 0)')
    generate.add_argument('--out', type=Path, required=True, help='output file')
    generate.add_argument('--format', choices=('yaml', 'benchmark'), help='default: by suffix')
    generate.add_argument('--name', help='scene name (default gen-L<level>-s<seed>)')
    generate.add_argument(
        '--no-ik',
        action='store_true',
        help='accept pre-grasps on the gripper clearance test alone (faster; reach unchecked)',
    )
    generate.set_defaults(func=_guarded(_generate))

    convert = commands.add_parser('convert', help='convert between benchmark .txt and .yaml')
    convert.add_argument('input', metavar='IN', help=scene_help)
    convert.add_argument('output', metavar='OUT', type=Path, help='output file')
    convert.add_argument('--format', choices=('yaml', 'benchmark'), help='default: by suffix')
    convert.set_defaults(func=_guarded(_convert))

    database = commands.add_parser(
        'database', help="write the object database of scenes (scene_ingestion's classes)"
    )
    database.add_argument('scenes', metavar='SCENE', nargs='+', help=scene_help)
    database.add_argument('--out', type=Path, help='output file (default: standard output)')
    database.set_defaults(func=_guarded(_database))


def _guarded(command: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        try:
            return command(args)
        except SceneError as err:
            print(f'm4m scene: error: {err}', file=sys.stderr)
            return EXIT_BAD_INPUT

    return run


def scene_summary(scene: Scene) -> dict[str, object]:
    """A JSON-ready summary: name, level, counts, object of interest and pre-grasp (SI units)."""
    ooi = scene.ooi
    summary: dict[str, object] = {
        'name': scene.name,
        'level': scene.level,
        'counts': {
            'shelf_parts': len(scene.shelf_parts),
            'immovable_obstacles': len(scene.obstacles),
            'movables': len(scene.movables),
            'objects': len(scene.objects),
        },
        'ooi': {'id': ooi.id, 'shape': ooi.shape.value, **_size(ooi), **_pose(ooi.pose)},
        'pregrasp': None,
    }
    if scene.pregrasp is not None:
        gx, gy, _ = scene.pregrasp.position
        ox, oy, _ = ooi.pose.position
        summary['pregrasp'] = {
            **_pose(scene.pregrasp),
            'distance_to_ooi': math.hypot(ox - gx, oy - gy),
            'gripper_clear_of_immovables': gripper_is_clear(scene, scene.pregrasp),
        }
    return summary


def _size(obj: SceneObject) -> dict[str, object]:
    if obj.shape is Shape.CYLINDER:
        return {'radius': obj.half_extents[0], 'height': obj.height}
    return {'half_extents': list(obj.half_extents)}


def _pose(pose: Pose) -> dict[str, object]:
    return {'position': list(pose.position), 'yaw_deg': math.degrees(pose.yaw)}


def _info(args: argparse.Namespace) -> int:
    scene = load_scene(args.scene)
    summary = scene_summary(scene)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    ooi = scene.ooi
    x, y, z = ooi.pose.position
    size = ', '.join(f'{key} {_fmt(value)}' for key, value in _size(ooi).items())
    lines = [
        f'scene {scene.name or "(unnamed)"}: level {scene.level} ({len(scene.movables)} movables, '
        f'{len(scene.obstacles)} immovable obstacles, {len(scene.shelf_parts)} shelf parts)',
        f'object of interest {ooi.id}: {ooi.shape.value}, {size} m, at ({x:.3f}, {y:.3f}, '
        f'{z:.3f}) m',
    ]
    pregrasp = summary['pregrasp']
    if isinstance(pregrasp, dict) and scene.pregrasp is not None:
        gx, gy, gz = scene.pregrasp.position
        lines.append(
            f'pre-grasp: ({gx:.3f}, {gy:.3f}, {gz:.3f}) m, yaw {pregrasp["yaw_deg"]:.1f} deg, '
            f'{pregrasp["distance_to_ooi"]:.3f} m from the OoI'
        )
    else:
        lines.append('pre-grasp: none')
    print('\n'.join(lines))
    return 0


def _fmt(value: object) -> str:
    if isinstance(value, list):
        return '(' + ', '.join(f'{v:.3f}' for v in value) + ')'
    return f'{value:.3f}' if isinstance(value, float) else str(value)


def _show(args: argparse.Namespace) -> int:
    scene = load_scene(args.scene)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    stem = scene.name or 'scene'
    written = [render_topdown(scene, out / f'{stem}_topdown.png')]
    try:
        snapshot = importlib.import_module(SNAPSHOT_MODULE)
    except ImportError:
        snapshot = None
    if snapshot is not None:
        written.append(snapshot.render_snapshot(scene, out / f'{stem}_snapshot.png'))
    for path in written:
        print(path)
    return 0


def _generate(args: argparse.Namespace) -> int:
    if args.level < 0 or args.seed < 0:
        msg = f'--level and --seed must be >= 0, got {args.level} and {args.seed}'
        raise SceneError(msg, location='arguments')
    name = args.name if args.name is not None else f'gen-L{args.level}-s{args.seed}'
    rng = np.random.default_rng(args.seed)
    check = _reach_unchecked if args.no_ik else None
    scene = generate_scene(args.level, rng, pregrasp_check=check, name=name)
    print(save_scene(scene, args.out, args.format))
    return 0


def _reach_unchecked(scene: Scene, pregrasp: Pose) -> bool:
    """A `PregraspCheck` accepting every pre-grasp (``--no-ik``)."""
    return True


def _convert(args: argparse.Namespace) -> int:
    scene = load_scene(args.input)
    print(save_scene(scene, args.output, args.format))
    return 0


def _database(args: argparse.Namespace) -> int:
    text = object_database_yaml(load_scene(spec) for spec in args.scenes)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    out: Path = args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(out)
    return 0
