"""The Fast DDS profiles file of the node processes: services wait for their clients.

A Fast DDS service sends a response only once the client's response reader is matched to its
response writer, and waits for that at most the writer's reliability ``max_blocking_time``
(100 ms by default); then the response is dropped and the client waits in vain. On a loaded
machine a fresh client's reader can take longer to match (seen in CI: a first ``get_scene``
never answered). The shipped profile (``m4m_ros/data/fastdds_profiles.xml``) raises that wait
to `SERVICE_MATCH_WAIT` for every service and action server of the node processes.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from importlib import resources

PROFILES_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
"""The environment variable Fast DDS 2.x reads its XML profiles from."""

SERVICE_MATCH_WAIT = 5.0
"""How long a service's response waits for the client's reader to be matched, seconds (the
``max_blocking_time`` of the profile named ``service`` in the shipped file)."""


def shipped_profiles() -> str:
    """The path of the profiles file installed with m4m_ros."""
    return str(resources.files('m4m_ros') / 'data' / 'fastdds_profiles.xml')


def use_shipped_profiles(environ: MutableMapping[str, str] | None = None) -> str:
    """Point Fast DDS at the shipped profiles unless a profiles file is already chosen.

    Call before ``rclpy.init``. A user's own file (the variable already set) is kept; it then
    needs a ``service`` data_writer profile of its own for the longer wait.

    Args:
        environ: the environment to update (default: this process's, ``os.environ``).

    Returns:
        The profiles file Fast DDS will read.
    """
    env = os.environ if environ is None else environ
    return env.setdefault(PROFILES_VARIABLE, shipped_profiles())
