"""The ``make demo`` job's pieces that need no running suite: the scene a bag folder names, the
suite it starts, and the Figure 4 region read back from the planner's markers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from m4m_ros.demo import DEFAULT_BAG, _suite_entries, scene_id_of
from m4m_ros.markers import region_from_markers


def test_the_shipped_bag_names_its_scene_and_the_suite_passes_it_on() -> None:
    assert DEFAULT_BAG.is_dir()
    assert scene_id_of(DEFAULT_BAG) == '100013'
    assert scene_id_of(Path('/tmp/recorded')) == ''
    entries = {e['name']: e for e in _suite_entries(2.0, '100013')}
    assert entries['scene_ingestion']['args'] == ['--ros-args', '-p', "scene_name:='100013'"]
    assert entries['sim_pr2']['args'] == ['--ros-args', '-p', 'real_time_factor:=2.0']
    assert entries['sim_validator']['count'] == 2
    assert 'args' not in {e['name']: e for e in _suite_entries(2.0, '')}['scene_ingestion']


def _marker(ns: str, kind: int, points: list[tuple[float, float, float]]) -> Marker:
    marker = Marker(ns=ns, type=kind)
    marker.scale.x = marker.scale.y = marker.scale.z = 0.02
    marker.points = [Point(x=x, y=y, z=z) for x, y, z in points]
    return marker


def test_the_ngr_columns_and_mapf_paths_come_back_from_the_markers() -> None:
    cubes = _marker(
        'ngr',
        Marker.CUBE_LIST,
        [(0.51, -0.5, 0.8), (0.51, -0.5, 0.82), (0.53, -0.5, 0.8), (0.51, -0.52, 0.9)],
    )
    path = _marker('mapf_paths', Marker.LINE_STRIP, [(0.6, -0.4, 0.85), (0.62, -0.42, 0.85)])
    scene = _marker('scene', Marker.CUBE, [])
    region = region_from_markers(
        MarkerArray(markers=[Marker(action=Marker.DELETEALL), scene, cubes, path])
    )
    assert region is not None
    centres, size, paths = region
    assert size == pytest.approx(0.02)
    assert sorted(map(tuple, centres.round(6).tolist())) == [
        (0.51, -0.52),
        (0.51, -0.5),
        (0.53, -0.5),
    ]
    assert len(paths) == 1
    np.testing.assert_allclose(paths[0], [[0.6, -0.4], [0.62, -0.42]])
    assert region_from_markers(MarkerArray(markers=[scene, path])) is None
