"""One arm's controller behind a checked call: every SDK call's return code becomes a Fault.

``call`` refuses to send anything once the cell is stopped, checks ``connected`` first, reports
progress to the watchdog when the controller answers, and turns a non-zero code into a
ControllerFault with the controller's own error and warning codes read back and explained.
``stop_call`` is the one way past the stop: what the stop itself sends.
"""
from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from engine.cell.model import Arm
from engine.errors import EgrapError
from engine.records import FailureReason
from executors.xarm import sdk
from executors.xarm.codes import Fault, api_message, classify, warning_message

log = logging.getLogger(__name__)


class ControllerFault(EgrapError):
    """A controller call that did not succeed."""

    def __init__(self, arm: str, call: str, fault: Fault):
        self.arm, self.call, self.fault = arm, call, fault
        super().__init__(f"arm '{arm}': {call} failed: {fault.message}")


class CellStopped(EgrapError):
    """The cell was stopped while this arm was working; nothing more may be sent."""


class Link:
    """Checked calls to one arm's controller (an XArmAPI or anything with its methods)."""

    def __init__(self, arm: Arm, controller: Any, stop: threading.Event, progress: Callable[[], None]):
        self.arm, self.controller, self._stop, self._progress = arm, controller, stop, progress
        self.warnings: list[str] = []

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    def call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Send ``name(*args, **kwargs)``; returns what follows the code (None, a value or a tuple)."""
        if self._stop.is_set():
            raise CellStopped(f"arm '{self.arm.name}': not sending {name}: the cell is stopped")
        if not self.controller.connected:
            raise ControllerFault(self.arm.name, name, Fault(FailureReason.STOPPED, api_message(
                sdk.APIState.NOT_CONNECTED), True))
        answer = getattr(self.controller, name)(*args, **kwargs)
        self._progress()
        code, rest = (answer[0], answer[1:]) if isinstance(answer, (tuple, list)) else (answer, ())
        if self._stop.is_set():
            raise CellStopped(f"arm '{self.arm.name}': {name} ended by the stop")
        if code == sdk.APIState.HAS_WARN:
            self._note_warning(name)
        elif code != 0:
            raise ControllerFault(self.arm.name, name, self._explain(code))
        return None if not rest else rest[0] if len(rest) == 1 else rest

    def wait(self, seconds: float) -> None:
        """Wait ``seconds`` on the wall clock; a stop ends the wait at once (CellStopped)."""
        if self._stop.wait(seconds):
            raise CellStopped(f"arm '{self.arm.name}': a wait ended by the stop")

    def stop_call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Send part of a stop: allowed after the stop, never raises for a code (it is logged)."""
        answer = getattr(self.controller, name)(*args, **kwargs)
        code = answer[0] if isinstance(answer, (tuple, list)) else answer
        if code not in (0, None):
            log.warning("arm '%s': %s during the stop: %s", self.arm.name, name, api_message(code))
        return answer

    def error_codes(self) -> tuple[int, int]:
        """(error, warning) as the controller reports them; (0, 0) when it cannot say. Once the
        cell is stopped, nothing is sent: they are read from the controller's last report."""
        if self._stop.is_set():
            return sdk.reported_error(self.controller), int(getattr(self.controller, "warn_code", 0) or 0)
        answer = self.controller.get_err_warn_code()
        if answer[0] not in (0, sdk.APIState.HAS_ERROR, sdk.APIState.HAS_WARN):
            return 0, 0
        error, warning = answer[1][0], answer[1][1]
        return int(error), int(warning)

    def _explain(self, code: int) -> Fault:
        if code == sdk.APIState.NOT_CONNECTED or not self.controller.connected:
            return classify(sdk.APIState.NOT_CONNECTED)
        if code == sdk.APIState.RES_TIMEOUT:  # the link does not answer: asking for the codes would wait again
            return classify(code)
        error, warning = self.error_codes()
        fault = classify(code, error)
        if warning:
            fault = Fault(fault.reason, f"{fault.message}; {warning_message(warning)}", fault.fatal)
        return fault

    def _note_warning(self, name: str) -> None:
        _, warning = self.error_codes()
        text = f"arm '{self.arm.name}': {name}: {warning_message(warning) if warning else 'a warning'}"
        self.warnings.append(text)
        log.warning(text)

