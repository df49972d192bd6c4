"""tf2_msgs and control_msgs from third_party_msgs/: built, and the same types as upstream.

rosidl writes each interface's RIHS01 type hash (REP 2011) into
``share/<package>/<kind>/<Name>.json``; the hashes of the types built here must be those of ROS 2
(third_party_msgs/README.md says where each expected value comes from), and so must the hashes of
the types they reference, as the Jazzy wheels in this environment have them. The hash is also
recomputed here from the JSON type description, by REP 2011's rule, as an independent check of
what rosidl generated.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip('rclpy')

REPO = Path(__file__).resolve().parents[2]
BUILD_SCRIPT = REPO / 'm4m_msgs_py' / 'build_interfaces.py'
PACKAGES = ('tf2_msgs', 'control_msgs')
UPSTREAM = {
    'tf2_msgs/msg/TFMessage': (
        'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
    ),
    'control_msgs/action/FollowJointTrajectory': (
        'RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6'
    ),
    'control_msgs/msg/JointTolerance': (
        'RIHS01_c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648'
    ),
    'control_msgs/msg/JointComponentTolerance': (
        'RIHS01_739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4'
    ),
}
"""Upstream type hashes (sources: third_party_msgs/README.md)."""
UPSTREAM_REFERENCED = {
    'std_msgs/msg/String': (
        'RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18'
    ),
    'sensor_msgs/msg/JointState': (
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e'
    ),
    'builtin_interfaces/msg/Time': (
        'RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197'
    ),
    'trajectory_msgs/msg/JointTrajectory': (
        'RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e'
    ),
    'trajectory_msgs/msg/MultiDOFJointTrajectory': (
        'RIHS01_3a18fd095292a65cfde8833c72985a30af981f3ec44494655c6267262b443a4a'
    ),
    'std_msgs/msg/Header': (
        'RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01'
    ),
    'unique_identifier_msgs/msg/UUID': (
        'RIHS01_1b8e8aca958cbea28fe6ef60bf6c19b683c97a9ef60bb34752067d0f2f7ab437'
    ),
}
"""Hashes of types from the same upstream sources, which this environment's Jazzy wheels share."""


def _description_file(type_name: str) -> Path:
    package, kind, name = type_name.split('/')
    return Path(sys.prefix) / 'share' / package / kind / f'{name}.json'


def _description(type_name: str) -> dict[str, Any]:
    document: dict[str, Any] = json.loads(_description_file(type_name).read_text('utf-8'))
    return document


def _generated_hash(type_name: str) -> str:
    hashes = {h['type_name']: h['hash_string'] for h in _description(type_name)['type_hashes']}
    hash_string: str = hashes[type_name]
    return hash_string


def _without_defaults(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_defaults(v) for k, v in value.items() if k != 'default_value'}
    if isinstance(value, list):
        return [_without_defaults(v) for v in value]
    return value


def _recomputed_hash(description: dict[str, Any]) -> str:
    """REP 2011's RIHS01: SHA-256 of the type description as compact-spaced JSON, no defaults."""
    text = json.dumps(_without_defaults(description), separators=(', ', ': '), ensure_ascii=True)
    return 'RIHS01_' + hashlib.sha256(text.encode('utf-8')).hexdigest()


@pytest.fixture(scope='module')
def built() -> None:
    """Both packages, built into this environment first if needed (a no-op when up to date)."""
    for package in PACKAGES:
        done = subprocess.run(
            [
                sys.executable,
                str(BUILD_SCRIPT),
                '--package',
                str(REPO / 'third_party_msgs' / package),
            ],
            capture_output=True,
            text=True,
            check=False,
            timeout=900,
        )
        assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.usefixtures('built')
@pytest.mark.parametrize('type_name', sorted(UPSTREAM))
def test_built_types_have_the_upstream_hashes(type_name: str) -> None:
    assert _generated_hash(type_name) == UPSTREAM[type_name]


@pytest.mark.usefixtures('built')
@pytest.mark.parametrize('type_name', sorted(UPSTREAM))
def test_the_generated_hash_is_the_hash_of_the_description(type_name: str) -> None:
    description = _description(type_name)['type_description_msg']
    assert _recomputed_hash(description) == _generated_hash(type_name)


@pytest.mark.parametrize('type_name', sorted(UPSTREAM_REFERENCED))
def test_referenced_types_of_this_environment_have_the_upstream_hashes(type_name: str) -> None:
    assert _generated_hash(type_name) == UPSTREAM_REFERENCED[type_name]


@pytest.mark.usefixtures('built')
def test_the_generated_classes_import_and_serialize() -> None:
    from control_msgs.action import FollowJointTrajectory
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage

    message = TFMessage(transforms=[TransformStamped(child_frame_id='a')])
    assert deserialize_message(serialize_message(message), TFMessage) == message
    result = FollowJointTrajectory.Result
    codes = (
        result.SUCCESSFUL,
        result.INVALID_GOAL,
        result.INVALID_JOINTS,
        result.OLD_HEADER_TIMESTAMP,
        result.PATH_TOLERANCE_VIOLATED,
        result.GOAL_TOLERANCE_VIOLATED,
    )
    assert codes == (0, -1, -2, -3, -4, -5)
