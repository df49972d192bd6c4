"""``m4m scene``: info, show, generate, convert and the exit code for bad input."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from m4m_core.cli import scene_cmd
from m4m_core.scene.benchmark_format import read_benchmark_scene
from m4m_core.scene.library import load_reference_scene, reference_scene_path
from m4m_core.scene.yaml_format import read_yaml_scene


def _run(*argv: str) -> int:
    parser = argparse.ArgumentParser(prog='m4m')
    scene_cmd.register(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(['scene', *argv])
    code: int = args.func(args)
    return code


def test_info_json_matches_the_scene(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run('info', '300000', '--json') == 0
    summary = json.loads(capsys.readouterr().out)
    scene = load_reference_scene(300000)
    assert summary['name'] == '300000'
    assert summary['level'] == 15
    assert summary['counts'] == {
        'shelf_parts': 5,
        'immovable_obstacles': 4,
        'movables': 15,
        'objects': 25,
    }
    assert summary['ooi']['id'] == scene.ooi_id == 7
    assert summary['ooi']['shape'] == 'cylinder'
    assert summary['ooi']['radius'] == scene.ooi.half_extents[0]
    assert scene.pregrasp is not None
    assert summary['pregrasp']['position'] == list(scene.pregrasp.position)
    assert summary['pregrasp']['yaw_deg'] == pytest.approx(math.degrees(0.75562))
    (gx, gy, _), (ox, oy, _) = scene.pregrasp.position, scene.ooi.pose.position
    assert summary['pregrasp']['distance_to_ooi'] == pytest.approx(math.hypot(ox - gx, oy - gy))


def test_info_text_reads_a_file_path(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run('info', str(reference_scene_path(100000))) == 0
    out = capsys.readouterr().out
    assert out.startswith('scene 100000: level 5 (5 movables, 4 immovable obstacles')
    assert 'object of interest 8: cylinder' in out


def test_show_writes_the_topdown_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _run('show', '000003', '--out', str(tmp_path / 'pics')) == 0
    printed = [Path(line) for line in capsys.readouterr().out.split()]
    assert tmp_path / 'pics' / '000003_topdown.png' in printed
    for path in printed:
        assert path.read_bytes()[:4] == b'\x89PNG'


def test_generate_writes_yaml_or_benchmark(tmp_path: Path) -> None:
    yaml_path = tmp_path / 'g.yaml'
    assert _run('generate', '--level', '5', '--seed', '4', '--out', str(yaml_path), '--no-ik') == 0
    scene = read_yaml_scene(yaml_path)
    assert scene.level == 5
    assert scene.name == 'gen-L5-s4'
    txt_path = tmp_path / 'g.txt'
    args = ('generate', '--level', '5', '--seed', '4', '--out', str(txt_path), '--no-ik')
    assert _run(*args, '--format', 'benchmark') == 0
    assert read_benchmark_scene(txt_path).objects == scene.objects


def test_convert_round_trips_through_yaml(tmp_path: Path) -> None:
    yaml_path = tmp_path / 'scene.yaml'
    assert _run('convert', '200007', str(yaml_path)) == 0
    back = tmp_path / 'plan_200007_SCENE.txt'
    assert _run('convert', str(yaml_path), str(back)) == 0
    assert read_benchmark_scene(back) == load_reference_scene(200007)


def test_bad_input_exits_2_with_the_error_on_stderr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / 'bad.txt'
    lines = reference_scene_path(100000).read_text().splitlines()
    lines[1] = '16'
    bad.write_text('\n'.join(lines))
    assert _run('info', str(bad)) == 2
    err = capsys.readouterr().err
    assert f'{bad}:line 2: O says 16 objects but 15 rows follow' in err
    assert _run('info', '999999') == 2
    assert 'not a reference scene id' in capsys.readouterr().err
    out = tmp_path / 'x.yaml'
    assert _run('generate', '--level', '-1', '--seed', '0', '--out', str(out)) == 2
    assert not out.exists()
    assert _run('convert', '100000', str(tmp_path / 'missing' / 'x.yaml')) == 2
    assert 'cannot write the file' in capsys.readouterr().err


def test_database_writes_every_object_class_exactly(tmp_path: Path) -> None:
    import yaml

    out = tmp_path / 'db' / 'objects.yaml'
    assert _run('database', '100013', '300002', '--out', str(out)) == 0
    classes = yaml.safe_load(out.read_text())['classes']
    for problem in ('100013', '300002'):
        scene = load_reference_scene(problem)
        for obj in scene.objects:
            key = f'ref{problem}_obj{obj.id}'
            if obj.kind.name == 'SHELF':
                assert key not in classes
                continue
            entry = classes.pop(key)
            assert entry['shape'] == obj.shape.value
            assert entry['size'] == [2.0 * h for h in obj.half_extents]  # exact, not rounded
            assert (entry['mass'], entry['friction']) == (obj.mass, obj.friction)
            assert entry['movable'] is (obj.kind.name == 'MOVABLE')
    assert classes == {}


def test_database_refuses_an_unnamed_scene(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = tmp_path / 'unnamed.yaml'
    assert _run('convert', '100013', str(scene)) == 0
    text = scene.read_text().replace("name: '100013'", "name: ''")
    scene.write_text(text)
    capsys.readouterr()
    assert _run('database', str(scene)) == 2
    assert 'the scene has no name' in capsys.readouterr().err
