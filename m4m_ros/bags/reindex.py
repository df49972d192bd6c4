"""m4m_bag_reindex: rebuild a killed bag's metadata.yaml from its storage files.

    m4m_bag_reindex BAG

A recorder killed without warning (SIGKILL, power loss) leaves no ``metadata.yaml``, and its
MCAP file ends without MCAP's summary and footer. m4m_bag_record flushes every complete chunk
(sqlite3: commits) at least every `m4m_ros.bags.record.FLUSH_PERIOD` seconds, so everything
received until then is on disk. This tool, like ``ros2 bag reindex``, cuts each MCAP file after
its last complete record and closes it with a footer without summary (readers then scan it),
and writes ``metadata.yaml`` (version 9) from what the storage files hold: their topics, types,
offered QoS, message counts and time span. A bag that is already complete gets a fresh
``metadata.yaml`` and unchanged storage files.
"""

from __future__ import annotations

import argparse
import struct
import sys
from collections.abc import Sequence
from io import StringIO
from pathlib import Path
from typing import Any

from rosbags.rosbag2.metadata import dump_qos_v9
from ruamel.yaml import YAML

from m4m_ros.bags import BagError
from m4m_ros.bags.source import READ_ERRORS, STORAGE_FILES, one_line

MCAP_MAGIC = b'\x89MCAP0\r\n'
DATA_END = b'\x0f' + struct.pack('<QI', 4, 0)
"""An MCAP Data End record (no data section checksum)."""
FOOTER = b'\x02' + struct.pack('<QQQI', 20, 0, 0, 0) + MCAP_MAGIC
"""An MCAP Footer record without summary, and the closing magic."""
FOOTER_SIZE = len(FOOTER)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='m4m_bag_reindex', description=__doc__.split('\n')[0])
    parser.add_argument('bag', type=Path, help='rosbag2 folder holding .mcap or .db3 files')
    return parser


def repair_mcap(path: Path) -> bool:
    """Close an MCAP file that ends without footer after its last complete record.

    Returns:
        True if the file was cut and closed, False if it was complete.

    Raises:
        BagError: if the file does not start as an MCAP file.
    """
    with path.open('r+b') as bio:
        if bio.read(8) != MCAP_MAGIC:
            msg = f'{path} does not start with the MCAP magic (empty or not MCAP)'
            raise BagError(msg)
        size = bio.seek(0, 2)
        if size >= 8 + FOOTER_SIZE:
            bio.seek(size - FOOTER_SIZE)
            tail = bio.read(FOOTER_SIZE)
            if tail[:9] == FOOTER[:9] and tail[-8:] == MCAP_MAGIC:
                return False
        end = 8
        while end + 9 <= size:
            bio.seek(end)
            op_, length = struct.unpack('<BQ', bio.read(9))
            if op_ in {0x02, 0x0F} or end + 9 + length > size:
                break  # a footer or data end of a broken close, or the cut record
            end += 9 + length
        bio.truncate(end)
        bio.seek(end)
        bio.write(DATA_END + FOOTER)
    return True


def _file_metadata(path: Path) -> tuple[Any, list[Any]]:
    """The opened storage's metadata and connections."""
    storage = STORAGE_FILES[path.suffix](path)
    storage.open()
    try:
        return storage.metadata, list(storage.connections)
    finally:
        storage.close()


def reindex(bag: Path) -> dict[str, int]:
    """Repair ``bag``'s MCAP files and write its ``metadata.yaml``; message count per topic.

    Raises:
        BagError: for a folder without storage files, of mixed storage, or unreadable ones.
    """
    if not bag.is_dir():
        msg = f'{bag} is not a bag folder'
        raise BagError(msg)
    files = sorted(p for p in bag.iterdir() if p.suffix in STORAGE_FILES)
    suffixes = {p.suffix for p in files}
    if len(suffixes) != 1:
        found = [p.name for p in files] or 'none'
        msg = f'{bag} must hold storage files of one kind (.mcap or .db3); found {found}'
        raise BagError(msg)
    storage_id = 'mcap' if suffixes == {'.mcap'} else 'sqlite3'
    entries = []
    topics: dict[tuple[str, str], dict[str, Any]] = {}
    for path in files:
        try:
            if storage_id == 'mcap':
                repair_mcap(path)
            meta, connections = _file_metadata(path)
        except READ_ERRORS as err:
            msg = f'cannot read {path}: {one_line(err)}'
            raise BagError(msg) from None
        count = meta.message_count
        start = meta.start_time if count else 0
        entries.append(
            (start, path.name, max(0, meta.end_time - 1 - start) if count else 0, count)
        )
        for connection in connections:
            key = (connection.topic, connection.msgtype)
            if key not in topics:
                topics[key] = {
                    'topic_metadata': {
                        'name': connection.topic,
                        'type': connection.msgtype,
                        'serialization_format': connection.ext.serialization_format,
                        'offered_qos_profiles': dump_qos_v9(connection.ext.offered_qos_profiles),
                        'type_description_hash': connection.digest,
                    },
                    'message_count': 0,
                }
            topics[key]['message_count'] += connection.msgcount
    entries.sort()
    _write_metadata(bag, storage_id, entries, list(topics.values()))
    return {topic: d['message_count'] for (topic, _), d in topics.items()}


def _write_metadata(
    bag: Path, storage_id: str, entries: list[tuple[int, str, int, int]], topics: list[Any]
) -> None:
    counted = [e for e in entries if e[3]]
    start = min((e[0] for e in counted), default=0)
    end = max((e[0] + e[2] for e in counted), default=0)
    info = {
        'version': 9,
        'storage_identifier': storage_id,
        'relative_file_paths': [name for _, name, _, _ in entries],
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(e[3] for e in entries),
        'topics_with_message_count': topics,
        'compression_format': '',
        'compression_mode': '',
        'files': [
            {
                'path': name,
                'starting_time': {'nanoseconds_since_epoch': first},
                'duration': {'nanoseconds': span},
                'message_count': count,
            }
            for first, name, span, count in entries
        ],
        'custom_data': None,
        'ros_distro': 'jazzy',
    }
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    text = StringIO()
    yaml.dump({'rosbag2_bagfile_information': info}, text)
    tmp = bag / 'metadata.yaml.tmp'
    tmp.write_text(text.getvalue(), encoding='utf-8')
    tmp.replace(bag / 'metadata.yaml')


def main(args: Sequence[str] | None = None) -> int:
    """Command line entry point (0 on success, 1 on a bag error).

    Args:
        args: the command line, program name first (default ``sys.argv``).
    """
    argv = list(args) if args is not None else sys.argv
    options = _parser().parse_args(argv[1:])
    try:
        counts = reindex(options.bag)
    except BagError as err:
        print(f'm4m_bag_reindex: {err}', file=sys.stderr)
        return 1
    total = sum(counts.values())
    print(f'reindexed {options.bag}: {total} messages {counts}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
