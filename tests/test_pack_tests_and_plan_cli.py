"""``egrap test`` and ``egrap plan`` as a user runs them."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.conftest import REPO, egrap


def _pack_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "hdd_copy"
    shutil.copytree(REPO / "device_packs" / "hdd_3_5", folder)
    return folder


def test_hdd_pack_tests_pass() -> None:
    result = egrap("test", "hdd_3_5")
    assert result.returncode == 0, result.stdout
    assert result.stdout.splitlines()[-1] == "17 passed, 0 failed"


def test_a_failing_expectation_is_shown_next_to_what_the_engine_made(tmp_path: Path) -> None:
    folder = _pack_copy(tmp_path)
    tests = folder / "tests" / "l1_lid.yaml"
    tests.write_text(tests.read_text().replace("        - screw_7 -> lid\n", "        - screw_7 -> lid\n"
                                               "        - lid -> screw_7\n", 1))
    result = egrap("test", str(folder), cwd=tmp_path)
    assert result.returncode == 1
    lines = result.stdout.splitlines()
    i = lines.index("FAIL  hdd_copy/tests/l1_lid.yaml::every lid screw holds the lid")
    assert lines[i + 1:i + 4] == [
        "      hdd_copy/tests/l1_lid.yaml:16:11: tests[0].expect.edges[7]",
        "        expected: edge lid -> screw_7",
        "        engine:   edges into screw_7: none",
    ]
    assert lines[-1] == "16 passed, 1 failed"


def test_plan_prints_the_paper_order_for_l3_and_is_deterministic() -> None:
    first = egrap("plan", "--pack", "hdd_3_5", "--scene", "l3_bottom")
    second = egrap("plan", "--pack", "hdd_3_5", "--scene", "device_packs/hdd_3_5/scenes/l3_bottom.yaml")
    assert first.returncode == 0 and first.stdout == second.stdout
    order = first.stdout.split("Order:\n")[1].split("\n\n")[0].splitlines()
    assert [line.split()[1] for line in order] == [
        "case_bottom_screw_1", "case_bottom_screw_4", "case_bottom_screw_5", "case_bottom_screw_3",
        "case_bottom_screw_2", "pcb", "case"]
    assert "  pcb -> case  [pcb_before_case]" in first.stdout


def test_plan_json_and_dot(tmp_path: Path) -> None:
    dot = tmp_path / "graph.dot"
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", "full_teardown", "--json", "--dot", str(dot))
    assert result.returncode == 0
    plan = json.loads(result.stdout)
    assert plan["order"].index("lid") == 7 and "device:top->bottom" in plan["order"]
    assert {"from": "screw_1", "to": "lid", "rules": ["lid_screws_hold_lid"]} in plan["edges"]
    lid = next(s for s in plan["steps"] if s["part"] == "lid")
    assert [a["template"] for a in lid["actions"]] == ["lift_cover", "drop_cover"]
    text = dot.read_text()
    assert text.startswith("digraph part_graph {")
    assert '"screw_1" -> "lid" [label="lid_screws_hold_lid", style=solid' in text
    assert '"lid" -> "platter" [label="lid_blocks_internals", style=dashed' in text


def test_plan_reports_bad_scenes_with_their_location(tmp_path: Path) -> None:
    scene = tmp_path / "scene.yaml"
    scene.write_text("egrap_scene: 1\ninstances:\n  - {label: screw, position: [0, 0]}\n")
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", str(scene), cwd=tmp_path)
    assert result.returncode == 1
    assert result.stderr.strip() == "scene.yaml:3:30: instances[0].position: needs at least 3 items; has 2"
    missing = egrap("plan", "--pack", "hdd_3_5", "--scene", "l9")
    assert missing.returncode == 2 and "the pack's scenes: full_teardown, l1_lid" in missing.stderr


def test_a_pack_test_with_a_missing_scene_or_side_fails_without_a_traceback(tmp_path: Path) -> None:
    folder = _pack_copy(tmp_path)
    tests = folder / "tests" / "l1_lid.yaml"
    text = tests.read_text().replace("scene: ../scenes/l1_lid.yaml\n    expect:\n      edge_count: 7",
                                     "scene: ../scenes/l1_lidd.yaml\n    expect:\n      edge_count: 7", 1)
    tests.write_text(text)
    result = egrap("test", str(folder), cwd=tmp_path)
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "hdd_copy/tests/l1_lid.yaml:5:12: tests[0].scene: no such scene file '../scenes/l1_lidd.yaml'" in result.stdout
    validated = egrap("validate", str(folder), cwd=tmp_path)
    assert "tests[0].scene: no such scene file '../scenes/l1_lidd.yaml'; did you mean 'l1_lid.yaml'?" in validated.stdout


def test_a_blocked_part_is_left_out_of_the_planned_order(tmp_path: Path) -> None:
    folder = _pack_copy(tmp_path)
    (folder / "tests" / "blocked.yaml").write_text(
        "egrap_pack_test: 1\ntests:\n  - name: a blocked screw holds the lid back\n"
        "    scene: ../scenes/l1_lid.yaml\n    expect: {not_ready: [lid]}\n    then:\n"
        "      - block: [screw_1]\n        expect:\n"
        "          order: [screw_2, screw_3, screw_7, screw_5, screw_6, screw_4]\n")
    result = egrap("test", str(folder), cwd=tmp_path)
    assert "PASS  hdd_copy/tests/blocked.yaml::a blocked screw holds the lid back" in result.stdout


def test_packs_are_found_on_the_pack_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shutil.copytree(REPO / "device_packs" / "hdd_3_5", tmp_path / "packs" / "my_drive")
    monkeypatch.setenv("EGRAP_PACK_PATH", str(tmp_path / "packs"))
    result = egrap("validate", "my_drive", cwd=tmp_path)
    assert result.returncode == 0
    assert result.stdout.startswith("packs/my_drive/pack.yaml: valid")
