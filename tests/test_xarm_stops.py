"""The xarm executor's stop paths through the unmodified SDK against emulated controllers: the
screwdriver switched off past the motion queue, a paused arm blocking no stop, every arm stopped
at once when one link stalls, a controller error stopping both arms, move timeouts at the reduced
speed, an unreachable controller, a collision sensitivity out of the SDK's range, and
``egrap xarm emulate``; and the stop and fault tests the fake controllers once ran, held to the
emulator. Delays are read from the emulators' journals (their clock is this
process's ``time.monotonic``)."""
from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from engine.actions.factory import Action, ResolvedStep
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.errors import EgrapError
from engine.geometry import Vec3
from engine.pack.model import Pack, RetryPolicy
from engine.records import FailureReason
from executors.xarm import motions, sdk
from executors.xarm.emulator import ControllerEmulator, EmulatedCell, FreeSpace
from executors.xarm.emulator.cell import arm_model
from executors.xarm.executor import REPORT_SILENCE, STOP_BOUND, XArmExecutor
from tests.conftest import REPO, fresh_address, next_outcome

pytestmark = pytest.mark.slow  # through the real SDK against the emulator: seconds a test (CI runs them)

STOP_WITHIN = 0.25  # s from the fault being observable (or the stop called) to every arm's stop sent
EMULATED = REPO / "device_packs" / "cells" / "xarm_emulated.yaml"
RUN_OUTPUT = ("tool", 0)  # the example cell's screwdriver run line
SAFETY_ORDER = ["connect", "get_version", "clean_error", "clean_warn", "get_err_warn_code", "motion_enable",
                "set_mode", "set_state", "set_tcp_offset", "set_tcp_load", "set_collision_sensitivity",
                "set_reduced_max_tcp_speed", "set_reduced_mode"]  # the executor's setup, before any motion


def action(primitive: str, capability: str, params: dict[str, object], pose: Vec3 | None = None) -> Action:
    """A one-step action, as the action factory would resolve it."""
    return Action(f"test/{primitive}", "test", capability, (ResolvedStep(primitive, pose, params),), RetryPolicy(),
                  None, None, None, pose or (0.0, 0.0, 0.0))


def rotation(seconds: float) -> Action:
    return action("rotate", "screwdriver", {"duration": seconds, "direction": "loosen"})


def with_controller(cell: Cell, name: str, **changes: object) -> Cell:
    """``cell`` with arm ``name``'s controller settings changed."""
    arm = cell.arms[name]
    assert arm.controller is not None
    changed = dataclasses.replace(arm, controller=dataclasses.replace(arm.controller, **changes))  # type: ignore[arg-type]
    return dataclasses.replace(cell, arms={**cell.arms, name: changed})


def until(condition: Callable[[], bool], timeout: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not condition():
        time.sleep(0.01)
    return condition()


def stop_sent(emulator: ControllerEmulator, since: float) -> float | None:
    """When ``emulator`` first received set_state(4) (emergency_stop sends it too) after ``since``."""
    times = [e.time for e in emulator.sent("set_state") if e.params == bytes([4]) and e.time >= since]
    return min(times, default=None)


def delays(emulated: EmulatedCell, since: float) -> dict[str, float | None]:
    """Per arm, seconds from ``since`` to its stop on the wire (None: none received)."""
    return {name: None if (sent := stop_sent(emu, since)) is None else sent - since
            for name, emu in emulated.arms.items()}


def set_up(cell: Cell, pack: Pack) -> XArmExecutor:
    """The executor set up on ``cell``, with the pack's device (no parts: the actions are made here)."""
    executor = XArmExecutor()
    executor.setup(cell)
    executor.load_device(pack, ())
    return executor


@pytest.fixture
def running(emulated_cell: tuple[Cell, EmulatedCell],
            minimal_pack: Pack) -> Iterator[tuple[Cell, EmulatedCell, XArmExecutor]]:
    """The emulated example cell with the executor set up on it (shut down afterwards)."""
    cell, emulated = emulated_cell
    executor = set_up(cell, minimal_pack)
    yield cell, emulated, executor
    executor.shutdown()


def rotating(cell: Cell, emulated: EmulatedCell, executor: XArmExecutor, seconds: float = 1.5) -> None:
    """Start a rotation on the tooling arm and wait until its driver runs."""
    executor.start(cell.arms["tooling"], rotation(seconds), cell.arms["tooling"].home)
    assert until(lambda: emulated.arms["tooling"].controller.tooling.outputs.get(RUN_OUTPUT) == 1)


# -- the stop paths ------------------------------------------------------------------------------
def test_a_stop_during_a_rotation_switches_the_driver_off(running: tuple[Cell, EmulatedCell, XArmExecutor]) -> None:
    cell, emulated, executor = running
    rotating(cell, emulated, executor)
    tooling = emulated.arms["tooling"]
    assert tooling.controller.queue  # the controller's own pause instruction: a sync write would wait behind it
    since = time.monotonic()
    executor.stop_all("test: a stop during a rotation")
    assert tooling.controller.tooling.outputs[RUN_OUTPUT] == 0
    off = [e for e in tooling.sent("set_tgpio_digital") if e.time >= since]
    assert off and off[0].params[-1] == 0  # sent with sync=False: applied at once, not queued
    assert all(d is not None and d < STOP_WITHIN for d in delays(emulated, since).values()), delays(emulated, since)
    outcome = next_outcome(executor, 5)
    assert outcome.reason is FailureReason.STOPPED
    time.sleep(0.2)
    assert tooling.controller.tooling.outputs[RUN_OUTPUT] == 0


def test_a_paused_arm_blocks_no_stop(running: tuple[Cell, EmulatedCell, XArmExecutor]) -> None:
    cell, emulated, executor = running
    rotating(cell, emulated, executor)
    tooling = emulated.arms["tooling"]
    tooling.inject_pause()  # the link monitor sees it in the report, and stops every arm
    assert until(lambda: executor.stopped) and "paused" in executor.stop_reason
    assert until(lambda: len(executor.stops) == 2)  # the monitor's stop: every arm's calls sent
    shown = min(o.time for o in tooling.wire if o.state == 3)
    sent = delays(emulated, shown)
    assert all(d is not None and d < STOP_WITHIN for d in sent.values()), sent
    assert emulated.arms["tooling"].controller.tooling.outputs[RUN_OUTPUT] == 0
    assert set(executor.stops.values()) <= {"set_state(4)", "emergency_stop"} and len(executor.stops) == 2


def test_a_stalled_link_holds_up_no_other_arms_stop(running: tuple[Cell, EmulatedCell, XArmExecutor]) -> None:
    _, emulated, executor = running
    emulated.arms["tooling"].stall_link()
    since = time.monotonic()
    executor.stop_all("test: a stop with the tooling link stalled")
    took = time.monotonic() - since
    sent = delays(emulated, since)
    assert sent["manipulation"] is not None and sent["manipulation"] < STOP_WITHIN, sent
    assert took < STOP_BOUND + 0.5
    assert executor.stops["manipulation"] == "set_state(4)"
    assert "not confirmed" in executor.stops["tooling"]
    emulated.arms["tooling"].restore_link()


def test_a_controller_error_stops_both_arms(running: tuple[Cell, EmulatedCell, XArmExecutor]) -> None:
    cell, emulated, executor = running
    manipulation = cell.arms["manipulation"]
    home = manipulation.home
    executor.start(manipulation, action("approach", "vacuum", {}, (home[0] + 0.1, home[1], home[2])), home)
    rotating(cell, emulated, executor)
    emulated.arms["manipulation"].inject_error(31, after=0.1)
    outcomes = {o.arm: o for o in (next_outcome(executor, 5), next_outcome(executor, 5))}
    assert outcomes["manipulation"].reason is FailureReason.COLLISION
    assert outcomes["tooling"].reason is FailureReason.STOPPED
    fault = emulated.arms["manipulation"].sent("fault: error C31")[0].time
    sent = delays(emulated, fault)
    # the SDK sees the error in its next report (every 0.2 s) and its wait polls every 0.05 s
    assert all(d is not None and d < STOP_WITHIN + 0.25 for d in sent.values()), sent
    assert emulated.arms["tooling"].controller.tooling.outputs[RUN_OUTPUT] == 0


@pytest.mark.slow
def test_a_move_timeout_follows_the_reduced_speed(emulated_cell: tuple[Cell, EmulatedCell], minimal_pack: Pack,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """10 mm at the 5 mm/s cap takes 2 s; counted from the requested 0.4 m/s the timeout would be 1.4 s."""
    monkeypatch.setattr(motions, "MOVE_TIMEOUT_MARGIN", 0.5)
    cell = with_controller(emulated_cell[0], "manipulation", reduced_speed=0.005)
    arm = cell.arms["manipulation"]
    with set_up(cell, minimal_pack) as executor:
        outcome = executor.execute(arm, action("approach", "vacuum", {}, (arm.home[0] + 0.01, *arm.home[1:])),
                                   arm.home)
    assert outcome.success, outcome.detail
    assert outcome.duration > 1.9


# -- the stop tests the fake controllers once ran, on the emulator --------------------------
def test_ctrl_c_stops_both_arms(emulated_cell: tuple[Cell, EmulatedCell], minimal_pack: Pack) -> None:
    cell, emulated = emulated_cell
    with pytest.raises(KeyboardInterrupt), set_up(cell, minimal_pack):
        raise KeyboardInterrupt
    assert all(emu.controller.state == 4 for emu in emulated.arms.values())
    assert all(emu.journal[-1].what in ("set_state", "get_state") for emu in emulated.arms.values())


def test_a_lost_connection_while_idle_is_seen_by_the_link_monitor(emulated_cell: tuple[Cell, EmulatedCell],
                                                                   minimal_pack: Pack) -> None:
    cell, emulated = emulated_cell
    assert cell.watchdog == 30  # the watchdog looks every 3 s; the link monitor every 0.05 s
    with set_up(cell, minimal_pack) as executor:
        sdk = executor.links["manipulation"].controller
        emulated.arms["manipulation"].drop_link()
        assert until(lambda: executor.stopped, timeout=3.0)
        # the monitor sees the closed socket itself: the SDK marks it only some 0.5 s after the drop
        assert "manipulation" in executor.stop_reason and "connection" in executor.stop_reason
        assert until(lambda: not sdk.connected, timeout=3.0)
    assert executor.stops["tooling"] == "set_state(4)"
    dropped = emulated.arms["manipulation"].sent("fault: dropped link")[0].time
    assert delays(emulated, dropped)["tooling"] < STOP_WITHIN  # type: ignore[operator]


@pytest.mark.parametrize("fault", ["pause", "error"])
def test_a_pause_or_an_error_on_an_idle_arm_stops_every_arm(emulated_cell: tuple[Cell, EmulatedCell],
                                                           minimal_pack: Pack, fault: str) -> None:
    """No call is waiting to hear of it: the link monitor reads it from the controller's report."""
    cell, emulated = emulated_cell
    tooling = emulated.arms["tooling"]
    with set_up(cell, minimal_pack) as executor:
        tooling.inject_pause() if fault == "pause" else tooling.inject_error(22)
        assert until(lambda: executor.stopped, timeout=3.0)
        assert executor.stop_reason.startswith("arm 'tooling': the controller reports ")
    shown = min(o.time for o in tooling.wire if o.state == 3 or (fault == "error" and o.error))
    sent = delays(emulated, shown)
    assert all(d is not None and 0 <= d < STOP_WITHIN for d in sent.values()), sent


def test_a_stalled_link_during_a_move_is_seen_by_the_silent_reports(running: tuple[Cell, EmulatedCell, XArmExecutor],
                                                                      ) -> None:
    """The SDK itself sees a stall during a move only when the move's reply times out (10 s, some
    14 s in all); the link monitor sees the reports stop (5 a second) and stops every arm."""
    cell, emulated, executor = running
    arm = cell.arms["manipulation"]
    emulated.arms["manipulation"].stall_link()
    executor.start(arm, action("approach", "vacuum", {}, (arm.home[0] + 0.05, *arm.home[1:])), arm.home)
    outcome = next_outcome(executor, REPORT_SILENCE + STOP_BOUND + 1.0)
    assert outcome.reason is FailureReason.STOPPED and "no report from the controller" in executor.stop_reason
    stalled = emulated.arms["manipulation"].sent("fault: stalled link")[0].time
    assert until(lambda: stop_sent(emulated.arms["tooling"], stalled) is not None)  # the outcome comes first
    # the first report missing comes up to a report period after the stall: counted from the stall
    assert delays(emulated, stalled)["tooling"] < REPORT_SILENCE + STOP_WITHIN  # type: ignore[operator]
    emulated.arms["manipulation"].restore_link()


def test_reports_this_process_has_not_read_yet_are_no_stalled_link(running: tuple[Cell, EmulatedCell, XArmExecutor],
                                                                    ) -> None:
    """The SDK's report socket thread held up (as a busy process holds its threads) while the
    controller goes on reporting: the reports wait unread, so the silence is no stall of the link."""
    _cell, emulated, executor = running
    controller = executor.links["tooling"].controller
    stream = controller._arm._stream_report
    release, read = threading.Event(), stream.com_read

    def held(size: int) -> bytes:
        release.wait()
        return read(size)

    stream.com_read = held
    try:
        assert not until(lambda: executor.stopped, timeout=3 * REPORT_SILENCE)
        assert (sdk.report_age(controller) or 0.0) > 2 * REPORT_SILENCE  # held all along
        assert sdk.report_waiting(controller)
    finally:
        stream.com_read = read
        release.set()
    assert until(lambda: not sdk.report_waiting(controller) and (sdk.report_age(controller) or 0.0) < REPORT_SILENCE)
    emulated.arms["tooling"].stall_link()  # the same silence with nothing sent is a stall
    assert until(lambda: executor.stopped, timeout=3 * REPORT_SILENCE)
    assert executor.stop_reason.startswith("arm 'tooling': no report from the controller")
    emulated.arms["tooling"].restore_link()


def test_the_safety_steps_reach_the_controller_in_order_before_any_motion(
        running: tuple[Cell, EmulatedCell, XArmExecutor]) -> None:
    _, emulated, _ = running
    for name, emu in emulated.arms.items():
        received = iter(entry.what for entry in emu.journal)
        assert all(step in received for step in SAFETY_ORDER[1:]), name  # in this order, others between
        assert not emu.sent("set_position")


def test_a_slipping_driver_is_reported_by_its_alarm_input(running: tuple[Cell, EmulatedCell, XArmExecutor]) -> None:
    cell, emulated, executor = running
    emulated.arms["tooling"].controller.tooling.inputs[("tool", 0)] = 1  # the example cell's alarm input
    outcome = executor.execute(cell.arms["tooling"], rotation(0.2), cell.arms["tooling"].home)
    assert outcome.reason is FailureReason.SLIP and "alarm input" in outcome.detail
    assert not executor.stopped  # a process failure: the scheduler may retry
    # "run off" (sync) goes out as the host's sleep ends, and takes effect when the controller's pause does
    assert until(lambda: emulated.arms["tooling"].controller.tooling.outputs[RUN_OUTPUT] == 0, timeout=0.5)


def test_a_vacuum_that_holds_nothing_is_lost_suction_and_switched_off(emulated_cell: tuple[Cell, EmulatedCell],
                                                                       minimal_pack: Pack) -> None:
    cell, emulated = emulated_cell
    controller = cell.arms["manipulation"].controller
    assert controller is not None and controller.vacuum is not None
    cell = with_controller(cell, "manipulation", vacuum=dataclasses.replace(controller.vacuum, timeout=0.5))
    emulated.arms["manipulation"].controller.surroundings = FreeSpace(catches=False)
    arm = cell.arms["manipulation"]
    with set_up(cell, minimal_pack) as executor:
        outcome = executor.execute(arm, action("pick", "vacuum", {}, arm.home), arm.home)
        assert outcome.reason is FailureReason.LOST_SUCTION and "no object at the cup" in outcome.detail
        assert not executor.stopped
    outputs = emulated.arms["manipulation"].controller.tooling.outputs
    assert (outputs[("tool", 0)], outputs[("tool", 1)]) == (0, 1)  # the pump off (hardware version 1)


def test_xarm_check_fails_on_a_controller_error(tmp_path: Path,
                                                sdk_ports: Callable[[ControllerEmulator], None]) -> None:
    path, _ = emulated_cell_file(tmp_path)
    emulated = EmulatedCell(load_cell(path))
    for emu in emulated.arms.values():
        sdk_ports(emu)
    try:
        emulated.arms["tooling"].inject_error(22)
        result = run_cli("xarm", "check", "--cell", str(path))
    finally:
        emulated.stop()
    assert result.exit_code == 1, result.output
    assert "error: controller error C22 Self-Collision Error" in result.output
    assert not any(emu.sent(name) for emu in emulated.arms.values()
                   for name in ("motion_enable", "set_state", "set_position"))  # nothing that moves


# -- before any motion ---------------------------------------------------------------------------
def test_a_collision_sensitivity_outside_the_sdks_range_is_refused_before_connecting(
        emulated_cell: tuple[Cell, EmulatedCell]) -> None:
    cell, emulated = emulated_cell
    with pytest.raises(EgrapError, match=r"arm 'tooling': collision_sensitivity 6 is outside the SDK's range"):
        XArmExecutor().setup(with_controller(cell, "tooling", collision_sensitivity=6))
    assert all(emu.journal == [] for emu in emulated.arms.values())


def run_cli(*args: str) -> Result:
    from egrap.cli import app

    return CliRunner().invoke(app, list(args))


def emulated_cell_file(folder: Path) -> tuple[Path, dict[str, str]]:
    """The shipped emulated cell with fresh loopback addresses; and those addresses by arm."""
    addresses = {"tooling": fresh_address(), "manipulation": fresh_address()}
    text = EMULATED.read_text().replace("127.0.0.2", addresses["tooling"])
    text = text.replace("127.0.0.3", addresses["manipulation"])
    path = folder / "cell.yaml"
    path.write_text(text)
    return path, addresses


def test_an_unreachable_controller_is_named_and_every_arm_is_checked(
        tmp_path: Path, sdk_ports: Callable[[ControllerEmulator], None]) -> None:
    path, addresses = emulated_cell_file(tmp_path)
    cell = load_cell(path)
    tooling = ControllerEmulator(addresses["tooling"], arm_model(cell.arms["tooling"]), name="tooling")
    sdk_ports(tooling)
    try:
        result = run_cli("xarm", "check", "--cell", str(path))
        assert result.exit_code == 1 and "Traceback" not in result.output
        assert f"tooling (xArm5, {addresses['tooling']}): connected, firmware" in result.output
        assert f"manipulation (UF850, {addresses['manipulation']}): not reachable" in result.output
        with pytest.raises(EgrapError, match=rf"arm 'manipulation': could not connect to the controller at "
                                             rf"{addresses['manipulation']}"):
            XArmExecutor().setup(cell)
        assert stop_sent(tooling, 0.0) is not None  # the arm already set up was stopped
    finally:
        tooling.stop()


# -- egrap xarm emulate --------------------------------------------------------------------------
def test_the_emulated_cell_validates_with_the_hdd_pack() -> None:
    result = run_cli("validate", "hdd_3_5", "--cell", "xarm_emulated")
    assert result.exit_code == 0, result.output


def test_emulate_refuses_a_cell_with_addresses_off_this_machine() -> None:
    result = run_cli("xarm", "emulate", "--cell", "xarm_example")
    assert result.exit_code != 0 and "not a loopback address" in str(result.exception)


@pytest.mark.slow
def test_emulate_serves_each_arm_until_sigterm(tmp_path: Path) -> None:
    path, addresses = emulated_cell_file(tmp_path)
    command = [sys.executable, "-c", "import sys; from egrap.cli import main; sys.exit(main(sys.argv[1:]))",
               "xarm", "emulate", "--cell", str(path), "--any-ports"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO,
                               env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        assert process.stdout is not None
        lines = [process.stdout.readline() for _ in range(3)]
        assert lines[0].startswith(f"tooling: emulated controller at {addresses['tooling']}, commands on port ")
        assert lines[1].startswith(f"manipulation: emulated controller at {addresses['manipulation']}")
        assert lines[2].strip() == "serving until Ctrl-C or SIGTERM"
        process.send_signal(signal.SIGTERM)
        rest, _ = process.communicate(timeout=10)
    finally:
        process.kill()
    assert process.returncode == 0 and "stopped: every emulated controller closed" in rest
