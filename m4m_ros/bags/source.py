"""Reading any rosbag2 bag as one time-ordered stream of raw CDR messages.

A bag is a folder with ``metadata.yaml`` and its storage files (MCAP or sqlite3, metadata
versions 1-9, zstd file or message compression, one file or several), or a single ``.mcap`` or
``.db3`` storage file. `rosbags` parses the metadata and the storage files; this module matches
the storage files' topics to the metadata's by topic name and type only (tools write the QoS
text differently, so it is no key), merges the files by timestamp, and undoes message
compression. Every read failure becomes a `BagError` of one line naming the bag.
"""

from __future__ import annotations

import heapq
import sqlite3
import struct
import sys
from collections.abc import Generator, Iterable, Iterator
from contextlib import ExitStack
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

from rosbags.interfaces import ConnectionExtRosbag2, Qos
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

from m4m_ros.bags import BagError

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

STORAGE_FILES: dict[str, Any] = {'.mcap': McapReader, '.db3': Sqlite3Reader}
"""Storage file suffix → `rosbags` storage reader class."""

READ_ERRORS = (ReaderError, OSError, sqlite3.Error, ValueError, EOFError, struct.error)
"""What `rosbags` raises for a bag it cannot read (missing, truncated or corrupt files)."""


class TopicKey(NamedTuple):
    """A replayable stream: topic name and message type."""

    topic: str
    msgtype: str


def one_line(text: object) -> str:
    """``text`` with its line breaks collapsed, for a one-line error message."""
    return ' '.join(str(text).split())


def _offered(connection: Any) -> list[Qos]:
    ext = connection.ext
    return list(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else []


class BagSource:
    """An open rosbag2 bag (use as a context manager).

    Attributes:
        topics: every (topic, type) of the bag → the QoS profiles its publishers offered.
        counts: (topic, type) → number of messages in the storage files.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.topics: dict[TopicKey, list[Qos]] = {}
        self.counts: dict[TopicKey, int] = {}
        self._stack = ExitStack()
        self._storages: list[Any] = []
        self._message_compressed = False

    def __enter__(self) -> BagSource:
        """Open the bag.

        Raises:
            BagError: for a missing, unsupported, truncated or corrupt bag.
        """
        try:
            self._open()
        except READ_ERRORS as err:
            self.close()
            reason = one_line(err)
            if self.path.is_dir() and not (self.path / 'metadata.yaml').exists():
                reason = f'no metadata.yaml (a killed recording? run m4m_bag_reindex {self.path})'
            msg = f'cannot read bag {self.path}: {reason}'
            raise BagError(msg) from None
        return self

    def _open(self) -> None:
        if not self.path.exists():
            msg = 'no such file or folder'
            raise ReaderError(msg)
        if self.path.is_dir():
            reader = DirectoryReader(self.path)
            reader.open()
            self._stack.callback(reader.close)
            self._storages = list(reader.storages)
            self._message_compressed = reader.metadata.compression_mode == 'message'
            for connection in reader.connections:
                key = TopicKey(connection.topic, connection.msgtype)
                self.topics.setdefault(key, _offered(connection))
        else:
            plugin = STORAGE_FILES.get(self.path.suffix)
            if plugin is None:
                msg = f'not a rosbag2 folder, .mcap or .db3 file (suffix {self.path.suffix!r})'
                raise ReaderError(msg)
            storage = plugin(self.path)
            storage.open()
            self._stack.callback(storage.close)
            self._storages = [storage]
        for storage in self._storages:
            for connection in storage.connections:
                key = TopicKey(connection.topic, connection.msgtype)
                self.topics.setdefault(key, _offered(connection))
                self.counts[key] = self.counts.get(key, 0) + connection.msgcount

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Close the bag's files."""
        self.close()

    def close(self) -> None:
        """Close the bag's files (idempotent)."""
        self._storages = []
        self._stack.close()

    def _stream(self, storage: Any, keys: set[TopicKey], start: int | None) -> Iterator[Any]:
        wanted = [c for c in storage.connections if TopicKey(c.topic, c.msgtype) in keys]
        if not wanted:
            return
        for connection, stamp, data in storage.messages(wanted, start, None):
            key = TopicKey(connection.topic, connection.msgtype)
            yield stamp, key, data

    def messages(
        self, keys: Iterable[TopicKey], start: int | None = None
    ) -> Generator[tuple[int, TopicKey, bytes], None, None]:
        """Timestamp [ns], topic and raw CDR of every message on ``keys``, in time order.

        Args:
            keys: the streams to read.
            start: only messages stamped at or after this time [ns since the epoch].

        Raises:
            BagError: if a storage file turns out truncated or corrupt while reading.
        """
        wanted = set(keys)
        streams = [self._stream(s, wanted, start) for s in self._storages]
        try:
            for stamp, key, data in heapq.merge(*streams, key=lambda m: m[0]):
                raw = zstd.decompress(data) if self._message_compressed else bytes(data)
                yield stamp, key, raw
        except (*READ_ERRORS, zstd.ZstdError) as err:
            msg = f'cannot read bag {self.path}: {one_line(err)}'
            raise BagError(msg) from None

    def first_stamp(self, keys: Iterable[TopicKey]) -> int | None:
        """Timestamp [ns] of the earliest message on ``keys`` (None if they have none).

        Unlike the metadata's ``starting_time`` this is the stored messages' own: in a
        multi-file bag some may precede it.
        """
        stream = self.messages(keys)
        try:
            first = next(stream, None)
        finally:
            stream.close()
        return None if first is None else first[0]
