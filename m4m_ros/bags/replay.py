"""m4m_bag_play: replay a bag into the live graph with its original timing.

    m4m_bag_play BAG [--rate R] [--loop] [--topics T ...] [--start-offset SECONDS]
                 [--delay SECONDS] [--wait-for-subscribers SECONDS]

Reads rosbag2 (MCAP or sqlite3) and rosbag1 bags, ours or any other tool's, with `rosbags`'
``AnyReader``; a topic is replayed if its type is importable in rclpy (the standard messages and
``m4m_msgs``), others are skipped with a warning. Each message's raw CDR bytes are published by
a publisher of the matching rclpy type (rosbag1 messages are converted to CDR first), at the
bag's inter-message timing divided by ``--rate``. Topics recorded from latched (transient local)
publishers are replayed latched. ``--start-offset`` skips the bag's first seconds, ``--loop``
repeats until SIGINT, ``--delay`` waits before the first message (for discovery), and
``--wait-for-subscribers`` waits up to that long for every topic to have a subscriber.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.utilities import remove_ros_args, try_shutdown
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import ConnectionExtRosbag2

from m4m_ros.bags import BagError, default_typestore, message_class, playback_qos
from m4m_ros.shutdown import init_ros, running

LINGER = 0.5
"""Seconds to keep the publishers after the last message so that it is delivered."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='m4m_bag_play', description=__doc__.split('\n')[0])
    parser.add_argument('bag', type=Path, help='rosbag2 folder (or rosbag1 .bag file)')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor (> 0)')
    parser.add_argument('--loop', action='store_true', help='replay until SIGINT')
    parser.add_argument('--topics', nargs='+', default=None, help='only these topics')
    parser.add_argument(
        '--start-offset', type=float, default=0.0, help='skip this many seconds of the bag'
    )
    parser.add_argument(
        '--delay', type=float, default=1.0, help='seconds to wait before the first message'
    )
    parser.add_argument(
        '--wait-for-subscribers',
        type=float,
        default=0.0,
        help='wait up to this many seconds for every topic to have a subscriber',
    )
    return parser


def _sleep_until(deadline: float) -> bool:
    """Sleep until the monotonic ``deadline``; False if the process was told to stop meanwhile."""
    while running():
        left = deadline - time.monotonic()
        if left <= 0:
            return True
        time.sleep(min(left, 0.05))
    return False


class BagPlayer(Node):
    """Publishers for a bag's topics, and the timed replay loop."""

    def __init__(self, reader: AnyReader, topics: Sequence[str] | None) -> None:
        super().__init__('m4m_bag_play')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        self.reader = reader
        self.publishers_by_id: dict[int, Any] = {}
        self.connections: list[Any] = []
        wanted = None if topics is None else {t if t.startswith('/') else f'/{t}' for t in topics}
        if wanted is not None:
            absent = sorted(wanted - {c.topic for c in reader.connections})
            if absent:
                msg = f'topics {absent} are not in the bag (it has {sorted(reader.topics)})'
                raise BagError(msg)
        publishers: dict[tuple[str, str], Any] = {}
        for connection in reader.connections:
            if wanted is not None and connection.topic not in wanted:
                continue
            try:
                cls = message_class(connection.msgtype)
            except BagError as err:
                self._log.warning(f'skipping {connection.topic}: {err}')
                continue
            key = (connection.topic, connection.msgtype)
            if key not in publishers:
                offered = (
                    connection.ext.offered_qos_profiles
                    if isinstance(connection.ext, ConnectionExtRosbag2)
                    else []
                )
                publishers[key] = self.create_publisher(
                    cls, connection.topic, playback_qos(offered)
                )
            self.publishers_by_id[id(connection)] = publishers[key]
            self.connections.append(connection)
        if not self.connections:
            msg = 'nothing to replay: no topic of the bag has a type known to rclpy'
            raise BagError(msg)

    def wait_for_subscribers(self, timeout: float) -> None:
        """Wait up to ``timeout`` s until every replayed topic has a subscriber."""
        deadline = time.monotonic() + timeout
        topics = {c.topic for c in self.connections}
        while time.monotonic() < deadline and running():
            if all(self.count_subscribers(t) > 0 for t in topics):
                return
            time.sleep(0.05)
        lonely = sorted(t for t in topics if self.count_subscribers(t) == 0)
        if lonely:
            self._log.warning(f'no subscriber on {lonely} after {timeout:g} s; playing anyway')

    def _raw(self, connection: Any, data: bytes) -> bytes:
        if isinstance(connection.ext, ConnectionExtRosbag2):
            return bytes(data)
        return bytes(self.reader.typestore.ros1_to_cdr(data, connection.msgtype))

    def play_once(self, rate: float, start_offset: float) -> int:
        """Replay the bag once with its timing; returns the number of messages published."""
        start = self.reader.start_time + round(start_offset * 1e9)
        wall_start = time.monotonic()
        published = 0
        for connection, stamp, data in self.reader.messages(self.connections, start=start):
            if not _sleep_until(wall_start + (stamp - start) / 1e9 / rate):
                break
            self.publishers_by_id[id(connection)].publish(self._raw(connection, data))
            published += 1
        return published


def play(
    bag: Path,
    *,
    rate: float = 1.0,
    loop: bool = False,
    topics: Sequence[str] | None = None,
    start_offset: float = 0.0,
    delay: float = 1.0,
    wait_for_subscribers: float = 0.0,
) -> int:
    """Replay ``bag`` (call after ``rclpy.init``); returns the number of messages published.

    Raises:
        BagError: for an unreadable bag, unknown topics, nothing replayable, or a bad option.
    """
    if not rate > 0:
        msg = f'--rate must be > 0, got {rate}'
        raise BagError(msg)
    if start_offset < 0:
        msg = f'--start-offset must be >= 0 s, got {start_offset}'
        raise BagError(msg)
    try:
        with AnyReader([bag], default_typestore=default_typestore()) as reader:
            node = BagPlayer(reader, topics)
            log = node.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
            try:
                if wait_for_subscribers > 0:
                    node.wait_for_subscribers(wait_for_subscribers)
                _sleep_until(time.monotonic() + delay)
                played = node.play_once(rate, start_offset)
                while loop and running():
                    played += node.play_once(rate, start_offset)
                _sleep_until(time.monotonic() + LINGER)
                log.info(f'played {played} messages from {bag}')
                return played
            finally:
                node.destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations
    except (AnyReaderError, FileNotFoundError) as err:
        msg = f'cannot read bag {bag}: {err}'
        raise BagError(msg) from err


def main(args: Sequence[str] | None = None) -> int:
    """Command line entry point (0 on success, 1 on a bag error).

    Args:
        args: the command line, program name first (default ``sys.argv``).
    """
    argv = list(args) if args is not None else sys.argv
    options = _parser().parse_args(remove_ros_args(args=argv)[1:])
    init_ros(argv)
    try:
        play(
            options.bag,
            rate=options.rate,
            loop=options.loop,
            topics=options.topics,
            start_offset=options.start_offset,
            delay=options.delay,
            wait_for_subscribers=options.wait_for_subscribers,
        )
    except BagError as err:
        rclpy.logging.get_logger('m4m_bag_play').error(str(err))  # type: ignore[no-untyped-call]  # rclpy.logging has no annotations
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
