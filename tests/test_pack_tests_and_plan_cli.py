"""``egrap test`` and ``egrap plan`` as a user runs them.

The shipped pack's own tests must pass; every other check runs on the test drive (tests/data/drive)
or on files the test writes itself, so the locations and texts below are the tests' own."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from tests.conftest import DRIVE, DRIVE_SCENES, REPO, egrap

HDD_TESTS = REPO / "device_packs" / "hdd_3_5" / "tests"


def _drive_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "drive_copy"
    shutil.copytree(DRIVE, folder)
    return folder


def _own_tests(folder: Path) -> int:
    """How many pack tests the folder's test files hold, counted from the files themselves."""
    return sum(len(yaml.safe_load(f.read_text())["tests"]) for f in (folder / "tests").glob("*.yaml"))


def test_the_shipped_pack_tests_pass() -> None:
    result = egrap("test", "hdd_3_5")
    assert result.returncode == 0, result.stdout
    *each, total = result.stdout.splitlines()
    assert each and all(line.startswith("PASS  device_packs/hdd_3_5/tests/") for line in each)
    assert total == f"{_own_tests(HDD_TESTS.parent)} passed, 0 failed"


def test_a_failing_expectation_is_shown_next_to_what_the_engine_made(tmp_path: Path) -> None:
    folder = _drive_copy(tmp_path)
    (folder / "tests" / "wrong.yaml").write_text(
        "egrap_pack_test: 1\ntests:\n  - name: a lid that holds its screw\n"
        "    scene: ../scenes/l1_lid.yaml\n    expect:\n      edges:\n        - screw_7 -> lid\n"
        "        - lid -> screw_7\n")
    result = egrap("test", str(folder), cwd=tmp_path)
    assert result.returncode == 1
    lines = result.stdout.splitlines()
    i = lines.index("FAIL  drive_copy/tests/wrong.yaml::a lid that holds its screw")
    assert lines[i + 1:i + 4] == [
        "      drive_copy/tests/wrong.yaml:8:11: tests[0].expect.edges[1]",
        "        expected: edge lid -> screw_7",
        "        engine:   edges into screw_7: none",
    ]
    assert lines[-1] == f"{_own_tests(DRIVE)} passed, 1 failed"


def test_plan_prints_the_order_and_is_deterministic() -> None:
    first = egrap("plan", "--pack", "tests/data/drive", "--scene", "l3_bottom")
    second = egrap("plan", "--pack", "tests/data/drive", "--scene", str(DRIVE_SCENES / "l3_bottom.yaml"))
    assert first.returncode == 0 and first.stdout == second.stdout
    order = first.stdout.split("Order:\n")[1].split("\n\n")[0].splitlines()
    # the drive's five screws on a short tour from the scene's start, then what they hold
    assert [line.split()[1] for line in order] == [
        "case_bottom_screw_1", "case_bottom_screw_4", "case_bottom_screw_5", "case_bottom_screw_3",
        "case_bottom_screw_2", "pcb", "case"]
    assert "  pcb -> case  [pcb_before_case, pcb_lies_on_case]" in first.stdout  # both rules named


def test_plan_json_and_dot(tmp_path: Path) -> None:
    dot = tmp_path / "graph.dot"
    result = egrap("plan", "--pack", "tests/data/drive", "--scene", "full_teardown", "--json", "--dot", str(dot))
    assert result.returncode == 0
    plan = json.loads(result.stdout)
    labels = {p["id"]: p["label"] for p in yaml.safe_load((DRIVE_SCENES / "full_teardown.yaml").read_text())
              ["instances"]}
    order = plan["order"]
    screws = [order.index(p) for p, label in labels.items() if label == "screw"]
    internals = [order.index(p) for p, label in labels.items()
                 if label in {"platter_holder", "platter", "actuator", "platter_holder_screw", "actuator_screw"}]
    assert max(screws) < order.index("lid") < min(internals) < max(internals) < order.index("device:top->bottom")
    assert {"from": "screw_1", "to": "lid", "rules": ["lid_screws_hold_lid"]} in plan["edges"]
    assert {"from": "pcb", "to": "case", "rules": ["pcb_before_case", "pcb_lies_on_case"]} in plan["edges"]
    lid = next(s for s in plan["steps"] if s["part"] == "lid")
    assert [a["template"] for a in lid["actions"]] == ["lift_cover", "drop_cover"]
    text = dot.read_text()
    assert text.startswith("digraph part_graph {")
    assert '"screw_1" -> "lid" [label="lid_screws_hold_lid", style=solid' in text
    assert '"lid" -> "platter" [label="lid_blocks_internals", style=dashed' in text


def test_plan_reports_bad_scenes_with_their_location(tmp_path: Path) -> None:
    scene = tmp_path / "scene.yaml"
    scene.write_text("egrap_scene: 1\ninstances:\n  - {label: screw, position: [0, 0]}\n")
    result = egrap("plan", "--pack", str(DRIVE), "--scene", str(scene), cwd=tmp_path)
    assert result.returncode == 1
    assert result.stderr.strip() == "scene.yaml:3:30: instances[0].position: needs at least 3 items; has 2"
    missing = egrap("plan", "--pack", "tests/data/drive", "--scene", "l9")
    names = ", ".join(sorted(f.stem for f in DRIVE_SCENES.glob("*.yaml")))
    assert missing.returncode == 2 and f"the pack's scenes: {names}" in missing.stderr


def test_a_pack_test_with_a_missing_scene_or_side_fails_without_a_traceback(tmp_path: Path) -> None:
    folder = _drive_copy(tmp_path)
    (folder / "tests" / "lost.yaml").write_text(
        "egrap_pack_test: 1\ntests:\n  - name: a scene that is not there\n"
        "    scene: ../scenes/l1_lidd.yaml\n    expect: {not_ready: [lid]}\n")
    result = egrap("test", str(folder), cwd=tmp_path)
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert ("drive_copy/tests/lost.yaml:4:12: tests[0].scene: no such scene file '../scenes/l1_lidd.yaml'"
            in result.stdout)
    validated = egrap("validate", str(folder), cwd=tmp_path)
    assert ("tests[0].scene: no such scene file '../scenes/l1_lidd.yaml'; did you mean 'l1_lid.yaml'?"
            in validated.stdout)


def test_a_blocked_part_is_left_out_of_the_planned_order(tmp_path: Path) -> None:
    folder = _drive_copy(tmp_path)
    (folder / "tests" / "blocked.yaml").write_text(
        "egrap_pack_test: 1\ntests:\n  - name: a blocked screw holds the lid back\n"
        "    instances:\n"
        "      - {id: lid, label: lid, position: [0, 0, 0.026], footprint: {extent: [0.1, 0.1]}}\n"
        "      - {id: s1, label: screw, position: [-0.03, 0, 0.027]}\n"
        "      - {id: s2, label: screw, position: [0.03, 0, 0.027]}\n"
        "    expect: {not_ready: [lid]}\n    then:\n"
        "      - block: [s1]\n        expect: {order: [s2]}\n")
    result = egrap("test", str(folder), cwd=tmp_path)
    assert "PASS  drive_copy/tests/blocked.yaml::a blocked screw holds the lid back" in result.stdout
    (folder / "tests" / "blocked.yaml").write_text(
        (folder / "tests" / "blocked.yaml").read_text().replace("order: [s2]", "order: [s2, lid]"))
    assert "FAIL  drive_copy/tests/blocked.yaml::" in egrap("test", str(folder), cwd=tmp_path).stdout


def test_packs_are_found_on_the_pack_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shutil.copytree(DRIVE, tmp_path / "packs" / "my_drive")
    monkeypatch.setenv("EGRAP_PACK_PATH", str(tmp_path / "packs"))
    result = egrap("validate", "my_drive", cwd=tmp_path)
    assert result.returncode == 0
    assert result.stdout.startswith("packs/my_drive/pack.yaml: valid")
