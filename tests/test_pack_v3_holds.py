"""Pack format 3 active holds: a hold that names its tool and motion has the holding arm change to
that tool first, takes hold by lifting the part's edge, and the audit re-derives the tool; a hold
with the wrong tool fails the audit, and validation refuses what no cell or capability can do."""
from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from engine.actions.factory import ActionFactory
from engine.audit.checks import audit_run
from engine.cell.loader import check_pack_against_cell, load_cell
from engine.cell.model import Cell
from engine.geometry import Footprint
from engine.pack.loader import load_pack, validate_pack_file
from engine.pack.model import Pack
from engine.pack.yaml_source import parse_document
from engine.protocols.executor import UnsupportedAction
from engine.records import RunResult
from engine.scene.model import PartInstance, Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor, KinematicSettings
from executors.xarm.executor import XArmExecutor
from tests.conftest import REPO, egrap, write_pack

ACTIVE_HOLD = {"capability": "vacuum", "offset": [0.05, 0.0, 0.0], "tool": "suction_cup",
               "motion": {"lift_edge_mm": 3, "force_n": 5}}


def glass_pack(hold: dict[str, Any], version: int = 3) -> dict[str, Any]:
    """A small pack: a screw holds a glass back; the tooling arm cuts the glass's adhesive while
    the manipulation arm holds it with ``hold``, then the manipulation arm takes the glass away."""
    return {
        "egrap_pack": version, "name": "glass", "categories": {"fastener": "screws", "cover": "covers"},
        "bins": {"screws": "screws", "covers": "covers"},
        "layers": [{"name": "L1", "side": "top"}],
        "labels": {
            "screw": {"category": "fastener", "priority": 1, "layer": "L1", "actions": ["unscrew", "drop_screw"]},
            "glass": {"category": "cover", "priority": 2, "layer": "L1",
                      "actions": ["cut_adhesive", "take_glass", "drop_glass"]},
        },
        "rules": [{"name": "screw_holds_glass", "kind": "precedence", "before": {"label": "screw"},
                   "after": {"label": "glass"}, "relation": {"type": "all"}}],
        "tie_breaks": ["priority", "short_move"],
        "templates": {
            "unscrew": {"capability": "screwdriver", "tool": "phillips_ph0", "steps": [
                {"primitive": "approach", "offset": [0, 0, 0.02]}, {"primitive": "seat", "depth": 0.0015, "force": 2.0},
                {"primitive": "rotate", "direction": "loosen", "duration": 3.0, "torque": 0.35},
                {"primitive": "retract", "offset": [0, 0, 0.03]}]},
            "drop_screw": {"capability": "screwdriver", "steps": [{"primitive": "place", "bin": "screws"},
                                                                  {"primitive": "release"}]},
            "cut_adhesive": {"capability": "screwdriver", "hold": hold, "steps": [
                {"primitive": "approach", "offset": [-0.04, 0, 0.02]},
                {"primitive": "approach", "offset": [-0.04, 0, 0.004], "dwell": 2.0},
                {"primitive": "retract", "offset": [-0.04, -0.2, 0.08]}]},
            "take_glass": {"capability": "vacuum", "steps": [
                {"primitive": "approach", "offset": [0, 0, 0.03]}, {"primitive": "pick", "vacuum": 40, "dwell": 0.5},
                {"primitive": "lift", "height": 0.03, "max_resistance": 20}]},
            "drop_glass": {"capability": "vacuum", "steps": [{"primitive": "place", "bin": "covers"},
                                                             {"primitive": "release"}]},
        },
    }


def scene() -> Scene:
    def part(part_id: str, label: str, at: tuple[float, float, float], extent: float) -> PartInstance:
        return PartInstance(part_id, label, at, Footprint.box(at[:2], (extent, extent)))

    return Scene((part("screw_1", "screw", (0.03, -0.05, 0.03), 0.006),
                  part("glass_1", "glass", (0.0, 0.0, 0.026), 0.14)), side="top")


@pytest.fixture(scope="module")
def tweezers_cell(tmp_path_factory: pytest.TempPathFactory) -> Cell:
    """The laptop cell whose manipulation arm starts with tweezers (a rack tool of its own)."""
    source = REPO / "device_packs" / "cells" / "laptop_cell.yaml"
    data = parse_document(source.read_text(), str(source)).data
    data["arms"]["manipulation"]["mounted_tool"] = "tweezers"
    data["tool_rack"]["tools"]["tweezers"] = {"position": [-0.36, 0.40, 0.05], "arms": ["manipulation"]}
    file = tmp_path_factory.mktemp("cell") / "tweezers_cell.yaml"
    file.write_text(json.dumps(data, indent=1))
    return load_cell(file)


def teardown(pack: Pack, cell: Cell) -> RunResult:
    executor = KinematicExecutor(KinematicSettings())
    executor.setup(cell)
    return Scheduler(pack, cell, executor).run(scene())


def test_the_holding_arm_changes_to_the_holds_tool_before_it_takes_hold(tmp_path: Path,
                                                                         tweezers_cell: Cell) -> None:
    pack = load_pack(write_pack(tmp_path, glass_pack(ACTIVE_HOLD)))
    result = teardown(pack, tweezers_cell)
    assert result.complete, result.summary()
    manipulation = [i for i in result.intervals if i.arm == "manipulation"]
    changes = [i for i in manipulation if i.category == "tool_change"]
    assert [c.tool for c in changes] == ["suction_cup"]  # ahead of need: idle, it changes at once
    take = next(i for i in manipulation if i.role.value == "take_hold")
    holding = next(i for i in manipulation if i.role.value == "holding")
    assert changes[0].end <= take.start
    assert take.tool == holding.tool == "suction_cup"
    assert audit_run(pack, scene(), tweezers_cell, result.intervals).passed


def test_a_still_hold_with_any_tool_needs_no_change(tmp_path: Path, tweezers_cell: Cell) -> None:
    still = {"capability": "vacuum", "offset": [0.05, 0.0, 0.0]}
    pack = load_pack(write_pack(tmp_path, glass_pack(still)))
    result = teardown(pack, tweezers_cell)
    assert result.complete, result.summary()
    assert not [i for i in result.intervals if i.arm == "manipulation" and i.category == "tool_change"]
    assert audit_run(pack, scene(), tweezers_cell, result.intervals).passed


def test_the_holds_motion_lifts_the_edge_within_its_force(tmp_path: Path, tweezers_cell: Cell) -> None:
    pack = load_pack(write_pack(tmp_path, glass_pack(ACTIVE_HOLD)))
    assert pack.templates["cut_adhesive"].hold.motion.lift_edge_mm == 3  # type: ignore[union-attr]
    part = scene().instances[1]
    (cut,) = [ActionFactory(pack).resolve(pack.templates["cut_adhesive"], part)]
    take, let_go = ActionFactory(pack).hold_pair(cut)
    assert [s.primitive for s in take.steps] == ["approach", "pick", "lift"]
    pick, lift = take.steps[1:]
    assert pick.params["vacuum"] > 0  # it seals, so it can lift
    assert lift.params["height"] == pytest.approx(0.003) and lift.params["max_resistance"] == 5
    assert lift.pose[2] == pytest.approx(pick.pose[2] + 0.003)  # type: ignore[index]
    assert let_go.steps[0].pose == lift.pose  # it lets go where it lifted the edge to
    assert take.tool == let_go.tool == "suction_cup"
    result = teardown(pack, tweezers_cell)
    (ran,) = [m for m in result.moves if m is not None and m[0].id == take.id]
    assert [s.primitive for s in ran[0].steps] == ["approach", "pick", "lift"]


def test_a_hold_with_the_wrong_tool_fails_the_audit(tmp_path: Path, tweezers_cell: Cell) -> None:
    pack = load_pack(write_pack(tmp_path, glass_pack(ACTIVE_HOLD)))
    result = teardown(pack, tweezers_cell)
    without_change = [i for i in result.intervals if not (i.arm == "manipulation" and i.category == "tool_change")]
    report = audit_run(pack, scene(), tweezers_cell, without_change)
    messages = [v.message for v in report.violations if v.check == "tool"]
    assert messages and all("glass_1" in m and "'suction_cup'" in m and "'tweezers'" in m for m in messages)
    assert {v.rule for v in report.violations if v.check == "tool"} == {"cut_adhesive.hold"}
    other_tool = [replace(i, tool="parallel_gripper") if i.category == "tool_change" and i.arm == "manipulation"
                  else i for i in result.intervals]
    assert not audit_run(pack, scene(), tweezers_cell, other_tool).passed


def test_a_hold_tool_or_motion_in_a_format_2_pack_is_told_to_say_format_3(tmp_path: Path) -> None:
    file = write_pack(tmp_path, glass_pack(ACTIVE_HOLD, version=2))
    errors = validate_pack_file(file).errors
    assert [e.path for e in errors] == ["templates.cut_adhesive.hold.tool", "templates.cut_adhesive.hold.motion"]
    assert errors[0].message == ("a hold's 'tool' is new in pack format 3; set 'egrap_pack: 3' "
                                 "(a version 2 pack means the same as version 3)")
    lines = file.read_text().splitlines()
    assert errors[0].line == next(n for n, t in enumerate(lines, 1) if '"tool": "suction_cup"' in t)
    assert errors[1].line == next(n for n, t in enumerate(lines, 1) if '"motion"' in t)


def test_a_motion_on_a_capability_that_cannot_lift_is_refused(tmp_path: Path) -> None:
    hold = {**ACTIVE_HOLD, "capability": "gripper", "tool": "parallel_gripper"}
    (error,) = validate_pack_file(write_pack(tmp_path, glass_pack(hold))).errors
    assert error.path == "templates.cut_adhesive.hold.motion"
    assert "capability 'gripper', which cannot lift a part" in error.message and "hold with vacuum" in error.message


def test_a_hold_tool_no_arm_of_the_cell_can_carry_is_refused(tmp_path: Path, tweezers_cell: Cell) -> None:
    file = write_pack(tmp_path, glass_pack({**ACTIVE_HOLD, "tool": "torx_t5"}))
    (misfit,) = check_pack_against_cell(load_pack(file), tweezers_cell)
    assert misfit[0] == ("templates", "cut_adhesive", "hold", "tool")
    assert "needs tool 'torx_t5' on an arm with 'vacuum'" in misfit[1] and "mounts it only on tooling" in misfit[1]
    shown = egrap("validate", str(file), "--cell", "laptop_cell")
    line = next(n for n, t in enumerate(file.read_text().splitlines(), 1) if '"tool": "torx_t5"' in t)
    assert shown.returncode == 1
    assert f"{file}:{line}:13: templates.cut_adhesive.hold.tool: template 'cut_adhesive' needs tool 'torx_t5'" \
        in shown.stdout + shown.stderr
    unknown = load_pack(write_pack(tmp_path, glass_pack({**ACTIVE_HOLD, "tool": "spoon"}), "spoon.yaml"))
    (misfit,) = check_pack_against_cell(unknown, tweezers_cell)
    assert "needs tool 'spoon', which is not in the tool rack" in misfit[1]


@pytest.mark.slow
def test_held_mainboard_screws_through_the_closed_loop_on_the_kinematic_executor(tmp_path: Path) -> None:
    """The laptop pack made format 3: its mainboard screws come out while the manipulation arm holds
    the board with its suction cup; that arm carries the gripper from the battery on, so each hold
    after gripper work comes behind a change back to the cup, through ``egrap teardown`` (scans,
    journal, audit) on the kinematic executor."""
    pack_dir = tmp_path / "laptop_held"
    shutil.copytree(REPO / "device_packs" / "laptop_14", pack_dir)
    text = (pack_dir / "pack.yaml").read_text().replace("egrap_pack: 2\n", "egrap_pack: 3\n", 1)
    t5 = "    description: Torx T5 mainboard screw.\n    tool: torx_t5\n"
    assert t5 in text
    text = text.replace(t5, t5 + "    hold: {capability: vacuum, offset: [0.02, 0, 0], tool: suction_cup}\n")
    (pack_dir / "pack.yaml").write_text(text)
    run = tmp_path / "run"
    result = egrap("teardown", "--pack", str(pack_dir), "--executor", "kinematic", "--scanner", "oracle",
                   "--seed", "1", "--run-dir", str(run), "--no-live")
    assert result.returncode == 0, result.stderr
    assert json.loads((run / "report.json").read_text())["audit"].startswith("passed")
    intervals = json.loads((run / "timeline.json").read_text())["intervals"]
    manipulation = [i for i in intervals if i["arm"] == "manipulation"]
    holds = [i for i in manipulation if i["role"] == "take_hold"]
    assert len(holds) == 4 and all(i["tool"] == "suction_cup" for i in holds)
    for take in holds:  # the last change before each take-hold mounted the cup
        before = [i for i in manipulation if i["role"] == "tool_change" and i["end"] <= take["start"]]
        assert before and before[-1]["tool"] == "suction_cup"


def test_an_executor_without_a_tool_changer_refuses_a_hold_tool_before_anything_moves(
        tmp_path: Path, tweezers_cell: Cell) -> None:
    pack = load_pack(write_pack(tmp_path, glass_pack(ACTIVE_HOLD)))
    with pytest.raises(UnsupportedAction, match=r"executor 'xarm' cannot run .*tool_change \(in cut_adhesive "
                                                r"\(its hold's tool\), unscrew \(its tool\)\)"):
        Scheduler(pack, tweezers_cell, XArmExecutor(lambda arm: None)).run(scene())


GENTLE = {"name": "glass_gently", "part": {"label": "glass"}, "forbid": {"max_force": 3}}


def test_a_hazard_sees_an_active_holds_motion_as_a_lift_at_its_force(tmp_path: Path) -> None:
    data = {**glass_pack(ACTIVE_HOLD), "hazards": [GENTLE]}
    held, taken = validate_pack_file(write_pack(tmp_path, data)).errors  # the take's own lift pulls 20 N
    assert held.path == "labels.glass.actions[0]" and taken.path == "labels.glass.actions[1]"
    assert "its action 'cut_adhesive' breaks hazard 'glass_gently' (its hold's 'lift' step's max_resistance 5 N " \
           "exceeds 3 N)" in held.message
    data["hazards"] = [{"name": "no_cup", "part": {"label": "glass"}, "forbid": {"tools": ["suction_cup"]}}]
    (error,) = validate_pack_file(write_pack(tmp_path, data, "cup.yaml")).errors  # a hold's tool is a tool in use
    assert "its hold's tool 'suction_cup' is forbidden" in error.message


def test_the_audit_flags_an_active_hold_breaking_a_hazard(tmp_path: Path, tweezers_cell: Cell) -> None:
    pack = load_pack(write_pack(tmp_path, glass_pack(ACTIVE_HOLD)))
    result = teardown(pack, tweezers_cell)
    guarded = load_pack(write_pack(tmp_path, {**glass_pack(ACTIVE_HOLD), "hazards": [
        {**GENTLE, "until": {"label": "screw"}}]}, "guarded.yaml"))
    assert audit_run(guarded, scene(), tweezers_cell, result.intervals).passed  # the screw was out first
    late_screw = [replace(i, start=i.start + 100, end=i.end + 100) if i.part == "screw_1" else i
                  for i in result.intervals]
    found = [v for v in audit_run(guarded, scene(), tweezers_cell, late_screw).violations if v.check == "hazard"]
    held = [v for v in found if v.intervals[0].role.is_hold]  # the take's own 20 N lift is flagged too
    assert held and all("its hold's 'lift' step's max_resistance 5 N exceeds 3 N" in v.message for v in held)
