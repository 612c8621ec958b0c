"""Pack format 2 in the engine: orders inside a label, orientations, the new steps' times, tool changes,
safety rules in the scheduler and the audit, and the xarm executor's refusals."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from engine.actions.factory import ActionFactory
from engine.audit.checks import audit_run
from engine.cell.loader import check_pack_against_cell, load_cell
from engine.cell.model import Cell
from engine.errors import InvalidInputError, InvalidPartError
from engine.geometry import angle_between, quat_from_rpy, rotate
from engine.graph.part_graph import PartGraph
from engine.order.planner import plan_scene
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.executor import UnsupportedAction
from engine.records import Interval, RunResult
from engine.scene.loader import load_scene, parse_scene
from engine.scene.model import PartInstance, Scene
from engine.scene.sequences import sequence_order
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor
from executors.xarm.executor import XArmExecutor
from executors.xarm.motions import tool_rpy

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "device_packs" / "laptop_14" / "scenes"
CELL = REPO / "device_packs" / "cells" / "laptop_cell.yaml"


@pytest.fixture(scope="module")
def laptop() -> Pack:
    return load_pack("laptop_14")


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(CELL)


def ring(n: int, label: str = "board_screw") -> list[PartInstance]:
    return [PartInstance.make(f"p{i}", label, (math.cos(i * math.tau / n), math.sin(i * math.tau / n), 0.0))
            for i in range(n)]


@pytest.mark.parametrize("by, n, expected", [
    ("star", 4, [0, 2, 1, 3]), ("star", 5, [0, 2, 4, 1, 3]), ("star", 6, [0, 3, 1, 4, 2, 5]),
    ("angle", 4, [0, 1, 2, 3]), ("id", 3, [0, 1, 2]),
])
def test_sequence_orders(by: str, n: int, expected: list[int]) -> None:
    assert [p.id for p in sequence_order(ring(n), by)] == [f"p{i}" for i in expected]


def test_ids_go_in_natural_order_and_positions_along_an_axis() -> None:
    parts = [PartInstance.make(i, "s", (x, -x, 0)) for i, x in (("s10", 0.1), ("s2", 0.3), ("s1", 0.2))]
    assert [p.id for p in sequence_order(parts, "id")] == ["s1", "s2", "s10"]
    assert [p.id for p in sequence_order(parts, "x")] == ["s10", "s1", "s2"]
    assert [p.id for p in sequence_order(parts, "y")] == ["s2", "s1", "s10"]


def test_a_star_keeps_its_order_as_parts_go_and_come(laptop: Pack) -> None:
    graph = PartGraph(laptop)
    screws = ring(4)
    graph.add(screws)
    rule = ("board_screws_in_a_star",)
    chain = [(e.source, e.target) for e in graph.edges() if e.rules == rule]
    assert chain == [("p0", "p2"), ("p1", "p3"), ("p2", "p1")]
    graph.remove(["p0"])
    assert graph.ready == {"p2"}
    graph.remove(["p1"])  # dropped from view out of turn: the chain closes round it
    assert [(e.source, e.target) for e in graph.edges()] == [("p2", "p3")]


def test_parts_ordered_by_number_must_carry_one(laptop: Pack) -> None:
    graph = PartGraph(laptop)
    with pytest.raises(InvalidPartError, match="rule 'heatsink_screws_in_their_order' orders heatsink_screw"):
        graph.add([PartInstance.make("h1", "heatsink_screw", (0, 0, 0))])
    assert len(graph) == 0  # refused whole, before anything was added
    text = ("egrap_scene: 1\nside: bottom\ninstances:\n"
            "  - {id: h1, label: heatsink_screw, position: [0, 0, 0.01], sequence: 1}\n"
            "  - {id: h2, label: HeatSink_Screw, position: [0.02, 0, 0.01]}\n")
    with pytest.raises(InvalidInputError) as caught:
        parse_scene(text, laptop, "s.yaml")
    assert [p.format() for p in caught.value.problems] == [
        "s.yaml:5:5: instances[1]: part 'h2' (heatsink_screw) has no 'sequence' number, but rule "
        "'heatsink_screws_in_their_order' orders heatsink_screw parts by it; give each one its number "
        "(sequence: 1, 2, ...)"]


def test_a_step_orientation_is_relative_to_the_part(laptop: Pack) -> None:
    turned = quat_from_rpy(0, 0, 90)
    part = PartInstance.make("ssd", "ssd", (0.1, 0, 0.01), (0.08, 0.02), orientation=turned)
    action = ActionFactory(laptop).resolve(laptop.templates["slide_out"], part)
    approach, grasp, pull, _ = action.steps
    assert approach.orientation is not None
    assert angle_between(approach.orientation, quat_from_rpy(0, 0, 180)) < 1e-6  # yaw 90 on a part at yaw 90
    assert grasp.orientation == approach.orientation  # it holds until a step sets another
    assert pull.pose is not None and grasp.pose is not None
    dx, dy, _ = (pull.pose[i] - grasp.pose[i] for i in range(3))
    assert (round(dx, 6), round(dy, 6)) == (0.0, -0.02)  # the part's -x is the world's -y
    plug = ActionFactory(laptop).resolve(laptop.templates["pry_keyboard"], PartInstance.make(
        "k", "keyboard", (0, 0, 0.02), (0.28, 0.12)))
    tilted = plug.steps[0].orientation
    assert tilted is not None
    down = rotate(tilted, (0.0, 0.0, -1.0))
    assert [round(v, 3) for v in down] == [0.0, round(0.5 / math.hypot(0.5, 0.87), 3),
                                           round(-0.87 / math.hypot(0.5, 0.87), 3)]


def test_the_kinematic_times_of_the_new_steps(laptop: Pack, cell: Cell) -> None:
    executor = KinematicExecutor()
    executor.setup(cell)
    arm = cell.arms["manipulation"]
    factory = ActionFactory(laptop, cell.bins, cell.tool_slots())
    part = PartInstance.make("bottom_cover", "bottom_cover", (0, 0, 0.02), (0.32, 0.22))
    pry = factory.resolve(laptop.templates["pry_cover"], part).steps[1]
    assert pry.pose is not None
    assert executor.step_time(arm, pry, pry.pose, travel=True) == pytest.approx(0.003 / 0.01 + 20 / 30)
    grasp = factory.resolve(laptop.templates["take_part"], part).steps[1]
    assert grasp.pose is not None
    assert executor.step_time(arm, grasp, grasp.pose, travel=True) == pytest.approx(0.07 / 0.05 + 0.3)
    change = factory.tool_change(factory.resolve(laptop.templates["take_part"], part), "parallel_gripper")
    (step,) = change.steps
    assert cell.tool_rack is not None
    assert step.pose is not None and step.pose == cell.tool_rack.tools["parallel_gripper"].position
    assert executor.step_time(arm, step, step.pose, travel=True) == pytest.approx(3.0)  # at the slot: the rack's time
    assert executor.turn_time(None, quat_from_rpy(0, 30, 0)) == pytest.approx(30 / 90)


def test_a_pry_or_pull_on_a_part_still_screwed_down_meets_resistance(laptop: Pack, cell: Cell) -> None:
    cover = PartInstance.make("bottom_cover", "bottom_cover", (0, 0, 0.02), (0.32, 0.22))
    screw = PartInstance.make("s1", "bottom_cover_screw", (0.15, 0.1, 0.021))
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(laptop, [cover, screw])
    action = ActionFactory(laptop, cell.bins).resolve(laptop.templates["pry_cover"], cover)
    outcome = executor.execute(cell.arms["manipulation"], action, cell.arms["manipulation"].home)
    assert outcome.reason is not None
    assert (outcome.reason.value, outcome.detail) == ("resistance_stop", "simulated resistance_stop at pry: s1 "
                                                      "still holds bottom_cover")


def schedule(pack: Pack, cell: Cell, scene: Scene) -> RunResult:
    executor = KinematicExecutor()
    executor.setup(cell)
    return Scheduler(pack, cell, executor).run(scene)


def test_the_scheduler_changes_tools_and_the_timeline_shows_it(laptop: Pack, cell: Cell) -> None:
    scene = load_scene(SCENES / "l2_internals.yaml", laptop)
    run = schedule(laptop, cell, scene)
    changes = [(i.arm, i.tool) for i in run.intervals if i.role.value == "tool_change"]
    assert changes == [("manipulation", "parallel_gripper"), ("tooling", "torx_t5")]
    first_t5 = min(i.start for i in run.intervals if i.template == "unscrew_t5")
    swap = next(i for i in run.intervals if i.tool == "torx_t5" and i.role.value == "tool_change")
    assert swap.end <= first_t5 and swap.duration >= 3.0  # counted: the rack's change time and the travel
    assert run.complete and audit_run(laptop, scene, cell, run.intervals).passed


def test_the_audit_names_an_operation_with_the_wrong_tool(laptop: Pack, cell: Cell) -> None:
    scene = load_scene(SCENES / "l2_internals.yaml", laptop)
    run = schedule(laptop, cell, scene)
    without_swaps = [i for i in run.intervals if not (i.role.value == "tool_change" and i.tool == "torx_t5")]
    report = audit_run(laptop, scene, cell, without_swaps)
    found = [v.format() for v in report.violations if v.check == "tool"]
    assert len(found) == 4 and found[0].startswith("tool [unscrew_t5]: board_screw_3/unscrew_t5 needs tool "
                                                   "'torx_t5' and arm 'tooling' carries 'phillips_ph0'")


def test_a_safety_rule_stops_the_run_instead_of_waiting(laptop: Pack, cell: Cell) -> None:
    scene = load_scene(SCENES / "upside_down.yaml", laptop)
    run = schedule(laptop, cell, scene)
    assert run.safety_stop == ("safety rule 'battery_disconnected_before_boards': keyboard_board/take_part would "
                               "touch keyboard_board (keyboard_board) while 1 battery_connector is still in the "
                               "device; the run stops rather than wait")
    assert "safety:battery_disconnected_before_boards" in run.blocked
    assert not any(i.part == "keyboard_board" and i.role.value != "tool_change" for i in run.intervals)
    assert run.removed == ("keyboard",) and audit_run(laptop, scene, cell, run.intervals).passed


def test_the_audit_checks_a_safety_rule_on_its_own(laptop: Pack, cell: Cell) -> None:
    scene = load_scene(SCENES / "upside_down.yaml", laptop)
    touched = Interval("manipulation", "keyboard_board/take_part", "take_part", "gripper", "keyboard_board",
                       "remove", 12.0, 15.0, "success")
    report = audit_run(laptop, scene, cell, [touched])
    assert [v.format() for v in report.violations if v.check == "safety"] == [
        "safety [battery_disconnected_before_boards]: keyboard_board is touched at 12.00 s while battery_connector "
        "is still in the device; safety rule 'battery_disconnected_before_boards' forbids it "
        "[manipulation keyboard_board/take_part 12.00-15.00 s]"]


def test_the_audit_rederives_an_order_inside_a_label(laptop: Pack, cell: Cell) -> None:
    scene = load_scene(SCENES / "l2_internals.yaml", laptop)
    run = schedule(laptop, cell, scene)
    a = next(i for i in run.intervals if i.part == "heatsink_screw_a" and i.template == "unscrew_ph0")
    c = next(i for i in run.intervals if i.part == "heatsink_screw_c" and i.template == "unscrew_ph0")
    swapped = [replace(i, start=i.start - 200, end=i.end - 200) if i.part == "heatsink_screw_c" else i
               for i in run.intervals]
    assert c.start >= a.end
    found = [v.rule for v in audit_run(laptop, scene, cell, swapped).violations if v.check == "precedence"]
    assert "heatsink_screws_in_their_order" in found


def test_the_xarm_executor_refuses_what_it_cannot_drive_before_anything_moves(laptop: Pack, cell: Cell) -> None:
    assert {"pry", "grasp", "tool_change"}.isdisjoint(XArmExecutor.primitives) and "pull" in XArmExecutor.primitives
    scene = load_scene(SCENES / "l1_base_cover.yaml", laptop)
    with pytest.raises(UnsupportedAction, match=r"executor 'xarm' cannot run grasp \(in slide_out, take_part, "
                                                r"turn_over, unplug\); pry \(in pry_cover, pry_keyboard\); "
                                                r"tool_change \(in slide_out \(its tool\), "):
        Scheduler(laptop, cell, XArmExecutor(lambda arm: None)).run(scene)


def test_an_xarm_tool_orientation_turns_the_default_in_the_arms_frame(cell: Cell) -> None:
    arm = cell.arms["tooling"]
    assert [round(v, 6) for v in tool_rpy(arm, (180.0, 0.0, 0.0), quat_from_rpy(0, 0, 0))] == [180.0, 0.0, 0.0]
    roll, pitch, yaw = tool_rpy(arm, (180.0, 0.0, 0.0), quat_from_rpy(0, 0, 90))
    assert (abs(round(roll, 6)), round(pitch, 6), round(yaw, 6)) == (180.0, 0.0, 90.0)


def test_a_bin_without_a_pose_is_named_with_the_bins_the_cell_has(laptop: Pack) -> None:
    paper = load_cell("paper_testbed")
    found = [m for _, m in check_pack_against_cell(laptop, paper) if m.startswith("bin 'batteries'")]
    assert found == ["bin 'batteries' has no pose in cell 'paper_testbed' (its bins: boards, chassis, components, "
                     "covers, screws)"]
    plan = plan_scene(laptop, load_scene(SCENES / "l1_base_cover.yaml", laptop), paper.bins)
    assert plan.missing_bins["batteries"] == ("bin 'batteries' has no pose in the cell (its bins: boards, chassis, "
                                              "components, covers, screws)")
