"""A whole HDD teardown (``egrap teardown --executor xarm``) through the unmodified SDK against two
emulated controllers (slow), and
the parts of the emulated world it stands on: the device as the tools meet it, the cup that holds
what it caught, the time-scaled clock, the cell's ``emulation`` block."""
from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import pytest

from egrap.xarm_emulated import ServedControllers, emulated_surroundings, relocated_cell
from engine.cell.loader import load_cell
from engine.errors import InvalidInputError
from executors.xarm.emulator import ControllerEmulator
from executors.xarm.emulator.device import STIFFNESS
from executors.xarm.emulator.motion import Pose
from executors.xarm.frames import to_arm_mm
from tests.conftest import egrap, fresh_address

CELL = "xarm_emulated"


def _pose_at(cell_name: str, arm: str, world: tuple[float, float, float]) -> Pose:
    x, y, z = to_arm_mm(load_cell(cell_name).arms[arm], world)
    return (x, y, z, math.pi, 0.0, 0.0)


def test_the_device_pushes_back_where_its_parts_are() -> None:
    around = emulated_surroundings("hdd_3_5", CELL, "samsung")
    tooling = around["tooling"]
    screw = next(p for p in tooling.parts if "screw" in p.label)  # type: ignore[attr-defined]
    x, y, z = screw.position
    assert tooling.force(_pose_at(CELL, "tooling", (x, y, z + 0.002)))[2] == 0.0  # above its head
    pressed = tooling.force(_pose_at(CELL, "tooling", (x, y, z - 0.001)))[2]
    assert pressed == pytest.approx(STIFFNESS * 0.001, rel=1e-3)
    assert around["manipulation"].under_cup(_pose_at(CELL, "manipulation", (x, y, z)))
    assert not around["manipulation"].under_cup(_pose_at(CELL, "manipulation", (x, y, z + 0.05)))


def test_the_cup_holds_what_it_caught_until_the_pump_stops() -> None:
    emulator = ControllerEmulator(fresh_address())
    controller = emulator.controller
    controller.surroundings = dataclasses.replace(controller.surroundings, catches=True)  # type: ignore[type-var]
    controller.write_tool(0x0101)  # output 0 (pump on) to 1, output 1 (release) left at 0
    assert controller.cup_holds()
    controller.surroundings = dataclasses.replace(controller.surroundings, catches=False)  # type: ignore[type-var]
    assert controller.cup_holds()  # carried away from where it was caught
    controller.write_tool(0x0100)  # pump off: it lets go
    assert not controller.cup_holds()


def test_a_time_scaled_emulator_moves_that_many_times_faster() -> None:
    emulator = ControllerEmulator(fresh_address(), time_scale=50.0)
    emulator._spawn(emulator._clock, "clock")  # the clock alone: no port is needed for it
    try:
        time.sleep(0.2)
    finally:
        emulator.stop()
    assert 50 * 0.15 < emulator.controller.clock < 50 * 0.3


def test_an_emulation_block_needs_loopback_controllers(tmp_path: Path) -> None:
    cell = relocated_cell(CELL, {"tooling": "192.168.1.20"}, tmp_path)
    with pytest.raises(InvalidInputError, match=r"emulation is for a cell of emulated controllers.*tooling"):
        load_cell(cell)
    assert load_cell(CELL).time_scale == 100


@pytest.mark.slow
def test_egrap_teardown_takes_a_drive_apart_through_the_sdk_on_two_emulated_controllers(
        tmp_path: Path, served_cell: tuple[Path, list[ServedControllers]]) -> None:
    """The command serves the emulated cell's controllers itself; here they are started where the
    SDK is pointed (the SDK's own ports where this process may open port 502)."""
    cell, served = served_cell
    run = tmp_path / "run"
    result = egrap("teardown", "--executor", "xarm", "--cell", str(cell), "--device", "samsung", "--seed", "1",
                   "--run-dir", str(run), "--no-live")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "emulated controllers served from a process of their own for arms tooling, manipulation" in result.stderr
    report = json.loads((run / "report.json").read_text(encoding="utf-8"))
    assert report["result"] == "complete" and report["parts_removed"] == report["parts_seen"] > 20, report
    assert str(report["audit"]).startswith("passed"), report["audit"]
    assert report["simulated"] is True  # emulated controllers: labelled so
    (controllers,) = served
    assert set(controllers.received) == {"tooling", "manipulation"}
    for name, received in controllers.received.items():
        assert received.sent("set_position"), name
        assert not received.unknown_registers, (name, received.unknown_registers)
        assert received.state == 4, name  # stopped at the end of the run
