"""m4m_bag_play against bags it did not write: rosbag2's own talker bags (MCAP and sqlite3, as
recorded by ``ros2 bag``), and bags made with the `rosbags` writer that are multi-file with
messages before the metadata's start, zstd compressed, hold service events or unknown types,
or are unreadable. Every replay goes over DDS to a listener process (test/ros/bag_peers.py).
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip('rclpy')

from node_processes import wait_ready
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from m4m_ros.bags.source import BagSource, TopicKey

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
PEERS = Path(__file__).resolve().parent / 'bag_peers.py'
TALKER_BAGS = REPO / 'test' / 'data' / 'rosbag2'
DOMAIN = 31  # distinct per ROS test module (see test/ros/README.md)
STORE = get_typestore(Stores.ROS2_JAZZY)
STRING = 'std_msgs/msg/String'
T0 = 1_700_000_000_000_000_000
"""First stamp of the made bags [ns]."""


@pytest.fixture(scope='module')
def env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    environment = dict(os.environ)
    environment.update(
        ROS_DOMAIN_ID=str(DOMAIN),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(tmp_path_factory.mktemp('ros_log')),
        RMW_IMPLEMENTATION='rmw_fastrtps_cpp',
        PYTHONUNBUFFERED='1',
    )
    return environment


def replay(
    bag: Path, topics: list[str], env: dict[str, str], tmp: Path, *options: str
) -> tuple[list[dict[str, Any]], str]:
    """Play ``bag`` into a listener process; the rows it received and the player's output."""
    out = tmp / 'received.jsonl'
    listen = [sys.executable, str(PEERS), 'listen', str(out), '--topics', *topics, '--idle', '2']
    listener = subprocess.Popen(listen, env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert listener.stdout is not None
        assert wait_ready(listener.stdout)
        play = [str(BIN / 'm4m_bag_play'), str(bag), '--topics', *topics]
        play += ['--wait-for-subscribers', '15', '--delay', '0.5', *options]
        player = subprocess.run(
            play, env=env, capture_output=True, text=True, timeout=60, check=False
        )
        output = player.stdout + player.stderr
        assert player.returncode == 0, output
        assert listener.wait(timeout=30) == 0
    finally:
        listener.kill()
        listener.communicate()
    rows = [json.loads(line) for line in out.read_text(encoding='utf-8').splitlines()]
    return rows, output


def _strings(rows: list[dict[str, Any]], topic: str) -> list[str]:
    return [r['data'] for r in rows if r['topic'] == topic]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_rosbag2_talker_bag_plays_every_message_in_order(
    env: dict[str, str], tmp_path: Path, storage: str
) -> None:
    bag = TALKER_BAGS / f'talker_{storage}'
    with BagSource(bag) as source:
        stored = list(source.messages(source.topics))

    def deserialize(data: bytes, msgtype: str) -> Any:
        return STORE.deserialize_cdr(data, msgtype)

    expected_topic = [deserialize(d, k.msgtype).data for _, k, d in stored if k.topic == '/topic']
    logs = [deserialize(d, k.msgtype) for _, k, d in stored if k.topic == '/rosout']
    assert len(expected_topic) == 10
    assert len(logs) == 10
    rows, output = replay(bag, ['/topic', '/rosout'], env, tmp_path)
    assert 'played 20 messages' in output
    assert _strings(rows, '/topic') == expected_topic
    names = {log.name for log in logs}
    received_logs = [(r['name'], r['msg']) for r in rows if r['topic'] == '/rosout']
    assert [x for x in received_logs if x[0] in names] == [(log.name, log.msg) for log in logs]
    times = [r['time'] for r in rows if r['topic'] == '/topic']
    bag_span = (stored[-1][0] - stored[0][0]) / 1e9
    assert abs((times[-1] - times[0]) - bag_span) < 1.0  # about 4.5 s of original timing


def _string(text: str) -> bytes:
    return bytes(STORE.serialize_cdr(STORE.types[STRING](data=text), STRING))


def _write(path: Path, stamps: dict[int, str], storage: StoragePlugin, **compression: Any) -> None:
    writer = Writer(path, version=9, storage_plugin=storage)
    if compression:
        writer.set_compression(compression['mode'], CompressionFormat.ZSTD)
    with writer:
        chatter = writer.add_connection('/chatter', STRING, typestore=STORE)
        for stamp, text in sorted(stamps.items()):
            writer.write(chatter, stamp, _string(text))


def test_multi_file_bag_plays_messages_before_the_metadata_start(
    env: dict[str, str], tmp_path: Path
) -> None:
    """Two MCAP files with interleaved stamps; metadata starts at message 5 of 20."""
    stamps = {T0 + i * 100_000_000: str(i) for i in range(20)}
    halves = [dict(list(stamps.items())[k::2]) for k in (0, 1)]
    for k, half in enumerate(halves):
        _write(tmp_path / f'part{k}', half, StoragePlugin.MCAP)
    bag = tmp_path / 'multi'
    bag.mkdir()
    yaml = YAML(typ='safe')
    info = yaml.load((tmp_path / 'part0' / 'metadata.yaml').read_text())
    meta = info['rosbag2_bagfile_information']
    for k in (0, 1):
        shutil.move(tmp_path / f'part{k}' / f'part{k}.mcap', bag / f'multi_{k}.mcap')
    meta['relative_file_paths'] = ['multi_0.mcap', 'multi_1.mcap']
    meta['starting_time']['nanoseconds_since_epoch'] = T0 + 5 * 100_000_000
    meta['message_count'] = 20
    meta['topics_with_message_count'][0]['message_count'] = 20
    meta.pop('files')
    with (bag / 'metadata.yaml').open('w') as file:
        yaml.dump(info, file)

    rows, output = replay(bag, ['/chatter'], env, tmp_path, '--rate', '4', '--start-offset', '0')
    assert _strings(rows, '/chatter') == [str(i) for i in range(20)]
    assert 'played 20 messages' in output
    rows, output = replay(bag, ['/chatter'], env, tmp_path, '--rate', '4', '--start-offset', '1')
    assert _strings(rows, '/chatter') == [str(i) for i in range(10, 20)]


@pytest.mark.parametrize(
    'storage', [StoragePlugin.MCAP, StoragePlugin.SQLITE3], ids=['mcap', 'sqlite3']
)
@pytest.mark.parametrize(
    'mode', [CompressionMode.FILE, CompressionMode.MESSAGE], ids=['file', 'message']
)
def test_zstd_compressed_bag_plays_every_message(
    env: dict[str, str], tmp_path: Path, storage: StoragePlugin, mode: CompressionMode
) -> None:
    bag = tmp_path / 'compressed'
    _write(bag, {T0 + i * 50_000_000: f'z{i}' for i in range(12)}, storage, mode=mode)
    assert all(p.suffix == '.zstd' for p in bag.iterdir() if p.name != 'metadata.yaml') == (
        mode == CompressionMode.FILE
    )
    rows, output = replay(bag, ['/chatter'], env, tmp_path, '--rate', '2')
    assert _strings(rows, '/chatter') == [f'z{i}' for i in range(12)]
    assert 'played 12 messages' in output


def test_service_events_and_unknown_types_are_named_and_skipped(
    env: dict[str, str], tmp_path: Path
) -> None:
    bag = tmp_path / 'mixed'
    rihs = 'RIHS01_' + '0' * 64
    event_def = (
        'service_msgs/ServiceEventInfo info\nBasicTypes_Request[<=1] request\n'
        'BasicTypes_Response[<=1] response\n' + '=' * 80 + '\nMSG: test_msgs/srv/BasicTypes_Event'
    )
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        chatter = writer.add_connection('/chatter', STRING, typestore=STORE)
        event = writer.add_connection(
            '/basic/_service_event',
            'test_msgs/srv/BasicTypes_Event',
            msgdef=event_def,
            rihs01=rihs,
        )
        unknown = writer.add_connection(
            '/thing', 'no_such_pkg/msg/Thing', msgdef='int32 x\n', rihs01=rihs
        )
        for i in range(6):
            stamp = T0 + i * 100_000_000
            writer.write(chatter, stamp, _string(f's{i}'))
            writer.write(event, stamp + 1, b'\x00\x01\x00\x00garbage')
            writer.write(unknown, stamp + 2, b'\x00\x01\x00\x00\x07\x00\x00\x00')
    with BagSource(bag) as source:
        assert source.counts[TopicKey('/basic/_service_event', 'test_msgs/srv/BasicTypes_Event')]
    play = [str(BIN / 'm4m_bag_play'), str(bag), '--delay', '0', '--rate', '10']
    result = subprocess.run(play, env=env, capture_output=True, text=True, timeout=60, check=False)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    warning = next(line for line in output.splitlines() if 'skipping' in line)
    assert '/basic/_service_event' in warning
    assert 'service event' in warning
    assert '/thing' in warning
    assert 'no_such_pkg' in warning
    assert 'played 6 messages' in output
    rows, _ = replay(bag, ['/chatter'], env, tmp_path, '--rate', '4')
    assert _strings(rows, '/chatter') == [f's{i}' for i in range(6)]


def _truncated(bag: Path) -> None:
    storage = next(bag.glob('*.mcap'))
    data = storage.read_bytes()
    storage.write_bytes(data[: len(data) // 2])


def _corrupt_chunk(bag: Path) -> None:
    """The first record inside the first chunk (after the MCAP header) given a huge length."""
    storage = next(bag.glob('*.mcap'))
    data = bytearray(storage.read_bytes())
    (header_length,) = struct.unpack_from('<Q', data, 9)
    chunk = 8 + 9 + header_length
    assert data[chunk] == 0x06
    struct.pack_into('<Q', data, chunk + 9 + 40 + 1, 2**40)
    storage.write_bytes(bytes(data))


def _no_metadata(bag: Path) -> None:
    (bag / 'metadata.yaml').unlink()


def _bad_metadata(bag: Path) -> None:
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9\n')


@pytest.mark.parametrize(
    ('damage', 'reason'),
    [
        (_truncated, 'cannot read bag'),
        (_corrupt_chunk, 'cannot read bag'),
        (_no_metadata, 'm4m_bag_reindex'),
        (_bad_metadata, 'YAML'),
    ],
)
def test_unreadable_bag_exits_non_zero_with_one_line(
    env: dict[str, str], tmp_path: Path, damage: Any, reason: str
) -> None:
    bag = tmp_path / 'broken'
    _write(bag, {T0 + i * 10_000_000: 'x' * 200 for i in range(200)}, StoragePlugin.MCAP)
    damage(bag)
    play = [str(BIN / 'm4m_bag_play'), str(bag), '--delay', '0', '--rate', '100']
    result = subprocess.run(play, env=env, capture_output=True, text=True, timeout=60, check=False)
    lines = [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]
    assert result.returncode == 1, lines
    errors = [line for line in lines if 'ERROR' in line]
    assert len(errors) == 1, lines
    assert str(bag) in errors[0]
    assert reason in errors[0]
    assert not any('Traceback' in line for line in lines)


@pytest.mark.parametrize('tool', ['m4m_bag_record', 'm4m_bag_play', 'm4m_bag_reindex'])
def test_help_prints_usage_and_starts_nothing(
    env: dict[str, str], tmp_path: Path, tool: str
) -> None:
    target = tmp_path / 'bag'
    command = [str(BIN / tool), str(target), '--help']
    if tool == 'm4m_bag_record':
        command += ['--topics', '/chatter']
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: {tool}')
    assert '--help' in result.stdout
    assert result.stderr == ''
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []
