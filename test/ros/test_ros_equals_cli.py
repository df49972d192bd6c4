"""The plan through the ROS suite is `m4m plan`'s, byte for byte, for a perceived scene.

Level-3 problem 300004 without its published pre-grasp (as scene_ingestion builds it from
detections) goes to the planner over real DDS, with arm_planner, mapf_planner and two
sim_validators as separate processes; `m4m plan` (a subprocess) plans the same scene from a YAML
file. Both derive the same pre-grasp (`m4m_core.scene.pregrasp`), validate pushes with the same
core (`PushValidation`), and carry every trajectory's exact point times across the messages, so
the plan files must be identical.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from m4m_msgs.action import Retrieve
from m4m_msgs.msg import Scene as SceneMsg
from node_processes import SpinningNode, ros_env, start_node, stop_node, wait_for

from m4m_core.plan.io import plan_to_json
from m4m_core.plan.model import StepKind
from m4m_core.scene.library import load_reference_scene, save_scene
from m4m_ros.action_client import LockedActionClient
from m4m_ros.conversions import plan_from_msg, scene_to_msg
from m4m_ros.qos import LATCHED

DOMAIN_ID = 24  # distinct per ROS test module (see test/ros/README.md)
NODES = (
    ('arm_planner', None),
    ('mapf_planner', None),
    ('sim_validator', 'sim_validator_0'),
    ('sim_validator', 'sim_validator_1'),
    ('planner', None),
)
BUDGET = 120.0


@pytest.fixture(scope='module')
def suite(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    tmp = tmp_path_factory.mktemp('ros_equals_cli')
    processes = [start_node(node, tmp, DOMAIN_ID, name=name) for node, name in NODES]
    try:
        yield tmp
    finally:
        codes = [stop_node(p) for p in processes]
        assert set(codes) == {0}, codes


def test_a_perceived_level_3_scene_gets_the_cli_plan_over_ros(suite: Path) -> None:
    scene = dataclasses.replace(load_reference_scene('300004'), pregrasp=None)
    scene_file = suite / 'perceived_300004.yaml'
    save_scene(scene, scene_file)
    cli_plan = suite / 'cli_plan.json'
    command = [sys.executable, '-m', 'm4m_core.cli.main', 'plan', str(scene_file)]
    cli = subprocess.Popen(
        [*command, '--budget', str(BUDGET), '--seed', '0', '--out', str(cli_plan)],
        env=ros_env(suite, DOMAIN_ID),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )

    client = SpinningNode('ros_equals_cli_client', DOMAIN_ID)
    publisher = client.node.create_publisher(SceneMsg, '/scene_ingestion/scene', LATCHED)
    action = LockedActionClient(client.node, Retrieve, '/planner/retrieve')
    client.start()
    try:
        publisher.publish(scene_to_msg(scene))
        assert action.wait_for_server(timeout_sec=60.0)  # type: ignore[no-untyped-call]  # rclpy's ActionClient has no annotations
        goal = Retrieve.Goal(
            object_id=scene.ooi_id, algorithm='m4m', time_budget=BUDGET, seed=0, execute=False
        )
        sent = action.send_goal_async(goal)
        assert wait_for(sent.done, 60.0)
        handle = sent.result()
        assert handle is not None and handle.accepted
        finished = handle.get_result_async()
        assert wait_for(finished.done, BUDGET + 60.0)
        result = finished.result().result
    finally:
        client.close()
    assert cli.wait(timeout=BUDGET + 60.0) == 0
    assert result.error_code == Retrieve.Result.SUCCESS, result.error_message
    ros_plan = plan_from_msg(result.plan)
    pushes = [s.object_id for s in ros_plan.steps if s.kind is StepKind.PUSH]
    assert len(pushes) >= 3, pushes
    assert plan_to_json(ros_plan) == cli_plan.read_text(), pushes
