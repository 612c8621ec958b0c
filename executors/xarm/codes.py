"""What the xArm controller's numbers mean: API return codes and controller error/warning codes.

API codes are the SDK's ``APIState`` (``xarm/x3/code.py``; the SDK documents them in Chinese, the
English here follows those comments). Controller error and warning titles and descriptions come from
the SDK's own tables (``xarm/core/config/x_code.py``). Each fault maps to the FailureReason the
scheduler's retry policies know, and to whether the whole cell must stop.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

from engine.records import FailureReason
from executors.xarm import sdk


@functools.cache
def _api_messages() -> dict[int, str]:
    """The API codes' meanings, by the SDK's numbers (read on first use: see executors/xarm/sdk.py)."""
    APIState = sdk.APIState
    return {
        APIState.NOT_CONNECTED: "not connected (the connection to the control box is lost)",
        APIState.NOT_READY: "not ready (motion not enabled or state not set, or an uncleared error)",
        APIState.API_EXCEPTION: "API exception (probably a bad parameter)",
        APIState.CMD_NOT_EXIST: "command does not exist",
        APIState.TCP_LIMIT: "Cartesian limit",
        APIState.JOINT_LIMIT: "joint angle limit",
        APIState.OUT_OF_RANGE: "out of range",
        APIState.EMERGENCY_STOP: "emergency stop",
        APIState.HAS_ERROR: "the controller has an uncleared error",
        APIState.HAS_WARN: "the controller has an uncleared warning",
        APIState.RES_TIMEOUT: "reply timed out",
        APIState.RES_LENGTH_ERROR: "TCP reply length error",
        APIState.CMD_NUM_ERROR: "TCP reply sequence number error",
        APIState.CMD_PROT_ERROR: "TCP protocol flag error",
        APIState.FUN_ERROR: "TCP reply does not match the command sent",
        APIState.NO_TCP: "sending failed",
        APIState.STATE_NOT_READY: "not ready to move",
        APIState.RET_IS_INVALID: "result invalid or execution failed",
        APIState.OTHER: "other error",
        APIState.PARAM_ERROR: "parameter error",
        APIState.SUCTION_CUP_TOUT: "timed out waiting for the vacuum gripper",
        APIState.MODE_IS_NOT_CORRECT: "mode is not correct",
        APIState.WAIT_FINISH_TIMEOUT: "timed out waiting for the motion to finish",
        APIState.CHECK_FAILED: "state checks failed too often while waiting for the motion",
        APIState.END_EFFECTOR_HAS_FAULT: "the end effector has a fault",
        APIState.END_EFFECTOR_NOT_ENABLED: "the end effector is not enabled",
    }


_COLLISION_ERRORS = {22, 31, 35}  # self-collision, collision current, safety boundary


def api_message(code: int) -> str:
    return f"API code {code}: {_api_messages().get(code, 'undocumented code')}"


def error_message(code: int) -> str:
    """``C31 Collision Caused Abnormal Current: <what to do>`` from the SDK's table."""
    entry = sdk.ControllerError(code)
    text = f"controller error C{code} {entry.title['en'].strip()}"
    return f"{text}: {entry.description['en']}" if entry.description["en"] else text


def warning_message(code: int) -> str:
    entry = sdk.ControllerWarn(code)
    return f"controller warning W{code} {entry.title['en'].strip()}"


@dataclass(frozen=True)
class Fault:
    """A call that did not succeed: why, in the scheduler's words, and whether every arm stops."""

    reason: FailureReason
    message: str
    fatal: bool


def error_reason(code: int) -> FailureReason:
    return FailureReason.COLLISION if code in _COLLISION_ERRORS else FailureReason.STOPPED


def classify(code: int, error_code: int = 0) -> Fault:
    """The Fault for a non-zero API ``code``, with the controller's error code when it has one."""
    message = api_message(code)
    if error_code:
        return Fault(error_reason(error_code), f"{message}; {error_message(error_code)}", True)
    if code == sdk.APIState.SUCTION_CUP_TOUT:
        return Fault(FailureReason.LOST_SUCTION, message, False)
    if code in (sdk.APIState.RES_TIMEOUT, sdk.APIState.WAIT_FINISH_TIMEOUT):
        return Fault(FailureReason.TIMEOUT, message, True)
    return Fault(FailureReason.STOPPED, message, True)
