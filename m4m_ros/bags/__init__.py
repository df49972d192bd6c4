"""Recording and replaying rosbag2 bags (MCAP or sqlite3) with the `rosbags` library.

`rosbag2_py` is not on PyPI; `rosbags` reads and writes the same files in pure Python. Message
definitions come from the standard ROS 2 Jazzy typestore, plus, for any other package (our
``m4m_msgs``), the ``.msg`` files installed under ``<prefix>/share/<package>/msg`` (prefixes from
``AMENT_PREFIX_PATH`` and the running environment) or, for ``m4m_msgs``, the source checkout's
``m4m_msgs_py/msg``. Messages travel as raw CDR bytes: rclpy ``raw=True`` subscriptions write
them, and a publisher of the matching rclpy type publishes them unchanged.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from m4m_core.errors import M4MError

SOURCE_MSG_DIRS = {'m4m_msgs': Path(__file__).resolve().parents[2] / 'm4m_msgs_py' / 'msg'}
"""Message folders of interface packages in the source checkout (used if not installed)."""


class BagError(M4MError, RuntimeError):
    """A bag that cannot be recorded or replayed (the text names the bag, topic or type)."""


def msg_directories(package: str) -> list[Path]:
    """Folders that may hold ``package``'s ``.msg`` files, in lookup order."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    folders = [Path(p) / 'share' / package / 'msg' for p in prefixes]
    if package in SOURCE_MSG_DIRS:
        folders.append(SOURCE_MSG_DIRS[package])
    return folders


def _package_types(package: str) -> dict[str, Any]:
    for folder in msg_directories(package):
        files = sorted(folder.glob('*.msg'))
        if files:
            types: dict[str, Any] = {}
            for path in files:
                name = f'{package}/msg/{path.stem}'
                types.update(get_types_from_msg(path.read_text(encoding='utf-8'), name))
            return types
    return {}


def typestore_for(msgtypes: Iterable[str]) -> Typestore:
    """The ROS 2 Jazzy typestore with the packages of any other ``msgtypes`` registered.

    Args:
        msgtypes: type names such as ``m4m_msgs/msg/ObjectDetectionArray``.

    Raises:
        BagError: naming a type whose definition is found nowhere.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    missing = sorted({t for t in msgtypes if t not in store.fielddefs})
    for package in sorted({t.split('/')[0] for t in missing}):
        types = _package_types(package)
        if types:
            store.register(types)
    unknown = [t for t in missing if t not in store.fielddefs]
    if unknown:
        folders = ', '.join(str(f) for t in unknown for f in msg_directories(t.split('/')[0]))
        msg = f'no message definition for {unknown} (looked in {folders})'
        raise BagError(msg)
    return store


def default_typestore() -> Typestore:
    """The ROS 2 Jazzy typestore plus ``m4m_msgs`` where its definitions are found."""
    try:
        return typestore_for(['m4m_msgs/msg/Scene'])
    except BagError:
        return get_typestore(Stores.ROS2_JAZZY)


def message_class(msgtype: str) -> Any:
    """The rclpy message class of a ``pkg/msg/Name`` type.

    Raises:
        BagError: if the package or type is not importable here.
    """
    parts = msgtype.split('/')
    if len(parts) != 3:
        msg = f'malformed message type {msgtype!r} (expected package/msg/Name)'
        raise BagError(msg)
    package, kind, name = parts
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        msg = f'message type {msgtype} is not available to rclpy here (is {package} installed?)'
        raise BagError(msg) from None


def _qos_time(nanoseconds: int) -> QosTime:
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    return QosTime(sec=sec, nsec=nsec)


def bag_qos(profile: QoSProfile) -> Qos:
    """The rosbags metadata form of an rclpy QoS profile (``offered_qos_profiles``)."""
    reliable = profile.reliability == ReliabilityPolicy.RELIABLE
    latched = profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    return Qos(
        history=QosHistory.KEEP_ALL
        if profile.history == HistoryPolicy.KEEP_ALL
        else QosHistory.KEEP_LAST,
        depth=int(profile.depth),
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        deadline=_qos_time(profile.deadline.nanoseconds),
        lifespan=_qos_time(profile.lifespan.nanoseconds),
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=False,
    )


def playback_qos(offered: Iterable[Qos], depth: int = 10) -> QoSProfile:
    """The QoS to replay a topic with, from the recorded publishers' profiles.

    Reliable unless a recorded publisher was best effort; transient local only if every
    recorded publisher was (latched topics stay latched).
    """
    profiles = list(offered)
    best_effort = any(q.reliability == QosReliability.BEST_EFFORT for q in profiles)
    latched = bool(profiles) and all(
        q.durability == QosDurability.TRANSIENT_LOCAL for q in profiles
    )
    return QoSProfile(  # type: ignore[no-untyped-call]  # rclpy's QoSProfile.__init__ has no annotations
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
