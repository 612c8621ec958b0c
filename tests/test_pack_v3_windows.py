"""Pack format 3 time windows: a windowed action follows its opening action in time on the
kinematic executor, the audit catches a window broken, and validation refuses one that cannot be met."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from egrap.cli import app
from engine.audit.checks import audit_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.geometry import Footprint
from engine.pack.loader import load_pack, validate_pack_file
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.model import PartInstance, Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor, KinematicSettings
from tests.conftest import CELL, egrap, hdd_in_format_3, write_pack

WINDOW = 5.0  # s from the end of the heat to the start of the cut

SCREW_STEPS = [{"primitive": "approach", "offset": [0, 0, 0.02]}, {"primitive": "seat", "depth": 0.0015, "force": 6.0},
               {"primitive": "rotate", "direction": "loosen", "duration": 3.0, "torque": 0.35},
               {"primitive": "retract", "offset": [0, 0, 0.03]}]


def glued_pack(within: dict[str, Any] | None, version: int = 3, press_dwell: float = 0.0) -> dict[str, Any]:
    """A small pack: a glued cover heated by the screwdriver arm (its heater) and cut free by the
    vacuum arm, ``within`` on the cut; a screw holds the cover and a slow block down (the block's
    20 s dwell: unrelated work for the vacuum arm that would break the window when both come free)."""
    cut: dict[str, Any] = {"capability": "vacuum", "steps": [
        {"primitive": "approach", "offset": [0, 0, 0.03]}, {"primitive": "pick", "vacuum": 40, "dwell": 0.5},
        {"primitive": "lift", "height": 0.03, "max_resistance": 20}]}
    if within is not None:
        cut["within"] = within
    return {
        "egrap_pack": version, "name": "glued", "categories": {"fastener": "screws", "cover": "covers"},
        "bins": {"screws": "screws", "covers": "covers"},
        "layers": [{"name": "L1", "side": "top"}],
        "labels": {
            "screw": {"category": "fastener", "priority": 1, "layer": "L1", "actions": ["unscrew", "drop_screw"]},
            "block": {"category": "cover", "priority": 3, "layer": "L1", "actions": ["slow_lift", "drop_cover"]},
            "glued_cover": {"category": "cover", "priority": 2, "layer": "L1",
                            "actions": ["heat", "press", "cut", "drop_cover"]},
        },
        "rules": [
            {"name": "screw_holds_cover", "kind": "precedence", "before": {"label": "screw"},
             "after": {"label": "glued_cover"}, "relation": {"type": "all"}},
            {"name": "screw_holds_block", "kind": "precedence", "before": {"label": "screw"},
             "after": {"label": "block"}, "relation": {"type": "all"}},
        ],
        "tie_breaks": ["priority", "short_move"],
        "templates": {
            "unscrew": {"capability": "screwdriver", "steps": SCREW_STEPS},
            "drop_screw": {"capability": "screwdriver", "steps": [{"primitive": "place", "bin": "screws"},
                                                                  {"primitive": "release"}]},
            "heat": {"capability": "screwdriver", "steps": [{"primitive": "approach", "offset": [0, 0, 0.01],
                                                             "dwell": 2.0}]},
            "press": {"capability": "screwdriver", "steps": [{"primitive": "approach", "offset": [0, 0, 0.012],
                                                              "dwell": press_dwell}]},
            "cut": cut,
            "slow_lift": {"capability": "vacuum", "steps": [
                {"primitive": "approach", "offset": [0, 0, 0.03]}, {"primitive": "pick", "vacuum": 40, "dwell": 20.0},
                {"primitive": "lift", "height": 0.03, "max_resistance": 20}]},
            "drop_cover": {"capability": "vacuum", "steps": [{"primitive": "place", "bin": "covers"},
                                                             {"primitive": "release"}]},
        },
    }


def scene(pack: Pack) -> Scene:
    def part(part_id: str, label: str, at: tuple[float, float, float], extent: float) -> PartInstance:
        return PartInstance(part_id, label, at, Footprint.box(at[:2], (extent, extent)))

    return Scene((part("screw_1", "screw", (0.05, 0.0, 0.03), 0.006),
                  part("block_1", "block", (0.05, 0.2, 0.03), 0.03),
                  part("cover_1", "glued_cover", (0.0, 0.0, 0.026), 0.12)), side="top")


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(CELL)


def teardown(pack: Pack, cell: Cell) -> RunResult:
    executor = KinematicExecutor(KinematicSettings())
    executor.setup(cell)
    return Scheduler(pack, cell, executor).run(scene(pack))


def gap(result: RunResult) -> float:
    """Seconds from the end of the cover's heat to the start of its cut."""
    by_template = {i.template: i for i in result.intervals if i.part == "cover_1"}
    return by_template["cut"].start - by_template["heat"].end


def test_the_scheduler_keeps_the_window_where_unrelated_work_would_break_it(tmp_path: Path, cell: Cell) -> None:
    free = load_pack(write_pack(tmp_path, glued_pack(None), "free.yaml"))
    kept = load_pack(write_pack(tmp_path, glued_pack({"after": "heat", "seconds": WINDOW})))
    unkept = teardown(free, cell)
    assert unkept.complete and gap(unkept) > WINDOW  # the vacuum arm's slow block comes in between
    result = teardown(kept, cell)
    assert result.complete, result.summary()
    assert 0 <= gap(result) <= WINDOW
    assert audit_run(kept, scene(kept), cell, result.intervals).passed
    block = next(i for i in result.intervals if i.template == "slow_lift")
    cut = next(i for i in result.intervals if i.template == "cut")
    assert block.start >= cut.end or block.end <= next(i for i in result.intervals if i.template == "heat").start


def test_egrap_plan_schedules_and_audits_the_window(tmp_path: Path) -> None:
    pack = write_pack(tmp_path, glued_pack({"after": "heat", "seconds": WINDOW}))
    scene_file = tmp_path / "scene.yaml"
    scene_file.write_text("egrap_scene: 1\npack: glued\nside: top\ninstances:\n" + "".join(
        f"  - {{id: {p.id}, label: {p.label}, position: {list(p.position)}, footprint: {{extent: "
        f"[{p.footprint.bbox[2] - p.footprint.bbox[0]:.3f}, {p.footprint.bbox[3] - p.footprint.bbox[1]:.3f}]}}}}\n"
        for p in scene(load_pack(pack)).instances))
    timeline = tmp_path / "timeline.json"
    result = CliRunner().invoke(app, ["plan", "--pack", str(pack), "--scene", str(scene_file), "--cell", str(CELL),
                                      "--schedule", "--timeline", str(timeline)])
    assert result.exit_code == 0, result.output
    intervals = {i["template"]: i for i in json.loads(timeline.read_text())["intervals"] if i["part"] == "cover_1"}
    assert 0 <= intervals["cut"]["start"] - intervals["heat"]["end"] <= WINDOW


def test_the_audit_catches_a_broken_window(tmp_path: Path, cell: Cell) -> None:
    kept = load_pack(write_pack(tmp_path, glued_pack({"after": "heat", "seconds": WINDOW})))
    result = teardown(kept, cell)
    late = WINDOW + 1.0 - gap(result)  # the cut (and all after it on its arm) started that much later
    cut_arm = next(i.arm for i in result.intervals if i.template == "cut")
    cut_at = next(i.start for i in result.intervals if i.template == "cut")
    shifted = [replace(i, start=i.start + late, end=i.end + late) if i.arm == cut_arm and i.start >= cut_at else i
               for i in result.intervals]
    report = audit_run(kept, scene(kept), cell, shifted)
    windows = [v for v in report.violations if v.check == "time_window"]
    assert len(windows) == 1 and windows[0].rule == "cut"
    assert f"starts {WINDOW + 1.0:.2f} s after" in windows[0].message
    unkept = teardown(load_pack(write_pack(tmp_path, glued_pack(None), "free.yaml")), cell)
    assert [v.check for v in audit_run(kept, scene(kept), cell, unkept.intervals).violations] == ["time_window"]


def test_validate_refuses_a_window_the_actions_in_between_cannot_meet(tmp_path: Path) -> None:
    file = write_pack(tmp_path, glued_pack({"after": "heat", "seconds": WINDOW}, press_dwell=WINDOW + 2))
    result = CliRunner().invoke(app, ["validate", str(file)])
    assert result.exit_code != 0
    line = next(n for n, text in enumerate(file.read_text().splitlines(), 1) if '"seconds"' in text)
    assert f"{file.name}:{line}:" in result.output
    assert "the window of 5 s from 'heat' to 'cut' cannot be met on label 'glued_cover': press in between " \
           "take at least 7 s" in result.output


def test_a_window_needs_its_opening_action_earlier_in_the_chain(tmp_path: Path) -> None:
    file = write_pack(tmp_path, glued_pack({"after": "drop_cover", "seconds": WINDOW}))
    (error,) = validate_pack_file(file).errors
    assert "label 'glued_cover' runs no 'drop_cover' before it" in error.message
    assert error.path == "labels.glued_cover.actions[2]"


def test_a_window_in_a_format_2_pack_is_told_to_say_format_3(tmp_path: Path) -> None:
    file = write_pack(tmp_path, glued_pack({"after": "heat", "seconds": WINDOW}, version=2))
    (error,) = validate_pack_file(file).errors
    assert error.message == ("a template's 'within' is new in pack format 3; set 'egrap_pack: 3' "
                             "(a version 2 pack means the same as version 3)")
    assert error.line == next(n for n, t in enumerate(file.read_text().splitlines(), 1) if '"within"' in t)
    assert load_pack(write_pack(tmp_path, glued_pack(None, version=2), "v2.yaml")).templates["cut"].within is None


def test_an_arm_kept_for_a_window_that_never_opens_goes_back_to_work(tmp_path: Path, cell: Cell) -> None:
    data = glued_pack({"after": "heat", "seconds": WINDOW})
    data["labels"]["screw"]["priority"] = 5  # the screw comes out after the heat is tried
    data["rules"][0]["relation"] = {"type": "nearest", "max_distance": 0.001}  # so nothing waits for it
    data["templates"]["heat"]["steps"].append({"primitive": "lift", "height": 0.01, "max_resistance": 5})
    pack = load_pack(write_pack(tmp_path, data))
    result = teardown(pack, cell)
    (heat,) = [i for i in result.intervals if i.template == "heat"]
    assert heat.outcome == "resistance_stop"  # the screw still holds the cover: the window never opens
    assert "cover_1" in result.blocked
    assert "block_1" in result.removed  # the vacuum arm, kept for the cover's cut, went back to work


def test_a_window_on_a_held_action_is_refused(tmp_path: Path) -> None:
    data = glued_pack({"after": "heat", "seconds": WINDOW})
    data["templates"]["cut"]["hold"] = {"capability": "screwdriver"}
    (error,) = validate_pack_file(write_pack(tmp_path, data)).errors
    assert error.path == "templates.cut.within"
    assert "a held action needs two arms free together when its window closes" in error.message



@pytest.mark.parametrize("held", ["heat", "press"])
def test_a_window_with_a_hold_before_it(tmp_path: Path, cell: Cell, held: str) -> None:
    """The vacuum arm holds the heat (then it is the holder that is kept for the cut) or the press in
    between (then the arm kept for the cut holds for its own part's work)."""
    data = glued_pack({"after": "heat", "seconds": WINDOW})
    data["templates"][held]["hold"] = {"capability": "vacuum", "offset": [0.0, 0.1, 0.0]}
    pack = load_pack(write_pack(tmp_path, data))
    result = teardown(pack, cell)
    assert result.complete, result.summary()
    assert any(i.part == "cover_1" and i.role.is_hold and i.held_template == held for i in result.intervals)
    assert 0 <= gap(result) <= WINDOW
    assert audit_run(pack, scene(pack), cell, result.intervals).passed


def back_and_cover(within: dict[str, Any] | None) -> dict[str, Any]:
    """The glued pack with the heat on a back plate that comes off first (a rule puts it before the
    cover) and the cover's cut, its first action, within ``within`` of the back's heat: a window a
    related part opens."""
    data = glued_pack(None)
    data["labels"]["back"] = {"category": "cover", "priority": 2, "layer": "L1", "actions": ["heat", "take_back"]}
    data["labels"]["glued_cover"]["actions"] = ["cut", "drop_cover"]
    data["rules"] += [{"name": "screw_holds_back", "kind": "precedence", "before": {"label": "screw"},
                       "after": {"label": "back"}, "relation": {"type": "all"}},
                      {"name": "back_over_cover", "kind": "access", "before": {"label": "back"},
                       "after": {"label": "glued_cover"}, "relation": {"type": "all"}}]
    data["templates"]["take_back"] = {"capability": "vacuum", "steps": [
        *data["templates"]["cut"]["steps"], {"primitive": "place", "bin": "covers"}, {"primitive": "release"}]}
    del data["templates"]["press"]
    if within is not None:
        data["templates"]["cut"]["within"] = within
    return data


def back_scene(pack: Pack) -> Scene:
    back = PartInstance("back_1", "back", (0.0, 0.0, 0.03), Footprint.box((0.0, 0.0), (0.12, 0.12)))
    return Scene((*scene(pack).instances, back), side="top")


def test_a_related_part_opens_the_window_and_an_arm_is_kept_for_it(tmp_path: Path, cell: Cell) -> None:
    windowed = {"after": "heat", "seconds": 10.0}
    pack = load_pack(write_pack(tmp_path, back_and_cover(windowed)))
    free = load_pack(write_pack(tmp_path, back_and_cover(None), "free.yaml"))
    runs = {}
    for name, which in (("kept", pack), ("free", free)):
        executor = KinematicExecutor(KinematicSettings())
        executor.setup(cell)
        runs[name] = Scheduler(which, cell, executor).run(back_scene(which))
        assert runs[name].complete, runs[name].summary()

    def related_gap(result: RunResult) -> float:
        heat = next(i for i in result.intervals if i.template == "heat")
        return next(i for i in result.intervals if i.template == "cut").start - heat.end

    assert related_gap(runs["free"]) > 10.0  # the vacuum arm's slow block comes in between
    assert related_gap(runs["kept"]) <= 10.0  # kept: it took the back off, then cut the cover
    kept = audit_run(pack, back_scene(pack), cell, runs["kept"].intervals)
    assert kept.passed
    assert [(w.part, w.opener, w.kept) for w in kept.windows] == [("cover_1", "back_1", True)]
    assert kept.windows[0].waited == pytest.approx(related_gap(runs["kept"]))
    broken = audit_run(pack, back_scene(pack), cell, runs["free"].intervals).violations
    assert [(v.check, v.rule) for v in broken] == [("time_window", "cut")]
    assert "cover_1/cut on cover_1 starts" in broken[0].message and "back_1/heat" in broken[0].format()


def test_a_related_window_counts_the_rest_of_the_openers_chain(tmp_path: Path) -> None:
    data = back_and_cover({"after": "heat", "seconds": 3.0})
    data["templates"]["take_back"]["steps"][1]["dwell"] = 4.0  # the back's pick, after its heat
    (error,) = validate_pack_file(write_pack(tmp_path, data)).errors
    assert "the window of 3 s from 'heat' to 'cut' cannot be met on label 'glued_cover': take_back in " \
           "between take at least 4 s" in error.message


@pytest.mark.slow
def test_a_glued_lid_through_the_closed_loop_on_the_kinematic_executor(tmp_path: Path) -> None:
    """The HDD pack made format 3: the lid's glue heated by the screwdriver arm and the lid lifted
    within 10 s, through ``egrap teardown`` (scans, journal, audit) on the kinematic executor."""
    pack_dir = tmp_path / "hdd_glued"
    text = hdd_in_format_3(pack_dir)
    text = text.replace("    actions: [lift_cover, drop_cover]", "    actions: [heat_lid, lift_glued_lid, drop_cover]")
    text = text.replace("templates:\n", "templates:\n  heat_lid:\n    capability: screwdriver\n    steps:\n"
                        "      - {primitive: approach, offset: [0, 0, 0.01], dwell: 3.0}\n"
                        "      - {primitive: retract, offset: [0, 0, 0.05]}\n  lift_glued_lid:\n"
                        "    extends: lift_cover\n    within: {after: heat_lid, seconds: 10}\n", 1)
    (pack_dir / "pack.yaml").write_text(text)
    run = tmp_path / "run"
    result = egrap("teardown", "--pack", str(pack_dir), "--executor", "kinematic", "--scanner", "oracle",
                   "--device", "samsung", "--seed", "1", "--run-dir", str(run), "--no-live")
    assert result.returncode == 0, result.stderr
    report = json.loads((run / "report.json").read_text())
    assert report["audit"].startswith("passed")
    lid = {i["template"]: i for i in json.loads((run / "timeline.json").read_text())["intervals"] if i["part"] == "lid"}
    waited = lid["lift_glued_lid"]["start"] - lid["heat_lid"]["end"]
    assert 0 <= waited <= 10
    assert report["time_windows"] == [{"part": "lid", "template": "lift_glued_lid", "after": "heat_lid",
                                       "opener": "lid", "window_s": 10.0, "waited_s": round(waited, 3), "kept": True}]
    assert f"time windows    1 of 1 kept, longest wait {waited:.1f} s" in result.stdout
