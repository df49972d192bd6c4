"""Bag record and replay over real DDS: m4m_bag_record (MCAP, sqlite3), m4m_bag_play into
scene_ingestion (the shipped demo bag and a recorded one), a foreign std_msgs bag, and a
recorder killed with SIGKILL whose bag m4m_bag_reindex makes whole again.
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip('rclpy')

from m4m_msgs.msg import Scene as SceneMsg  # noqa: E402
from node_processes import stop_node  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from m4m_core.scene.library import load_reference_scene  # noqa: E402
from m4m_ros.bags import default_typestore  # noqa: E402
from m4m_ros.conversions import scene_from_msg  # noqa: E402
from m4m_ros.qos import LATCHED, RELIABLE_STREAM  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
DEMO_PROBLEM = '100013'
"""The reference problem of the shipped demo bag and the object database's ref classes."""
DEMO_BAG = REPO / 'm4m_ros' / 'data' / 'bags' / f'scene_{DEMO_PROBLEM}'
DOMAIN = 11  # distinct per ROS test module (see test/ros/README.md)
REFERENCE = load_reference_scene(DEMO_PROBLEM)


@pytest.fixture(scope='module')
def ros_env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    log = tmp_path_factory.mktemp('ros_log')
    with pytest.MonkeyPatch.context() as patch:
        for name, value in {
            'ROS_DOMAIN_ID': str(DOMAIN),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'ROS_LOG_DIR': str(log),
            'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
        }.items():
            patch.setenv(name, value)
        yield dict(os.environ)


def _start(command: list[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    with log.open('wb') as out:
        return subprocess.Popen(command, env=env, stdout=out, stderr=subprocess.STDOUT)


def _node(name: str) -> list[str]:
    return [str(BIN / name), '--ros-args', '--params-file', str(REPO / 'config' / f'{name}.yaml')]


def _stop(process: subprocess.Popen[bytes], log: Path) -> None:
    assert stop_node(process) == 0, log.read_text(errors='replace')


def _finish(process: subprocess.Popen[bytes], log: Path, timeout: float = 30.0) -> None:
    try:
        code = process.wait(timeout=timeout)
    finally:
        process.kill()
    assert code == 0, log.read_text(errors='replace')


def _read(bag: Path) -> tuple[list[Any], list[int], list[Any]]:
    """Connections, receive stamps [ns] and deserialized messages of a bag."""
    with AnyReader([bag], default_typestore=default_typestore()) as reader:
        rows = [(c, t, reader.deserialize(d, c.msgtype)) for c, t, d in reader.messages()]
        return list(reader.connections), [t for _, t, _ in rows], [m for _, _, m in rows]


@pytest.fixture(scope='module')
def recorded(ros_env: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """2 s of scene_publisher's /detections, recorded into an MCAP and a sqlite3 bag at once."""
    folder = tmp_path_factory.mktemp('bags')
    publisher = _start(_node('scene_publisher'), ros_env, folder / 'publisher.log')
    bags = {}
    try:
        recorders = []
        for storage in ('mcap', 'sqlite3'):
            bags[storage] = folder / f'detections_{storage}'
            command = [str(BIN / 'm4m_bag_record'), str(bags[storage]), '--topics', 'detections']
            command += ['--storage', storage, '--duration', '2']
            log = folder / f'record_{storage}.log'
            recorders.append((_start(command, ros_env, log), log))
        for recorder, log in recorders:
            _finish(recorder, log)
    finally:
        _stop(publisher, folder / 'publisher.log')
    return bags


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_recorder_writes_the_published_detections(recorded: dict[str, Path], storage: str) -> None:
    bag = recorded[storage]
    suffix = '.mcap' if storage == 'mcap' else '.db3'
    assert [p.suffix for p in bag.iterdir() if p.name != 'metadata.yaml'] == [suffix]
    connections, stamps, messages = _read(bag)
    assert [(c.topic, c.msgtype) for c in connections] == [
        ('/detections', 'm4m_msgs/msg/ObjectDetectionArray')
    ]
    assert 6 <= len(messages) <= 14  # 2 s at 5 Hz
    gaps = sorted(b - a for a, b in itertools.pairwise(stamps))
    assert 0.1e9 < gaps[len(gaps) // 2] < 0.3e9  # median spacing about 0.2 s
    detections = messages[-1].detections
    expected = [o for o in REFERENCE.objects if o not in REFERENCE.shelf_parts]
    assert [d.id for d in detections] == [str(o.id) for o in expected]
    assert [d.class_id for d in detections] == [f'ref{DEMO_PROBLEM}_obj{o.id}' for o in expected]
    for detection, obj in zip(detections, expected, strict=True):
        p = detection.pose.position
        assert (p.x, p.y, p.z) == obj.pose.position
        assert (detection.size.x, detection.size.y, detection.size.z) == (0.0, 0.0, 0.0)


class _Listener:
    def __init__(self, topics: dict[str, Any]) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('m4m_test_listener', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[tuple[float, Any]]] = {t: [] for t in topics}
        for topic, (msg_type, qos) in topics.items():
            self.node.create_subscription(
                msg_type,
                topic,
                lambda m, t=topic: self.received[t].append((time.monotonic(), m)),
                qos,
            )

    def spin_while(self, process: subprocess.Popen[bytes], timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while process.poll() is None and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        for _ in range(20):
            self.executor.spin_once(timeout_sec=0.02)

    def spin_until(self, topic: str, timeout: float = 15.0) -> None:
        """Spin until a message on ``topic`` arrived (discovery can take seconds)."""
        deadline = time.monotonic() + timeout
        while not self.received[topic] and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.parametrize('source', ['demo_mcap', 'recorded_sqlite3'])
def test_replay_into_scene_ingestion_gives_the_reference_scene(
    ros_env: dict[str, str], recorded: dict[str, Path], tmp_path: Path, source: str
) -> None:
    bag = DEMO_BAG if source == 'demo_mcap' else recorded['sqlite3']
    listener = _Listener({'/scene_ingestion/scene': (SceneMsg, LATCHED)})
    ingestion = _start(_node('scene_ingestion'), ros_env, tmp_path / 'ingestion.log')
    try:
        play = [str(BIN / 'm4m_bag_play'), str(bag), '--wait-for-subscribers', '10']
        player = _start([*play, '--delay', '0.3'], ros_env, tmp_path / 'play.log')
        listener.spin_while(player)
        _finish(player, tmp_path / 'play.log')
        listener.spin_until('/scene_ingestion/scene')  # latched: it comes once matched
    finally:
        _stop(ingestion, tmp_path / 'ingestion.log')
        scenes = [m for _, m in listener.received['/scene_ingestion/scene']]
        listener.close()
    assert len(scenes) == 1, (tmp_path / 'ingestion.log').read_text()
    scene = scene_from_msg(scenes[0])
    unnamed = tuple(replace(o, name='') for o in scene.objects)
    assert unnamed == tuple(replace(o, name='') for o in REFERENCE.objects)
    assert scene.ooi_id == REFERENCE.ooi_id
    assert 'played' in (tmp_path / 'play.log').read_text()


def test_foreign_std_msgs_bag_replays_with_rate_offset_and_topic_filter(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    string_type = store.types['std_msgs/msg/String']
    bag = tmp_path / 'foreign'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
        noise = writer.add_connection('/noise', 'std_msgs/msg/String', typestore=store)
        start = 1_700_000_000_000_000_000
        for i in range(5):
            stamp = start + i * 250_000_000
            data = store.serialize_cdr(string_type(data=f'm{i}'), 'std_msgs/msg/String')
            writer.write(chatter, stamp, bytes(data))
            writer.write(noise, stamp + 1, bytes(data))

    listener = _Listener(
        {'/chatter': (String, RELIABLE_STREAM), '/noise': (String, RELIABLE_STREAM)}
    )
    try:
        command = [str(BIN / 'm4m_bag_play'), str(bag), '--topics', '/chatter', '--rate', '2']
        command += ['--start-offset', '0.3', '--wait-for-subscribers', '10', '--delay', '0.3']
        player = _start(command, ros_env, tmp_path / 'play.log')
        listener.spin_while(player)
        _finish(player, tmp_path / 'play.log')
    finally:
        received = listener.received
        listener.close()
    assert [m.data for _, m in received['/chatter']] == ['m2', 'm3', 'm4']
    assert received['/noise'] == []
    span = received['/chatter'][-1][0] - received['/chatter'][0][0]
    assert 0.15 < span < 0.6  # 0.5 s of bag at rate 2


PEERS = Path(__file__).resolve().parent / 'bag_peers.py'
TALK_RATE = 20.0
"""Hz of the talker whose stream the killed recorder records."""


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_recorder_killed_with_sigkill_keeps_all_but_the_last_moments(
    ros_env: dict[str, str], tmp_path: Path, storage: str
) -> None:
    """A 20 Hz talker; a listener process tells which message was the last one out at the kill."""
    talker = _start(
        [sys.executable, str(PEERS), 'talk', '--topic', '/chatter'],
        ros_env,
        tmp_path / 'talker.log',
    )
    received = tmp_path / 'received.jsonl'
    listen = [sys.executable, str(PEERS), 'listen', str(received), '--topics', '/chatter']
    listener = _start([*listen, '--idle', '60'], ros_env, tmp_path / 'listener.log')
    bag = tmp_path / 'killed'
    log = tmp_path / 'record.log'
    try:
        command = [str(BIN / 'm4m_bag_record'), str(bag), '--topics', '/chatter']
        recorder = _start([*command, '--storage', storage], ros_env, log)
        deadline = time.monotonic() + 30
        while 'recording' not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert 'recording' in log.read_text(), log.read_text()
        time.sleep(4.0)
        recorder.kill()
        recorder.wait(timeout=10)
        last_out = int(json.loads(received.read_text().splitlines()[-1])['data'])
    finally:
        for process in (talker, listener):
            process.terminate()
            process.wait(timeout=10)
    assert not (bag / 'metadata.yaml').exists()
    reindex = subprocess.run(
        [str(BIN / 'm4m_bag_reindex'), str(bag)], capture_output=True, text=True, check=False
    )
    assert reindex.returncode == 0, reindex.stderr
    _, stamps, messages = _read(bag)
    numbers = [int(m.data) for m in messages]
    print(
        f'{storage}: recovered {len(numbers)} messages {numbers[0]}..{numbers[-1]}, '
        f'last published before the kill {last_out}'
    )
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))  # none lost between
    assert numbers[-1] >= last_out - 1.5 * TALK_RATE
    assert len(numbers) >= 2.0 * TALK_RATE  # 4 s recorded, at most 1.5 s lost
    assert stamps == sorted(stamps)

    replay_listener = _Listener({'/chatter': (String, RELIABLE_STREAM)})
    try:
        play = [str(BIN / 'm4m_bag_play'), str(bag), '--wait-for-subscribers', '10']
        player = _start([*play, '--delay', '0.3', '--rate', '4'], ros_env, tmp_path / 'play.log')
        replay_listener.spin_while(player)
        _finish(player, tmp_path / 'play.log')
    finally:
        replayed = [int(m.data) for _, m in replay_listener.received['/chatter']]
        replay_listener.close()
    assert replayed == numbers
