"""The m4m_msgs interfaces: build, constants, serialization, and a service across processes."""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

rclpy = pytest.importorskip('rclpy')

from node_processes import wait_ready  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from m4m_core.scene.model import ObjectKind, Scene, SceneObject, Shape  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
PACKAGE_DIR = REPO / 'm4m_msgs_py'
BUILD_SCRIPT = PACKAGE_DIR / 'build_interfaces.py'
TIMEOUT = 15.0


def _load_build_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location('m4m_build_interfaces', BUILD_SCRIPT)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run_build_script(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(BUILD_SCRIPT), *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=900,
    )


@pytest.fixture(scope='module')
def msgs() -> ModuleType:
    """m4m_msgs, built into this environment first if needed (a no-op when up to date)."""
    built = _run_build_script()
    assert built.returncode == 0, built.stdout + built.stderr
    import m4m_msgs
    import m4m_msgs.action
    import m4m_msgs.msg
    import m4m_msgs.srv

    package: ModuleType = m4m_msgs
    return package


def _interface_names(folder: str, suffix: str) -> list[str]:
    return sorted(p.stem for p in (PACKAGE_DIR / folder).glob(f'*{suffix}'))


def _constants(cls: type) -> dict[str, Any]:
    return {n: getattr(cls, n) for n in dir(type(cls)) if n.isupper() and not n.startswith('_')}


def _classes_with_codes(msgs: ModuleType) -> list[Any]:
    classes: list[Any] = []
    for name in _interface_names('srv', '.srv'):
        classes.append(getattr(msgs.srv, name).Response)
    for name in _interface_names('action', '.action'):
        classes.append(getattr(msgs.action, name).Result)
    return classes


# --- definitions and constants --------------------------------------------------------------


def test_every_source_file_is_listed_in_cmake_and_imports(msgs: ModuleType) -> None:
    cmake = (PACKAGE_DIR / 'CMakeLists.txt').read_text(encoding='utf-8')
    for folder, suffix, module in (
        ('msg', '.msg', msgs.msg),
        ('srv', '.srv', msgs.srv),
        ('action', '.action', msgs.action),
    ):
        names = _interface_names(folder, suffix)
        assert names, folder
        for name in names:
            assert f'"{folder}/{name}{suffix}"' in cmake, f'{name}{suffix} missing in CMakeLists'
            interface = getattr(module, name)
            if folder == 'srv':
                interface.Request()
                interface.Response()
            elif folder == 'action':
                interface.Goal()
                interface.Result()
                interface.Feedback()
            else:
                interface()


def test_scene_object_message_carries_every_core_field(msgs: ModuleType) -> None:
    fields = msgs.msg.SceneObject.get_fields_and_field_types()
    core = {f.name for f in dataclasses.fields(SceneObject)}
    assert core <= set(fields)
    assert fields['half_extents'] == 'geometry_msgs/Vector3'
    assert fields['pose'] == 'geometry_msgs/Pose'
    scene_fields = set(msgs.msg.Scene.get_fields_and_field_types())
    assert {f.name for f in dataclasses.fields(Scene) if f.init} <= scene_fields | {'pregrasp'}
    assert {'header', 'has_pregrasp', 'pregrasp'} <= scene_fields


def test_shape_and_kind_constants_mirror_the_core_enums(msgs: ModuleType) -> None:
    constants = _constants(msgs.msg.SceneObject)
    assert {s.name: constants[s.name] for s in Shape} == {'BOX': 0, 'CYLINDER': 1}
    assert {k.name: constants[k.name] for k in ObjectKind} == {
        'SHELF': 0,
        'IMMOVABLE': 1,
        'MOVABLE': 2,
    }


def test_documented_constant_values(msgs: ModuleType) -> None:
    m, srv, action = msgs.msg, msgs.srv, msgs.action
    assert _constants(m.PlanStep) == {'PUSH': 0, 'RETRIEVE': 1}
    assert _constants(m.Violation) == {
        'TILT': 0,
        'SPEED': 1,
        'ANGULAR_SPEED': 2,
        'FELL_OFF_SHELF': 3,
        'IMMOVABLE_CONTACT': 4,
        'SHELF_CONTACT': 5,
        'WRONG_OBJECT_GRASPED': 6,
        'GRASP_FAILED': 7,
        'DISCONTINUOUS_TRAJECTORY': 8,
        'ROBOT': -1,
        'NO_OBJECT': -2,
    }
    assert _constants(action.Retrieve.Result) == {
        'SUCCESS': 0,
        'TIMEOUT': 101,
        'NO_GRASP': 102,
        'NO_RETRIEVAL_PATH': 103,
        'MAPF_FAILED': 104,
        'VALIDATION_FAILED': 106,
        'INVALID_INPUT': 201,
        'UNKNOWN_OBJECT': 202,
        'BUSY': 203,
        'NO_SCENE': 204,
        'CANCELED': 301,
        'NODE_UNAVAILABLE': 302,
        'EXECUTION_FAILED': 303,
        'INTERNAL_ERROR': 399,
    }
    assert _constants(action.ExecutePlan.Result) == {
        'SUCCESS': 0,
        'INVALID_PLAN': 205,
        'INVALID_JOINTS': 206,
        'CANCELED': 301,
        'CONTROLLER_TIMEOUT': 304,
        'PATH_TOLERANCE_VIOLATED': 305,
        'CONSTRAINT_VIOLATED': 306,
        'INTERNAL_ERROR': 399,
    }
    assert _constants(srv.RetrieveObject.Response) == _constants(action.Retrieve.Result)
    assert _constants(srv.RetrieveObject.Request) == _constants(action.Retrieve.Goal)
    assert _constants(action.Retrieve.Goal) == {
        'ALGORITHM_M4M': 'm4m',
        'ALGORITHM_M4M_HAT': 'm4m_hat',
    }
    assert set(_constants(action.Retrieve.Feedback).values()) == {
        'retrieval',
        'mapf',
        'push_planning',
        'simulation',
        'execution',
    }
    assert _constants(srv.PlanPush.Response)['NO_PUSH'] == 105
    assert _constants(srv.GetScene.Response)['NO_SCENE'] == 204


def test_error_codes_share_one_numbering(msgs: ModuleType) -> None:
    """A code name means one value in every interface, and no value has two names."""
    by_name: dict[str, int] = {}
    by_value: dict[int, str] = {}
    for cls in _classes_with_codes(msgs):
        codes = _constants(cls)
        assert codes['SUCCESS'] == 0, cls
        assert 'error_code' in cls.get_fields_and_field_types(), cls
        assert 'error_message' in cls.get_fields_and_field_types(), cls
        for name, value in codes.items():
            assert by_name.setdefault(name, value) == value, (cls, name)
            assert by_value.setdefault(value, name) == name, (cls, name, value)
    assert len(by_name) >= 19


def test_readme_error_code_table_matches_the_interfaces(msgs: ModuleType) -> None:
    declared: dict[tuple[int, str], set[str]] = {}
    names = _interface_names('srv', '.srv') + _interface_names('action', '.action')
    for name, cls in zip(names, _classes_with_codes(msgs), strict=True):
        for code, value in _constants(cls).items():
            declared.setdefault((value, code), set()).add(name)
    documented: dict[tuple[int, str], set[str]] = {}
    readme = (PACKAGE_DIR / 'README.md').read_text(encoding='utf-8')
    for line in readme.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) == 4 and cells[0].isdigit():
            where = set(names) if cells[3] == 'all' else {w.strip() for w in cells[3].split(',')}
            documented[(int(cells[0]), cells[1].strip('`'))] = where
    assert documented == declared


def test_stage_results_echo_the_seed(msgs: ModuleType) -> None:
    for name in (
        'PlanRetrieval',
        'PlanMapf',
        'PlanPush',
        'ValidateTrajectories',
        'RetrieveObject',
    ):
        interface = getattr(msgs.srv, name)
        assert interface.Request.get_fields_and_field_types()['seed'] == 'uint32', name
        assert interface.Response.get_fields_and_field_types()['seed'] == 'uint32', name
        assert interface.Request.get_fields_and_field_types()['time_budget'] == 'double', name
    assert msgs.action.Retrieve.Result.get_fields_and_field_types()['seed'] == 'uint32'


# --- serialization ---------------------------------------------------------------------------


def _pose(msgs_geometry: ModuleType, x: float, y: float, z: float, qz: float, qw: float) -> Any:
    pose = msgs_geometry.Pose()
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    pose.orientation.z, pose.orientation.w = qz, qw
    return pose


def _sample_scene(msgs: ModuleType) -> Any:
    from geometry_msgs import msg as geometry

    scene = msgs.msg.Scene()
    scene.header.frame_id = 'base_footprint'
    scene.header.stamp.sec = 12
    scene.header.stamp.nanosec = 345
    scene.name = '300000'
    scene.ooi_id = 7
    scene.has_pregrasp = True
    scene.pregrasp = _pose(geometry, 0.6, -0.4, 0.85, 0.0, 1.0)
    specs = [
        (1, 'floor', 'BOX', 'SHELF', (0.3, 0.5, 0.01), 0.0),
        (7, 'soup_can', 'CYLINDER', 'IMMOVABLE', (0.035, 0.035, 0.05), 0.35),
        (9, 'cracker_box', 'BOX', 'MOVABLE', (0.08, 0.03, 0.1), 0.41),
    ]
    for i, (oid, name, shape, kind, half, mass) in enumerate(specs):
        obj = msgs.msg.SceneObject()
        obj.id, obj.name, obj.mass, obj.friction = oid, name, mass, 0.4 + 0.1 * i
        obj.shape = getattr(msgs.msg.SceneObject, shape)
        obj.kind = getattr(msgs.msg.SceneObject, kind)
        obj.pose = _pose(geometry, 0.5 + 0.1 * i, -0.3 - 0.05 * i, 0.8, 0.6, 0.8)
        obj.half_extents.x, obj.half_extents.y, obj.half_extents.z = half
        scene.objects.append(obj)
    return scene


def _sample_plan(msgs: ModuleType) -> Any:
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    plan = msgs.msg.Plan(scene_name='300000', algorithm='m4m', seed=4242)
    for kind, oid in ((msgs.msg.PlanStep.PUSH, 9), (msgs.msg.PlanStep.RETRIEVE, 7)):
        trajectory = JointTrajectory(joint_names=[f'r_joint_{j}' for j in range(7)])
        for t in range(3):
            point = JointTrajectoryPoint(positions=[0.1 * t + 0.01 * j for j in range(7)])
            point.time_from_start.sec = t
            point.time_from_start.nanosec = 500_000_000
            trajectory.points.append(point)
        grasp = -1 if kind == msgs.msg.PlanStep.PUSH else 2
        plan.steps.append(
            msgs.msg.PlanStep(kind=kind, object_id=oid, grasp_index=grasp, trajectory=trajectory)
        )
    return plan


def test_scene_round_trips_through_rclpy_serialization(msgs: ModuleType) -> None:
    scene = _sample_scene(msgs)
    data = serialize_message(scene)
    back = deserialize_message(data, msgs.msg.Scene)
    assert back == scene
    assert back.header.frame_id == 'base_footprint'
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (12, 345)
    assert [o.id for o in back.objects] == [1, 7, 9]
    assert [o.shape for o in back.objects] == [0, 1, 0]
    assert [o.kind for o in back.objects] == [0, 1, 2]
    assert back.objects[1].half_extents.x == pytest.approx(0.035, abs=0.0)
    assert back.objects[2].friction == scene.objects[2].friction
    assert back.pregrasp.position.z == 0.85
    assert serialize_message(back) == data


def test_retrieve_result_round_trips_with_nested_plan(msgs: ModuleType) -> None:
    result = msgs.action.Retrieve.Result(
        error_code=msgs.action.Retrieve.Result.VALIDATION_FAILED,
        error_message='object 9 tilted 31 deg > 25 deg in push 1',
        plan=_sample_plan(msgs),
        seed=4242,
    )
    result.statistics.planning_time = 3.25
    result.statistics.pushes_committed = 1
    back = deserialize_message(serialize_message(result), msgs.action.Retrieve.Result)
    assert back == result
    assert back.plan.steps[1].trajectory.points[2].positions[6] == pytest.approx(0.26, abs=1e-12)
    assert back.plan.steps[0].grasp_index == -1
    assert back.statistics.planning_time == 3.25


def test_custom_messages_are_bag_compatible_with_rosbags(msgs: ModuleType) -> None:
    """rosbags (used for bags) reads our .msg files and decodes rclpy's bytes identically."""
    typestore_module = pytest.importorskip('rosbags.typesys')
    typestore = typestore_module.get_typestore(typestore_module.Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted((PACKAGE_DIR / 'msg').glob('*.msg')):
        text = path.read_text(encoding='utf-8')
        types.update(typestore_module.get_types_from_msg(text, f'm4m_msgs/msg/{path.stem}'))
    typestore.register(types)
    scene = _sample_scene(msgs)
    decoded = typestore.deserialize_cdr(bytes(serialize_message(scene)), 'm4m_msgs/msg/Scene')
    assert decoded.name == scene.name
    assert [o.id for o in decoded.objects] == [o.id for o in scene.objects]
    assert decoded.objects[2].half_extents.z == scene.objects[2].half_extents.z
    assert decoded.objects[1].shape == decoded.objects[1].CYLINDER == 1
    # Padding bytes may differ (Fast CDR leaves them uninitialised): compare decoded values.
    encoded = bytes(typestore.serialize_cdr(decoded, 'm4m_msgs/msg/Scene'))
    assert deserialize_message(encoded, msgs.msg.Scene) == scene


# --- build script -------------------------------------------------------------------------


def test_build_script_is_idempotent(msgs: ModuleType) -> None:
    stamp = Path(sys.prefix) / 'share' / 'm4m_msgs' / 'm4m_msgs_sources.sha256'
    before = stamp.stat().st_mtime_ns
    started = time.monotonic()
    second = _run_build_script()
    elapsed = time.monotonic() - started
    assert second.returncode == 0, second.stderr
    assert 'up to date' in second.stdout
    assert '+ cmake' not in second.stdout
    assert elapsed < 5.0
    assert stamp.stat().st_mtime_ns == before
    check = _run_build_script('--check')
    assert check.returncode == 0, check.stdout
    assert stamp.read_text(encoding='utf-8').strip() == _load_build_script().source_digest(
        PACKAGE_DIR
    )


def test_source_digest_changes_with_any_interface_file(tmp_path: Path) -> None:
    script = _load_build_script()
    copy = tmp_path / 'm4m_msgs_py'
    shutil.copytree(PACKAGE_DIR, copy, ignore=shutil.ignore_patterns('__pycache__'))
    original = script.source_digest(copy)
    assert script.source_digest(copy) == original
    assert script.source_digest(PACKAGE_DIR) == original
    (copy / 'README.md').write_text('not an interface source\n', encoding='utf-8')
    assert script.source_digest(copy) == original
    for relative in ('msg/Scene.msg', 'srv/PlanMapf.srv', 'action/Retrieve.action'):
        target = copy / relative
        saved = target.read_bytes()
        target.write_bytes(saved + b'# comment\n')
        assert script.source_digest(copy) != original, relative
        target.write_bytes(saved)
    (copy / 'msg' / 'Extra.msg').write_text('int32 x\n', encoding='utf-8')
    assert script.source_digest(copy) != original


# --- a custom service across two processes over DDS --------------------------------------------

SPEED_LIMIT = 0.1
"""The toy server's rule: a candidate whose last first-joint position exceeds this is invalid."""

SERVER = f"""
import copy
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from m4m_msgs.msg import CandidateOutcome, ObjectPose, SceneObject, Violation
from m4m_msgs.srv import ValidateTrajectories

LIMIT = {SPEED_LIMIT!r}


def validate(request, response):
    response.first_valid_index = -1
    for index, candidate in enumerate(request.candidates):
        shift = candidate.points[-1].positions[0]
        outcome = CandidateOutcome(simulated=True, valid=shift <= LIMIT)
        for obj in request.scene.objects:
            if obj.kind != SceneObject.SHELF:
                pose = ObjectPose(id=obj.id, pose=copy.deepcopy(obj.pose))
                pose.pose.position.x += shift
                outcome.final_poses.append(pose)
        outcome.moved_ids = [request.pushed_object_id]
        if not outcome.valid:
            outcome.violations.append(Violation(
                kind=Violation.SPEED, object_id=request.pushed_object_id,
                other_id=Violation.NO_OBJECT, step_index=index, value=shift, limit=LIMIT,
                detail=f'object {{request.pushed_object_id}} too fast'))
        elif response.first_valid_index < 0:
            response.first_valid_index = index
        response.outcomes.append(outcome)
    response.error_code = ValidateTrajectories.Response.SUCCESS
    response.seed = request.seed
    return response


def main():
    rclpy.init(args=sys.argv)
    node = rclpy.create_node('m4m_test_validator')
    node.create_service(ValidateTrajectories, 'validate_trajectories', validate)
    print('ready', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


main()
"""


@pytest.fixture
def ros_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """An isolated DDS setup (localhost only, a test-specific domain) for both processes."""
    settings = {
        'ROS_DOMAIN_ID': str(150 + os.getpid() % 80),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'HOME': str(tmp_path),
        'ROS_LOG_DIR': str(tmp_path / 'log'),
        'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
    }
    for name, value in settings.items():
        monkeypatch.setenv(name, value)
    return dict(os.environ)


def _request(msgs: ModuleType) -> Any:
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    request = msgs.srv.ValidateTrajectories.Request()
    request.scene = _sample_scene(msgs)
    request.pushed_object_id = 9
    request.grasp_object_id = -1
    request.seed = 77
    request.time_budget = 2.0
    for shift in (0.25, 0.05, 0.08):
        trajectory = JointTrajectory(joint_names=['r_shoulder_pan_joint'])
        trajectory.points = [JointTrajectoryPoint(positions=[p]) for p in (0.0, shift)]
        request.candidates.append(trajectory)
    return request


def test_service_round_trip_across_processes(
    msgs: ModuleType, tmp_path: Path, ros_environment: dict[str, str]
) -> None:
    script = tmp_path / 'validator_server.py'
    script.write_text(SERVER, encoding='utf-8')
    server = subprocess.Popen(
        [sys.executable, str(script)],
        env=ros_environment,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    context = Context()
    try:
        assert server.stdout is not None
        assert wait_ready(server.stdout), server.stderr
        rclpy.init(context=context)
        node = rclpy.create_node('m4m_test_client', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            client = node.create_client(msgs.srv.ValidateTrajectories, 'validate_trajectories')
            assert client.wait_for_service(timeout_sec=TIMEOUT)
            request = _request(msgs)
            future = client.call_async(request)
            executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
            response = future.result()
        finally:
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=TIMEOUT)
        finally:
            server.kill()
            _, server_errors = server.communicate()
    assert server.returncode == 0, server_errors

    assert response is not None
    assert response.error_code == msgs.srv.ValidateTrajectories.Response.SUCCESS
    assert response.seed == request.seed
    shifts = [c.points[-1].positions[0] for c in request.candidates]
    assert [o.valid for o in response.outcomes] == [s <= SPEED_LIMIT for s in shifts]
    assert response.first_valid_index == 1
    movables = [o for o in request.scene.objects if o.kind != msgs.msg.SceneObject.SHELF]
    for shift, outcome in zip(shifts, response.outcomes, strict=True):
        assert [p.id for p in outcome.final_poses] == [o.id for o in movables]
        for obj, final in zip(movables, outcome.final_poses, strict=True):
            assert final.pose.position.x == pytest.approx(obj.pose.position.x + shift, abs=1e-12)
            assert final.pose.position.y == obj.pose.position.y
            assert final.pose.orientation == obj.pose.orientation
        assert list(outcome.moved_ids) == [9]
    (violation,) = response.outcomes[0].violations
    assert violation.kind == msgs.msg.Violation.SPEED
    assert violation.step_index == 0
    assert violation.value == shifts[0]
    assert violation.limit == SPEED_LIMIT
    assert violation.detail == 'object 9 too fast'
    assert not response.outcomes[1].violations
