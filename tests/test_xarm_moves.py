"""The xarm executor's moves through the unmodified SDK against emulated controllers: each move
confirmed by reading the pose back, the payload following what the cup carries, a controller in
simulation mode refused, moves into contact at the slow speed, and the safety check covering the
tool point and the flange at the start pose, along the move and after a flip."""
from __future__ import annotations

import dataclasses
import math
import struct

import pytest

from engine.actions.factory import Action, ResolvedStep
from engine.cell.model import Cell, SafetyBox
from engine.errors import EgrapError
from engine.geometry import Vec3
from engine.pack.model import Pack, RetryPolicy
from engine.records import FailureReason
from executors.xarm.emulator import ControllerEmulator, EmulatedCell
from executors.xarm.frames import MM, TargetRefused, move_refusal, to_arm_mm
from tests.test_xarm_stops import action, set_up, until

pytestmark = pytest.mark.slow  # through the real SDK against the emulator: seconds a test (CI runs them)

FLAT_HOLDER = SafetyBox((-0.45, -0.45, -0.005), (0.45, 0.45, 0.40))  # the box's floor at the holder
TIME_SCALE = 20.0  # the emulators' clocks against the wall's in the tests that move far


def fast(emulated_cell: tuple[Cell, EmulatedCell]) -> tuple[Cell, EmulatedCell]:
    """The emulated cell with its controllers' clocks (and the executor's, through the cell)
    ``TIME_SCALE`` times the wall's, as an ``emulation.time_scale`` makes them."""
    cell, emulated = emulated_cell
    for emulator in emulated.arms.values():
        emulator.time_scale = TIME_SCALE
    return dataclasses.replace(cell, time_scale=TIME_SCALE), emulated


def steps(*resolved: ResolvedStep) -> Action:
    """A vacuum action of ``resolved`` steps, as the action factory would resolve it."""
    return Action("test/steps", "test", "vacuum", resolved, RetryPolicy(), None, None, None,
                  resolved[0].pose or (0.0, 0.0, 0.0))


def moves(emulator: ControllerEmulator) -> list[tuple[float, ...]]:
    """The set_position commands ``emulator`` received: x, y, z (mm), roll, pitch, yaw (rad),
    speed (mm/s), acceleration, time."""
    return [struct.unpack_from("<9f", entry.params) for entry in emulator.sent("set_position")]


def below(pose: Vec3, dz: float) -> Vec3:
    return (pose[0], pose[1], pose[2] - dz)


# -- every move confirmed ------------------------------------------------------------------------
def test_a_move_the_controller_answers_for_but_drops_is_a_fault_that_stops_the_cell(
        emulated_cell: tuple[Cell, EmulatedCell], minimal_pack: Pack) -> None:
    """The controller refuses a target out of its arm's reach with warning W14 ("no solution"),
    and the SDK's set_position still answers; the pose read back shows the arm never went."""
    cell, emulated = emulated_cell
    arm = cell.arms["manipulation"]
    target = (arm.home[0], arm.home[1] - 0.10, arm.home[2])  # 0.43 m from the base; the cell says 0.85
    controller = emulated.arms["manipulation"].controller
    controller.model = dataclasses.replace(controller.model, reach=400.0)  # the home, 0.35 m, in reach
    with set_up(cell, minimal_pack) as executor:
        outcome = executor.execute(arm, action("approach", "vacuum", {}, target), arm.home)
        assert outcome.reason is FailureReason.STOPPED and "did not happen" in outcome.detail, outcome.detail
        assert "W14" in outcome.detail and "100.0 mm" in outcome.detail
        assert executor.stopped
    assert emulated.arms["manipulation"].sent("get_position")[-1].time > moves_time(emulated, "manipulation")


def moves_time(emulated: EmulatedCell, arm: str) -> float:
    """When ``arm``'s emulator received its last set_position."""
    return emulated.arms[arm].sent("set_position")[-1].time


def test_a_move_that_happened_is_confirmed_and_the_pose_is_its_target(
        emulated_cell: tuple[Cell, EmulatedCell], minimal_pack: Pack) -> None:
    cell, emulated = fast(emulated_cell)
    arm = cell.arms["manipulation"]
    target = (arm.home[0] + 0.02, arm.home[1], arm.home[2])
    with set_up(cell, minimal_pack) as executor:
        outcome = executor.execute(arm, action("approach", "vacuum", {}, target), arm.home)
        assert outcome.success, outcome.detail
        reached = emulated.arms["manipulation"].controller.pose
    assert math.dist(reached[:3], to_arm_mm(arm, target)) < 1.0  # mm


# -- the payload ---------------------------------------------------------------------------------
def test_the_payload_follows_what_the_cup_carries(emulated_cell: tuple[Cell, EmulatedCell],
                                                   minimal_pack: Pack) -> None:
    cell, emulated = emulated_cell
    arm = cell.arms["manipulation"]
    config = arm.controller
    assert config is not None and config.vacuum is not None
    controller = emulated.arms["manipulation"].controller
    with set_up(cell, minimal_pack) as executor:
        assert until(lambda: controller.tcp_load[0] == pytest.approx(config.payload_mass))
        assert executor.execute(arm, action("pick", "vacuum", {}, arm.home), arm.home).success
        carried = config.payload_mass + config.vacuum.carried_mass
        assert until(lambda: controller.tcp_load[0] == pytest.approx(carried)), controller.tcp_load
        tcp_mm = config.tcp_offset[2] * MM
        center = (config.payload_mass * config.payload_center[2] * MM + config.vacuum.carried_mass * tcp_mm) / carried
        assert controller.tcp_load[3] == pytest.approx(center, rel=1e-4)  # the part at the tool point
        assert executor.execute(arm, action("release", "vacuum", {}, arm.home), arm.home).success
        assert until(lambda: controller.tcp_load[0] == pytest.approx(config.payload_mass)), controller.tcp_load


# -- simulation mode -----------------------------------------------------------------------------
def test_a_controller_in_simulation_mode_is_refused_before_any_motion(emulated_cell: tuple[Cell, EmulatedCell],
                                                                       minimal_pack: Pack) -> None:
    cell, emulated = emulated_cell
    emulated.arms["tooling"].controller.simulation = True  # what set_simulation_robot(True) leaves
    with pytest.raises(EgrapError, match=r"arm 'tooling': the controller at \S+ is in simulation mode"):
        set_up(cell, minimal_pack)
    assert not any(emu.sent("set_position") for emu in emulated.arms.values())


# -- slow into contact ---------------------------------------------------------------------------
def test_moves_into_contact_go_at_the_contact_speed_never_the_travel_speed(
        emulated_cell: tuple[Cell, EmulatedCell], minimal_pack: Pack) -> None:
    cell, emulated = fast(emulated_cell)
    arm = cell.arms["manipulation"]
    above, part = arm.home, below(arm.home, 0.03)
    with set_up(cell, minimal_pack) as executor:
        outcome = executor.execute(arm, steps(ResolvedStep("align", part, {}), ResolvedStep("retract", above, {}),
                                              ResolvedStep("pick", part, {}),
                                              ResolvedStep("retract", above, {"speed": 0.1}),
                                              ResolvedStep("pick", part, {"speed": 0.01})), arm.home)
        assert outcome.success, outcome.detail
    speeds = [round(m[6], 3) for m in moves(emulated.arms["manipulation"])]
    travel = min(arm.speed, cell.max_speed or arm.speed) * MM
    # align and pick without a speed: the cell's contact speed; the pack's own where it gives one
    assert speeds == [cell.contact_speed * MM, travel, cell.contact_speed * MM, 100.0, 10.0]


# -- the safety check: tool point and flange -----------------------------------------------------
def test_a_start_pose_whose_flange_is_outside_the_box_is_refused(emulated_cell: tuple[Cell, EmulatedCell],
                                                                  minimal_pack: Pack) -> None:
    """The tool point inside the box, the tool pointing up: the flange 0.10 m below it, under the floor."""
    cell, emulated = emulated_cell
    arm = cell.arms["manipulation"]
    x, y, z = to_arm_mm(arm, (0.0, 0.30, -0.15))
    emulated.arms["manipulation"].controller.pose = (x, y, z, 0.0, 0.0, 0.0)
    with pytest.raises(EgrapError, match=r"arm 'manipulation' starts where it may not work: the flange .* lies "
                                         r"outside the safety box"):
        set_up(cell, minimal_pack)
    assert not any(emu.sent("set_position") for emu in emulated.arms.values())


def _flip_and_place(cell: Cell, emulated: EmulatedCell, minimal_pack: Pack) -> None:
    """Pick at the manipulation arm's home, turn the part over, place it 0.20 m lower (the tool
    point 0.05 m above the holder, the flange now 0.05 m below it)."""
    arm = cell.arms["manipulation"]
    flip = steps(ResolvedStep("pick", arm.home, {}), ResolvedStep("flip", None, {"axis": "x", "angle": 180.0}),
                 ResolvedStep("place", below(arm.home, 0.20), {}))
    with set_up(cell, minimal_pack) as executor:
        outcome = executor.execute(arm, flip, arm.home)
        assert outcome.success, outcome.detail


def test_a_place_after_a_flip_that_puts_the_flange_under_the_holder_is_refused(
        emulated_cell: tuple[Cell, EmulatedCell], minimal_pack: Pack) -> None:
    cell, emulated = fast(emulated_cell)
    with pytest.raises(TargetRefused, match=r"refused, nothing sent: the flange at \(.*, -0\.0500\) m lies outside "
                                            r"the safety box .* at the target of the move"):
        _flip_and_place(dataclasses.replace(cell, box=FLAT_HOLDER), emulated, minimal_pack)
    last = moves(emulated.arms["manipulation"])[-1]
    assert last[2] == pytest.approx(to_arm_mm(cell.arms["manipulation"], cell.arms["manipulation"].home)[2])


def test_the_same_place_is_sent_where_the_box_reaches_below_the_holder(
        emulated_cell: tuple[Cell, EmulatedCell], minimal_pack: Pack) -> None:
    cell, emulated = fast(emulated_cell)
    assert cell.box is not None and cell.box.lo[2] <= -0.05  # the example cell: a holder on a stand
    _flip_and_place(cell, emulated, minimal_pack)
    last = moves(emulated.arms["manipulation"])[-1]
    assert last[3] == pytest.approx(0.0, abs=1e-3)  # sent with the tool turned over: roll 0


def test_a_turning_move_is_checked_along_its_turn_not_only_at_its_ends(emulated_cell: tuple[Cell, EmulatedCell],
                                                                        ) -> None:
    """A 90-degree turn of a tilted tool through pointing straight down: at both ends the flange is
    0.071 m above the tool point, half way 0.10 m; a box 0.08 m above it lets only the ends in."""
    cell, _ = emulated_cell
    arm = cell.arms["manipulation"]
    tcp = arm.home
    tight = dataclasses.replace(cell, box=SafetyBox((-0.45, -0.45, -0.2), (0.45, 0.45, tcp[2] + 0.08)))
    start, end = (tcp, (135.0, 0.0, 0.0)), (tcp, (-135.0, 0.0, 0.0))
    assert move_refusal(tight, arm, start, start) is None and move_refusal(tight, arm, end, end) is None
    why = move_refusal(tight, arm, start, end)
    assert why is not None and "flange" in why and "of the way" in why, why
