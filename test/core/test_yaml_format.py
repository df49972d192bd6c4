"""The m4m YAML scene format: exact round trips, hand-written files and bad input."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from m4m_core.geometry import Pose
from m4m_core.scene import ObjectKind, Scene, SceneError, Shape
from m4m_core.scene.benchmark_format import format_benchmark_scene, parse_benchmark_scene
from m4m_core.scene.generator import generate_scene
from m4m_core.scene.library import REFERENCE_LEVELS, load_reference_scene, reference_scene_ids
from m4m_core.scene.validation import reference_shelf_parts
from m4m_core.scene.yaml_format import (
    FORMAT_VERSION,
    format_yaml_scene,
    parse_yaml_scene,
    read_yaml_scene,
    write_yaml_scene,
)

SAMPLE_IDS = [i for level in REFERENCE_LEVELS for i in reference_scene_ids(level)][::5]

HAND_WRITTEN = """\
version: 1
name: tiny
ooi: 6
pregrasp:
  position: [0.65, -0.5, 0.845]
  rpy: [0, 0, 0]
objects:
- id: 6
  kind: immovable
  shape: cylinder
  position: [0.75, -0.5, 0.845]
  radius: 0.04
  height: 0.15
  mass: 0.3
  friction: 1.0
- id: 7
  kind: movable
  shape: box
  position: [0.9, -0.3, 0.86]
  rpy: [0, 0, 0.5]
  half_extents: [0.05, 0.03, 0.09]
  mass: 0.2
  friction: 0.9
  name: cereal
"""


def test_reference_scenes_round_trip_exactly() -> None:
    for scene_id in SAMPLE_IDS:
        scene = load_reference_scene(scene_id)
        assert parse_yaml_scene(format_yaml_scene(scene)) == scene


def test_benchmark_to_yaml_to_benchmark_keeps_the_problem(tmp_path: Path) -> None:
    scene = load_reference_scene(200042)
    path = write_yaml_scene(scene, tmp_path / 'scene.yaml')
    again = parse_benchmark_scene(format_benchmark_scene(read_yaml_scene(path)), name='200042')
    assert again == scene


def test_a_hand_written_file_reads_as_written() -> None:
    scene = parse_yaml_scene(HAND_WRITTEN, source='tiny.yaml')
    assert scene.name == 'tiny'
    assert scene.shelf_parts == reference_shelf_parts()
    ooi = scene.ooi
    assert (ooi.shape, ooi.kind) == (Shape.CYLINDER, ObjectKind.IMMOVABLE)
    assert ooi.half_extents == (0.04, 0.04, 0.075)
    assert ooi.pose.orientation == (0.0, 0.0, 0.0, 1.0)
    box = scene[7]
    assert box.name == 'cereal'
    assert box.pose.yaw == pytest.approx(0.5)
    assert box.half_extents == (0.05, 0.03, 0.09)
    assert scene.pregrasp == Pose((0.65, -0.5, 0.845))
    assert parse_yaml_scene(format_yaml_scene(scene)) == scene


def test_the_written_file_carries_the_format_and_version() -> None:
    text = format_yaml_scene(load_reference_scene(0))
    assert 'format: m4m-scene\n' in text
    assert f'version: {FORMAT_VERSION}\n' in text
    assert 'shelf: reference\n' in text


def test_non_reference_shelf_names_are_written_explicitly() -> None:
    scene = load_reference_scene(100000)
    renamed = scene.with_objects(
        [replace(o, name='') if o.kind is ObjectKind.SHELF else o for o in scene.objects]
    )
    text = format_yaml_scene(renamed)
    assert 'shelf: explicit' in text
    assert text.count('kind: shelf') == 5
    assert parse_yaml_scene(text) == renamed


def _with(old: str, new: str) -> str:
    assert old in HAND_WRITTEN
    return HAND_WRITTEN.replace(old, new, 1)


BAD_DOCUMENTS = {
    'non-unit quaternion': (
        _with('  rpy: [0, 0, 0.5]\n', '  orientation: [0, 0, 0.5, 0.5]\n'),
        r'line 20 object 7 field orientation: orientation quaternion has norm 0\.707',
    ),
    'pregrasp quaternion': (
        _with('  rpy: [0, 0, 0]\n', '  orientation: [0, 0, 0, 2]\n'),
        r'line 6 field orientation: orientation quaternion has norm 2',
    ),
    'nan': (_with('mass: 0.2', 'mass: .nan'), r'line 16 object 7: .*NaN'),
    'negative mass': (_with('mass: 0.2', 'mass: -0.2'), r'line 22 object 7 field mass: mass'),
    'negative size': (
        _with('[0.05, 0.03, 0.09]', '[0.05, -0.03, 0.09]'),
        r'line 21 object 7 field size: sizes must be positive',
    ),
    'unknown shape': (
        _with('shape: box', 'shape: sphere'),
        r"line 18 field shape: unknown shape 'sphere'",
    ),
    'unknown field': (
        _with('friction: 0.9', 'frction: 0.9'),
        r"line 23 field frction: unknown field 'frction' in box objects\[1\]",
    ),
    'wrong version': (_with('version: 1', 'version: 7'), r'line 1 field version: unsupported'),
    'missing ooi': (_with('ooi: 6\n', ''), r"line 1 field ooi: scene has no 'ooi' field"),
    'movable ooi': (
        _with('ooi: 6', 'ooi: 7'),
        r'line 3 ooi: object of interest 7 must be immovable',
    ),
    'missing radius': (
        _with('  radius: 0.04\n', ''),
        r"line 8 field radius: objects\[0\] has no 'radius'",
    ),
    'both orientations': (
        _with('  rpy: [0, 0, 0.5]\n', '  rpy: [0, 0, 0.5]\n  orientation: [0, 0, 0, 1]\n'),
        r'field rpy: give orientation \(quaternion\) or rpy, not both',
    ),
    'short vector': (
        _with('[0.9, -0.3, 0.86]', '[0.9, -0.3]'),
        r'line 19 field position: position must be a list of 3 numbers',
    ),
    'duplicate key': (
        _with('  mass: 0.2\n', '  mass: 0.2\n  mass: 0.3\n'),
        r"line 23: duplicate field 'mass' \(first on line 22\)",
    ),
    'syntax': (_with('objects:', 'objects: ['), r'line \d+: not valid YAML'),
    'interpenetrating': (
        _with('[0.9, -0.3, 0.86]', '[0.78, -0.5, 0.86]'),
        r'line (8 object 6|16 object 7): interpenetrates object',
    ),
    'outside the shelf': (
        _with('[0.9, -0.3, 0.86]', '[1.3, -0.3, 0.86]'),
        r'line 16 object 7: outside the shelf',
    ),
    'duplicate id': (_with('- id: 7', '- id: 6'), r'line 16 field id: duplicate object id 6'),
}


@pytest.mark.parametrize('case', sorted(BAD_DOCUMENTS))
def test_bad_documents_name_file_line_field_and_reason(tmp_path: Path, case: str) -> None:
    text, pattern = BAD_DOCUMENTS[case]
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(SceneError, match=pattern) as raised:
        read_yaml_scene(path)
    assert str(raised.value).startswith(f'{path}:')


def test_the_unchanged_hand_written_file_is_valid() -> None:
    """The bad documents above differ from a valid one only in the named place."""
    assert isinstance(parse_yaml_scene(HAND_WRITTEN), Scene)


def _accept_all(scene: Scene, pregrasp: Pose) -> bool:
    return True


@settings(max_examples=12, deadline=None)
@given(level=st.sampled_from(REFERENCE_LEVELS), seed=st.integers(0, 2**32 - 1))
def test_generated_scenes_round_trip_in_both_formats(level: int, seed: int) -> None:
    scene = generate_scene(
        level, np.random.default_rng(seed), pregrasp_check=_accept_all, name='g'
    )
    assert parse_yaml_scene(format_yaml_scene(scene)) == scene
    assert parse_benchmark_scene(format_benchmark_scene(scene), name='g') == scene


@settings(max_examples=25, deadline=None)
@given(
    yaw=st.floats(-10.0, 10.0),
    x=st.floats(0.6, 0.95),
    y=st.floats(-0.75, -0.25),
)
def test_arbitrary_yaws_and_positions_round_trip(yaw: float, x: float, y: float) -> None:
    scene = parse_yaml_scene(HAND_WRITTEN.replace('  name: cereal\n', ''))  # no names in .txt
    moved = scene.with_poses({6: Pose.from_xyz_rpy(x, y, 0.845, yaw=yaw)})
    moved = replace(moved, pregrasp=Pose.from_xyz_rpy(x - 0.1, y, 0.845, yaw=yaw))
    assert parse_yaml_scene(format_yaml_scene(moved), check_geometry=False) == moved
    text = format_benchmark_scene(moved)
    assert parse_benchmark_scene(text, name='tiny', check_geometry=False) == moved
