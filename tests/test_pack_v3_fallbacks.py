"""Pack format 3 fallbacks: a failed action's part is tried with the alternative its template names
for the failure's reason (kinematic executor, scripted faults), the record says which template each
try ran, a resume keeps the chain's place, the audit re-derives the chain, and validation refuses a
bad fallback where it is written."""
from __future__ import annotations

import json
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from egrap.bench.run import run_bench
from egrap.bench.spec import make_spec
from egrap.cli import app
from egrap.teardown_report import summary, summary_table
from engine.audit.checks import audit_run
from engine.audit.fallbacks import fallbacks_used
from engine.cell.loader import check_pack_against_cell, load_cell
from engine.cell.model import Cell
from engine.geometry import Footprint
from engine.loop.journal import JOURNAL_VERSION, Journal, RecordKill, kill_after, read_journal
from engine.loop.teardown import TeardownResult, run_teardown
from engine.pack.loader import load_pack, validate_pack_file
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.model import PartInstance, Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor, KinematicSettings
from executors.kinematic.scanner import KinematicOracleScanner
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from tests.conftest import CELL, egrap, hdd_in_format_3, write_pack

LIFT: list[dict[str, Any]] = [{"primitive": "approach", "offset": [0, 0, 0.03]},
                              {"primitive": "pick", "vacuum": 40, "dwell": 0.5},
                              {"primitive": "lift", "height": 0.03, "max_resistance": 20}]


def tabbed_pack(fallbacks: dict[str, list[dict[str, Any]]], version: int = 3) -> dict[str, Any]:
    """A battery under a screw, pulled out by its tab (``pull_tab``), with ``fallbacks`` per
    template: softened and lifted with a card (``card_lift``), or levered (``lever``)."""
    templates: dict[str, Any] = {
        "unscrew": {"capability": "screwdriver", "steps": [
            {"primitive": "approach", "offset": [0, 0, 0.02]}, {"primitive": "seat", "depth": 0.0015, "force": 6.0},
            {"primitive": "rotate", "direction": "loosen", "duration": 3.0, "torque": 0.35},
            {"primitive": "retract", "offset": [0, 0, 0.03]}]},
        "drop_screw": {"capability": "screwdriver", "steps": [{"primitive": "place", "bin": "screws"},
                                                              {"primitive": "release"}]},
        "pull_tab": {"capability": "vacuum", "steps": LIFT},
        "card_lift": {"capability": "vacuum", "steps": [{**LIFT[0]}, {**LIFT[1], "dwell": 4.0}, LIFT[2]]},
        "lever": {"capability": "vacuum", "steps": [{**LIFT[0]}, {**LIFT[1], "dwell": 1.0}, LIFT[2]]},
        "drop_battery": {"capability": "vacuum", "steps": [{"primitive": "place", "bin": "cells"},
                                                           {"primitive": "release"}]},
    }
    for name, listed in fallbacks.items():
        templates[name]["fallbacks"] = listed
    return {
        "egrap_pack": version, "name": "tabbed", "categories": {"fastener": "screws", "component": "parts"},
        "bins": {"screws": "screws", "cells": "batteries"},
        "layers": [{"name": "L1", "side": "top"}],
        "labels": {
            "screw": {"category": "fastener", "priority": 1, "layer": "L1", "actions": ["unscrew", "drop_screw"]},
            "battery": {"category": "component", "priority": 2, "layer": "L1",
                        "actions": ["pull_tab", "drop_battery"]},
        },
        "rules": [{"name": "screw_holds_battery", "kind": "precedence", "before": {"label": "screw"},
                   "after": {"label": "battery"}, "relation": {"type": "all"}}],
        "tie_breaks": ["priority", "short_move"],
        "templates": templates,
    }


CHAIN = {"pull_tab": [{"on": ["resistance_stop"], "use": "card_lift"}],
         "card_lift": [{"on": ["resistance_stop"], "use": "lever"}]}


def scene() -> Scene:
    return Scene((PartInstance("screw_1", "screw", (0.05, 0.0, 0.03), Footprint.box((0.05, 0.0), (0.006, 0.006))),
                  PartInstance("battery_1", "battery", (0.0, 0.0, 0.02), Footprint.box((0.0, 0.0), (0.06, 0.04)))),
                 side="top")


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(CELL)


def teardown(pack: Pack, cell: Cell, **scripted: list[str | None]) -> RunResult:
    executor = KinematicExecutor(KinematicSettings(scripted={f"battery_1/{t}": s for t, s in scripted.items()}))
    executor.setup(cell)
    return Scheduler(pack, cell, executor).run(scene())


def tries(result: RunResult | TeardownResult, part: str) -> list[tuple[str, str]]:
    return [(i.template, i.outcome) for i in sorted(result.intervals, key=lambda i: i.start)
            if i.part == part and i.role.value == "operate"]


def test_a_snapped_tab_falls_back_on_the_card_and_the_battery_comes_out(tmp_path: Path, cell: Cell) -> None:
    pack = load_pack(write_pack(tmp_path, tabbed_pack(CHAIN)))
    result = teardown(pack, cell, pull_tab=["resistance_stop"])
    assert result.complete, result.summary()
    assert tries(result, "battery_1") == [("pull_tab", "resistance_stop"), ("card_lift", "success"),
                                          ("drop_battery", "success")]
    assert audit_run(pack, scene(), cell, result.intervals).passed
    assert fallbacks_used(pack, {"battery_1": "battery"}, result.intervals) == {"card_lift": 1}


def test_a_failing_fallback_falls_back_on_its_own_and_then_the_part_gives_up(tmp_path: Path, cell: Cell) -> None:
    pack = load_pack(write_pack(tmp_path, tabbed_pack(CHAIN)))
    result = teardown(pack, cell, pull_tab=["resistance_stop"], card_lift=["resistance_stop"])
    assert result.complete, result.summary()
    assert [t for t, _ in tries(result, "battery_1")] == ["pull_tab", "card_lift", "lever", "drop_battery"]
    assert fallbacks_used(pack, {"battery_1": "battery"}, result.intervals) == {"card_lift": 1, "lever": 1}
    assert audit_run(pack, scene(), cell, result.intervals).passed
    given_up = teardown(pack, cell, pull_tab=["resistance_stop"], card_lift=["resistance_stop"],
                        lever=["resistance_stop"])
    assert given_up.blocked == {"battery_1": "lever failed: resistance_stop on try 1 of 1"}  # as with no fallback


def test_a_reason_no_fallback_lists_blocks_the_part_as_before(tmp_path: Path, cell: Cell) -> None:
    pack = load_pack(write_pack(tmp_path, tabbed_pack(CHAIN)))
    result = teardown(pack, cell, pull_tab=["lost_suction"])  # a lost cup, not a snapped tab
    assert result.blocked == {"battery_1": "pull_tab failed: lost_suction on try 1 of 1"}
    assert tries(result, "battery_1") == [("pull_tab", "lost_suction")]


def test_a_label_s_fallbacks_take_the_place_of_its_template_s(tmp_path: Path, cell: Cell) -> None:
    data = tabbed_pack(CHAIN)
    data["labels"]["battery"]["fallbacks"] = {"pull_tab": [{"on": ["resistance_stop"], "use": "lever"}]}
    pack = load_pack(write_pack(tmp_path, data))
    result = teardown(pack, cell, pull_tab=["resistance_stop"])
    assert [t for t, _ in tries(result, "battery_1")] == ["pull_tab", "lever", "drop_battery"]
    assert audit_run(pack, scene(), cell, result.intervals).passed
    by_template = teardown(load_pack(write_pack(tmp_path, tabbed_pack(CHAIN), "plain.yaml")), cell,
                           pull_tab=["resistance_stop"])
    assert audit_run(pack, scene(), cell, by_template.intervals).violations[0].check == "fallback"  # not this label's


def test_the_audit_refuses_a_fallback_the_record_does_not_earn(tmp_path: Path, cell: Cell) -> None:
    pack = load_pack(write_pack(tmp_path, tabbed_pack(CHAIN)))
    intervals = teardown(pack, cell, pull_tab=["resistance_stop"], card_lift=["resistance_stop"]).intervals
    card = next(i for i in intervals if i.template == "card_lift")
    skipped = [i for i in intervals if i is not card]  # the lever after a pull tab that failed: card_lift skipped
    (violation,) = audit_run(pack, scene(), cell, skipped).violations
    assert violation.check == "fallback"
    assert "ran 'lever' after battery_1/pull_tab failed (resistance_stop), where label 'battery' asks for " \
           "'pull_tab' or 'card_lift' next" in violation.message
    back = [replace(i, template="pull_tab") if i.template == "lever" else i for i in intervals]
    (violation,) = audit_run(pack, scene(), cell, back).violations  # no way back to the chain's own action
    assert violation.check == "fallback" and "ran 'pull_tab' after battery_1/card_lift failed" in violation.message


def bad(tmp_path: Path, data: dict[str, Any]) -> tuple[str, int, str]:
    file = write_pack(tmp_path, data)
    (error,) = validate_pack_file(file).errors
    return error.path, error.line, error.message


def line_of(tmp_path: Path, text: str, after: int = 0) -> int:
    lines = (tmp_path / "pack.yaml").read_text().splitlines()
    return next(n for n, line in enumerate(lines, 1) if n > after and text in line)


def test_validate_refuses_an_unknown_fallback_where_it_is_named(tmp_path: Path) -> None:
    path, line, message = bad(tmp_path, tabbed_pack({"pull_tab": [{"on": ["resistance_stop"], "use": "card_lfit"}]}))
    assert (path, message) == ("templates.pull_tab.fallbacks[0].use",
                               "undeclared template 'card_lfit'; did you mean 'card_lift'?")
    assert line == line_of(tmp_path, '"card_lfit"')
    result = CliRunner().invoke(app, ["validate", str(tmp_path / "pack.yaml")])
    assert result.exit_code != 0 and f"pack.yaml:{line}:" in result.output


def test_validate_refuses_a_cycle_of_fallbacks(tmp_path: Path) -> None:
    cycle = {**CHAIN, "lever": [{"on": ["resistance_stop"], "use": "pull_tab"}]}
    path, line, message = bad(tmp_path, tabbed_pack(cycle))
    assert path == "templates.card_lift.fallbacks"
    assert message.startswith("the fallbacks form a cycle, so a failing part would be tried for ever: "
                              "card_lift -> lever -> pull_tab -> card_lift")
    assert line == line_of(tmp_path, '"fallbacks"', line_of(tmp_path, '"card_lift": {'))
    path, _, message = bad(tmp_path, tabbed_pack({"pull_tab": [{"on": ["slip"], "use": "pull_tab"}]}))
    assert path == "templates.pull_tab.fallbacks[0].use" and "falls back on itself" in message


def test_validate_refuses_a_reason_an_earlier_fallback_takes(tmp_path: Path) -> None:
    twice = {"pull_tab": [{"on": ["resistance_stop"], "use": "card_lift"},
                          {"on": ["lost_suction", "resistance_stop"], "use": "lever"}]}
    path, _, message = bad(tmp_path, tabbed_pack(twice))
    assert path == "templates.pull_tab.fallbacks[1].on[1]"
    assert "reason 'resistance_stop' is taken by fallbacks[0] already" in message


def test_validate_refuses_a_label_s_fallbacks_for_a_template_it_never_runs(tmp_path: Path) -> None:
    data = tabbed_pack(CHAIN)
    data["labels"]["screw"]["fallbacks"] = {"pull_tab": [{"on": ["slip"], "use": "lever"}]}
    path, line, message = bad(tmp_path, data)
    assert path == "labels.screw.fallbacks.pull_tab"
    assert message == ("label 'screw' never runs template 'pull_tab' (its actions and their fallbacks: drop_screw, "
                       "unscrew), so this list would never apply")
    assert line == line_of(tmp_path, '"pull_tab": [')
    del data["labels"]["screw"]["fallbacks"]
    data["labels"]["battery"]["fallbacks"] = {"lever": [{"on": ["slip"], "use": "pull_tab"}]}
    path, _, message = bad(tmp_path, data)  # the battery's chain: pull_tab -> card_lift -> lever -> pull_tab
    assert path == "labels.battery.fallbacks.lever" and message.startswith("the fallbacks form a cycle")


def test_a_fallback_in_a_format_2_pack_is_told_to_say_format_3(tmp_path: Path) -> None:
    _, line, message = bad(tmp_path, tabbed_pack({"pull_tab": CHAIN["pull_tab"]}, version=2))
    assert message == ("a template's 'fallbacks' is new in pack format 3; set 'egrap_pack: 3' "
                       "(a version 2 pack means the same as version 3)")
    assert line == line_of(tmp_path, '"fallbacks"')
    data = tabbed_pack({}, version=2)
    data["labels"]["battery"]["fallbacks"] = {"pull_tab": CHAIN["pull_tab"]}
    assert bad(tmp_path, data)[2].startswith("a label's 'fallbacks' is new in pack format 3")


def test_a_fallback_needs_its_capability_in_the_cell(tmp_path: Path, cell: Cell) -> None:
    data = tabbed_pack(CHAIN)
    data["templates"]["lever"]["capability"] = "gripper"
    found = check_pack_against_cell(load_pack(write_pack(tmp_path, data)), cell)
    wanted = (("templates", "card_lift", "fallbacks", 0, "use"), "fallback 'lever' of template 'card_lift' needs "
              "capability 'gripper', which no arm of cell 'test_cell' has")
    assert wanted in [(path, message.split(" (arms")[0]) for path, message in found]
    data["labels"]["battery"]["fallbacks"] = {"pull_tab": [{"on": ["slip"], "use": "lever"}]}
    found = check_pack_against_cell(load_pack(write_pack(tmp_path, data)), cell)
    assert ("labels", "battery", "fallbacks", "pull_tab", 0, "use") in [path for path, _ in found]


# -- the closed loop: journal, resume ------------------------------------------------------------
def glued_lid_hdd(tmp_path: Path) -> Pack:
    """The HDD pack made format 3, its lid's lift falling back on a slow peel and that on a pry."""
    folder = tmp_path / "hdd_fallbacks"
    text = hdd_in_format_3(folder)
    text = text.replace("    retry: {tries: 3, on: [lost_suction], offsets: [[0, 0, 0], [0.01, 0, 0]]}\n",
                        "    retry: {tries: 3, on: [lost_suction], offsets: [[0, 0, 0], [0.01, 0, 0]]}\n"
                        "    fallbacks: [{on: [resistance_stop], use: peel_lid}]\n", 1)
    text = text.replace("templates:\n", "templates:\n  peel_lid:\n    extends: lift_cover\n"
                        "    fallbacks: [{on: [resistance_stop], use: pry_lid}]\n"
                        "  pry_lid:\n    extends: lift_cover\n", 1)
    (folder / "pack.yaml").write_text(text)
    return load_pack(folder)


def session(pack: Pack, cell: Cell, run: Path, kill_at: int | None = None) -> TeardownResult | None:
    """One session of the lid's run into ``run`` (a resume where its journal is there), the lid's
    lift and its peel scripted to meet resistance; killed after journal line ``kill_at``."""
    state = read_journal(run / "journal.jsonl") if (run / "journal.jsonl").is_file() else None
    executor = KinematicExecutor(KinematicSettings(seed=1, scripted={"lid/lift_cover": ["resistance_stop"],
                                                                     "lid/peel_lid": ["resistance_stop"]}))
    executor.setup(cell)
    executor.load_device(pack, ground_truth_scene(load_device_model("samsung", pack), pack, cell).instances)
    run.mkdir(exist_ok=True)
    journal = Journal(run / "journal.jsonl", state.offset if state else 0.0, durable=False,
                      after_record=kill_after(kill_at) if kill_at else None).open()
    try:
        if state is None:
            journal.write("run", version=JOURNAL_VERSION, config={}, side="top")
        with executor:
            return run_teardown(pack, cell, executor, KinematicOracleScanner(executor), listener=journal,
                                resume=state)
    except RecordKill:
        return None
    finally:
        journal.close()


def lid_outcomes(run: Path) -> list[tuple[int, str, str]]:
    """(journal line, template, outcome) of every operation on the lid on record."""
    lines = (run / "journal.jsonl").read_text().splitlines()
    return [(n, r["interval"]["template"], r["interval"]["outcome"]) for n, r in enumerate(map(json.loads, lines), 1)
            if r["kind"] == "outcome" and r["part"] == "lid" and r["interval"]["role"] == "operate"]


def test_the_closed_loop_records_each_template_tried(tmp_path: Path, cell: Cell) -> None:
    pack = glued_lid_hdd(tmp_path)
    result = session(pack, cell, tmp_path / "run")
    assert result is not None and result.complete, result and result.run.summary()
    assert [(t, o) for _, t, o in lid_outcomes(tmp_path / "run")] == [
        ("lift_cover", "resistance_stop"), ("peel_lid", "resistance_stop"), ("pry_lid", "success"),
        ("drop_cover", "success")]
    assert result.audit.passed
    figures = summary(pack, list(cell.arms), result)
    assert figures["fallbacks"] == {"peel_lid": 1, "pry_lid": 1}
    assert "fallbacks       peel_lid x1, pry_lid x1" in summary_table(figures, simulated=True)


@pytest.mark.parametrize("cut_after", ["lift_cover", "peel_lid"])
def test_a_resume_keeps_the_fallback_chain_where_it_was(tmp_path: Path, cell: Cell, cut_after: str) -> None:
    pack = glued_lid_hdd(tmp_path)
    reference = tmp_path / "reference"
    session(pack, cell, reference)
    line = next(n for n, t, _ in lid_outcomes(reference) if t == cut_after)
    run = tmp_path / "run"
    assert session(pack, cell, run, kill_at=line) is None  # killed right after that failure's outcome
    result = session(pack, cell, run)
    assert result is not None and result.complete, result and result.run.summary()
    resumed = [t for n, t, _ in lid_outcomes(run) if n > line]
    assert resumed[0] == ("peel_lid" if cut_after == "lift_cover" else "pry_lid")  # neither restarted nor repeated
    assert resumed[-2:] == ["pry_lid", "drop_cover"] and "lift_cover" not in resumed
    assert result.audit.passed, result.audit.summary()
    assert audit_run(pack, result.seen, cell, result.intervals).passed


@pytest.mark.slow
def test_the_bench_counts_the_fallbacks_each_run_used(tmp_path: Path) -> None:
    glued_lid_hdd(tmp_path)
    spec = make_spec(str(tmp_path / "hdd_fallbacks"), ["seagate"], 3, 4, ["resistance_stop=0.3"], executor="kinematic")
    data = run_bench(spec, tmp_path / "out", workers=1)
    reports = {c: [json.loads(p.read_text()) for p in sorted((tmp_path / "out" / "runs").glob(f"*/{c}/report.json"))]
               for c in ("recovery", "no_recovery")}
    used: Counter[str] = Counter()
    for report in reports["recovery"]:
        used.update(report["fallbacks"])
    table = data["tables"]["fallbacks"]
    assert table["recovery"] == {"used": dict(used), "runs": 3,
                                 "runs_using": sum(1 for r in reports["recovery"] if r["fallbacks"])}
    assert used["peel_lid"] > 0  # the faults struck the lid's lift (seed 4)
    assert table["no_recovery"] == {"used": {}, "runs": 3, "runs_using": 0}  # recovery off: no fallback either
    markdown = (tmp_path / "out" / "bench.md").read_text()
    assert f"| recovery | {', '.join(f'{k} x{n}' for k, n in sorted(used.items()))} | " \
           f"{table['recovery']['runs_using']} of 3 |" in markdown


@pytest.mark.slow
def test_a_sim_vacuum_leak_is_what_the_lid_s_fallback_takes_over(tmp_path: Path) -> None:
    """The sim's own fault (``vacuum_leak``: the cup loses the lid, ``lost_suction``) is a reason a
    fallback is for: the lid's lift, picked again once where a re-scan sees it, then the peel."""
    folder = tmp_path / "hdd_sim_fallbacks"
    text = hdd_in_format_3(folder)
    text = text.replace("    retry: {tries: 3, on: [lost_suction], offsets: [[0, 0, 0], [0.01, 0, 0]]}\n",
                        "    fallbacks: [{on: [lost_suction, resistance_stop], use: peel_lid}]\n", 1)
    text = text.replace("templates:\n", "templates:\n  peel_lid:\n    extends: lift_cover\n", 1)
    (folder / "pack.yaml").write_text(text)
    run = tmp_path / "run"
    egrap("teardown", "--pack", str(folder), "--executor", "sim", "--scanner", "oracle", "--device", "samsung",
          "--seed", "2", "--fault", "vacuum_leak=0.9", "--run-dir", str(run), "--no-live")
    report = json.loads((run / "report.json").read_text())
    lid = [(i["template"], i["outcome"]) for i in json.loads((run / "timeline.json").read_text())["intervals"]
           if i["part"] == "lid" and i["role"] == "operate"]
    assert lid[:3] == [("lift_cover", "lost_suction"), ("lift_cover", "lost_suction"), ("peel_lid", lid[2][1])]
    assert report["fallbacks"]["peel_lid"] == 1
    assert report["audit"].startswith("passed")
