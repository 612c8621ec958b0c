"""The unmodified xarm-python-sdk against the xArm controller emulator, over loopback: connection,
enable and states, timed moves read back, the reach, stops in flight, a paused arm, injected
errors, dropped and stalled links, the emergency stop, reduced mode and the TCP boundary, the
vacuum gripper, a whole emulated cell. Every wait is bounded; each emulator has its own
loopback address (the SDK's ports are fixed)."""
from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from engine.cell.model import Cell
from executors.xarm.emulator import (
    ArmModel,
    ControllerEmulator,
    EmulatedCell,
    FreeSpace,
    Ports,
    serve,
)
from executors.xarm.emulator.motion import Pose
from executors.xarm.emulator.protocol import Request, Status, reply, split_requests
from executors.xarm.sdk import XArmAPI
from tests.conftest import fresh_address, loopback_cell

pytestmark = pytest.mark.slow  # through the real SDK against the emulator: seconds a test (CI runs them)

START = (300.0, 0.0, 300.0)


@pytest.fixture
def emulator(sdk_ports: Callable[[ControllerEmulator], None]) -> Iterator[ControllerEmulator]:
    emu = ControllerEmulator(fresh_address(), ArmModel(reach=700.0, pose=(*START, 3.14159265, 0.0, 0.0)))
    sdk_ports(emu)
    yield emu
    emu.stop()


def connect(emu: ControllerEmulator) -> Any:
    arm = XArmAPI(emu.host, is_radian=False, do_not_open=True)
    arm.connect()
    return arm


@pytest.fixture
def arm(emulator: ControllerEmulator) -> Iterator[Any]:
    """A connected SDK arm, enabled, in mode 0 and ready."""
    sdk = connect(emulator)
    assert sdk.motion_enable(True) == 0 and sdk.set_mode(0) == 0 and sdk.set_state(0) == 0
    yield sdk
    sdk.disconnect()


def until(condition: Callable[[], bool], timeout: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return condition()


def in_background(call: Callable[[], Any]) -> tuple[threading.Thread, list[Any]]:
    result: list[Any] = []
    thread = threading.Thread(target=lambda: result.append(call()), daemon=True)
    thread.start()
    return thread, result


def move(arm: Any, x: float, speed: float = 200.0, **kwargs: Any) -> int:
    return int(arm.set_position(x=x, y=0, z=300, roll=180, pitch=0, yaw=0, speed=speed, mvacc=2000,
                                is_radian=False, wait=True, timeout=10, **kwargs))


# -- the wire --------------------------------------------------------------------------------------
def test_requests_split_at_frame_boundaries() -> None:
    frame = bytes([0, 7, 0, 2, 0, 2, 13, 0])  # transaction 7, protocol 2, get_state with a stray byte
    requests, rest = split_requests(frame + frame[:5])
    assert requests == [Request(7, 2, 13, b"\x00")] and rest == frame[:5]
    assert reply(requests[0], Status.ERROR, b"\x04") == bytes([0, 7, 0, 2, 0, 3, 13, 0x40, 4])


# -- connection, enable, states --------------------------------------------------------------------
def test_the_sdk_connects_and_reads_the_version(emulator: ControllerEmulator) -> None:
    sdk = connect(emulator)
    try:
        assert sdk.connected and sdk.version_number == (2, 5, 0)
        assert sdk.get_version()[1].endswith("v2.5.0")
        assert sdk.get_state() == (0, 4)  # a control box starts stopped, motors off
        assert sdk.motion_enable(True) == 0 and sdk.set_mode(0) == 0 and sdk.set_state(0) == 0
        assert sdk.get_state() == (0, 2)
        assert until(lambda: sdk.state == 2 and sdk.mode == 0 and all(sdk.motor_enable_states[:6]))  # reports
        assert not emulator.unknown_registers
    finally:
        sdk.disconnect()


# -- moves -----------------------------------------------------------------------------------------
def test_a_move_takes_its_modelled_time_and_is_read_back(arm: Any) -> None:
    started = time.monotonic()
    assert move(arm, 400.0) == 0  # 100 mm at 200 mm/s, 2000 mm/s²: 0.5 + 0.1 s
    elapsed = time.monotonic() - started
    assert 0.6 <= elapsed < 1.2
    code, pose = arm.get_position(is_radian=False)
    assert code == 0 and pose[:3] == pytest.approx([400.0, 0.0, 300.0], abs=0.01)


def test_a_move_past_the_reach_is_flagged_no_solution_and_not_made(arm: Any, emulator: ControllerEmulator) -> None:
    assert move(arm, 900.0) == 0  # the SDK answers 0 to a move the controller flags with a warning
    assert arm.get_err_warn_code()[1] == [0, 14]  # W14: user instructions and parameters have no solution
    assert arm.get_position(is_radian=False)[1][:3] == pytest.approx(list(START), abs=0.01)
    assert emulator.controller.log == ["no solution for (900.0, 0.0, 300.0) mm"]


def test_a_joint_move_takes_its_modelled_time_and_is_read_back(arm: Any) -> None:
    started = time.monotonic()
    code = arm.set_servo_angle(angle=[30, 0, 0, 0, 0, 0], speed=60, mvacc=600, is_radian=False, wait=True, timeout=5)
    assert code == 0 and 0.6 <= time.monotonic() - started < 1.2  # 30° at 60°/s, 600°/s²: 0.5 + 0.1 s
    assert arm.get_servo_angle(is_radian=False)[1][:2] == pytest.approx([30.0, 0.0], abs=0.01)


def test_set_state_4_stops_a_move_in_flight(arm: Any) -> None:
    thread, result = in_background(lambda: move(arm, 600.0, speed=100.0))
    time.sleep(0.6)
    assert arm.set_state(4) == 0
    thread.join(2.0)
    assert result == [-9]  # APIState.EMERGENCY_STOP: the SDK's wait saw state 4
    x = arm.get_position(is_radian=False)[1][0]
    assert START[0] + 10 < x < 600.0 - 10
    assert arm.get_state() == (0, 4)


def test_emergency_stop_halts_the_arm(arm: Any) -> None:
    thread, result = in_background(lambda: move(arm, 600.0, speed=100.0))
    time.sleep(0.4)
    started = time.monotonic()
    arm.emergency_stop()
    assert time.monotonic() - started < 1.0 and arm.state == 4
    thread.join(2.0)
    assert result == [-9]


def test_the_queued_output_behind_a_pause_instruction_is_lost_on_a_stop(arm: Any, emulator: ControllerEmulator) -> None:
    """The screwdriver case: "run off" sent with sync=True waits behind the controller's own pause
    instruction, and set_state(4) clears the queue, so the output stays on."""
    assert arm.set_tgpio_digital(0, 1) == 0
    assert arm.set_pause_time(1.0) == 0
    assert arm.set_tgpio_digital(0, 0) == 0  # queued behind the pause
    assert arm.get_cmdnum() == (0, 2)
    assert emulator.controller.tooling.outputs[("tool", 0)] == 1
    assert arm.set_state(4) == 0
    time.sleep(1.2)
    assert emulator.controller.tooling.outputs[("tool", 0)] == 1
    assert arm.set_tgpio_digital(0, 0, sync=False) == 0  # the immediate path reaches it
    assert emulator.controller.tooling.outputs[("tool", 0)] == 0


# -- a paused arm ----------------------------------------------------------------------------------
def test_a_paused_arm_blocks_the_sdks_gpio_write_until_it_resumes(arm: Any, emulator: ControllerEmulator) -> None:
    emulator.inject_pause()
    assert until(lambda: arm.state == 3)
    thread, result = in_background(lambda: arm.set_cgpio_digital(2, 1))
    thread.join(0.6)
    assert thread.is_alive() and ("controller", 2) not in emulator.controller.tooling.outputs  # never sent
    assert arm.set_state(0) == 0
    thread.join(2.0)
    assert result == [0] and emulator.controller.tooling.outputs[("controller", 2)] == 1


def test_a_move_resumes_after_a_pause(arm: Any, emulator: ControllerEmulator) -> None:
    thread, result = in_background(lambda: move(arm, 400.0, speed=200.0))
    emulator.inject_pause(after=0.2)
    assert until(lambda: arm.state == 3)
    held = arm.get_position(is_radian=False)[1][0]
    time.sleep(0.4)
    assert arm.get_position(is_radian=False)[1][0] == pytest.approx(held, abs=0.01)
    assert arm.set_state(0) == 0
    thread.join(3.0)
    assert result == [0] and arm.get_position(is_radian=False)[1][0] == pytest.approx(400.0, abs=0.01)


# -- controller faults -----------------------------------------------------------------------------
def test_an_injected_error_reaches_error_code_through_the_report_port(arm: Any, emulator: ControllerEmulator) -> None:
    emulator.inject_error(31, after=0.2)
    assert until(lambda: arm.error_code == 31)
    assert arm.state == 4 and arm.has_error
    assert move(arm, 400.0) == 1  # APIState.HAS_ERROR
    assert arm.clean_error() == 0 and arm.motion_enable(True) == 0 and arm.set_state(0) == 0
    assert arm.get_err_warn_code() == (0, [0, 0]) and arm.get_state() == (0, 2)


def test_an_injected_warning_shows_and_a_collision_stops(arm: Any, emulator: ControllerEmulator) -> None:
    emulator.inject_warning(11)
    assert until(lambda: arm.warn_code == 11)
    thread, result = in_background(lambda: move(arm, 600.0, speed=100.0))
    emulator.inject_collision(after=0.3)
    thread.join(3.0)
    assert result[0] in (1, -9)  # HAS_ERROR from the report, or EMERGENCY_STOP if its poll saw state 4 first
    assert arm.get_err_warn_code() == (0, [31, 11])


def test_collision_sensitivity_is_checked_by_the_sdk_and_kept_by_the_controller(arm: Any,
                                                                                emulator: ControllerEmulator) -> None:
    with pytest.raises(AssertionError):
        arm.set_collision_sensitivity(6)
    assert arm.set_collision_sensitivity(0) == 0
    assert until(lambda: arm.collision_sensitivity == 0)
    emulator.inject_collision()
    time.sleep(0.1)
    assert emulator.controller.error == 0  # detection off: the collision goes unnoticed


# -- the link --------------------------------------------------------------------------------------
def test_a_dropped_link_makes_connected_false_and_calls_answer_at_once(arm: Any, emulator: ControllerEmulator) -> None:
    emulator.drop_link()
    assert until(lambda: not arm.connected, timeout=3.0)
    started = time.monotonic()
    assert arm.get_state()[0] == -1 and move(arm, 400.0) == -1  # APIState.NOT_CONNECTED
    assert time.monotonic() - started < 0.5
    with pytest.raises(Exception, match="connect socket failed"):  # refused while the link is down
        connect(emulator)
    emulator.restore_link()
    again = connect(emulator)
    assert again.connected and again.get_state() == (0, 2)
    again.disconnect()


def test_a_stalled_link_times_calls_out_and_stays_connected(arm: Any, emulator: ControllerEmulator) -> None:
    emulator.stall_link()
    started = time.monotonic()
    assert arm.get_state()[0] == 3  # APIState.RES_TIMEOUT, after the SDK's 2 s
    assert 1.9 < time.monotonic() - started < 3.0 and arm.connected
    emulator.restore_link()
    assert arm.get_state() == (0, 2)


def test_a_slow_link_delays_every_reply(arm: Any, emulator: ControllerEmulator) -> None:
    emulator.slow_link(0.3)
    time.sleep(0.05)
    started = time.monotonic()
    assert arm.get_state() == (0, 2)
    assert 0.3 <= time.monotonic() - started < 1.0


def test_the_journal_times_what_the_controller_received_and_the_faults(arm: Any, emulator: ControllerEmulator) -> None:
    emulator.inject_error(22, after=0.1)
    assert until(lambda: arm.error_code == 22)
    assert arm.set_state(4) == 0
    fault, stop = emulator.sent("fault: error C22")[0], emulator.sent("set_state")[-1]
    assert stop.params == bytes([4]) and 0 < stop.time - fault.time < 1.0
    assert [e.what for e in emulator.sent("motion_enable")] == ["motion_enable"]


# -- reduced mode, boundary, vacuum, F/T ----------------------------------------------------------------
def test_reduced_mode_caps_the_speed(arm: Any) -> None:
    assert arm.set_reduced_max_tcp_speed(100) == 0 and arm.set_reduced_mode(True) == 0
    started = time.monotonic()
    assert move(arm, 350.0, speed=400.0) == 0  # 50 mm at 100 mm/s, not 400: 0.5 + 0.05 s
    assert time.monotonic() - started >= 0.55
    assert until(lambda: arm.is_reduced_mode)  # through the report port


def test_a_move_timeout_counted_from_the_requested_speed_runs_out_under_the_reduced_cap(arm: Any) -> None:
    assert arm.set_reduced_max_tcp_speed(20) == 0 and arm.set_reduced_mode(True) == 0
    started = time.monotonic()
    code = arm.set_position(x=350, speed=400, mvacc=2000, wait=True, timeout=0.5)  # 50 mm takes 2.5 s at 20 mm/s
    assert code == 100 and time.monotonic() - started < 1.0  # APIState.WAIT_FINISH_TIMEOUT


def test_the_tcp_boundary_stops_a_move_where_it_crosses(arm: Any) -> None:
    assert arm.set_reduced_tcp_boundary([350, 0, 200, -200, 500, 0]) == 0
    assert arm.set_fence_mode(True) == [0]  # the SDK answers a list here
    assert move(arm, 500.0) in (1, -9)  # as for a collision: the error or the stop, whichever the SDK sees first
    assert arm.get_err_warn_code()[1][0] == 35  # C35 safety boundary limit
    assert arm.get_position(is_radian=False)[1][0] == pytest.approx(350.0, abs=0.5)


def test_the_vacuum_gripper_picks_when_something_is_under_the_cup(arm: Any, emulator: ControllerEmulator) -> None:
    assert arm.set_vacuum_gripper(True, wait=True, timeout=1) == 0
    assert arm.get_vacuum_gripper() == (0, 1)
    assert arm.set_vacuum_gripper(False, wait=False) == 0
    assert arm.get_vacuum_gripper() == (0, -1)  # the SDK reads the pump's outputs first: off
    emulator.controller.surroundings = FreeSpace(catches=False)
    started = time.monotonic()
    assert arm.set_vacuum_gripper(True, wait=True, timeout=0.5, hardware_version=2) == 41  # SUCTION_CUP_TOUT
    assert time.monotonic() - started < 1.0


class Bench:
    """A stiff surface at z = 250 mm under the tool."""

    def force(self, pose: Pose) -> tuple[float, ...]:
        return (0.0, 0.0, 10.0 * max(0.0, 250.0 - pose[2]), 0.0, 0.0, 0.0)  # 10 N/mm

    def under_cup(self, pose: Pose) -> bool:
        return pose[2] <= 252.0


def test_the_ft_sensor_and_the_cup_follow_the_surroundings(arm: Any, emulator: ControllerEmulator) -> None:
    emulator.controller.surroundings = Bench()
    assert arm.set_ft_sensor_enable(1) == 0 and arm.set_ft_sensor_zero() == 0
    assert arm.set_position(z=248, speed=200, mvacc=2000, wait=True, timeout=5) == 0
    code, reading = arm.get_ft_sensor_data()
    assert code == 0 and reading[2] == pytest.approx(20.0, abs=0.1)
    assert arm.set_vacuum_gripper(True, wait=True, timeout=1) == 0


# -- a cell ----------------------------------------------------------------------------------------
def test_an_emulated_cell_serves_each_arm_at_its_address(emulated_cell: tuple[Cell, EmulatedCell]) -> None:
    cell, emulated = emulated_cell
    for name in cell.arms:
        sdk = connect(emulated.arms[name])
        assert sdk.connected and sdk.get_position(is_radian=False)[0] == 0
        sdk.disconnect()


def test_serve_runs_until_told_to_stop() -> None:
    stop = threading.Event()
    thread, result = in_background(lambda: serve(loopback_cell(), stop.is_set, poll=0.05, ports=Ports(0, 0, 0, 0)))
    time.sleep(0.2)
    stop.set()
    thread.join(3.0)
    assert not thread.is_alive() and isinstance(result[0], EmulatedCell)


def test_the_xarm_executor_sets_up_and_stops_an_emulated_cell(emulated_cell: tuple[Cell, EmulatedCell]) -> None:
    from executors.xarm.executor import XArmExecutor

    cell, emulated = emulated_cell
    executor = XArmExecutor()
    executor.setup(cell)
    assert all(version.endswith("v2.5.0") for version in executor.versions.values())
    assert all(emu.controller.state == 2 and emu.controller.enabled for emu in emulated.arms.values())
    executor.shutdown()
    assert set(executor.stops.values()) == {"set_state(4)"}
    assert all(emu.controller.state == 4 for emu in emulated.arms.values())
    assert not any(emu.unknown_registers for emu in emulated.arms.values())
