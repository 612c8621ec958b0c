"""``egrap plan --schedule`` with its timeline and Gantt chart, as a user runs it, on the test drive."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml

from engine.scheduling.pilot import MAX_PARTS
from tests.conftest import DRIVE_SCENES, egrap

DRIVE = ("--pack", "tests/data/drive")


@pytest.mark.slow
def test_schedule_prints_the_quality_table_and_writes_its_files(tmp_path: Path) -> None:
    gantt, timeline = tmp_path / "gantt.png", tmp_path / "timeline.json"
    result = egrap("plan", *DRIVE, "--scene", "full_teardown", "--schedule", "--rollouts", "400",
                   "--gantt", str(gantt), "--timeline", str(timeline))
    assert result.returncode == 0, result.stderr
    table = result.stdout.split("Schedule (simulated by the 'kinematic' executor on cell 'paper_testbed'):")[1]
    for row in ("makespan", "tooling busy / idle", "manipulation busy / idle", "critical path",
                "lower bound", "makespan / bound", "single-arm baseline", "speed-up"):
        assert f"  {row}" in table
    parts = len(yaml.safe_load((DRIVE_SCENES / "full_teardown.yaml").read_text())["instances"])
    assert re.search(rf"\n  outcome +all {parts} parts removed\n", table)
    assert re.search(r"\n  order +planned by \d+ rollouts \(a beam of 2\) on the motion model in \d+\.\d s "
                     r"\(there, simulated: \d+\.\d s unplanned, \d+\.\d s planned\)\n", table)  # 30 parts: 2
    assert gantt.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    saved = json.loads(timeline.read_text())
    assert saved["meta"]["simulated"] is True and saved["meta"]["complete"] is True
    arms = {i["arm"] for i in saved["intervals"]}
    assert arms == {"tooling", "manipulation"}
    assert {"arm", "action", "part", "start", "end", "outcome"} <= set(saved["intervals"][0])


@pytest.mark.slow
def test_faults_reach_the_timeline_and_a_blocked_part_fails_the_command(tmp_path: Path) -> None:
    timeline = tmp_path / "timeline.json"
    result = egrap("plan", *DRIVE, "--scene", "l1_lid", "--timeline", str(timeline),
                   "--fault", "failed_engagement=1.0")
    assert result.returncode == 1
    saved = json.loads(timeline.read_text())
    assert saved["meta"]["complete"] is False
    # every screw fails (rate 1.0); the drive's unscrew allows 4 tries, and the lid waits on its screws
    assert saved["meta"]["blocked"]["screw_1"] == "unscrew failed: failed_engagement on try 4 of 4"
    assert saved["meta"]["waiting"]["lid"].startswith("waits for screw_1")


def test_bad_fault_options_are_usage_errors() -> None:
    unknown = egrap("plan", *DRIVE, "--scene", "l1_lid", "--schedule", "--fault", "slipp=0.1")
    assert unknown.returncode == 2
    assert "unknown fault 'slipp'; did you mean 'slip'?" in unknown.stderr
    out_of_range = egrap("plan", *DRIVE, "--scene", "l1_lid", "--schedule", "--fault", "slip=2")
    assert out_of_range.returncode == 2 and "between 0 and 1" in out_of_range.stderr
    no_such = egrap("plan", *DRIVE, "--scene", "l1_lid", "--schedule", "--executor", "kinematc")
    assert no_such.returncode == 2 and "no executor 'kinematc'; did you mean 'kinematic'?" in no_such.stderr
    assert unknown.stdout == out_of_range.stdout == no_such.stdout == ""  # refused before the plan


def test_executors_command_lists_the_kinematic_executor() -> None:
    result = egrap("executors")
    assert result.returncode == 0
    rows = {line.split()[0]: line.split()[1:] for line in result.stdout.splitlines()}
    assert rows["kinematic"][0] == "built-in" and "primitives:" in rows["kinematic"]


def test_json_output_carries_the_schedule_too() -> None:
    result = egrap("plan", *DRIVE, "--scene", "l1_lid", "--schedule", "--json")
    assert result.returncode == 0
    schedule = json.loads(result.stdout)["schedule"]
    assert schedule["simulated"] is True and schedule["complete"] is True
    assert 0 < schedule["lower_bound_s"] <= schedule["makespan_s"]


@pytest.mark.slow
def test_rollouts_plan_the_order_within_their_budget_and_need_a_schedule() -> None:
    unplanned = json.loads(egrap("plan", *DRIVE, "--scene", "l2_internals", "--schedule", "--json").stdout)["schedule"]
    assert unplanned["order"] is None and unplanned["complete"] is True  # no rollouts by default
    result = egrap("plan", *DRIVE, "--scene", "l2_internals", "--schedule", "--json", "--rollouts", "400")
    assert result.returncode == 0
    planned = json.loads(result.stdout)["schedule"]
    assert planned["order"]["rollouts"] <= planned["order"]["budget"] == 400
    assert "planning the order: 40 of at most 400 rollouts" in result.stderr  # progress, on stderr
    assert planned["order"]["model_planned_s"] == pytest.approx(planned["makespan_s"], abs=1e-3)  # the model
    assert planned["order"]["model_unplanned_s"] == pytest.approx(unplanned["makespan_s"], abs=1e-3)
    assert unplanned["makespan_s"] > planned["makespan_s"]
    again = json.loads(egrap("plan", *DRIVE, "--scene", "l2_internals", "--schedule", "--json", "--rollouts",
                             "400").stdout)["schedule"]
    assert again["order"]["rollouts"] == planned["order"]["rollouts"]  # counted in rollouts: the same plan
    assert again["makespan_s"] == planned["makespan_s"]
    alone = egrap("plan", *DRIVE, "--scene", "l2_internals", "--rollouts", "10")
    assert alone.returncode == 2 and "--rollouts only applies to a scheduled run" in alone.stderr


def test_a_scene_over_the_rollout_part_limit_is_scheduled_unplanned_and_says_why(tmp_path: Path) -> None:
    grid = [(-0.07 + 0.01 * (k % 15), -0.045 + 0.01 * (k // 15)) for k in range(MAX_PARTS)]  # lid + these: one over
    screws = [{"id": f"screw_{k + 1}", "label": "screw", "position": [x, y, 0.027],
               "footprint": {"extent": [0.006, 0.006]}} for k, (x, y) in enumerate(grid)]
    lid = {"id": "lid", "label": "lid", "position": [0.0, 0.0, 0.026], "footprint": {"extent": [0.16, 0.11]}}
    scene = tmp_path / "many_screws.yaml"
    scene.write_text(yaml.safe_dump({"egrap_scene": 1, "pack": "test_drive", "side": "top",
                                     "instances": [lid, *screws]}))
    result = egrap("plan", *DRIVE, "--scene", str(scene), "--schedule", "--rollouts", "400")
    assert result.returncode == 0, result.stderr
    assert re.search(rf"\n  order +not planned: the scene has more than {MAX_PARTS} parts \(each rollout runs it "
                     r"whole\)\n", result.stdout)


def test_the_gantt_file_keeps_the_name_it_was_given(tmp_path: Path) -> None:
    chart = tmp_path / "chart"
    result = egrap("plan", *DRIVE, "--scene", "l3_bottom", "--gantt", str(chart))
    assert result.returncode == 0 and chart.read_bytes()[:4] == b"\x89PNG"
