"""The benchmark scene reader/writer on the 400 shipped scenes and on broken files."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pytest

from m4m_core.scene import ObjectKind, Scene, SceneError, Shape
from m4m_core.scene.benchmark_format import (
    format_benchmark_scene,
    parse_benchmark_scene,
    read_benchmark_scene,
    write_benchmark_scene,
)
from m4m_core.scene.library import (
    REFERENCE_LEVELS,
    level_of_id,
    load_reference_scene,
    reference_scene_ids,
    reference_scene_path,
)

ALL_IDS = [scene_id for level in REFERENCE_LEVELS for scene_id in reference_scene_ids(level)]
SAMPLE = reference_scene_path('100000')


def test_every_level_ships_100_scenes_with_the_right_ids() -> None:
    for index, level in enumerate(REFERENCE_LEVELS):
        ids = reference_scene_ids(level)
        assert ids == [f'{index * 100_000 + i:06d}' for i in range(100)]


@pytest.mark.parametrize('level', REFERENCE_LEVELS)
def test_all_reference_scenes_read_with_the_published_counts(level: int) -> None:
    for scene_id in reference_scene_ids(level):
        scene = load_reference_scene(scene_id)
        assert scene.name == scene_id
        assert level_of_id(scene_id) == level
        assert len(scene.movables) == level == scene.level
        assert len(scene.obstacles) == 4
        assert len(scene.immovables) == 5
        assert len(scene.shelf_parts) == 5
        assert scene.ooi.kind is ObjectKind.IMMOVABLE
        assert len(scene.objects) == 10 + level


def test_rows_map_to_objects_field_by_field() -> None:
    """Object 7 of 100000 is a cylinder: sizes radius, radius, full height in the file."""
    row = SAMPLE.read_text().splitlines()[8].split(',')
    assert row[0] == '7'
    obj = load_reference_scene(100000)[7]
    assert obj.shape is Shape.CYLINDER
    assert obj.kind is ObjectKind.IMMOVABLE
    assert obj.pose.position == (float(row[3]), float(row[4]), float(row[5]))
    assert obj.pose.yaw == pytest.approx(float(row[8]), abs=1e-12)
    assert obj.half_extents == (float(row[9]), float(row[10]), float(row[11]) / 2)
    assert obj.mass == float(row[12])
    assert obj.friction == float(row[13])
    # The centre is half the full height above the floor top.
    assert obj.pose.position[2] - obj.half_extents[2] == pytest.approx(0.77)


def test_pregrasps_point_at_the_ooi_from_7_5_to_12_5_cm() -> None:
    """Checks the G conversion (including the flipped roll = ±π rows) on every scene."""
    flipped = 0
    for scene_id in ALL_IDS:
        scene = load_reference_scene(scene_id)
        assert scene.pregrasp is not None
        gx, gy, gz = scene.pregrasp.position
        ox, oy, oz = scene.ooi.pose.position
        roll, pitch, yaw = scene.pregrasp.rpy
        assert abs(roll) < 1e-9
        assert abs(pitch) < 1e-9
        bearing = math.atan2(oy - gy, ox - gx)
        assert math.remainder(yaw - bearing, math.tau) == pytest.approx(0.0, abs=2e-3)
        assert 0.075 - 1e-4 <= math.hypot(ox - gx, oy - gy) <= 0.125 + 1e-4
        assert gz == pytest.approx(oz, abs=1e-5)
        text = reference_scene_path(scene_id).read_text()
        flipped += '3.14159,3.14159' in text.replace('-', '')
    assert flipped == 41


def test_write_then_read_gives_an_equal_scene_for_all_400(tmp_path: Path) -> None:
    for scene_id in ALL_IDS:
        scene = load_reference_scene(scene_id)
        again = parse_benchmark_scene(format_benchmark_scene(scene), name=scene.name)
        assert again == scene
    path = write_benchmark_scene(load_reference_scene(300000), tmp_path / 'plan_300000_SCENE.txt')
    assert read_benchmark_scene(path) == load_reference_scene(300000)


def test_unknown_reference_ids_are_rejected() -> None:
    for bad in ('abc', 400000, -1, '1234567'):
        with pytest.raises(SceneError, match='scene id'):
            reference_scene_path(bad)
    with pytest.raises(SceneError, match='level'):
        reference_scene_ids(7)


def _variant(tmp_path: Path, edit: Callable[[list[str]], None]) -> Path:
    lines = SAMPLE.read_text().splitlines()
    edit(lines)
    path = tmp_path / 'plan_100000_SCENE.txt'
    path.write_text('\n'.join(lines) + '\n')
    return path


def _set_field(lines: list[str], object_id: int, column: int, value: str) -> None:
    row = lines[object_id + 1].split(',')
    assert row[0] == str(object_id)
    row[column] = value
    lines[object_id + 1] = ','.join(row)


def _move(lines: list[str], object_id: int, x: float, y: float) -> None:
    _set_field(lines, object_id, 3, repr(x))
    _set_field(lines, object_id, 4, repr(y))


BAD_FILES: dict[str, tuple[Callable[[list[str]], None], str]] = {
    'wrong count': (lambda ls: ls.__setitem__(1, '16'), r'line 2: O says 16 objects but 15 rows'),
    'missing row': (lambda ls: ls.__delitem__(10), r'line 2: O says 15 objects but 14 rows'),
    'unknown shape': (
        lambda ls: _set_field(ls, 9, 1, '1'),
        r'line 11 field shape: unknown shape 1',
    ),
    'unknown type': (lambda ls: _set_field(ls, 9, 2, '3'), r'line 11 field type: unknown type 3'),
    'nan': (lambda ls: _set_field(ls, 9, 4, 'nan'), r'line 11 object 9: .*NaN'),
    'not a number': (lambda ls: _set_field(ls, 9, 5, 'abc'), r"line 11 field z: .*'abc'"),
    'field count': (lambda ls: ls.__setitem__(10, '9,0,0'), r'line 11: expected 15 .* got 3'),
    'negative size': (
        lambda ls: _set_field(ls, 6, 10, '-0.07'),
        r'line 8 object 6 field size: sizes must be positive',
    ),
    'negative mass': (
        lambda ls: _set_field(ls, 6, 12, '-0.2'),
        r'line 8 object 6 field mass: mass must be >= 0',
    ),
    'movable flag': (
        lambda ls: _set_field(ls, 6, 14, 'True'),
        r'line 8 field movable: movable is True but type is 0',
    ),
    'outside the shelf': (
        lambda ls: _move(ls, 6, 1.2, -0.39),
        r'line 8 object 6: outside the shelf',
    ),
    'through the side wall': (
        lambda ls: _move(ls, 6, 0.7, -0.11),
        r'line 8 object 6: outside the shelf: crosses the left wall',
    ),
    'floating': (
        lambda ls: _set_field(ls, 6, 5, '0.9'),
        r'line 8 object 6: does not rest on the floor',
    ),
    'interpenetrating': (
        # Object 7 (a cylinder of radius 3 cm) moved 2 cm next to object 6's centre.
        lambda ls: _move(ls, 7, 0.9954695491192564, -0.3740493099553108),
        r'line (8 object 6|9 object 7): interpenetrates object (7|6) by more than 1 mm',
    ),
    'missing ooi': (lambda ls: ls.__delitem__(slice(-2, None)), r"file: the file has no 'ooi'"),
    'ooi movable': (
        lambda ls: ls.__setitem__(-1, '11'),
        r'line 33 ooi: object of interest 11 must be immovable, it is movable',
    ),
    'ooi unknown': (lambda ls: ls.__setitem__(-1, '99'), r'object of interest 99 is not among'),
    'robot pose': (
        lambda ls: ls.__setitem__(ls.index('R') + 1, '0.1,0.0,0.0,0.0,0.0,0.0,1.0'),
        r'block R: the robot base pose must be the identity',
    ),
    'unknown tag': (lambda ls: ls.__setitem__(0, 'Objects'), r'line 1: expected a block tag'),
    'duplicate id': (
        lambda ls: _set_field(ls, 7, 0, '6'),
        r'line 9 field id: duplicate object id 6 \(first on line 8\)',
    ),
}


@pytest.mark.parametrize('case', sorted(BAD_FILES))
def test_bad_files_raise_errors_naming_file_line_and_reason(tmp_path: Path, case: str) -> None:
    edit, pattern = BAD_FILES[case]
    path = _variant(tmp_path, edit)
    with pytest.raises(SceneError, match=pattern) as raised:
        read_benchmark_scene(path)
    assert raised.value.source == str(path)
    assert str(raised.value).startswith(f'{path}:')


def test_the_unchanged_sample_passes(tmp_path: Path) -> None:
    """The bad-file cases above start from a valid file."""
    scene = read_benchmark_scene(_variant(tmp_path, lambda ls: None))
    assert isinstance(scene, Scene)
    assert scene == load_reference_scene(100000)


def test_geometry_checks_can_be_skipped(tmp_path: Path) -> None:
    path = _variant(tmp_path, BAD_FILES['floating'][0])
    scene = read_benchmark_scene(path, check_geometry=False)
    assert scene[6].pose.position[2] == 0.9


def test_a_missing_file_is_a_scene_error(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match='cannot read the file'):
        read_benchmark_scene(tmp_path / 'nope.txt')
