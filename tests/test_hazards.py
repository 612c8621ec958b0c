"""Hazard rules (pack format 3) and guards expected but never seen: the scheduler holds a violating
job back, the audit re-derives the check from the intervals, validate refuses a label whose own
chain can only break one, and an unseen expected guard blocks what it guards with its reason."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from engine.actions.roles import Role
from engine.audit.checks import audit_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.loop.journal import JOURNAL_NAME, read_journal
from engine.pack.loader import load_pack, validate_pack_file
from engine.pack.model import Pack
from engine.records import Interval, RunResult
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor
from tests.conftest import egrap

REPO = Path(__file__).resolve().parents[1]
LAPTOP = REPO / "device_packs" / "laptop_14"
CELL = REPO / "device_packs" / "cells" / "laptop_cell.yaml"

DRIVE_AFTER_CELL = """
hazards:
  - name: drive_over_the_cell_flex
    description: The drive lies over the cell's flex; nothing touches round it while the cell is in.
    part: {label: ssd}
    within: 0.005
    until: {label: battery}
    forbid: {contact: true}
"""
HEATSINK_AFTER_CELL = """
hazards:
  - name: cooler_off_the_cell_flex
    part: {label: heatsink}
    until: {label: battery}
    forbid: {contact: true}
"""
NO_BIT_ON_CELL = """
hazards:
  - name: no_bit_on_the_cell
    part: {label: battery}
    within: 0.002
    forbid: {tools: [phillips_ph0]}
"""
BOARDS_DEAD_FIRST = """
hazards:
  - name: boards_dead_first
    part: {label: mainboard}
    until: {label: battery_connector}
    forbid: {contact: true}
"""


def _connector_expected(text: str) -> str:
    """The laptop's battery connector given an expected count of one."""
    old = "    category: connector\n    priority: 1\n    layer: L2\n    actions: [unplug]"
    assert old in text
    return text.replace(old, old.replace("actions: [unplug]", "expected_count: 1\n    actions: [unplug]"), 1)


def laptop_variant(folder: Path, hazards: str = "", edit: Callable[[str], str] = str) -> Path:
    """A copy of the laptop pack's folder, at format 3 with ``hazards`` added and ``edit`` applied."""
    copy = folder / "laptop_14"
    shutil.copytree(LAPTOP, copy)
    text = (copy / "pack.yaml").read_text().replace("egrap_pack: 2", "egrap_pack: 3", 1)
    (copy / "pack.yaml").write_text(edit(text) + hazards)
    return copy / "pack.yaml"


def variant_pack(folder: Path, hazards: str = "", edit: Callable[[str], str] = str) -> Pack:
    return load_pack(laptop_variant(folder, hazards, edit))


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(CELL)


@pytest.fixture(scope="module")
def laptop() -> Pack:
    return load_pack("laptop_14")


@pytest.fixture(scope="module")
def internals(laptop: Pack) -> Scene:
    return load_scene(LAPTOP / "scenes" / "l2_internals.yaml", laptop)


def schedule(pack: Pack, cell: Cell, scene: Scene) -> RunResult:
    executor = KinematicExecutor()
    executor.setup(cell)
    return Scheduler(pack, cell, executor).run(scene)


def operations(run: RunResult | list[Interval], part: str) -> list[Interval]:
    intervals = run.intervals if isinstance(run, RunResult) else run
    return [i for i in intervals if i.part == part and i.role.value == "operate"]


def removed_at(run: RunResult, part: str) -> float:
    return operations(run, part)[-1].end


# -- the scheduler -------------------------------------------------------------------------------
def test_the_scheduler_holds_a_job_back_until_its_hazard_is_lifted(tmp_path: Path, laptop: Pack, cell: Cell,
                                                                  internals: Scene) -> None:
    plain = schedule(laptop, cell, internals)
    assert operations(plain, "ssd_screw")[0].start < removed_at(plain, "battery")  # it would go first
    pack = variant_pack(tmp_path, DRIVE_AFTER_CELL)
    run = schedule(pack, cell, internals)
    assert run.complete
    assert operations(run, "ssd_screw")[0].start >= removed_at(run, "battery")
    assert audit_run(pack, internals, cell, run.intervals).passed


def test_the_scheduler_never_starts_a_job_a_lasting_hazard_forbids(tmp_path: Path, cell: Cell,
                                                                   internals: Scene) -> None:
    pack = variant_pack(tmp_path, NO_BIT_ON_CELL)
    run = schedule(pack, cell, internals)
    assert not operations(run, "battery_screw_1") and not operations(run, "battery_screw_2")
    assert run.waiting["battery_screw_1"] == ("hazard 'no_bit_on_the_cell': battery_screw_1/unscrew_ph0 works "
                                              "within 0.002 m of battery (battery) and tool 'phillips_ph0' is "
                                              "forbidden")
    assert run.waiting["battery"] == "waits for battery_screw_1, battery_screw_2 (battery_screws_hold_battery)"
    assert "mainboard" in run.removed  # the rest of the device is taken apart
    assert audit_run(pack, internals, cell, run.intervals).passed


def _teardown(pack: str, folder: Path) -> tuple[int, str, list[dict[str, Any]]]:
    """``egrap teardown`` of the laptop's device model on the kinematic executor: its exit code,
    what it printed and its timeline's intervals."""
    done = egrap("teardown", "--executor", "kinematic", "--seed", "2", "--pack", pack, "--run-dir", str(folder),
                 "--no-live")
    intervals = json.loads((folder / "timeline.json").read_text())["intervals"]
    return done.returncode, done.stdout + done.stderr, [i for i in intervals if i["role"] == "operate"]


def _first(intervals: list[dict[str, Any]], label: str) -> float:
    return min(i["start"] for i in intervals if i["part"].startswith(label))


def _gone(intervals: list[dict[str, Any]], part: str) -> float:
    return max(i["end"] for i in intervals if i["part"] == part)


def test_a_kinematic_teardown_keeps_the_hazard(tmp_path: Path) -> None:
    code, out, plain = _teardown("laptop_14", tmp_path / "plain")
    assert code == 0, out
    assert _first(plain, "heatsink_screw") < _gone(plain, "battery")  # without the hazard they go first
    pack = laptop_variant(tmp_path, HEATSINK_AFTER_CELL)
    code, out, kept = _teardown(str(pack), tmp_path / "kept")
    assert code == 0 and "result          complete" in out and "audit           passed" in out, out
    assert _first(kept, "heatsink_screw") >= _gone(kept, "battery")


def test_a_kinematic_teardown_refuses_what_a_hazard_forbids_and_says_why(tmp_path: Path) -> None:
    code, out, intervals = _teardown(str(laptop_variant(tmp_path, NO_BIT_ON_CELL)), tmp_path / "run")
    assert code != 0 and "audit           passed" in out, out
    assert not [i for i in intervals if i["part"].startswith("battery_screw")]
    assert ("battery_screw_1: hazard 'no_bit_on_the_cell': battery_screw_1/unscrew_ph0 works within 0.002 m of "
            "battery (battery) and tool 'phillips_ph0' is forbidden") in out


# -- the audit -----------------------------------------------------------------------------------
def test_the_audit_catches_intervals_that_break_a_hazard(tmp_path: Path, laptop: Pack, cell: Cell,
                                                         internals: Scene) -> None:
    plain = schedule(laptop, cell, internals)  # scheduled without the hazard
    pack = variant_pack(tmp_path, DRIVE_AFTER_CELL)
    found = [v for v in audit_run(pack, internals, cell, plain.intervals).violations if v.check == "hazard"]
    unscrew = operations(plain, "ssd_screw")[0]
    assert found[0].format() == (
        f"hazard [drive_over_the_cell_flex]: ssd_screw/unscrew_ph0 at {unscrew.start:.2f} s works within 0.005 m "
        "of ssd and its 'approach' step touches it while battery is still in the device; hazard "
        f"'drive_over_the_cell_flex' forbids it [tooling ssd_screw/unscrew_ph0 {unscrew.start:.2f}-"
        f"{unscrew.end:.2f} s]")
    assert {v.intervals[0].part for v in found} == {"ssd_screw"}
    assert audit_run(laptop, internals, cell, plain.intervals).passed  # the pack without it has nothing to say


def test_the_audit_reads_the_tool_the_arm_carried(tmp_path: Path, cell: Cell, internals: Scene) -> None:
    pack = variant_pack(tmp_path, NO_BIT_ON_CELL.replace("tools: [phillips_ph0]", "tools: [suction_cup]"))
    dropped = Interval("manipulation", "battery/drop_battery", "drop_battery", "gripper", "battery", "battery",
                       2.0, 3.0, "success")  # a template without a tool: it runs with what the arm carries
    report = audit_run(pack, internals, cell, [dropped])  # the cell mounts the suction cup
    assert [v.message for v in report.violations if v.check == "hazard"] == [
        "battery/drop_battery at 2.00 s works on battery and tool 'suction_cup' is forbidden; hazard "
        "'no_bit_on_the_cell' forbids it"]
    change = Interval("manipulation", "manipulation/tool_change", "tool_change", "gripper", None, "tool_change",
                      0.0, 1.0, "success", role=Role.TOOL_CHANGE, tool="parallel_gripper")
    report = audit_run(pack, internals, cell, [change, dropped])
    assert not [v for v in report.violations if v.check == "hazard"]


# -- validate ------------------------------------------------------------------------------------
def test_validate_refuses_a_label_its_own_templates_can_only_break_a_hazard(tmp_path: Path) -> None:
    file = laptop_variant(tmp_path, "\nhazards:\n  - name: cell_not_squeezed\n    part: {label: battery}\n"
                                    "    forbid: {max_force: 10}\n")
    report = validate_pack_file(file)
    assert report.pack is None
    (problem,) = report.errors
    text = file.read_text().splitlines()
    line = next(n for n, row in enumerate(text, 1) if row == "  battery:")
    assert (problem.path, problem.line) == ("labels.battery.actions[0]", line + 4)
    assert problem.message == ("label 'battery' can never be removed: its action 'take_part' breaks hazard "
                               "'cell_not_squeezed' (its 'grasp' step's force 20 N exceeds 10 N), which holds on "
                               "every battery part for good; give it a template the hazard allows")
    result = egrap("validate", str(file))
    assert result.returncode != 0 and f":{line + 4}:" in result.stdout + result.stderr


def test_a_hazard_guarded_by_its_own_label_is_refused_and_one_guarded_by_another_is_not(tmp_path: Path) -> None:
    own = laptop_variant(tmp_path / "own", "\nhazards:\n  - name: no_touch\n    part: {label: battery}\n"
                                           "    until: {label: battery}\n    forbid: {contact: true}\n")
    assert [p.path for p in validate_pack_file(own).errors] == ["labels.battery.actions[0]",
                                                                "labels.battery.actions[1]"]
    other = laptop_variant(tmp_path / "other", BOARDS_DEAD_FIRST)
    assert validate_pack_file(other).errors == ()


def test_a_hazard_names_tools_the_templates_use(tmp_path: Path) -> None:
    file = laptop_variant(tmp_path, NO_BIT_ON_CELL.replace("phillips_ph0", "phillips_ph1"))
    (problem,) = validate_pack_file(file).errors
    assert problem.path == "hazards[0].forbid.tools[0]"
    assert problem.message.startswith("no template uses the tool 'phillips_ph1'; did you mean 'phillips_ph0'?")


# -- guards expected and never seen ---------------------------------------------------------------
def without_connector(scene: Scene) -> Scene:
    return replace(scene, instances=tuple(p for p in scene.instances if p.label != "battery_connector"))


def test_a_safety_guard_expected_and_never_seen_blocks_what_it_guards(tmp_path: Path, laptop: Pack, cell: Cell,
                                                                      internals: Scene) -> None:
    scene = without_connector(internals)
    unexpected = schedule(laptop, cell, scene)  # no count: a guard never seen is taken as absent
    assert "mainboard" in unexpected.removed
    pack = variant_pack(tmp_path, edit=_connector_expected)
    run = schedule(pack, cell, scene)
    assert not operations(run, "mainboard")
    assert run.waiting["mainboard"] == ("safety rule 'battery_disconnected_before_boards': mainboard waits for 1 "
                                        "battery_connector, expected and not seen yet; it never passes unseen")
    assert audit_run(pack, scene, cell, run.intervals).passed
    flagged = [v for v in audit_run(pack, scene, cell, unexpected.intervals).violations if v.check == "safety"]
    assert flagged and {v.intervals[0].part for v in flagged} == {"mainboard"}


def test_a_hazard_guard_expected_and_never_seen_blocks_with_its_reason(tmp_path: Path, cell: Cell,
                                                                       internals: Scene) -> None:
    pack = variant_pack(tmp_path, BOARDS_DEAD_FIRST, edit=lambda text: _connector_expected(text).replace(
        "    kind: safety\n", "    kind: access\n", 1))  # the hazard alone guards the board
    run = schedule(pack, cell, without_connector(internals))
    assert not operations(run, "mainboard")
    assert run.waiting["board_screw_3"] == (
        "hazard 'boards_dead_first': board_screw_3/unscrew_t5 works inside the footprint of mainboard (mainboard) "
        "and its 'approach' step touches it, while 1 battery_connector (expected) has not been seen; it never "
        "passes unseen")
    over_the_board = {i.part for i in run.intervals} & {p.id for p in internals.instances
                                                          if p.label in ("fan", "heatsink", "board_screw")}
    assert not over_the_board  # what lies on the board is not touched either
    seen = schedule(pack, cell, internals)  # seen, unplugged and gone: the board goes
    assert seen.complete and audit_run(pack, internals, cell, seen.intervals).passed


@pytest.mark.slow
def test_a_guard_removed_before_a_kill_counts_as_seen_on_resume(tmp_path: Path) -> None:
    order = ("  - name: heatsink_screws_in_their_order\n    kind: precedence\n    description: The numbers printed on "
             "the heat sink, so it is let go evenly.\n    before: {label: heatsink_screw}\n    after: {label: "
             "heatsink_screw}\n    relation: {type: sequence, by: sequence}\n")

    def edit(text: str) -> str:  # a resume loses the screws' printed numbers today: the order by them is left out
        assert order in text
        return _connector_expected(text.replace(order, ""))

    pack = laptop_variant(tmp_path, edit=edit)
    folder = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    killed = subprocess.run([sys.executable, str(REPO / "tests" / "data" / "kill_teardown.py"), "30", "finished",
                             "teardown", "--executor", "kinematic", "--seed", "2", "--pack", str(pack),
                             "--run-dir", str(folder), "--no-live"],
                            check=False, env=env, capture_output=True, text=True, timeout=120)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    assert "battery_connector" in read_journal(folder / JOURNAL_NAME).removed  # gone before the kill
    resumed = egrap("teardown", "--resume", str(folder), "--no-live")
    assert resumed.returncode == 0 and "result          complete" in resumed.stdout, resumed.stdout
