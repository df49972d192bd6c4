"""m4m_bag_record: record topics of the live graph into a rosbag2 bag (MCAP by default).

    m4m_bag_record OUTPUT --topics /detections [/other ...] [--storage mcap|sqlite3]
                   [--duration SECONDS] [--discovery-timeout SECONDS]

Waits until every topic has a publisher (its type comes from the graph), then records raw CDR
from ``raw=True`` subscriptions, stamped with the receive time, until ``--duration`` has passed
or SIGINT/SIGTERM. Received messages reach the disk at least every `FLUSH_PERIOD` (0.5 s), so a
recorder killed outright (SIGKILL) loses only the last moments: ``m4m_bag_reindex OUTPUT`` then
writes the missing ``metadata.yaml`` (and closes the MCAP file). The subscription matches the
publishers: reliable unless one is best effort, transient local (so latched messages are
recorded too) if all are. Types are registered from
the standard Jazzy typestore and our ``.msg`` files (`m4m_ros.bags.typestore_for`).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args, try_shutdown
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from m4m_ros.bags import BagError, bag_qos, message_class, typestore_for
from m4m_ros.shutdown import STOP_POLL, init_ros, running

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
BAG_VERSION: Literal[9] = 9
"""rosbag2 metadata version written (Jazzy's)."""
FLUSH_PERIOD = 0.5
"""Seconds between flushes of the received messages to disk (what a SIGKILL can lose)."""


def flush(writer: Writer) -> None:
    """Put every message written so far on disk, readable after a kill of the process.

    MCAP: the pending chunk is closed (with its message indexes) and the file flushed; sqlite3:
    the transaction is committed. `rosbags`' Writer only does this when it closes, so its
    storage writer is reached directly. ``m4m_bag_reindex`` makes a killed bag whole again.
    """
    storage = writer.storage
    if isinstance(storage, McapWriter):
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()
    elif isinstance(storage, Sqlite3Writer):
        storage.conn.commit()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='m4m_bag_record', description=__doc__.split('\n')[0])
    parser.add_argument('output', type=Path, help='bag folder to create (must not exist)')
    parser.add_argument('--topics', nargs='+', required=True, help='topics to record')
    parser.add_argument('--storage', choices=sorted(STORAGES), default='mcap')
    parser.add_argument(
        '--duration', type=float, default=0.0, help='stop after this many seconds (0: on SIGINT)'
    )
    parser.add_argument(
        '--discovery-timeout',
        type=float,
        default=10.0,
        help='seconds to wait for every topic to have a publisher',
    )
    return parser


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else f'/{topic}'


class BagRecorder(Node):
    """Raw subscriptions that write every message into an open `rosbags` writer."""

    def __init__(self) -> None:
        super().__init__('m4m_bag_record')
        self.counts: dict[str, int] = {}

    def discover(self, topics: Sequence[str], timeout: float, executor: Any) -> dict[str, str]:
        """Topic → message type, once every topic has a publisher.

        Raises:
            BagError: naming the topics still without a publisher after ``timeout`` seconds,
                or one with several types.
        """
        deadline = time.monotonic() + timeout
        while True:
            graph = dict(self.get_topic_names_and_types())
            found = {t: graph[t] for t in topics if self.count_publishers(t) and t in graph}
            if len(found) == len(topics):
                break
            if time.monotonic() > deadline:
                missing = [t for t in topics if t not in found]
                msg = f'no publisher on {missing} after {timeout:g} s'
                raise BagError(msg)
            executor.spin_once(timeout_sec=0.1)
        for topic, types in found.items():
            if len(types) != 1:
                msg = f'topic {topic} has several types {types}; cannot record it'
                raise BagError(msg)
        return {topic: types[0] for topic, types in found.items()}

    def subscription_qos(self, topic: str) -> tuple[QoSProfile, list[QoSProfile]]:
        """The QoS to subscribe with, and the publishers' offered profiles."""
        offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
        reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
        latched = bool(offered) and all(
            p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered
        )
        profile = QoSProfile(  # type: ignore[no-untyped-call]  # rclpy's QoSProfile.__init__ has no annotations
            history=HistoryPolicy.KEEP_LAST,
            depth=100,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        return profile, offered

    def record(self, writer: Writer, types: dict[str, str], store: Any) -> None:
        """Add a bag connection and a raw subscription per topic."""
        for topic, msgtype in types.items():
            qos, offered = self.subscription_qos(topic)
            connection = writer.add_connection(
                topic,
                msgtype,
                typestore=store,
                offered_qos_profiles=[bag_qos(p) for p in offered],
            )
            self.counts[topic] = 0

            def write(data: bytes, topic: str = topic, connection: Any = connection) -> None:
                writer.write(connection, time.time_ns(), data)
                self.counts[topic] += 1

            self.create_subscription(message_class(msgtype), topic, write, qos, raw=True)


def record(
    output: Path, topics: Sequence[str], storage: str, duration: float, timeout: float
) -> dict[str, int]:
    """Record until ``duration`` (0: until shutdown); returns the message count per topic.

    Call after ``rclpy.init``.

    Raises:
        BagError: for a missing publisher, an unknown type or an existing output folder.
    """
    if output.exists():
        msg = f'{output} exists already; choose a new bag folder'
        raise BagError(msg)
    node = BagRecorder()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    log = node.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
    try:
        wanted = [_absolute(t) for t in topics]
        types = node.discover(wanted, timeout, executor)
        store = typestore_for(types.values())
        with Writer(output, version=BAG_VERSION, storage_plugin=STORAGES[storage]) as writer:
            node.record(writer, types, store)
            log.info(f'recording {sorted(types)} into {output} ({storage})')
            end = time.monotonic() + duration if duration > 0 else None
            flushed = time.monotonic()
            flush(writer)
            try:
                while running() and (end is None or time.monotonic() < end):
                    executor.spin_once(timeout_sec=STOP_POLL)
                    if time.monotonic() - flushed >= FLUSH_PERIOD:
                        flush(writer)
                        flushed = time.monotonic()
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
        log.info(f'wrote {output}: {node.counts}')
        return dict(node.counts)
    finally:
        executor.shutdown()
        node.destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations


def main(args: Sequence[str] | None = None) -> int:
    """Command line entry point (0 on success, 1 on a bag error)."""
    argv = list(args) if args is not None else sys.argv
    options = _parser().parse_args(remove_ros_args(args=argv)[1:])
    init_ros(argv)
    try:
        record(
            options.output,
            options.topics,
            options.storage,
            options.duration,
            options.discovery_timeout,
        )
    except BagError as err:
        rclpy.logging.get_logger('m4m_bag_record').error(str(err))  # type: ignore[no-untyped-call]  # rclpy.logging has no annotations
        return 1
    finally:
        try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
