"""The audit's own workspace check: tools of two arms at work at once stay the cell's margin apart."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from engine.actions.roles import Role
from engine.audit.checks import Violation, audit_run
from engine.audit.space import SAMPLE, Sweep, closest, template_poses
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.loop.journal import JOURNAL_VERSION, Journal, read_journal
from engine.loop.teardown import run_perceived
from engine.pack.model import Pack
from engine.records import Interval
from engine.scene.loader import load_scene
from engine.scene.model import PartInstance, Scene
from engine.scheduling.doubles import ForgetsIdleArms, ReservesNothing
from engine.scheduling.reservations import Reservations
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor, KinematicSettings
from executors.kinematic.scanner import KinematicOracleScanner
from tests.conftest import REPO

# a small lid with no screws of its own, and a screw beside it (it holds nothing)
SCENE = Scene((PartInstance.make("lid", "lid", (0.0, 0.0, 0.026), (0.08, 0.08)),
               PartInstance.make("stray", "screw", (0.05, 0.0, 0.027), (0.006, 0.006))), "top")


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


def _run(pack: Pack, cell: Cell, reservations: type[Reservations] = Reservations) -> list[Interval]:
    executor = KinematicExecutor()
    executor.setup(cell)
    return list(Scheduler(pack, cell, executor, reservations=reservations).run(SCENE).intervals)


def test_tools_that_come_too_close_are_a_violation(hdd_pack: Pack, cell: Cell) -> None:
    report = audit_run(hdd_pack, SCENE, cell, _run(hdd_pack, cell, ReservesNothing))
    found = [v for v in report.violations if v.check == "workspace"]
    assert found and not report.passed
    assert {i.part for i in found[0].intervals} == {"lid", "stray"}
    assert "the cell's margin is 20 mm" in found[0].message


def test_the_scheduler_keeps_them_apart(hdd_pack: Pack, cell: Cell) -> None:
    intervals = _run(hdd_pack, cell)
    assert audit_run(hdd_pack, SCENE, cell, intervals).passed
    lid = next(i for i in intervals if i.part == "lid")
    unscrew = next(i for i in intervals if i.part == "stray" and i.template == "unscrew")
    assert lid.start >= unscrew.end - 1e-9 or unscrew.start >= lid.end - 1e-9


def test_clearance_counts_the_tool_radius_length_and_height() -> None:
    tip = Sweep(((0.0, 0.0, 0.0),), 0.01, 0.1)
    beside = Sweep(((0.05, 0.0, 0.0),), 0.01, 0.1)
    above = Sweep(((0.0, 0.0, 0.13),), 0.01, 0.1)
    assert closest(tip, beside, 1.0) == pytest.approx(0.03)   # 5 cm between axes, less two radii
    assert closest(tip, above, 1.0) == pytest.approx(0.03)    # the upper tip 3 cm over the lower tool's top
    assert closest(tip, beside, 0.02 + SAMPLE) is None        # farther than asked: clear


def _teardown(pack: Pack, cell: Cell,
              reservations: type[Reservations] = Reservations) -> tuple[Scene, list[Interval]]:
    scene = load_scene(REPO / "device_packs" / "hdd_3_5" / "scenes" / "full_teardown.yaml", pack)
    executor = KinematicExecutor()
    executor.setup(cell)
    return scene, list(Scheduler(pack, cell, executor, reservations=reservations).run(scene).intervals)


def test_an_idle_arm_standing_where_the_other_works_is_a_violation(hdd_pack: Pack, cell: Cell) -> None:
    """After the flip the vacuum arm stands over the drive; the screwdriver's tool must keep the
    margin from it too, not only from an arm at work."""
    scene, intervals = _teardown(hdd_pack, cell, ForgetsIdleArms)
    found = [v for v in audit_run(hdd_pack, scene, cell, intervals).violations if v.check == "workspace"]
    assert found
    assert "of arm 'manipulation', standing idle from" in found[0].message
    assert found[0].intervals[0].arm == "tooling"


def test_the_scheduler_sends_an_idle_arm_in_the_way_home(hdd_pack: Pack, cell: Cell) -> None:
    scene, intervals = _teardown(hdd_pack, cell)
    assert audit_run(hdd_pack, scene, cell, intervals).passed
    flip = next(i for i in intervals if i.role is Role.REORIENT)
    home = next(i for i in intervals if i.role is Role.RETREAT and i.start >= flip.end - 1e-9)
    assert home.arm == "manipulation" and home.start == pytest.approx(flip.end)
    assert all(i.start >= home.end - 1e-9 for i in intervals if i.arm == "tooling" and i.start > flip.start)


# one actuator screw (held while it is loosened: template unscrew_held), and its held unscrew failing
HELD_SCENE = Scene((PartInstance.make("pivot", "actuator_screw", (0.0, 0.0, 0.03), (0.006, 0.006)),), "top")
OP = "pivot/unscrew_held"


def _piece(role: Role, start: float, end: float) -> Interval:
    name = {Role.TAKE_HOLD: "hold", Role.HOLDING: "holding", Role.LET_GO: "unhold"}[role]
    return Interval("manipulation", f"{OP}/{name}", name, "vacuum", "pivot", "hold", start, end, "success",
                    role=role, held=OP, held_template="unscrew_held")


def _failed_hold(clear_first: bool) -> list[Interval]:
    """Hold, the held unscrew failing at 20 s, then (``clear_first``) the screwdriver going home
    before the let-go, or the let-go at once with the screwdriver still where it stopped."""
    let_go_at = 22.0 if clear_first else 20.0
    timeline = [_piece(Role.TAKE_HOLD, 0.0, 2.0),
                Interval("tooling", OP, "unscrew_held", "screwdriver", "pivot", "unscrew", 2.0, 20.0,
                         "failed_engagement"),
                _piece(Role.HOLDING, 2.0, let_go_at), _piece(Role.LET_GO, let_go_at, let_go_at + 1.0)]
    if clear_first:
        timeline.append(Interval("tooling", "tooling/retreat#1", "retreat", "camera", "pivot", "other", 20.0, 22.0,
                                 "success", role=Role.RETREAT))
    return timeline


def test_a_let_go_beside_an_arm_whose_held_action_failed_is_a_violation(hdd_pack: Pack, cell: Cell) -> None:
    """Issue 11: the let-go swept past the screwdriver that had stopped beside the hold; the audit
    sees it on its own, from where the failed unscrew may have left the tool."""
    report = audit_run(hdd_pack, HELD_SCENE, cell, _failed_hold(clear_first=False))
    found = [v for v in report.violations if v.check == "workspace"]
    assert len(found) == 1 and found[0].intervals[0].role is Role.LET_GO
    assert "of arm 'tooling', standing idle from 20.00 s" in found[0].message
    assert audit_run(hdd_pack, HELD_SCENE, cell, _failed_hold(clear_first=True)).passed


def test_a_transit_sweeps_the_move_onto_the_action_it_names(cell: Cell) -> None:
    """The laptop's move from the rack to its first board screw crosses the battery: the audit works
    that path out from the action the transit names; a battery lift moved into that time is a
    violation, where the schedule itself passes."""
    from engine.pack.loader import load_pack
    pack, laptop = load_pack("laptop_14"), load_cell(REPO / "device_packs" / "cells" / "laptop_cell.yaml")
    scene = load_scene(REPO / "device_packs" / "laptop_14" / "scenes" / "full_teardown.yaml", pack)
    executor = KinematicExecutor()
    executor.setup(laptop)
    intervals = list(Scheduler(pack, laptop, executor).run(scene).intervals)
    assert audit_run(pack, scene, laptop, intervals).passed
    transit = next(i for i in intervals if i.role is Role.TRANSIT and i.part == "board_screw_3")
    lift = next(i for i in intervals if i.part == "battery" and i.template == "take_part")
    moved = [replace(i, start=transit.start, end=transit.end) if i is lift else i for i in intervals]
    found = [v for v in audit_run(pack, scene, laptop, moved).violations
             if v.check == "workspace" and transit in v.intervals]
    assert found and lift.action in {i.action for i in found[0].intervals}


# an actuator whose lift fails (lost suction), and a loose screw that the vacuum arm's path from
# home to the actuator passes over: the screwdriver unscrews it while the vacuum arm stands still
STOP_SCENE = Scene((PartInstance.make("act", "actuator", (-0.15, 0.0, 0.03), (0.04, 0.04)),
                    PartInstance.make("loose", "screw", (-0.075, 0.15, 0.027), (0.006, 0.006))), "top")
LIFTED = (-0.15, 0.0, 0.08)  # where remove_component's lift takes the tool: 5 cm over the pick


def _stopped_then_unscrew(stopped_at: tuple[float, float, float] | None) -> list[Interval]:
    return [Interval("manipulation", "act/remove_component", "remove_component", "vacuum", "act", "remove",
                     0.0, 4.0, "lost_suction", stopped_at=stopped_at),
            Interval("tooling", "loose/unscrew", "unscrew", "screwdriver", "loose", "unscrew", 4.0, 10.0, "success")]


def _workspace_violations(timeline: list[Interval], hdd_pack: Pack, cell: Cell) -> list[Violation]:
    return [v for v in audit_run(hdd_pack, STOP_SCENE, cell, timeline).violations if v.check == "workspace"]


def test_a_failed_action_stopped_where_the_executor_reported_it(hdd_pack: Pack, cell: Cell) -> None:
    """The lift failed at its end, over the actuator, clear of the loose screw: the audit takes the
    executor's report where it lies on the path it re-derives for the action."""
    assert _workspace_violations(_stopped_then_unscrew(LIFTED), hdd_pack, cell) == []


@pytest.mark.parametrize("stopped_at", [None, (0.5, 0.5, 0.5)], ids=["not reported", "off its path"])
def test_an_unknown_stop_may_be_anywhere_on_the_failed_path(stopped_at: tuple[float, float, float] | None,
                                                             hdd_pack: Pack, cell: Cell) -> None:
    """Without a report, or with one that lies off the action's path, the tool may have stopped over
    the loose screw on its way from home: the unscrew beside it is a violation."""
    found = _workspace_violations(_stopped_then_unscrew(stopped_at), hdd_pack, cell)
    assert len(found) == 1
    assert "of arm 'manipulation', standing idle from 4.00 s" in found[0].message
    assert found[0].intervals[0].part == "loose"


def test_a_run_and_its_journal_keep_where_a_failed_action_stopped(hdd_pack: Pack, cell: Cell, tmp_path: Path) -> None:
    """The scheduler records the executor's stop in the failed interval, the journal keeps it, and
    the audit finds it on the action's path."""
    executor = KinematicExecutor(KinematicSettings(scripted={"act/remove_component": ["lost_suction"]}))
    executor.setup(cell)
    executor.load_device(hdd_pack, STOP_SCENE.instances)
    journal = Journal(tmp_path / "journal.jsonl", durable=False).open()
    journal.write("run", version=JOURNAL_VERSION, config={}, side="top")
    try:
        scheduler = Scheduler(hdd_pack, cell, executor)
        result = run_perceived(scheduler, KinematicOracleScanner(executor), listener=journal)
    finally:
        journal.close()
    failed = next(i for i in result.intervals if i.outcome == "lost_suction")
    picked = (-0.15, 0.0, 0.03)  # lost suction strikes at the pick, on the actuator
    assert failed.stopped_at == pytest.approx(picked)
    journaled = next(i for i in read_journal(tmp_path / "journal.jsonl").intervals if i.outcome != "success")
    assert (journaled.action, journaled.stopped_at) == (failed.action, failed.stopped_at)
    assert audit_run(hdd_pack, STOP_SCENE, cell, result.intervals).passed


def _held_screws_run(hdd_pack: Pack, cell: Cell) -> tuple[Scene, list[Interval]]:
    scene = load_scene(REPO / "device_packs" / "hdd_3_5" / "scenes" / "l2_internals.yaml", hdd_pack)
    executor = KinematicExecutor()
    executor.setup(cell)
    return scene, list(Scheduler(hdd_pack, cell, executor).run(scene).intervals)


@pytest.mark.parametrize("where", ["on its path, where it began", "off its path"])
def test_a_move_clear_of_a_hold_is_audited_from_where_it_stopped(where: str, hdd_pack: Pack, cell: Cell) -> None:
    """A held screw is carried off part of the way alone, and the holder lets go while the rest of
    the carry goes on: the audit takes the carry from where the executor reported the move stopped,
    so a stop reported back beside the hold (or off the move's path: then it may be anywhere along
    it) puts the carry beside the let-go, a violation, where the run itself passes."""
    scene, intervals = _held_screws_run(hdd_pack, cell)
    assert audit_run(hdd_pack, scene, cell, intervals).passed
    clear = next(i for i in intervals if i.role is Role.TRANSIT and i.held_template == "drop_screw")
    held = next(i for i in intervals if i.arm == clear.arm and i.end == pytest.approx(clear.start))
    assert held.template == "unscrew_held" and clear.stopped_at is not None
    screw = next(p for p in scene.instances if p.id == held.part)
    began = template_poses(hdd_pack.templates["unscrew_held"], screw, cell.holder, held.attempt, dict(cell.bins),
                           cell.arms[held.arm].home)[-1]  # where the unscrew left the bit: over the screw
    off = (clear.stopped_at[0], clear.stopped_at[1] + 0.4, clear.stopped_at[2])
    moved = [replace(i, stopped_at=began if where.startswith("on") else off) if i is clear else i for i in intervals]
    found = [v for v in audit_run(hdd_pack, scene, cell, moved).violations if v.check == "workspace"]
    assert found and any(i.role is Role.LET_GO for v in found for i in v.intervals)
