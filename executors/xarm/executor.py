"""The real-arm executor: one xArm controller per arm through xarm-python-sdk, safety first.

Construction never connects. ``setup(cell)`` checks the cell (a controller on every arm, a
safety box), then per arm, before any motion: connect, clean_error, clean_warn, read the
error/warning codes (refusing to go on while one remains), motion_enable, set_mode(0),
set_state(0), set_tcp_offset, set_tcp_load, set_collision_sensitivity, the reduced mode, and the
F/T sensor where guarded moves use it. A failure there stops the arms already set up and raises.

A fault the controller reports (an error code, a lost connection, a timeout) stops every arm at
once; process failures (no engagement, slip, lost suction, resistance) are Outcomes the
scheduler may retry. A stop goes to every arm at once, each on its own thread, and waits at most
``STOP_BOUND`` for them: per arm it switches the screwdriver off through the controller's
immediate path (``sync=False``: not queued behind the motion), and so the heater, then sends ``emergency_stop`` to
an arm that is moving or has an error and ``set_state(4)`` to one at rest, as the controller's
last report tells (nothing is asked over the link first); the vacuum stays as it is, so a held
part is not dropped. The SDK is told not to hold GPIO writes while an arm is paused
(``check_is_pause=False``: the controller queues them instead), so no write waits for a paused
arm to resume. A link monitor looks at every arm every ``LINK_POLL`` s while the cell runs and
stops every arm when a controller reports an error code or a pause (state 3), whatever the arm
is doing, when a connection is lost or closed by the controller (a look at the SDK's sockets:
``sdk.link_closed``), or when the controller's reports (5 a second) have been silent for
``REPORT_SILENCE`` and none waits unread (``sdk.report_waiting``; a report that came and that this
process's busy threads have not read yet is no silence of the link's): a stalled link, which the
SDK itself notices only when a reply times out (10 s for a move). ``shutdown()`` stops (if not
stopped yet) and disconnects.

A first run on a real cell takes the options ``speed_scale`` (every motion's speed and
acceleration times it, above 0 and at most 1), ``step`` (the operator asked on the terminal before
each motion: ``executors/xarm/step_prompt.py``; ``q`` stops every arm) and ``rehearse`` (every
motion at least the cell's ``safety.rehearsal_height`` above the holder, no contact, no vacuum).
"""
from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from engine.actions.factory import Action
from engine.cell.model import Arm, Cell
from engine.errors import EgrapError, UsageError
from engine.geometry import Vec3
from engine.pack.primitives import CORE_PRIMITIVES
from engine.protocols.plugins import check_options
from engine.records import FailureReason, Outcome
from executors.threaded import ThreadedExecutor
from executors.xarm import sdk
from executors.xarm.codes import error_message, error_reason, warning_message
from executors.xarm.frames import MM, pose_refusal, to_world
from executors.xarm.link import CellStopped, ControllerFault, Link
from executors.xarm.motions import FirstRun, Motions, OperatorStop, StepFailed, write_call
from executors.xarm.step_prompt import Stepper, TerminalStepper

log = logging.getLogger(__name__)
ControllerFactory = Callable[[Arm], Any]  # an unconnected XArmAPI (or a stand-in) for one arm
STOP_BOUND = 2.5  # s a stop waits for every arm's stop calls before it returns
LINK_POLL = 0.02  # s between two looks of the link monitor
REPORT_SILENCE = 0.35  # s without a report (due every 0.2 s) from a controller that count as a stalled link
PAUSED = 3  # the controller's state of an arm paused
COLLISION_SENSITIVITIES = range(6)  # what the SDK's set_collision_sensitivity asserts: 0 (off) to 5


def sdk_controller(arm: Arm) -> Any:
    """The SDK's controller for ``arm``, not yet connected; its GPIO writes do not wait while the
    arm is paused (the module docstring says why)."""
    return sdk.XArmAPI(arm.controller.ip, is_radian=False, do_not_open=True,  # type: ignore[union-attr]
                       check_is_pause=False)


def xarm_cell_problems(cell: Cell) -> list[str]:
    """What a cell lacks for a real-arm run (empty: nothing)."""
    problems = [f"arm '{arm.name}' has no controller (ip, tcp_offset, payload) in cell '{cell.name}' "
                f"({cell.source or 'no file'}); the xarm executor needs one on every arm"
                for arm in cell.arms.values() if arm.controller is None]
    problems += [f"arm '{arm.name}': collision_sensitivity {arm.controller.collision_sensitivity!r} is outside "
                 f"the SDK's range, a whole number from 0 (off) to 5"
                 for arm in cell.arms.values() if arm.controller is not None
                 and not _is_sensitivity(arm.controller.collision_sensitivity)]
    if cell.box is None:
        problems.append(f"cell '{cell.name}' has no safety.box; the xarm executor checks every target "
                        f"against it before sending")
    return problems


def _is_sensitivity(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value in COLLISION_SENSITIVITIES


class XArmExecutor(ThreadedExecutor):
    name = "xarm"
    primitives = CORE_PRIMITIVES - {"pry", "grasp", "tool_change"}  # no lever, gripper or tool changer driven
    simulated = False
    options = ("speed_scale", "step", "rehearse")

    def __init__(self, controller_factory: ControllerFactory | None = None, *, simulated: bool = False,
                 pause_scale: float | None = None, speed_scale: float = 1.0, stepper: Stepper | None = None,
                 rehearse: bool = False):
        super().__init__()
        if not 0.0 < speed_scale <= 1.0:
            raise UsageError(f"--speed-scale {speed_scale:g}: must be above 0 and at most 1 (a fraction of the "
                             f"cell's speeds and accelerations, never above its limits), e.g. 0.25")
        self.speed_scale, self.stepper, self.rehearse = speed_scale, stepper, rehearse
        self.controller_factory = controller_factory or sdk_controller
        self.simulated = simulated
        self.pause_scale = pause_scale  # wall s per s of a pause (None: the cell's, 1 / its time_scale)
        self.time_scale = 1.0  # the controllers' clock against the wall's (an emulated cell's time_scale)
        self.links: dict[str, Link] = {}
        self.motions: dict[str, Motions] = {}
        self.versions: dict[str, str] = {}
        self.stops: dict[str, str] = {}  # arm -> how it was stopped
        self._stopping: dict[str, threading.Thread] = {}  # arm -> the thread sending its stop
        self._stops_sent = threading.Event()  # set once a stop's calls are all sent (or given up on)

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> XArmExecutor:
        """Options ``speed_scale`` (0 to 1), ``step`` (ask the operator on the terminal before each
        motion) and ``rehearse`` (every motion at the cell's rehearsal height, touching nothing)."""
        check_options("executor", cls.name, cls.options, options)
        scale = options.get("speed_scale")
        return cls(speed_scale=1.0 if scale is None else float(scale),
                   stepper=TerminalStepper() if options.get("step") else None, rehearse=bool(options.get("rehearse")))

    # -- setup: safety before any motion ---------------------------------------------------------
    def setup(self, cell: Cell) -> None:
        problems = xarm_cell_problems(cell)
        if self.rehearse and cell.rehearsal_height is None:
            problems.append(f"cell '{cell.name}' ({cell.source or 'no file'}) has no safety.rehearsal_height; a "
                            f"rehearsal keeps every motion that high above the holder (m, above the tallest "
                            f"device, inside the box), e.g. rehearsal_height: 0.15")
        if problems:
            raise EgrapError("cell not fit for the xarm executor:\n  " + "\n  ".join(problems))
        sdk.require()  # its codes read every answer, a dry run's too: no arm is touched if it cannot start
        self.cell = cell
        self.time_scale = cell.time_scale
        self.simulated = self.simulated or cell.time_scale != 1.0  # time-scaled: emulated controllers
        self._stop.clear()
        self._stops_sent.clear()
        self.stops = {}
        try:
            for arm in cell.arms.values():
                self._prepare(cell, arm)
        except BaseException as exc:
            self._stop_everything(f"setup failed: {exc}", cause=None)
            self._disconnect()
            raise
        super().setup(cell)
        threading.Thread(target=self._monitor_links, args=(cell,), name="xarm-link-monitor", daemon=True).start()

    def _prepare(self, cell: Cell, arm: Arm) -> None:
        config = arm.controller
        if config is None:  # xarm_cell_problems refuses such a cell first
            raise EgrapError(f"arm '{arm.name}' has no controller")
        controller = self.controller_factory(arm)
        link = self.links[arm.name] = Link(arm, controller, self._stop, lambda: self._progress(arm))
        try:
            controller.connect()
        except Exception as exc:  # the SDK raises a bare Exception when no controller answers
            raise EgrapError(f"arm '{arm.name}': could not connect to the controller at {config.ip}: {exc}") from None
        if not controller.connected:
            raise EgrapError(f"arm '{arm.name}': could not connect to the controller at {config.ip}")
        self.versions[arm.name] = str(link.call("get_version"))
        link.call("clean_error")
        link.call("clean_warn")
        error, warning = link.error_codes()
        if error:
            raise EgrapError(f"arm '{arm.name}': {error_message(error)} remains after clean_error; "
                             f"clear its cause at the arm before running")
        if warning:
            log.warning("arm '%s': %s remains after clean_warn", arm.name, warning_message(warning))
        link.call("motion_enable", enable=True)
        link.call("set_mode", 0)
        link.call("set_state", 0)
        offset = [v * MM for v in config.tcp_offset[:3]] + list(config.tcp_offset[3:])
        link.call("set_tcp_offset", offset, is_radian=False, wait=True)
        link.call("set_tcp_load", config.payload_mass, [v * MM for v in config.payload_center], wait=True)
        link.call("set_collision_sensitivity", config.collision_sensitivity)
        if config.reduced_speed is not None:
            link.call("set_reduced_max_tcp_speed", config.reduced_speed * MM)
            link.call("set_reduced_mode", True)
        else:
            link.call("set_reduced_mode", False)
        if config.force.source == "ft_sensor":
            link.call("set_ft_sensor_enable", 1)
        state = link.call("get_state")
        if state in (3, 4):
            raise EgrapError(f"arm '{arm.name}': state {state} ({'paused' if state == 3 else 'stopped'}) after "
                             f"set_state(0); the arm is not ready to move")
        self._refuse_simulation_mode(arm, link)
        position = link.call("get_position", is_radian=False)
        start: tuple[Vec3, Vec3] = (to_world(arm, (position[0], position[1], position[2])),
                                    (position[3], position[4], position[5]))
        outside = pose_refusal(cell, arm, start)
        if outside is not None:
            raise EgrapError(f"arm '{arm.name}' starts where it may not work: {outside}; jog it into the box "
                             f"(tool point and flange) before running")
        pause_scale = 1.0 / cell.time_scale if self.pause_scale is None else self.pause_scale
        rehearsal_z = cell.holder[2] + cell.rehearsal_height if self.rehearse and cell.rehearsal_height else None
        first_run = FirstRun(self.speed_scale, self.stepper, rehearsal_z)
        self.motions[arm.name] = Motions(cell, arm, link, start, pause_scale, first_run)

    @staticmethod
    def _refuse_simulation_mode(arm: Arm, link: Link) -> None:
        """A controller in its simulation mode moves no motor (and answers every GPIO call with 0):
        refused. The SDK learns the mode from the controller's reports, so the first one is waited
        for (``REPORT_SILENCE`` at most)."""
        deadline = time.monotonic() + REPORT_SILENCE
        while sdk.first_report_read(link.controller) is False and time.monotonic() < deadline:
            time.sleep(0.01)
        if getattr(link.controller, "is_simulation_robot", False) is True:
            raise EgrapError(f"arm '{arm.name}': the controller at {arm.controller.ip} is in simulation mode "  # type: ignore[union-attr]
                             f"(its motors do not move); switch it off (set_simulation_robot(False), or in "
                             f"UFactory Studio) before a run")

    def clock(self) -> float:
        """Seconds since setup on the controllers' clock: the wall's, or an emulated cell's time-scaled one."""
        return super().clock() * self.time_scale

    # -- running ---------------------------------------------------------------------------------
    def _execute(self, arm: Arm, action: Action, start_pose: Vec3) -> Outcome:
        motions = self.motions[arm.name]
        started = self.clock()
        motions.notes = []

        def ended(reason: FailureReason | None = None, detail: str = "") -> Outcome:
            notes = "; ".join(motions.notes)
            text = "; ".join(t for t in (detail, notes) if t)
            return Outcome(action.id, arm.name, reason is None, self.clock() - started, motions.pose, reason, text)

        try:
            for step in action.steps:
                motions.run(step)
        except StepFailed as failed:
            return ended(failed.reason, failed.detail)
        except OperatorStop as stop:
            self._stop_everything(str(stop), cause=arm.name)
            if self.stepper is not None:
                self.stepper.stopped()
            return ended(FailureReason.STOPPED, str(stop))
        except CellStopped:
            error = sdk.reported_error(motions.link.controller)
            if error:  # the stop this arm's own error caused: the action ends for that error
                return ended(error_reason(error), f"stopped: {self.stop_reason}")
            return ended(FailureReason.STOPPED, f"stopped: {self.stop_reason}")
        except ControllerFault as fault:
            if fault.fault.fatal:
                self._stop_everything(str(fault), cause=arm.name)
            return ended(fault.fault.reason, str(fault))
        return ended()

    def _health(self, arm: Arm) -> str | None:
        link = self.links.get(arm.name)
        if link is None:
            return None
        address = arm.controller.ip  # type: ignore[union-attr]
        if not link.controller.connected or sdk.link_closed(link.controller):
            return f"arm '{arm.name}': the connection to the controller at {address} is lost"
        silent = sdk.report_age(link.controller)
        if silent is not None and silent > REPORT_SILENCE and not sdk.report_waiting(link.controller):
            return f"arm '{arm.name}': no report from the controller at {address} for {silent:.1f} s (a stalled link)"
        return None

    def _reported_fault(self, arm: Arm) -> str | None:
        """The error code or pause ``arm``'s controller reports (None: neither), read from its
        last report: nothing is sent."""
        link = self.links.get(arm.name)
        if link is None:
            return None
        error = sdk.reported_error(link.controller)
        if error:
            return f"arm '{arm.name}': the controller reports {error_message(error)}"
        if getattr(link.controller, "state", None) == PAUSED:
            return f"arm '{arm.name}': the controller reports the arm paused (state 3)"
        return None

    def _monitor_links(self, cell: Cell) -> None:
        """Stop every arm at the first fault a controller reports or problem ``_health`` finds,
        until the cell is stopped; a reported fault is its arm's own (its action ends for it)."""
        while not self._stop.wait(LINK_POLL):
            for arm in cell.arms.values():
                fault = self._reported_fault(arm)
                problem = fault or self._health(arm)
                if problem is not None:
                    self._stop_everything(problem, cause=arm.name if fault else None)
                    return

    # -- stopping --------------------------------------------------------------------------------
    def _stop_everything(self, reason: str, cause: str | None, routine: bool = False) -> None:
        if self._stop.is_set():
            return
        super()._stop_everything(reason, cause, routine)
        self._await_stops()
        self._stops_sent.set()

    def _stop_arm(self, arm: Arm, reason: str) -> None:
        """Start sending ``arm``'s stop on its own thread: a slow link holds up no other arm."""
        thread = threading.Thread(target=self._send_stop, args=(arm,), name=f"xarm-stop-{arm.name}", daemon=True)
        self._stopping[arm.name] = thread
        thread.start()

    def _await_stops(self) -> None:
        """Wait up to ``STOP_BOUND`` for the stops under way; an arm still waiting is named."""
        deadline = time.monotonic() + STOP_BOUND
        stopping, self._stopping = self._stopping, {}
        for name, thread in stopping.items():
            thread.join(max(0.0, deadline - time.monotonic()))
            if thread.is_alive():
                self.stops.setdefault(name, f"stop not confirmed within {STOP_BOUND:g} s: the controller does not "
                                            f"answer (use the arm's emergency stop)")
                log.error("arm '%s': %s", name, self.stops[name])

    def _send_stop(self, arm: Arm) -> None:
        try:
            how = self._stop_calls(arm)
            if how is not None:
                self.stops[arm.name] = how
        except Exception:
            log.exception("stopping arm '%s' failed", arm.name)

    def _stop_calls(self, arm: Arm) -> str | None:
        """Send ``arm``'s stop: the driver off at once, then the motion stopped (``emergency_stop``
        unless the last report says the arm is at rest without an error); says how (None: the arm
        was never connected)."""
        link = self.links.get(arm.name)
        if link is None:
            return None
        if not link.controller.connected:
            log.error("arm '%s': no stop could be sent: the connection is lost", arm.name)
            return "no stop could be sent: the connection is lost (use the arm's emergency stop)"
        driver = arm.controller.screwdriver if arm.controller else None
        if driver is not None:
            link.stop_call(write_call(driver.run), driver.run.ionum, 0, sync=False)
        heater = arm.controller.heater if arm.controller else None
        if heater is not None:
            link.stop_call(write_call(heater.output), heater.output.ionum, 0, sync=False)
        state = getattr(link.controller, "state", None)
        if state not in (2, 3, 4) or sdk.reported_error(link.controller):
            link.stop_call("emergency_stop")
            return "emergency_stop"
        link.stop_call("set_state", 4)
        return "set_state(4)"

    def shutdown(self) -> None:
        super().shutdown()
        if self._stop.is_set():  # a stop under way on another thread (the link monitor's) is let finish first
            self._stops_sent.wait(STOP_BOUND + 0.5)
        self._disconnect()

    def _disconnect(self) -> None:
        for link in self.links.values():
            if link.controller.connected:
                link.stop_call("disconnect")
        self.links, self.motions = {}, {}
