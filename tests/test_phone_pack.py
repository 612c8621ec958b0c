"""The third shipped pack, a glass-back smartphone (pack format 3): it validates against its cell,
its rule tests pass, and it comes apart on the kinematic executor and in the sim with the audit
passing: the SIM tray out of the frame's edge first, the back glass heated and cut within its
window and opened under an active hold, the battery unplugged before anything touches the board
and lifted only once its pull tabs are drawn; the sim's grasp and pull act on it as they should."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from engine.actions.factory import ActionFactory
from engine.cell.loader import load_cell
from engine.pack.loader import load_pack
from engine.records import FailureReason
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.testbed import SimWorld
from sim.world import SimSettings
from tests.conftest import REPO, egrap

PHONE = REPO / "device_packs" / "phone_6"
CELL = REPO / "device_packs" / "cells" / "phone_cell.yaml"
PHONE_WEIGHTS = PHONE / "detector" / "phone_centernet.pt"  # trained on the pack's labels (docs/phone.md)


def journal(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / "journal.jsonl").read_text().splitlines()]


def outcomes(folder: Path) -> list[dict[str, Any]]:
    return [r for r in journal(folder) if r.get("kind") == "outcome"]


def first_success(records: list[dict[str, Any]], action: str) -> dict[str, Any]:
    return next(r for r in records if r["action"] == action and r["success"])


def test_the_phone_validates_against_its_cell_and_its_rule_tests_pass() -> None:
    result = egrap("validate", str(PHONE), "--cell", str(CELL))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "valid (pack 'phone_6': 11 labels" in result.stdout and "checked against cell 'phone_cell'" in result.stdout
    result = egrap("test", str(PHONE))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "4 passed, 0 failed" in result.stdout


def check_phone_teardown(folder: Path, stdout: str) -> None:
    """What every complete phone teardown shows in its summary and its journal."""
    assert "result          complete" in stdout and "parts left      0 of 15" in stdout
    assert "time windows    1 of 1 kept" in stdout
    report = json.loads((folder / "report.json").read_text())
    assert report["verdict"]["passed"] and report["audit"].startswith("passed")
    done = [r for r in outcomes(folder) if r["success"]]
    order = [r["action"] for r in done]
    position = {action: order.index(action) for action in reversed(order)}
    assert position["sim_tray/drop_small_part"] < position["back_glass/heat_back_glass"]
    assert position["back_glass/heat_back_glass"] < position["back_glass/cut_back_glass"] \
        < position["back_glass/open_back_glass/hold"] < position["back_glass/open_back_glass"] \
        < position["back_glass/take_cover"]
    heat, cut = first_success(done, "back_glass/heat_back_glass"), first_success(done, "back_glass/cut_back_glass")
    assert cut["interval"]["start"] - heat["interval"]["end"] <= 40.0
    assert position["battery/pull_battery_tabs"] < position["battery/take_battery"]
    unplugged = position["battery_connector/drop_flex"]
    on_the_board = [a for a in order if a.split("/")[0] in ("mainboard", "display_connector", "camera_module")
                    or a.startswith("board_screw")]
    assert on_the_board and all(position[a] > unplugged for a in on_the_board if "/tool_change" not in a)
    assert not any("pry" in a for a in order)


def test_the_phone_comes_apart_on_the_kinematic_executor(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    result = egrap("teardown", "--pack", "phone_6", "--executor", "kinematic", "--scanner", "oracle", "--seed", "1",
                   "--run-dir", str(folder), "--no-live")
    assert result.returncode == 0, result.stdout + result.stderr
    check_phone_teardown(folder, result.stdout)


def test_the_plan_schedules_every_part_on_the_phone_cell() -> None:
    result = egrap("plan", "--pack", "phone_6", "--scene", "full_teardown", "--schedule")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "cell 'phone_cell'" in result.stdout and "outcome                   all 15 parts removed" in result.stdout


def _world_actions() -> tuple[Any, Any, Any, dict[str, Any]]:
    pack = load_pack("phone_6")
    cell = load_cell(CELL)
    model = load_device_model("glassback_6", pack)
    parts = {p.id: p for p in ground_truth_scene(model, pack, cell).instances}
    return pack, cell, model, parts


def test_in_the_sim_the_battery_resists_until_its_pull_tabs_are_drawn() -> None:
    pack, cell, model, parts = _world_actions()
    factory = ActionFactory(pack, cell.bins)
    battery = parts["battery"]
    with SimWorld(cell, model, seed=3, settings=SimSettings(coarse_error=0.0, render_frames=False)) as world:
        for part in ("back_glass", "battery_connector"):  # out of the way, as the run takes them
            world.put_in_bin(part, None)
        event = world.run("manipulation", factory.resolve(pack.templates["take_battery"], battery))
        assert event.reason is FailureReason.RESISTANCE_STOP and event.primitive == "lift"
        assert "held by adhesive under battery (30 N)" in event.detail
        assert world.run("manipulation", world.home_action("manipulation")).success
        event = world.run("manipulation", factory.resolve(pack.templates["pull_battery_tabs"], battery))
        assert event.success, event.detail
        assert not world.glue["battery"].holds(world.time) and world.location("battery") == "device"
        assert world.run("manipulation", world.home_action("manipulation")).success
        event = world.run("manipulation", factory.resolve(pack.templates["take_battery"], battery))
        assert event.success, event.detail
        assert world.location("battery") == "tool:manipulation"


def test_in_the_sim_a_grasped_connector_comes_off_with_the_pull_and_a_screwed_plate_stops_it() -> None:
    pack, cell, model, parts = _world_actions()
    factory = ActionFactory(pack, cell.bins)
    with SimWorld(cell, model, seed=3, settings=SimSettings(coarse_error=0.0, render_frames=False)) as world:
        world.put_in_bin("back_glass", None)
        connector = parts["battery_connector"]
        event = world.run("manipulation", factory.resolve(pack.templates["unplug_flex"], connector))
        assert event.success, event.detail
        assert world.location("battery_connector") == "tool:manipulation"
        assert world.run("manipulation", factory.resolve(pack.templates["drop_flex"], connector)).success
        assert world.location("battery_connector") == "bin:flex"
        event = world.run("manipulation", factory.resolve(pack.templates["unplug_flex"], parts["midframe"]))
        assert event.reason is FailureReason.RESISTANCE_STOP and event.primitive == "pull"
        assert "held by midframe_screw_" in event.detail and world.location("midframe") == "device"


@pytest.mark.slow  # a sim teardown
@pytest.mark.parametrize("seed", ["1", "9"])  # seed 9: a midframe screw the bit hides after its correction
def test_the_phone_comes_apart_in_the_sim(tmp_path: Path, seed: str) -> None:
    folder = tmp_path / "run"
    result = egrap("teardown", "--pack", "phone_6", "--scanner", "oracle", "--seed", seed,
                   "--run-dir", str(folder), "--no-live")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "executor sim" in result.stderr
    check_phone_teardown(folder, result.stdout)


@pytest.mark.slow  # renders a data set and runs the detector on it
def test_the_phones_trained_detector_finds_its_parts_on_views_it_never_saw(tmp_path: Path) -> None:
    """The weights shipped beside the pack (docs/phone.md: how they were trained), scored on views
    of a seed no training image came from."""
    from egrap.perception.backends import make_detector
    from egrap.perception.evaluate import evaluate

    views = tmp_path / "views"
    made = egrap("dataset", "--pack", "phone_6", "--cell", "phone_cell", "--devices", "glassback_6", "--seeds", "200",
                 "--augmented", "0", "--out", str(views))
    assert made.returncode == 0, made.stderr
    detector = make_detector("torch", weights=PHONE_WEIGHTS)
    assert set(detector.labels) == set(load_pack("phone_6").labels)
    scored = evaluate(detector, [views])["all"]
    assert scored.images == 34 and scored.map50 >= 0.88 and scored.precision >= 0.9 and scored.recall >= 0.9, scored
