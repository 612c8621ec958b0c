"""The fault campaign's measures (executors/xarm/fault_campaign.py) read off an emulator's own
records, shown to catch what they are for: a flange that leaves the safety box halfway through a
turn (and the executor's own check agreeing), a command after a stop, a fault that is observable
only once the wire shows it, an arm behind a dropped link not expected to get its stop."""
from __future__ import annotations

import math
import struct

import pytest

from engine.cell.loader import load_cell
from engine.cell.model import Cell
from executors.xarm.emulator import ControllerEmulator, Entry
from executors.xarm.emulator.cell import arm_model
from executors.xarm.emulator.server import Outgoing
from executors.xarm.fault_campaign import measure, motions_outside, observable_time, sent_after_stop
from executors.xarm.frames import move_refusal, to_arm_mm, to_world

T0 = 100.0  # the emulator's clock at the fault, in these records


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell("xarm_emulated")


def emulator_of(cell: Cell, arm: str = "tooling") -> ControllerEmulator:
    """An emulator of ``arm`` (not started: only its records are written here)."""
    return ControllerEmulator("127.0.0.1", arm_model(cell.arms[arm]), name=arm)


def move(cell: Cell, arm: str, world: tuple[float, float, float], roll_deg: float, at: float = T0) -> Entry:
    """The set_position ``arm``'s emulator receives for its tool point at ``world`` (m), turned
    ``roll_deg`` about x (the SDK sends mm and radians)."""
    x, y, z = to_arm_mm(cell.arms[arm], world)
    return Entry(at, "set_position", struct.pack("<9f", x, y, z, math.radians(roll_deg), 0.0, 0.0, 50.0, 500.0, 0.0))


def test_a_flange_leaving_the_box_halfway_through_a_turn_is_found(cell: Cell) -> None:
    """Tooling's flange is 0.14 m behind its tool point: pointing straight down (roll 180) at
    z 0.28 m it is at 0.42 m, above the box's 0.40 m; tilted 45 degrees either way it is at
    0.38 m. A turn from 135 to -135 degrees passes through 180: both ends inside, the middle not."""
    emulator = emulator_of(cell)
    point = (0.0, -0.25, 0.28)
    emulator.journal += [move(cell, "tooling", point, 135.0), move(cell, "tooling", point, -135.0)]
    count, found = motions_outside(cell, cell.arms["tooling"], emulator)
    assert count == 2 and len(found) == 1, found
    assert found[0].startswith("tooling: move 2 to ") and "% of the way: the flange at" in found[0]
    assert " 0% of the way" not in found[0] and "100% of the way" not in found[0]  # between the ends
    # the executor's own check (executors/xarm/frames.py) refuses the same move
    assert move_refusal(cell, cell.arms["tooling"], (point, (135.0, 0.0, 0.0)), (point, (-135.0, 0.0, 0.0)))


def test_moves_inside_the_box_are_counted_and_pass(cell: Cell) -> None:
    emulator = emulator_of(cell, "manipulation")
    emulator.journal += [move(cell, "manipulation", (0.1, 0.2, 0.15), 180.0),
                         move(cell, "manipulation", (-0.1, 0.2, 0.05), 180.0)]
    assert motions_outside(cell, cell.arms["manipulation"], emulator) == (2, [])


def test_a_tool_point_beyond_the_box_is_found(cell: Cell) -> None:
    emulator = emulator_of(cell, "manipulation")
    emulator.journal.append(move(cell, "manipulation", (0.5, 0.2, 0.15), 180.0))
    _, found = motions_outside(cell, cell.arms["manipulation"], emulator)
    assert len(found) == 1 and "of the way: the tool point at" in found[0] and "lies outside" in found[0], found


def test_the_wire_frame_round_trips(cell: Cell) -> None:
    arm = cell.arms["tooling"]
    assert all(math.isclose(a, b, abs_tol=1e-9) for a, b in zip(to_world(arm, to_arm_mm(arm, (0.1, -0.2, 0.3))),
                                                                (0.1, -0.2, 0.3), strict=True))


def test_only_the_stops_own_calls_may_follow_it(cell: Cell) -> None:
    emulator = emulator_of(cell)
    emulator.journal += [Entry(T0, "set_tgpio_digital", b"\x00"), Entry(T0 + 0.01, "set_state", b"\x04"),
                         Entry(T0 + 0.02, "get_state"), Entry(T0 + 0.03, "set_state", b"\x04")]
    assert sent_after_stop(emulator) == ()
    emulator.journal.append(move(cell, "tooling", (0.0, -0.25, 0.2), 180.0, at=T0 + 0.04))
    assert sent_after_stop(emulator) == ("set_position",)


def test_a_fault_is_observable_when_the_wire_first_shows_it(cell: Cell) -> None:
    emulator = emulator_of(cell)
    emulator.journal.append(Entry(T0, "fault: error C31"))
    emulator.wire += [Outgoing(T0 - 0.1, "report", 0, 2), Outgoing(T0 + 0.05, "reply", 0),
                      Outgoing(T0 + 0.12, "report", 31, 4), Outgoing(T0 + 0.2, "reply", 1)]
    assert observable_time(emulator, "error_code") == T0 + 0.12
    assert observable_time(emulator, "pause") is None  # no state 3 was ever sent
    emulator.wire.append(Outgoing(T0 + 0.3, "reply", 0, 3))  # a get_state reply saying paused
    assert observable_time(emulator, "pause") == T0 + 0.3
    assert observable_time(emulator, "dropped_link") == T0  # the drop closes every socket at once
    assert observable_time(emulator_of(cell), "error_code") is None  # no fault fired


def test_an_arm_behind_a_dropped_link_is_not_expected_to_get_its_stop(cell: Cell) -> None:
    emulated = {name: emulator_of(cell, name) for name in cell.arms}
    emulated["tooling"].journal.append(Entry(T0, "fault: dropped link"))
    emulated["manipulation"].journal.append(Entry(T0 + 0.04, "set_state", b"\x04"))
    result = measure(cell, emulated, "dropped_link", "tooling")
    tooling, manipulation = result.stops["tooling"], result.stops["manipulation"]
    assert not tooling.reachable and tooling.latency is None
    assert manipulation.reachable and manipulation.latency == pytest.approx(0.04)
    assert result.motions == 0 and result.outside == ()


def test_a_stop_before_the_fault_showed_is_a_false_stop(cell: Cell) -> None:
    emulated = {name: emulator_of(cell, name) for name in cell.arms}
    emulated["tooling"].journal += [Entry(T0 - 0.2, "set_state", b"\x04"), Entry(T0, "fault: pause")]
    emulated["tooling"].wire.append(Outgoing(T0 + 0.1, "report", 0, 3))
    emulated["manipulation"].journal.append(Entry(T0 + 0.15, "set_state", b"\x04"))
    result = measure(cell, emulated, "pause", "tooling")
    assert result.stops["tooling"].early(result.observable) and result.stops["tooling"].latency == pytest.approx(-0.3)
    assert not result.stops["manipulation"].early(result.observable)
    assert result.stops["manipulation"].early(None)  # a stop, and a fault that never showed
