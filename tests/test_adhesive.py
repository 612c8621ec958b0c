"""Heat and adhesive (pack format 3, device models): a glued lid resists its lift until it is heated
to its softening temperature and cut while still soft, on the kinematic executor and in the sim;
a heat step's parameters are checked where they are written, and a real cell needs a heater."""
from __future__ import annotations

import copy
import json
from pathlib import Path
from types import MappingProxyType
from typing import Any

import pytest

from engine.actions.factory import ActionFactory
from engine.cell.loader import check_pack_against_cell, load_cell
from engine.cell.model import Cell, HeaterIO, IOPoint
from engine.errors import InvalidInputError
from engine.pack.loader import load_pack, validate_pack_file
from engine.pack.model import Pack, Step, Template
from engine.pack.yaml_source import load_document
from engine.records import FailureReason
from executors.kinematic import KinematicExecutor
from executors.kinematic.device import Fastening
from executors.xarm.emulator import EmulatedCell
from sim.adhesive import Adhesive, GlueJoint
from sim.faults import SimFaults
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.testbed import SimWorld
from sim.world import SimSettings
from tests.conftest import REPO, egrap, next_outcome, write_pack
from tests.test_xarm_stops import action, set_up, until, with_controller

HDD = REPO / "device_packs" / "hdd_3_5"
GLUE = {"strength_n": 12, "softens_at_c": 80, "soft_for_s": 40, "heat_s": 15}
HEAT_LID = {"description": "Hot air on the lid's seam until its adhesive softens.", "capability": "screwdriver",
            "steps": [{"primitive": "approach", "offset": [0, 0, 0.03], "speed": 0.15},
                      {"primitive": "heat", "offset": [0, 0, 0.008], "seconds": 20, "temperature": 90},
                      {"primitive": "retract", "offset": [0, 0, 0.03], "speed": 0.1}]}
CUT_LID = {"description": "A blade along the softened seam.", "capability": "screwdriver",
           "within": {"after": "heat_lid", "seconds": 30},
           "steps": [{"primitive": "approach", "offset": [-0.06, 0.03, 0.008], "speed": 0.15},
                     {"primitive": "cut", "axis": [1, 0, 0], "length": 0.12, "force": 20},
                     {"primitive": "retract", "offset": [0.06, 0.03, 0.03], "speed": 0.1}]}


def glued_pack(heat: bool) -> dict[str, Any]:
    """The HDD pack in format 3 whose lid is glued: with ``heat`` its chain heats and cuts the
    lid's adhesive (the cut within 30 s of the heat) before the lift, without it the lift is first."""
    data = copy.deepcopy(load_document(HDD / "pack.yaml").data)
    data = {"egrap_pack": 3, **{k: v for k, v in data.items() if k != "egrap_pack"}, "name": "hdd_glued"}
    if heat:
        data["templates"] = {**data["templates"], **copy.deepcopy({"heat_lid": HEAT_LID, "cut_lid": CUT_LID})}
        data["labels"]["lid"]["actions"] = ["heat_lid", "cut_lid", "lift_cover", "drop_cover"]
    return data


def glued_model(glue: dict[str, Any] = GLUE) -> dict[str, Any]:
    """Samsung's drive with its lid glued to the case as well as screwed."""
    data = copy.deepcopy(load_document(HDD / "models" / "samsung.yaml").data)
    data = {"egrap_device_model": 1, **{k: v for k, v in data.items() if k != "egrap_device_model"},
            "name": "glued", "pack": "hdd_glued"}
    data["parts"]["lid"]["adhesive"] = glue
    return data


def pack_folder(tmp_path: Path, heat: bool) -> Path:
    folder = tmp_path / "hdd_glued"
    (folder / "models").mkdir(parents=True)
    write_pack(folder, glued_pack(heat))
    (folder / "models" / "glued.yaml").write_text(json.dumps(glued_model(), indent=1))
    return folder


def journal(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / "journal.jsonl").read_text().splitlines()]


def lid_outcomes(folder: Path) -> list[dict[str, Any]]:
    return [r for r in journal(folder) if r.get("kind") == "outcome" and str(r.get("action", "")).startswith("lid/")]


def test_a_glue_joint_lets_go_only_when_cut_soon_enough_after_a_hot_enough_heat() -> None:
    joint = GlueJoint(Adhesive(12, 80, 40, heat_s=15))
    assert not joint.cut(0.0, 5.0) and joint.holds(10.0)  # hard: the blade stalls
    assert not joint.heat(70, 30, 40.0) and not joint.heat(90, 10, 50.0)  # too cool, too short
    assert joint.heat(90, 20, 60.0) and joint.soft_at(100.0) and not joint.soft_at(100.5)
    assert not joint.cut(101.0, 110.0)  # set again: softness decays after soft_for_s
    assert joint.heat(90, 20, 200.0) and joint.cut(230.0, 242.0)
    assert joint.holds(241.0) and not joint.holds(242.0)
    tabs = GlueJoint(Adhesive(12, 80, 40, pull_tabs=True))
    assert tabs.pull_tabs(3.0) and not tabs.holds(3.0)
    assert not GlueJoint(Adhesive(12, 80, 40)).pull_tabs(3.0)  # no tabs: a pull meets the glue


def test_without_heat_the_glued_lid_resists_its_lift_on_the_kinematic_executor(tmp_path: Path) -> None:
    folder, run = pack_folder(tmp_path, heat=False), tmp_path / "run"
    result = egrap("teardown", "--pack", str(folder), "--device", "glued", "--executor", "kinematic", "--seed", "1",
                   "--run-dir", str(run), "--no-live")
    assert result.returncode != 0, result.stdout + result.stderr
    failures = [r for r in lid_outcomes(run) if not r["success"]]
    assert failures and all(r["reason"] == FailureReason.RESISTANCE_STOP.value for r in failures)
    assert "adhesive (12 N) still holds lid" in failures[0]["detail"]
    assert not any(r["success"] for r in lid_outcomes(run) if r["action"].startswith("lid/lift_cover"))


def test_heat_then_cut_in_the_window_frees_the_glued_lid_on_the_kinematic_executor(tmp_path: Path) -> None:
    folder, run = pack_folder(tmp_path, heat=True), tmp_path / "run"
    result = egrap("teardown", "--pack", str(folder), "--device", "glued", "--executor", "kinematic", "--seed", "1",
                   "--run-dir", str(run), "--no-live")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "result          complete" in result.stdout
    lid = {r["action"].split("/")[1]: r for r in lid_outcomes(run)}
    assert all(lid[t]["success"] for t in ("heat_lid", "cut_lid", "lift_cover", "drop_cover"))
    report = json.loads((run / "report.json").read_text())
    assert report["verdict"]["passed"] and report["audit"].startswith("passed")


def test_a_cut_after_the_softening_has_decayed_stalls_on_the_kinematic_executor(tmp_path: Path) -> None:
    pack_data = glued_pack(heat=True)
    pack_data["templates"]["cut_lid"] = {k: v for k, v in CUT_LID.items() if k != "within"}
    pack_data["templates"]["heat_lid"]["steps"][2]["dwell"] = 45.0  # the heater lingers, the glue sets again
    folder = pack_folder(tmp_path, heat=True)
    (folder / "pack.yaml").write_text(json.dumps(pack_data, indent=1))
    run = tmp_path / "run"
    result = egrap("teardown", "--pack", str(folder), "--device", "glued", "--executor", "kinematic", "--seed", "1",
                   "--run-dir", str(run), "--no-live")
    assert result.returncode != 0
    cut = next(r for r in lid_outcomes(run) if r["action"].startswith("lid/cut_lid"))
    assert not cut["success"] and cut["reason"] == FailureReason.RESISTANCE_STOP.value
    assert "at cut: the adhesive under lid is hard (soft until" in cut["detail"]


@pytest.mark.parametrize("tabs", [True, False])
def test_a_pull_draws_pull_tabs_out_and_frees_the_part_or_meets_the_glue(tmp_path: Path, tabs: bool) -> None:
    pack = load_pack(pack_folder(tmp_path, heat=True))
    data = glued_model({**GLUE, "pull_tabs": tabs})
    data["parts"] = {p: part for p, part in data["parts"].items() if not p.startswith("lid_screw")}
    (tmp_path / "tabs.yaml").write_text(json.dumps(data, indent=1))
    model = load_device_model(tmp_path / "tabs.yaml", pack)
    cell = load_cell()
    truth = ground_truth_scene(model, pack, cell).instances
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(pack, truth, Fastening.of_model(model))
    lid, arm = next(p for p in truth if p.id == "lid"), cell.arms["manipulation"]
    pull = Template("pull_tabs", "vacuum", (Step("pick", MappingProxyType({"vacuum": 40})), Step(
        "pull", MappingProxyType({"axis": [0, 0, 1], "travel": 0.01, "force": 10}))))
    factory = ActionFactory(pack, cell.bins)
    outcome = executor.execute(arm, factory.resolve(pull, lid), arm.home)
    assert outcome.success is tabs, outcome.detail
    if not tabs:
        assert outcome.reason is FailureReason.RESISTANCE_STOP and "adhesive (12 N) still holds lid" in outcome.detail
    lift = executor.execute(arm, factory.resolve(pack.templates["lift_cover"], lid), arm.home)
    assert lift.success is tabs


def test_a_model_refuses_glue_on_the_part_in_the_holder_where_it_is_written(tmp_path: Path) -> None:
    pack = load_pack(pack_folder(tmp_path, heat=True))
    data = glued_model()
    data["parts"]["case"]["adhesive"] = GLUE
    file = tmp_path / "bad.yaml"
    file.write_text(json.dumps(data, indent=1))
    with pytest.raises(InvalidInputError) as caught:
        load_device_model(file, pack)
    [problem] = caught.value.problems
    assert problem.path == "parts.case.adhesive" and "has no host (it sits in the holder)" in problem.message
    assert file.read_text().splitlines()[problem.line - 1].strip().startswith('"adhesive"')


@pytest.mark.parametrize("change, where, key, message", [
    ({"temperature": 500}, "templates.heat_lid.steps[1].temperature", '"temperature"', "must be at most 300; got 500"),
    ({"seconds": 0}, "templates.heat_lid.steps[1].seconds", '"seconds"', "must be greater than 0; got 0"),
    ({"temperature": None}, "templates.heat_lid.steps[1]", "{", "missing required key 'temperature'"),
])
def test_validate_refuses_a_bad_heat_parameter_where_it_is_written(tmp_path: Path, change: dict[str, Any],
                                                                   where: str, key: str, message: str) -> None:
    data = glued_pack(heat=True)
    step = data["templates"]["heat_lid"]["steps"][1]
    step.update(change)
    data["templates"]["heat_lid"]["steps"][1] = {k: v for k, v in step.items() if v is not None}
    file = tmp_path / "pack.yaml"
    file.write_text(json.dumps(data, indent=1))
    problems = validate_pack_file(file).problems
    assert [(p.path, p.message) for p in problems] == [(where, message)]
    assert file.read_text().splitlines()[problems[0].line - 1].strip().startswith(key)


def test_heat_and_cut_need_pack_format_3(tmp_path: Path) -> None:
    data = {**glued_pack(heat=True), "egrap_pack": 2}
    del data["templates"]["cut_lid"]["within"]
    file = tmp_path / "pack.yaml"
    file.write_text(json.dumps(data, indent=1))
    problems = {p.path: p.message for p in validate_pack_file(file).problems}
    assert sorted(problems) == ["templates.cut_lid.steps[1].primitive", "templates.heat_lid.steps[1].primitive"]
    assert problems["templates.heat_lid.steps[1].primitive"].startswith("the 'heat' step is new in pack format 3; "
                                                                        "set 'egrap_pack: 3'")


def test_a_real_cell_without_a_heater_is_refused_for_a_pack_that_heats(tmp_path: Path) -> None:
    folder = pack_folder(tmp_path, heat=True)
    pack = load_pack(folder)
    cell_data = copy.deepcopy(load_document(REPO / "device_packs" / "cells" / "xarm_example.yaml").data)
    found = check_pack_against_cell(pack, load_cell(REPO / "device_packs" / "cells" / "xarm_example.yaml"))
    assert [p for p, _ in found] == [("templates", "heat_lid", "steps", 1, "primitive")]
    assert "no arm with 'screwdriver'" in found[0][1] and "has a heater wired" in found[0][1]
    io = cell_data["arms"]["tooling"]["controller"]["io"]
    io["heater"] = {"output": {"bus": "controller", "ionum": 3}, "max_temperature": 60}
    (tmp_path / "heated.yaml").write_text(json.dumps(cell_data, indent=1))
    found = check_pack_against_cell(pack, load_cell(tmp_path / "heated.yaml"))
    assert [p for p, _ in found] == [("templates", "heat_lid", "steps", 1, "temperature")]
    assert "reaches 60 °C; heat to at most 60 °C" in found[0][1]
    assert check_pack_against_cell(pack, load_cell()) == []  # a simulated cell heats without wiring


def _sim_pack(tmp_path: Path) -> Pack:
    return load_pack(pack_folder(tmp_path, heat=True))


def test_in_the_sim_the_glued_lid_resists_until_heated_and_cut(tmp_path: Path) -> None:
    pack = _sim_pack(tmp_path)
    cell = load_cell()
    model = load_device_model(tmp_path / "hdd_glued" / "models" / "glued.yaml", pack)
    lid = next(p for p in ground_truth_scene(model, pack, cell).instances if p.id == "lid")
    factory = ActionFactory(pack, cell.bins)
    settings = SimSettings(coarse_error=0.0, render_frames=False)
    with SimWorld(cell, model, seed=5, faults=SimFaults.parse(["missing_screw=1"]), settings=settings) as world:
        lift = factory.resolve(pack.templates["lift_cover"], lid)  # no screws: only the glue holds the lid
        event = world.run("manipulation", lift)
        assert event.reason is FailureReason.RESISTANCE_STOP and event.primitive == "lift"
        assert "held by adhesive under lid (12 N)" in event.detail and world.location("lid") == "device"
        assert world.run("manipulation", world.home_action("manipulation")).success  # out of the blade's way
        cut = factory.resolve(pack.templates["cut_lid"], lid)
        event = world.run("tooling", cut)
        assert event.reason is FailureReason.RESISTANCE_STOP and event.primitive == "cut"
        assert "the adhesive is hard (never heated" in event.detail
        assert world.run("tooling", factory.resolve(pack.templates["heat_lid"], lid)).success
        assert world.glue["lid"].soft_at(world.time)
        event = world.run("tooling", factory.resolve(pack.templates["cut_lid"], lid))
        assert event.success, event.detail
        assert not world.glue["lid"].holds(world.time)
        assert world.run("tooling", world.home_action("tooling")).success
        event = world.run("manipulation", factory.resolve(pack.templates["lift_cover"], lid))
        assert event.success, event.detail
        assert world.location("lid") == "tool:manipulation"


@pytest.mark.slow  # through the real SDK against the emulator
def test_on_the_xarm_a_heat_is_the_heater_output_on_for_its_seconds_and_a_stop_switches_it_off(
        emulated_cell: tuple[Cell, EmulatedCell], minimal_pack: Pack) -> None:
    cell, emulated = emulated_cell
    heated = with_controller(cell, "tooling", heater=HeaterIO(IOPoint("tool", 2), 150.0))
    executor = set_up(heated, minimal_pack)
    heater = emulated.arms["tooling"].controller.tooling.outputs
    try:
        executor.start(heated.arms["tooling"], action("heat", "screwdriver", {"seconds": 0.4, "temperature": 90}),
                       heated.arms["tooling"].home)
        assert until(lambda: heater.get(("tool", 2)) == 1)
        outcome = next_outcome(executor, 10)
        assert outcome.success, outcome.detail
        assert until(lambda: heater[("tool", 2)] == 0)  # the off write waits in the queue behind the pause
        executor.start(heated.arms["tooling"], action("heat", "screwdriver", {"seconds": 5, "temperature": 90}),
                       heated.arms["tooling"].home)
        assert until(lambda: heater.get(("tool", 2)) == 1)
        executor.stop_all("test: a stop while heating")
        assert heater[("tool", 2)] == 0  # sent past the queue (sync=False): off at once
        assert next_outcome(executor, 5).reason is FailureReason.STOPPED
    finally:
        executor.shutdown()
