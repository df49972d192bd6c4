"""Peer processes for the bag tests: a listener and a talker, each a real rclpy process.

    python bag_peers.py listen OUT.jsonl --topics /topic /rosout [--idle 3]
    python bag_peers.py talk --topic /chatter --rate 20

``listen`` writes one JSON line per message (topic, receive time [s since the epoch], and for
``std_msgs/String`` its data, for ``rcl_interfaces/Log`` the logger name and text) and flushes
it at once; after its first message it exits 0 once no message came for ``--idle`` seconds, or
on SIGINT/SIGTERM. It prints ``ready`` when its subscriptions exist. ``talk`` publishes
``String`` messages ``0``, ``1``, ... at ``--rate`` Hz until stopped.
"""

from __future__ import annotations

import argparse
import functools
import json
import signal
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
import rclpy.utilities
from rcl_interfaces.msg import Log
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

STOP: list[bool] = []


def _stop(*_: Any) -> None:
    STOP.append(True)


def listen(out: Path, topics: list[str], idle: float) -> None:
    node = rclpy.create_node('m4m_bag_listener')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)  # type: ignore[no-untyped-call]  # rclpy's QoSProfile.__init__ has no annotations
    last = [0.0]
    with out.open('w', encoding='utf-8') as file:

        def write(topic: str, msg: Any) -> None:
            if isinstance(msg, Log):
                row: dict[str, Any] = {'topic': topic, 'name': msg.name, 'msg': msg.msg}
            else:
                row = {'topic': topic, 'data': msg.data}
            row['time'] = time.time()
            file.write(json.dumps(row) + '\n')
            file.flush()
            last[0] = time.monotonic()

        for topic in topics:
            msg_type = Log if topic == '/rosout' else String
            node.create_subscription(msg_type, topic, functools.partial(write, topic), qos)
        print('ready', flush=True)
        while not STOP and not (last[0] and time.monotonic() - last[0] > idle):
            rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations


def talk(topic: str, rate: float) -> None:
    node = rclpy.create_node('m4m_bag_talker')
    publisher = node.create_publisher(String, topic, 10)
    count = 0
    next_time = time.monotonic()
    while not STOP:
        publisher.publish(String(data=str(count)))
        count += 1
        next_time += 1.0 / rate
        while not STOP and time.monotonic() < next_time:
            rclpy.spin_once(node, timeout_sec=max(0.0, min(0.01, next_time - time.monotonic())))
    node.destroy_node()  # type: ignore[no-untyped-call]  # rclpy's Node.destroy_node has no annotations


def main() -> int:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest='command', required=True)
    listener = sub.add_parser('listen')
    listener.add_argument('out', type=Path)
    listener.add_argument('--topics', nargs='+', required=True)
    listener.add_argument('--idle', type=float, default=3.0)
    talker = sub.add_parser('talk')
    talker.add_argument('--topic', default='/chatter')
    talker.add_argument('--rate', type=float, default=20.0)
    options = parser.parse_args()
    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        if options.command == 'listen':
            listen(options.out, options.topics, options.idle)
        else:
            talk(options.topic, options.rate)
    finally:
        rclpy.utilities.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
