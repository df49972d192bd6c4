"""The 400 reference benchmark scenes shipped in ``m4m_core/data/reference_scenes``.

Ids are the 6-digit benchmark ids; the first digit gives the level (docs/reference.md §1.4):
0xxxxx → 0 movables, 1xxxxx → 5, 2xxxxx → 10, 3xxxxx → 15 (the paper's levels 1-3 are 5, 10,
15). Scenes are read once and cached (they are immutable).
"""

from __future__ import annotations

import functools
from pathlib import Path

from m4m_core.scene.benchmark_format import read_benchmark_scene, write_benchmark_scene
from m4m_core.scene.errors import SceneError
from m4m_core.scene.model import Scene
from m4m_core.scene.yaml_format import read_yaml_scene, write_yaml_scene

REFERENCE_LEVELS: tuple[int, ...] = (0, 5, 10, 15)
"""Numbers of movable objects of the benchmark levels, one folder each."""

REFERENCE_SCENES_DIR = Path(__file__).resolve().parent.parent / 'data' / 'reference_scenes'
"""Folder of the shipped scene files (``<level>/plan_<id>_SCENE.txt``)."""


def reference_scene_id(problem_id: str | int) -> str:
    """The canonical 6-digit id (``'000042'``) of a benchmark problem.

    Args:
        problem_id: the id as an int (``42``, ``300000``) or a string of digits.

    Raises:
        SceneError: if it is not a non-negative integer below 400000.
    """
    text = str(problem_id).strip()
    if not text.isdigit() or len(text) > 6 or int(text) >= 100_000 * len(REFERENCE_LEVELS):
        msg = f'not a reference scene id (0 to 399999, e.g. 300000): {problem_id!r}'
        raise SceneError(msg, location='scene id')
    return f'{int(text):06d}'


def level_of_id(problem_id: str | int) -> int:
    """Number of movables of a benchmark id (its first digit selects the level)."""
    return REFERENCE_LEVELS[int(reference_scene_id(problem_id)) // 100_000]


def reference_scene_path(problem_id: str | int) -> Path:
    """Path of a shipped reference scene file.

    Raises:
        SceneError: if the id is malformed or no such scene is shipped.
    """
    scene_id = reference_scene_id(problem_id)
    path = REFERENCE_SCENES_DIR / str(level_of_id(scene_id)) / f'plan_{scene_id}_SCENE.txt'
    if not path.is_file():
        msg = f'no shipped reference scene {scene_id} (ids per level: {_id_ranges()})'
        raise SceneError(msg, location='scene id')
    return path


def reference_scene_ids(level: int) -> list[str]:
    """Sorted ids of the shipped scenes of one level (0, 5, 10 or 15 movables).

    Raises:
        SceneError: for another level.
    """
    if level not in REFERENCE_LEVELS:
        msg = f'no reference level {level}; the levels are {REFERENCE_LEVELS}'
        raise SceneError(msg, location='level')
    folder = REFERENCE_SCENES_DIR / str(level)
    return sorted(p.name[5:11] for p in folder.glob('plan_*_SCENE.txt'))


def load_reference_scene(problem_id: str | int) -> Scene:
    """The validated reference scene with this id (read once, then cached).

    Args:
        problem_id: e.g. ``300000``, ``'300000'`` or ``42`` (= ``'000042'``).

    Raises:
        SceneError: for an unknown id.
    """
    return _load(reference_scene_id(problem_id))


@functools.lru_cache(maxsize=512)
def _load(scene_id: str) -> Scene:
    return read_benchmark_scene(reference_scene_path(scene_id))


YAML_SUFFIXES = ('.yaml', '.yml')
"""File suffixes of the m4m YAML scene format; anything else is read as a benchmark file."""


def load_scene(spec: str | Path, *, check_geometry: bool = True) -> Scene:
    """A scene from a file (``.yaml``/``.yml``: m4m YAML, else benchmark) or a reference id.

    Args:
        spec: a path, or the id of a shipped reference scene (e.g. ``'300000'``) when no file of
            that name exists.
        check_geometry: also run the geometry checks of `validate_scene` (files only; the
            reference scenes are always fully validated).

    Raises:
        SceneError: for an unreadable or invalid file or an unknown id.
    """
    path = Path(spec)
    if not path.exists() and str(spec).strip().isdigit():
        return load_reference_scene(str(spec))
    if path.suffix.lower() in YAML_SUFFIXES:
        return read_yaml_scene(path, check_geometry=check_geometry)
    return read_benchmark_scene(path, check_geometry=check_geometry)


def save_scene(scene: Scene, path: str | Path, scene_format: str | None = None) -> Path:
    """Write a scene; returns the path written.

    Args:
        scene: the scene.
        path: the file.
        scene_format: ``'yaml'`` or ``'benchmark'``; default from the suffix (``.yaml``/``.yml``
            YAML, anything else benchmark).

    Raises:
        SceneError: for an unknown format or a file that cannot be written.
    """
    path = Path(path)
    if scene_format is None:
        scene_format = 'yaml' if path.suffix.lower() in YAML_SUFFIXES else 'benchmark'
    if scene_format not in ('yaml', 'benchmark'):
        msg = f"unknown scene format {scene_format!r} (use 'yaml' or 'benchmark')"
        raise SceneError(msg, location='format')
    try:
        if scene_format == 'yaml':
            return write_yaml_scene(scene, path)
        return write_benchmark_scene(scene, path)
    except OSError as err:
        msg = f'cannot write the file: {err.strerror}'
        raise SceneError(msg, source=str(path)) from err


def _id_ranges() -> str:
    return ', '.join(
        f'{level}: {i * 100_000:06d}-{i * 100_000 + 99:06d}'
        for i, level in enumerate(REFERENCE_LEVELS)
    )
