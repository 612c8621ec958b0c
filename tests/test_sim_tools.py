"""The tool rules of the world: engagement within the capture tolerance, rotation time from the thread,
screws riding the bit to the bin, suction only on flat regions, guarded lifts, leaks, collisions."""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import pytest

from engine.actions.factory import Action, ActionFactory
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.errors import UsageError
from engine.pack.model import Pack
from engine.records import FailureReason
from engine.scene.model import PartInstance
from sim.events import SimEvent
from sim.faults import SimFaults
from sim.ground_truth import ground_truth_scene
from sim.model import DeviceModel, load_device_model
from sim.testbed import SimWorld
from sim.world import SimError, SimSettings
from tests.conftest import screw_variant

EXACT = SimSettings(coarse_error=0.0, render_frames=False)
Parts = dict[str, PartInstance]  # the model's parts by id, where the ground truth puts them


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


@pytest.fixture(scope="module")
def model(hdd_pack: Pack) -> DeviceModel:
    return load_device_model("samsung", hdd_pack)


@pytest.fixture(scope="module")
def parts(hdd_pack: Pack, cell: Cell, model: DeviceModel) -> dict[str, PartInstance]:
    return {p.id: p for p in ground_truth_scene(model, hdd_pack, cell).instances}


def _world(cell: Cell, model: DeviceModel, faults: Sequence[str] = (), settings: SimSettings = EXACT) -> SimWorld:
    return SimWorld(cell, model, seed=5, faults=SimFaults.parse(faults), settings=settings)


def _action(pack: Pack, cell: Cell, template: str, part: PartInstance, *, shift: float = 0.0,
            without: tuple[str, ...] = ()) -> Action:
    """``template`` on ``part`` as perceived ``shift`` metres off along x, minus the ``without`` steps."""
    seen = dataclasses.replace(part, position=(part.position[0] + shift, *part.position[1:]))
    action = ActionFactory(pack, cell.bins).resolve(pack.templates[template], seen)
    return dataclasses.replace(action, steps=tuple(s for s in action.steps if s.primitive not in without))


@pytest.mark.parametrize("fraction, engages", [(0.8, True), (1.2, False)])
def test_seat_engages_only_within_the_capture_tolerance(hdd_pack: Pack, cell: Cell, model: DeviceModel, parts: Parts,
                                                        fraction: float, engages: bool) -> None:
    tolerance = screw_variant(model.parts["lid_screw_1"]).capture_tolerance
    action = _action(hdd_pack, cell, "unscrew", parts["lid_screw_1"], shift=fraction * tolerance, without=("align",))
    with _world(cell, model) as world:
        event = world.run("tooling", action)
        if engages:
            assert event.success, event.detail
            assert world.location("lid_screw_1") == "tool:tooling"
        else:
            assert event.reason is FailureReason.FAILED_ENGAGEMENT and event.primitive == "seat"
            assert "cam-out" in event.detail and f"{tolerance * 1000:.2f} mm" in event.detail
            assert world.screw_held("lid_screw_1")


def test_fine_alignment_recovers_a_coarse_pose_outside_the_tolerance(hdd_pack: Pack, cell: Cell, model: DeviceModel,
                                                                     parts: Parts) -> None:
    action = _action(hdd_pack, cell, "unscrew", parts["lid_screw_1"], shift=0.0012)
    with _world(cell, model) as world:
        event = world.run("tooling", action)
    assert event.success, event.detail


def test_coarse_only_skips_alignment_and_cams_out_where_fine_alignment_engages(hdd_pack: Pack, cell: Cell,
                                                                               model: DeviceModel,
                                                                               parts: Parts) -> None:
    action = _action(hdd_pack, cell, "unscrew", parts["lid_screw_1"], shift=0.0012)
    coarse = dataclasses.replace(EXACT, coarse_only=True)
    with _world(cell, model, settings=coarse) as world:
        event = world.run("tooling", action)
    assert event.reason is FailureReason.FAILED_ENGAGEMENT and "cam-out" in event.detail
    without_align = _action(hdd_pack, cell, "unscrew", parts["lid_screw_1"], without=("align",))
    with _world(cell, model, settings=coarse) as world:
        coarse_time = world.run("tooling", _action(hdd_pack, cell, "unscrew", parts["lid_screw_1"])).duration
    with _world(cell, model) as world:
        assert coarse_time == pytest.approx(world.run("tooling", without_align).duration, abs=1e-6)


def test_rotation_time_follows_the_thread(hdd_pack: Pack, cell: Cell, model: DeviceModel, parts: Parts) -> None:
    durations = {}
    for screw in ("lid_screw_1", "lid_screw_5"):  # t8_lid (4.5 mm) and t8_pivot (6 mm)
        for steps in (("rotate", "retract"), ("retract",)):
            with _world(cell, model) as world:
                durations[screw, steps] = world.run("tooling", _action(hdd_pack, cell, "unscrew", parts[screw],
                                                                       without=("align", *steps))).duration
    rpm = cell.arms["tooling"].tool.rpm
    assert rpm is not None  # a screwdriver's
    for screw in ("lid_screw_1", "lid_screw_5"):
        variant = screw_variant(model.parts[screw])
        expected = variant.shank_length / variant.thread_pitch * 60 / rpm + 2 * EXACT.button_press_s
        measured = durations[screw, ("retract",)] - durations[screw, ("rotate", "retract")]
        assert measured == pytest.approx(expected, abs=0.02)
    assert screw_variant(model.parts["lid_screw_5"]).turns > screw_variant(model.parts["lid_screw_1"]).turns


def test_freed_screw_rides_the_bit_to_the_screw_bin(hdd_pack: Pack, cell: Cell, model: DeviceModel,
                                                    parts: Parts) -> None:
    unscrew = _action(hdd_pack, cell, "unscrew", parts["lid_screw_2"], without=("align",))
    drop = _action(hdd_pack, cell, "drop_screw", parts["lid_screw_2"])
    with _world(cell, model) as world:
        assert world.run("tooling", unscrew).success
        tip = world.tool_tip("tooling")
        head = world.part_position("lid_screw_2")
        assert head is not None
        assert math.dist(tip[:2], head[:2]) < 1e-3 and head[2] > parts["lid_screw_2"].position[2]
        assert world.run("tooling", drop).success
        assert world.location("lid_screw_2") == "bin:screws"
        assert world.location("lid_screw_1") == "device"


def test_lift_with_a_screw_left_stops_with_resistance(hdd_pack: Pack, cell: Cell, model: DeviceModel,
                                                      parts: Parts) -> None:
    with _world(cell, model) as world:
        event = world.run("manipulation", _action(hdd_pack, cell, "lift_cover", parts["lid"]))
        assert event.reason is FailureReason.RESISTANCE_STOP and event.primitive == "lift"
        assert "held by lid_screw_1, lid_screw_2" in event.detail
        assert world.location("lid") == "device"
        # the cup lifted straight off the lid: the arm no longer rests on the device (it may be cleared away)
        assert "manipulation" not in world.resting
        assert world.tool_tip("manipulation")[2] > parts["lid"].position[2] + 0.005


def test_a_screw_not_fully_out_holds_the_lid(hdd_pack: Pack, cell: Cell, model: DeviceModel, parts: Parts) -> None:
    with _world(cell, model, ["screw_not_out=1", "missing_screw=0"]) as world:
        event = world.run("tooling", _action(hdd_pack, cell, "unscrew", parts["lid_screw_1"], without=("align",)))
        assert event.success  # the driver cannot tell
        assert world.screw_held("lid_screw_1") and world.location("lid_screw_1") == "device"
        assert ("screw_not_out", "lid_screw_1") in world.dice.struck


def test_suction_holds_only_on_a_flat_region(hdd_pack: Pack, cell: Cell, model: DeviceModel, parts: Parts) -> None:
    lid = parts["lid"]
    corner = dataclasses.replace(lid, position=(lid.position[0] + 0.06, lid.position[1] + 0.035, lid.position[2]))
    with _world(cell, model, ["missing_screw=1"]) as world:  # no screws: the lid is free
        event = world.run("manipulation", _action(hdd_pack, cell, "lift_cover", corner))
        assert event.reason is FailureReason.LOST_SUCTION and "not on a flat region of 'lid'" in event.detail
        event = world.run("manipulation", _action(hdd_pack, cell, "lift_cover", lid))
        assert event.success
        assert world.location("lid") == "tool:manipulation"


def test_a_vacuum_leak_drops_the_part_back(hdd_pack: Pack, cell: Cell, model: DeviceModel, parts: Parts) -> None:
    with _world(cell, model, ["missing_screw=1", "vacuum_leak=1"]) as world:
        event = world.run("manipulation", _action(hdd_pack, cell, "lift_cover", parts["lid"]))
        assert event.reason is FailureReason.LOST_SUCTION and event.primitive == "lift"
        assert "slipped back" in event.detail
        assert world.location("lid") == "device"
        lid = world.part_position("lid")
        assert lid is not None and abs(lid[2] - model.parts["lid"].center[2]) < 1e-6


def test_a_missing_screw_gives_no_contact(hdd_pack: Pack, cell: Cell, model: DeviceModel, parts: Parts) -> None:
    with _world(cell, model, ["missing_screw=1"]) as world:
        assert world.location("lid_screw_3") == "missing"
        event = world.run("tooling", _action(hdd_pack, cell, "unscrew", parts["lid_screw_3"]))
        assert event.reason is FailureReason.FAILED_ENGAGEMENT and "no screw head" in event.detail


def test_two_arms_driven_into_each_other_collide_and_both_stop(hdd_pack: Pack, cell: Cell, model: DeviceModel) -> None:
    meeting = (0.0, 0.0, 0.20)
    with _world(cell, model) as world:
        for arm in ("tooling", "manipulation"):
            home = world.home_action(arm)
            crash = dataclasses.replace(home.steps[-1], pose=meeting)
            world.begin(arm, dataclasses.replace(home, id=f"{arm}/crash", steps=(crash,)))
        events: list[SimEvent] = []
        while not events and world.time < 20:
            events = world.step()
        assert sorted(e.arm for e in events) == ["manipulation", "tooling"]
        assert all(e.reason is FailureReason.COLLISION for e in events)
        assert len({e.finished for e in events}) == 1 and events[0].finished < 20
        assert not world.busy("tooling") and not world.busy("manipulation")
        (contact,) = world.collisions
        assert contact.distance < cell.margin
        assert math.dist(world.tool_tip("tooling"), meeting) > 0.02  # stopped short of the meeting point


def test_an_arm_put_elsewhere_after_a_check_is_checked_where_it_stands_now(hdd_pack: Pack, cell: Cell,
                                                                          model: DeviceModel) -> None:
    """The contact check keeps an arm's boxes while its joints stay put: an arm moved since (here at
    once, by ``move_tool``) is checked where it is now, not where the last check saw it."""
    meeting = (0.0, 0.0, 0.20)
    with _world(cell, model) as world:
        world.run("tooling", world.home_action("tooling"))  # checks with the vacuum arm at home
        world.move_tool("manipulation", meeting)
        home = world.home_action("tooling")
        crash = dataclasses.replace(home.steps[-1], pose=meeting)
        event = world.run("tooling", dataclasses.replace(home, id="tooling/crash", steps=(crash,)))
        assert event.reason is FailureReason.COLLISION
        (contact,) = world.collisions
        assert "manipulation" in f"{contact.first} {contact.second}"


def test_begin_refuses_a_busy_arm_and_a_missing_capability(hdd_pack: Pack, cell: Cell, model: DeviceModel,
                                                           parts: Parts) -> None:
    with _world(cell, model) as world:
        unscrew = _action(hdd_pack, cell, "unscrew", parts["lid_screw_1"])
        with pytest.raises(SimError, match="lacks capability 'screwdriver'"):
            world.begin("manipulation", unscrew)
        world.begin("tooling", unscrew)
        with pytest.raises(SimError, match="busy"):
            world.begin("tooling", unscrew)
        with pytest.raises(UsageError, match="no arm 'left'"):
            world.begin("left", unscrew)


def test_fault_names_are_checked(cell: Cell, model: DeviceModel) -> None:
    with pytest.raises(UsageError, match="unknown fault 'vacum_leak'; did you mean 'vacuum_leak'"):
        SimFaults.parse(["vacum_leak=0.1"])
    with pytest.raises(UsageError, match="between 0 and 1"):
        SimFaults.parse(["dim_light=2"])
