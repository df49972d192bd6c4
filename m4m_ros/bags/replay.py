"""m4m_bag_play: replay a bag into the live graph with its original timing.

    m4m_bag_play BAG [--rate R] [--loop] [--topics T ...] [--start-offset SECONDS]
                 [--delay SECONDS] [--wait-for-subscribers SECONDS]

Reads any rosbag2 bag, ours or ``ros2 bag``'s (a folder, or one ``.mcap`` or ``.db3`` file; see
`m4m_ros.bags.source`). A topic is replayed if its type is a message type importable in rclpy
(the standard messages and ``m4m_msgs``); the others (service events, unknown types) are named
in a warning and skipped. Each message's raw CDR bytes are published by a publisher of the
matching rclpy type, in timestamp order at the bag's inter-message timing divided by
``--rate``. Topics recorded from latched (transient local) publishers are replayed latched.
``--start-offset`` skips the first seconds after the first stored message (0: play from it),
``--loop`` repeats until SIGINT, ``--delay`` waits before the first message (for discovery), and
``--wait-for-subscribers`` waits up to that long for every topic to have a subscriber. A bag that
cannot be read ends the program with exit code 1 and one error line.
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

from m4m_ros.bags import BagError, message_class, playback_qos
from m4m_ros.bags.source import BagSource, TopicKey
from m4m_ros.shutdown import init_ros, running

LINGER = 0.5
"""Seconds to keep the publishers after the last message so that it is delivered."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='m4m_bag_play', description=__doc__.split('\n')[0])
    parser.add_argument('bag', type=Path, help='rosbag2 folder, or one .mcap or .db3 file')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor (> 0)')
    parser.add_argument('--loop', action='store_true', help='replay until SIGINT')
    parser.add_argument('--topics', nargs='+', default=None, help='only these topics')
    parser.add_argument(
        '--start-offset',
        type=float,
        default=0.0,
        help='skip this many seconds after the first message',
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


def _playable(key: TopicKey) -> str | None:
    """Why the stream ``key`` cannot be replayed, or None if it can."""
    parts = key.msgtype.split('/')
    if len(parts) == 3 and parts[1] == 'srv':
        return f'{key.msgtype} is a service event type (only message topics are replayed)'
    try:
        message_class(key.msgtype)
    except BagError as err:
        return str(err)
    return None


class BagPlayer(Node):
    """Publishers for a bag's topics, and the timed replay loop."""

    def __init__(self, source: BagSource, topics: Sequence[str] | None) -> None:
        super().__init__('m4m_bag_play')
        self._log = self.get_logger()  # type: ignore[no-untyped-call]  # rclpy's Node.get_logger has no annotations
        self.source = source
        self.publishers_by_key: dict[TopicKey, Any] = {}
        names = {k.topic for k in source.topics}
        wanted = None if topics is None else {t if t.startswith('/') else f'/{t}' for t in topics}
        if wanted is not None and (absent := sorted(wanted - names)):
            msg = f'topics {absent} are not in the bag (it has {sorted(names)})'
            raise BagError(msg)
        skipped = []
        for key, offered in source.topics.items():
            if wanted is not None and key.topic not in wanted:
                continue
            reason = _playable(key)
            if reason is not None:
                skipped.append(f'{key.topic} ({reason})')
                continue
            cls = message_class(key.msgtype)
            self.publishers_by_key[key] = self.create_publisher(
                cls, key.topic, playback_qos(offered)
            )
        if skipped:
            self._log.warning(f'skipping {len(skipped)} topic(s): {"; ".join(skipped)}')
        if not self.publishers_by_key:
            msg = 'nothing to replay: no selected topic of the bag has a type known to rclpy'
            raise BagError(msg)

    def wait_for_subscribers(self, timeout: float) -> None:
        """Wait up to ``timeout`` s until every replayed topic has a subscriber."""
        deadline = time.monotonic() + timeout
        topics = {k.topic for k in self.publishers_by_key}
        while time.monotonic() < deadline and running():
            if all(self.count_subscribers(t) > 0 for t in topics):
                return
            time.sleep(0.05)
        lonely = sorted(t for t in topics if self.count_subscribers(t) == 0)
        if lonely:
            self._log.warning(f'no subscriber on {lonely} after {timeout:g} s; playing anyway')

    def play_once(self, rate: float, start_offset: float) -> int:
        """Replay the bag once with its timing; returns the number of messages published.

        ``start_offset`` [s] counts from the first stored message of the replayed topics.

        Raises:
            BagError: if a full replay read fewer messages than the storage files index.
        """
        first = self.source.first_stamp(self.publishers_by_key)
        published = 0
        if first is not None:
            start = first + round(start_offset * 1e9)
            wall_start = time.monotonic()
            for stamp, key, data in self.source.messages(self.publishers_by_key, start=start):
                if not _sleep_until(wall_start + (stamp - start) / 1e9 / rate):
                    return published
                self.publishers_by_key[key].publish(data)
                published += 1
        indexed = sum(self.source.counts.get(k, 0) for k in self.publishers_by_key)
        if start_offset == 0 and published < indexed:
            msg = (
                f'cannot read bag {self.source.path}: only {published} of its {indexed} indexed'
                ' messages could be read (a corrupt storage file?)'
            )
            raise BagError(msg)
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
    with BagSource(bag) as source:
        node = BagPlayer(source, topics)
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
