"""M4MCommander against the real planner (with arm_planner, mapf_planner, sim_validator) over DDS.

retrieve / feedback / result / last_error on a level-0 problem, cancel on a problem that keeps
the loop busy, errors (unknown object, no server) reported through last_error, and the commander
usable for another goal after each.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('m4m_msgs')

from commander_harness import Harness  # noqa: E402
from m4m_msgs.action import Retrieve  # noqa: E402
from node_processes import start_node, stop_node, wait_for  # noqa: E402
from rclpy.context import Context  # noqa: E402

from m4m_ros import commander as commander_module  # noqa: E402
from m4m_ros.commander import M4MCommander  # noqa: E402

DOMAIN_ID = 13  # distinct per ROS test module (see test/ros/README.md)
EASY = '000010'
HARD = '200000'
R = Retrieve.Result


@pytest.fixture(scope='module')
def harness(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Harness]:
    tmp: Path = tmp_path_factory.mktemp('commander')
    nodes = [
        start_node('arm_planner', tmp, DOMAIN_ID),
        start_node('mapf_planner', tmp, DOMAIN_ID),
        start_node('sim_validator', tmp, DOMAIN_ID, name='sim_validator_0'),
        start_node('planner', tmp, DOMAIN_ID),
    ]
    harness = Harness(DOMAIN_ID, settle=1.0)
    try:
        assert harness.commander.wait_until_ready(30.0)
        yield harness
    finally:
        harness.close()
        codes = [stop_node(p) for p in nodes]
        assert codes == [0] * len(nodes), [p.read_text()[-1500:] for p in tmp.glob('*.log')]


def test_retrieve_reports_feedback_and_a_result(harness: Harness) -> None:
    commander = harness.commander
    ooi = harness.publish(EASY)
    assert commander.is_task_complete()
    assert commander.retrieve(ooi, budget=30.0, seed=7, execute=False)
    assert not commander.is_task_complete()
    assert commander.result() is None
    assert commander.wait(60.0)
    assert commander.is_task_complete()
    result = commander.result()
    assert result is not None
    assert commander.last_error() == (R.SUCCESS, '')
    assert result.seed == 7 and result.plan.seed == 7
    assert [s.kind for s in result.plan.steps] == [1]
    assert result.plan.steps[0].object_id == ooi
    feedback = commander.feedback()
    assert feedback is not None and feedback.phase == 'simulation'
    assert 0.0 < feedback.elapsed <= result.statistics.planning_time + 0.5


def test_a_result_that_never_came_is_asked_for_again(
    harness: Harness, monkeypatch: pytest.MonkeyPatch
) -> None:
    commander = harness.commander
    ooi = harness.publish(EASY)
    assert commander.retrieve(ooi, budget=30.0, seed=7, execute=False)
    assert commander.wait(60.0)
    first = commander.result()
    assert first is not None
    monkeypatch.setattr(commander_module, 'RESULT_RETRY', 0.2)
    with commander._lock:  # as if the answer to the result request had been lost
        commander._result = None
        commander._done.clear()
    assert not commander.is_task_complete()
    assert commander.result() is None
    assert commander.wait(10.0)  # the goal has ended: the result is asked for again
    again = commander.result()
    assert again is not None
    assert again.seed == first.seed == 7
    assert [s.object_id for s in again.plan.steps] == [s.object_id for s in first.plan.steps]


def test_errors_come_back_through_last_error(harness: Harness) -> None:
    commander = harness.commander
    harness.publish(EASY)
    assert commander.retrieve(555, budget=10.0, execute=False)
    assert commander.wait(30.0)
    code, message = commander.last_error()
    assert code == R.UNKNOWN_OBJECT and '555' in message
    for budget in (-2.0, 0.0, math.nan):  # 0 is no default: refused as the docs say
        assert commander.retrieve(8, budget=budget, execute=False)
        assert commander.wait(30.0)
        code, message = commander.last_error()
        assert code == R.INVALID_INPUT and 'time_budget' in message, (budget, message)


def test_cancel_stops_the_goal_and_the_commander_is_reusable(harness: Harness) -> None:
    commander = harness.commander
    ooi = harness.publish(HARD)
    try:
        assert commander.retrieve(ooi, budget=60.0, execute=False)
        assert wait_for(lambda: (commander.feedback() or Retrieve.Feedback()).phase == 'mapf', 40)
        assert commander.cancel()
        asked = time.monotonic()
        assert commander.wait(10.0)
        assert time.monotonic() - asked < 1.5
        assert commander.last_error()[0] == R.CANCELED
        assert not commander.cancel()  # nothing runs
    finally:
        ooi = harness.publish(EASY)
    assert commander.retrieve(ooi, budget=30.0, execute=False)
    assert commander.wait(60.0)
    assert commander.last_error() == (R.SUCCESS, '')


def test_no_server_is_node_unavailable() -> None:
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    lonely = M4MCommander('/no_such_retrieve', node_name='lonely', context=context)
    try:
        assert not lonely.retrieve(8, timeout=1.0)
        assert lonely.is_task_complete()
        code, message = lonely.last_error()
        assert code == R.NODE_UNAVAILABLE and 'not available' in message
    finally:
        lonely.close()
        rclpy.try_shutdown(context=context)
