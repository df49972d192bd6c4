"""End to end over real DDS: a recorded perception bag → scene_ingestion → planner (with
arm_planner, mapf_planner, sim_validator ×2) → executor → sim_pr2, every node its own process.

The bag is recorded here from the perception stand-in (scene_publisher) for a level-0 reference
problem, with an object database written from that scene, then replayed with m4m_bag_play. The
Retrieve goal executes its plan; sim_pr2 must report the object retrieved and no violation, and
the plan must equal the one `m4m plan` (run as a command: the in-process planner) gives for the
scene scene_ingestion published, with the same seed. The shipped demo bag (problem
100013) is exercised by `make demo` and, through scene_ingestion, by test_bags.py.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from m4m_msgs.action import Retrieve  # noqa: E402
from m4m_msgs.msg import Scene as SceneMsg  # noqa: E402
from node_processes import SpinningNode, ros_env, start_node, stop_node, wait_for  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from m4m_core.plan.io import read_plan  # noqa: E402
from m4m_core.scene.library import load_reference_scene, save_scene  # noqa: E402
from m4m_core.scene.model import ObjectKind, Scene, Shape  # noqa: E402
from m4m_ros.action_client import LockedActionClient  # noqa: E402
from m4m_ros.conversions import plan_from_msg, scene_from_msg  # noqa: E402
from m4m_ros.qos import LATCHED  # noqa: E402

DOMAIN_ID = 14  # distinct per ROS test module (see test/ros/README.md)
TIMEOUT = 30.0
SCENE = '000010'
SEED = 3
BUDGET = 60.0
REAL_TIME_FACTOR = 5.0
"""sim_pr2's simulated seconds per wall second."""


def write_database(scene: Scene, path: Path) -> None:
    """An object database whose classes ``ref<scene>_obj<id>`` are the scene's objects."""
    classes = {}
    for obj in scene.objects:
        if obj.kind is ObjectKind.SHELF:
            continue
        hx, hy, hz = obj.half_extents
        classes[f'ref{scene.name}_obj{obj.id}'] = {
            'shape': 'box' if obj.shape is Shape.BOX else 'cylinder',
            'size': [2.0 * hx, 2.0 * hy, 2.0 * hz],
            'mass': obj.mass,
            'friction': obj.friction,
            'movable': obj.kind is ObjectKind.MOVABLE,
        }
    path.write_text(yaml.safe_dump({'classes': classes}))


class Client(SpinningNode):
    """Retrieve client plus subscribers of the ingested scene and sim_pr2's status."""

    def __init__(self) -> None:
        super().__init__('end_to_end_client', DOMAIN_ID)
        self.action = LockedActionClient(self.node, Retrieve, '/planner/retrieve')
        self.scene: SceneMsg | None = None
        self.status: dict[str, Any] = {}
        self.node.create_subscription(SceneMsg, '/scene_ingestion/scene', self._on_scene, LATCHED)
        self.node.create_subscription(String, '/sim_pr2/status', self._on_status, LATCHED)
        self.start()

    def _on_scene(self, msg: SceneMsg) -> None:
        self.scene = msg

    def _on_status(self, msg: String) -> None:
        self.status = json.loads(msg.data)

    def retrieve(self, goal: Retrieve.Goal, timeout: float) -> Retrieve.Result:
        assert self.action.wait_for_server(timeout_sec=TIMEOUT)  # type: ignore[no-untyped-call]  # rclpy's ActionClient.wait_for_server has no annotations
        future = self.action.send_goal_async(goal)
        assert wait_for(future.done)
        handle = future.result()
        assert handle is not None and handle.accepted
        result = handle.get_result_async()
        assert wait_for(result.done, timeout), 'no Retrieve result'
        return result.result().result


def _bag_tool(module: str, args: list[str], tmp: Path, timeout: float) -> None:
    command = [sys.executable, '-m', module, *args]
    done = subprocess.run(
        command, env=ros_env(tmp, DOMAIN_ID), capture_output=True, timeout=timeout, check=False
    )
    assert done.returncode == 0, done.stderr.decode()[-2000:]


@pytest.fixture(scope='module')
def suite(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, Client]]:
    tmp = tmp_path_factory.mktemp('end_to_end')
    scene = load_reference_scene(SCENE)
    database = tmp / 'objects.yaml'
    write_database(scene, database)
    perception = start_node(
        'scene_publisher',
        tmp,
        DOMAIN_ID,
        '-p',
        f"scene:='{SCENE}'",
        '-p',
        f'object_database:={database}',
    )
    try:
        record = ['m4m_ros.bags.record', str(tmp / 'bag'), '--topics', '/detections']
        _bag_tool('m4m_ros.bags.record', [*record[1:], '--duration', '2'], tmp, 40.0)
    finally:
        assert stop_node(perception) == 0
    nodes = [
        start_node(
            'scene_ingestion',
            tmp,
            DOMAIN_ID,
            '-p',
            f'object_database:={database}',
            '-p',
            f'ooi_id:={scene.ooi_id}',
        ),
        start_node('arm_planner', tmp, DOMAIN_ID),
        start_node('mapf_planner', tmp, DOMAIN_ID),
        start_node('sim_validator', tmp, DOMAIN_ID, name='sim_validator_0'),
        start_node('sim_validator', tmp, DOMAIN_ID, name='sim_validator_1'),
        start_node('planner', tmp, DOMAIN_ID),
        # The executor times a trajectory from its own reading of /clock, and sim_pr2 starts
        # it on receipt. At 5x real time, the PR2's 0.6 s goal-time tolerance would leave only
        # 0.12 s of wall time for that latency. One CI run under load exceeded that, so the
        # tolerance is scaled to keep the PR2's 0.6 s of wall time.
        start_node(
            'executor',
            tmp,
            DOMAIN_ID,
            '-p',
            'use_sim_time:=true',
            '-p',
            f'goal_time_tolerance:={0.6 * REAL_TIME_FACTOR}',
        ),
        start_node('sim_pr2', tmp, DOMAIN_ID, '-p', f'real_time_factor:={REAL_TIME_FACTOR}'),
    ]
    client = Client()
    try:
        yield tmp, client
    finally:
        client.close()
        codes = [stop_node(p) for p in nodes]
        logs = {p.name: p.read_text()[-1500:] for p in tmp.glob('*.log')}
        assert codes == [0] * len(nodes), (codes, logs)


def test_replayed_scene_is_planned_executed_and_equal_to_the_in_process_plan(
    suite: tuple[Path, Client],
) -> None:
    tmp, client = suite
    _bag_tool('m4m_ros.bags.replay', [str(tmp / 'bag'), '--wait-for-subscribers', '15'], tmp, 60.0)
    assert wait_for(lambda: client.scene is not None)
    assert client.scene is not None
    ingested = scene_from_msg(client.scene)
    reference = load_reference_scene(SCENE)
    assert {o.id: o.pose for o in ingested.objects} == {o.id: o.pose for o in reference.objects}
    assert wait_for(lambda: client.status.get('scene') is not None), 'sim_pr2 has no scene'
    goal = Retrieve.Goal(
        object_id=reference.ooi_id, algorithm='m4m', time_budget=BUDGET, seed=SEED, execute=True
    )
    result = client.retrieve(goal, BUDGET + 60.0)
    assert result.error_code == Retrieve.Result.SUCCESS, result.error_message
    assert result.seed == SEED
    assert wait_for(lambda: bool(client.status.get('retrieved')), 10.0), client.status
    assert client.status.get('violations', []) == [], client.status
    remote = plan_from_msg(result.plan)
    scene_file = save_scene(ingested, tmp / 'ingested.yaml')
    local_file = tmp / 'local_plan.json'
    command = [sys.executable, '-m', 'm4m_core.cli.main', 'plan', str(scene_file)]
    command += ['--budget', str(BUDGET), '--seed', str(SEED), '--out', str(local_file)]
    done = subprocess.run(command, capture_output=True, timeout=BUDGET + 60.0, check=False)
    assert done.returncode == 0, done.stdout.decode()[-2000:] + done.stderr.decode()[-2000:]
    local = read_plan(local_file)
    assert [s.kind for s in remote.steps] == [s.kind for s in local.steps]
    for ours, theirs in zip(remote.steps, local.steps, strict=True):
        assert ours.grasp_index == theirs.grasp_index
        assert ours.object_id == theirs.object_id
        a, b = ours.trajectory, theirs.trajectory
        assert len(a.points) == len(b.points)
        assert np.allclose([p.positions for p in a.points], [p.positions for p in b.points])
        times = [p.time_from_start for p in a.points]
        assert np.allclose(times, [p.time_from_start for p in b.points], atol=1e-8)
    assert result.statistics.planning_time > 0.0
    assert result.statistics.retrieval_time > 0.0
