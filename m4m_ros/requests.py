"""What the planning nodes' services share: reading a request's common fields, and answering.

Every service of the suite answers bad input with an error code and a message naming the field
(`MessageError` → INVALID_INPUT; `RequestError` → its own code) and any other failure with
INTERNAL_ERROR, logs the message, and keeps serving (`answer`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Collection, Sequence
from typing import Any

import numpy as np

from m4m_core.errors import M4MError
from m4m_core.robot.pr2 import HOME_ARM_POSITIONS
from m4m_core.scene.model import Scene
from m4m_ros.conversions import MessageError, scene_from_msg


class RequestError(M4MError):
    """A request that cannot be served: an error code of the service and a message."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def answer(
    service: str,
    handler: Callable[[Any, Any], None],
    request: Any,
    response: Any,
    log: Any,
    *,
    quiet: Collection[int] = (0,),
) -> float:
    """Fill ``response`` with ``handler``; errors become codes and messages, logged.

    Args:
        service: the service's name, the first word of every error message.
        handler: fills the response from the request (sets ``error_code`` on success).
        request: the request.
        response: the response (a message class with ``INVALID_INPUT`` and ``INTERNAL_ERROR``).
        log: the node's logger; a code outside ``quiet`` is logged as a warning.
        quiet: codes that are not logged (default: SUCCESS).

    Returns:
        The seconds the handler took.
    """
    started = time.perf_counter()
    codes = type(response)
    try:
        handler(request, response)
    except RequestError as err:
        response.error_code, response.error_message = err.code, f'{service}: {err.message}'
    except MessageError as err:
        response.error_code = codes.INVALID_INPUT
        response.error_message = f'{service}: {err}'
    except Exception as err:  # answered, logged, the node keeps serving
        response.error_code = codes.INTERNAL_ERROR
        response.error_message = f'{service}: internal error: {err!r}'
    if response.error_code not in quiet:
        log.warning(response.error_message)
    return time.perf_counter() - started


def start_positions(values: Sequence[float], field: str = 'start_positions') -> np.ndarray:
    """The arm start (7 finite joint angles, rad) of a request; empty means home.

    Raises:
        MessageError: for another length or a non-finite value.
    """
    if len(values) == 0:
        return np.asarray(HOME_ARM_POSITIONS, dtype=np.float64)
    if len(values) != len(HOME_ARM_POSITIONS):
        reason = f'needs {len(HOME_ARM_POSITIONS)} joint positions (ARM_JOINTS order) or none'
        raise MessageError(field=field, reason=f'{reason}, got {len(values)}')
    q = np.asarray([float(v) for v in values], dtype=np.float64)
    if not np.all(np.isfinite(q)):
        raise MessageError(field=field, reason=f'must be finite numbers, got {q.tolist()}')
    return q


def time_budget(value: float, field: str = 'time_budget') -> float:
    """A request's budget, seconds (finite, > 0).

    Raises:
        MessageError: otherwise.
    """
    budget = float(value)
    if not (math.isfinite(budget) and budget > 0):
        raise MessageError(
            field=field, reason=f'must be a finite number of seconds > 0, got {value}'
        )
    return budget


def request_scene(msg: object) -> Scene:
    """The core scene of a request's ``scene`` field (`MessageError` naming the field)."""
    try:
        return scene_from_msg(msg)
    except MessageError as err:
        within = err.within('scene')
        raise within from err
