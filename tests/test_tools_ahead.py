"""Tools ahead of need (engine/scheduling/ahead.py): an arm the decision leaves idle changes now to the
tool its likely next job needs, off the critical path, and the audit still checks tool possession."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.audit.checks import audit_run
from engine.audit.quality import critical_tool_changes
from engine.cell.loader import load_cell
from engine.cell.model import Arm, Cell
from engine.geometry import Vec3
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.pack.yaml_source import parse_document
from engine.records import FailureReason, Outcome, RunResult
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.decisions import Decisions
from engine.scheduling.doubles import ChangesOnNeed
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor
from tests.conftest import REPO

CELLS = REPO / "device_packs" / "cells"


def run(pack: Pack, cell: Cell, scene: Scene, decisions: type[Decisions] = Decisions) -> RunResult:
    executor = KinematicExecutor()
    executor.setup(cell)
    result = Scheduler(pack, cell, executor, decisions=decisions).run(scene)
    assert result.complete, result.summary()
    return result


def makespan(result: RunResult) -> float:
    return max(i.end for i in result.intervals)


def phone_back() -> tuple[Pack, Cell, Scene]:
    pack = load_pack("phone_6")
    scene = load_scene(REPO / "device_packs/phone_6/scenes/l1_back.yaml", pack)
    return pack, load_cell(CELLS / "phone_cell.yaml"), scene


def laptop_connectors() -> tuple[Pack, Cell, Scene]:
    """The laptop's two connectors and the board screw under them: the screwdriver waits for the
    vacuum arm's unplugging, then needs its Torx bit."""
    pack = load_pack("laptop_14")
    full = load_scene(REPO / "device_packs/laptop_14/scenes/full_teardown.yaml", pack)
    parts = {"battery_connector", "fan_connector", "board_screw_3"}
    scene = Scene(tuple(p for p in full.instances if p.id in parts), full.side)
    return pack, load_cell(CELLS / "laptop_cell.yaml"), scene


def test_the_vacuum_arm_takes_its_suction_cup_during_the_heat_soak_and_the_run_is_shorter() -> None:
    """On the phone's back the tooling arm heats the glass for 25 s, then cuts, then opens it with the
    other arm's suction cup holding its edge. The vacuum arm, idle through the soak, changed to the
    cup only once the hold was due, on the critical path; now it changes during the soak."""
    pack, cell, scene = phone_back()
    before, after = run(pack, cell, scene, ChangesOnNeed), run(pack, cell, scene)
    heat = next(i for i in after.intervals if i.template == "heat_back_glass")
    cup = next(i for i in after.intervals if i.role is Role.TOOL_CHANGE and i.tool == "suction_cup")
    assert cup.arm == "manipulation" and cup.part is None  # a change of its own, for no part yet
    assert heat.start <= cup.start and cup.end <= heat.end
    take = next(i for i in after.intervals if i.role is Role.TAKE_HOLD)
    assert take.tool == "suction_cup" and not any(i.role is Role.TOOL_CHANGE and i.start > cup.end
                                                  and i.arm == "manipulation" and i.end <= take.start
                                                  for i in after.intervals)
    changes = [sorted(i.tool or "" for i in r.intervals if i.role is Role.TOOL_CHANGE) for r in (before, after)]
    assert changes[0] == changes[1]  # the same changes, made earlier
    assert makespan(after) <= makespan(before) - cup.duration
    assert critical_tool_changes(after.intervals) < critical_tool_changes(before.intervals)
    assert audit_run(pack, scene, cell, after.intervals).passed


def test_the_audit_still_checks_the_tool_a_change_ahead_mounted() -> None:
    """Drop the change ahead from the timeline and the hold's tool is missing: the audit says so."""
    pack, cell, scene = phone_back()
    result = run(pack, cell, scene)
    kept = tuple(i for i in result.intervals if not (i.role is Role.TOOL_CHANGE and i.tool == "suction_cup"))
    report = audit_run(pack, scene, cell, kept)
    assert not report.passed and {v.check for v in report.violations} == {"tool"}


def test_the_screwdriver_changes_bits_while_the_other_arm_unplugs_what_the_screw_waits_for() -> None:
    """The board screw waits for the connectors over it (work under way on the other arm): the
    screwdriver changes to its Torx bit at once, not once they are out, so it has no move from the
    rack onto the screw when its turn comes."""
    pack, cell, scene = laptop_connectors()
    before, after = run(pack, cell, scene, ChangesOnNeed), run(pack, cell, scene)
    change = next(i for i in after.intervals if i.role is Role.TOOL_CHANGE and i.arm == "tooling")
    unplug = next(i for i in after.intervals if i.part == "fan_connector")
    screw = next(i for i in after.intervals if i.part == "board_screw_3")
    assert change.tool == "torx_t5" and change.end <= unplug.end <= screw.start
    assert not any(i.role is Role.TRANSIT and i.arm == "tooling" for i in after.intervals)
    assert makespan(after) < makespan(before)
    gripper = next(i for i in after.intervals if i.role is Role.TOOL_CHANGE and i.arm == "manipulation")
    on_need = next(i for i in before.intervals if i.role is Role.TOOL_CHANGE and i.arm == "tooling")
    assert critical_tool_changes(after.intervals) == gripper.duration  # the gripper's, which starts the run
    assert critical_tool_changes(before.intervals) == gripper.duration + on_need.duration
    assert audit_run(pack, scene, cell, after.intervals).passed


def test_no_change_ahead_for_a_tool_the_other_arm_may_mount(tmp_path: Path) -> None:
    """A tool another arm can take from the rack may be needed there: it is taken only when the job
    that needs it starts."""
    pack, _, scene = laptop_connectors()
    data = parse_document((CELLS / "laptop_cell.yaml").read_text(), "laptop_cell.yaml").data
    data["tool_rack"]["tools"]["torx_t5"]["arms"] = ["tooling", "manipulation"]
    (tmp_path / "shared_rack.yaml").write_text(json.dumps(data))
    shared = load_cell(tmp_path / "shared_rack.yaml")
    result = run(pack, shared, scene)
    change = next(i for i in result.intervals if i.role is Role.TOOL_CHANGE and i.arm == "tooling")
    assert change.part == "board_screw_3"  # the job's own change
    assert [(i.start, i.end) for i in result.intervals] == [(i.start, i.end) for i in
                                                             run(pack, shared, scene, ChangesOnNeed).intervals]


class RackJams(KinematicExecutor):
    """A kinematic executor whose changes made ahead of need (for no part) fail at the rack."""

    def _simulate(self, arm: Arm, action: Action, start_pose: Vec3, start_time: float) -> Outcome:
        outcome = super()._simulate(arm, action, start_pose, start_time)
        if action.role is Role.TOOL_CHANGE and action.part is None:
            return replace(outcome, success=False, reason=FailureReason.COLLISION, detail="the slot jammed")
        return outcome


def test_a_change_ahead_that_fails_blocks_nothing() -> None:
    """The screwdriver's change ahead jams: it keeps its Phillips bit, and the board screw's own job
    changes to the Torx bit when it starts; nothing is blocked."""
    pack, cell, scene = laptop_connectors()
    executor = RackJams()
    executor.setup(cell)
    result = Scheduler(pack, cell, executor).run(scene)
    assert result.complete and not result.blocked, result.summary()
    changes = [i for i in result.intervals if i.role is Role.TOOL_CHANGE and i.arm == "tooling"]
    assert [(i.part, i.outcome) for i in changes] == [(None, "collision"), ("board_screw_3", "success")]
    assert audit_run(pack, scene, cell, result.intervals).passed


def test_the_critical_tool_change_time_follows_the_chain_that_ends_the_run() -> None:
    """Only changes on the back-to-back chain that ends the run count: the screwdriver's change made
    while the other arm unplugs is off it, the same change again once the run's last work ends is on it."""
    pack, cell, scene = laptop_connectors()
    result = run(pack, cell, scene)
    on_chain = critical_tool_changes(result.intervals)
    change = next(i for i in result.intervals if i.role is Role.TOOL_CHANGE and i.arm == "tooling")
    late = max(i.end for i in result.intervals)
    again = replace(change, start=late, end=late + change.duration)
    assert critical_tool_changes([*result.intervals, again]) == pytest.approx(on_chain + change.duration)
    assert critical_tool_changes([]) == 0.0


def test_the_cp_sat_model_keeps_the_tools_each_arm_carries() -> None:
    """The laptop's screwdriver swaps its Phillips bit for a Torx one: the exact model may move the
    change, but its best schedule (found within a deterministic work limit, the same on any machine)
    never runs a Torx screw before it, so it passes the audit's tool check as the run does."""
    pytest.importorskip("ortools")
    from egrap.cpsat import build_problem, solve

    pack = load_pack("laptop_14")
    cell = load_cell(CELLS / "laptop_cell.yaml")
    scene = load_scene(REPO / "device_packs/laptop_14/scenes/l2_internals.yaml", pack)
    result = run(pack, cell, scene)
    solution = solve(build_problem("l2_internals", pack, cell, scene, result), None, 1, 0, work_limit=2.0)
    assert solution.admits_run and solution.best is not None and solution.best <= makespan(result) + 0.01
    assert any(i.role is Role.TOOL_CHANGE for i in solution.schedule)
    assert audit_run(pack, scene, cell, solution.schedule).passed
