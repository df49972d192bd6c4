"""The core's status values are the interfaces' error codes, value for value."""

from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from m4m_msgs.action import ExecutePlan, Retrieve
from m4m_msgs.srv import (
    GetScene,
    PlanMapf,
    PlanPush,
    PlanRetrieval,
    RetrieveObject,
    ValidateTrajectories,
)

from m4m_core.mapf.cbs import MapfStatus
from m4m_core.planning.status import PlanningStatus
from m4m_ros.status_codes import mapf_code, mapf_status, planning_code, planning_status

RESULTS = {
    'Retrieve': Retrieve.Result,
    'RetrieveObject': RetrieveObject.Response,
    'ExecutePlan': ExecutePlan.Result,
    'GetScene': GetScene.Response,
    'PlanMapf': PlanMapf.Response,
    'PlanPush': PlanPush.Response,
    'PlanRetrieval': PlanRetrieval.Response,
    'ValidateTrajectories': ValidateTrajectories.Response,
}


def _codes(kind: type) -> dict[str, int]:
    return {
        name: getattr(kind, name)
        for name in dir(kind)
        if name.isupper() and isinstance(getattr(kind, name), int)
    }


@pytest.mark.parametrize('interface', sorted(RESULTS))
def test_a_status_named_in_an_interface_has_its_value_there(interface: str) -> None:
    codes = _codes(RESULTS[interface])
    for status in PlanningStatus:
        if status.name in codes:
            assert codes[status.name] == status.value, (interface, status)


def test_one_numbering_across_the_interfaces() -> None:
    seen: dict[str, int] = {}
    for kind in RESULTS.values():
        for name, value in _codes(kind).items():
            assert seen.setdefault(name, value) == value, name


def test_every_status_a_retrieval_can_end_with_is_a_retrieve_code() -> None:
    codes = _codes(Retrieve.Result)
    for status in PlanningStatus:
        code = planning_code(status)
        assert code in codes.values(), status
        assert planning_status(code, PlanningStatus.NO_RETRIEVAL_PATH) in (
            status,
            PlanningStatus.NO_RETRIEVAL_PATH,
        )
    assert planning_code(PlanningStatus.NO_PATH) == Retrieve.Result.NO_RETRIEVAL_PATH
    assert planning_status(Retrieve.Result.INTERNAL_ERROR, PlanningStatus.NO_GRASP) is (
        PlanningStatus.NO_GRASP
    )


def test_every_cbs_outcome_has_a_plan_mapf_code_and_back() -> None:
    for status in MapfStatus:
        assert mapf_status(mapf_code(status)) is status
    assert mapf_code(MapfStatus.NO_SOLUTION) == PlanMapf.Response.MAPF_FAILED
    assert mapf_status(PlanMapf.Response.INTERNAL_ERROR) is MapfStatus.NO_SOLUTION
