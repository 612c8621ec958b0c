"""``egrap test`` and ``egrap plan`` as a user runs them."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from tests.test_cli_validate import REPO, egrap


def _pack_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "hdd_copy"
    shutil.copytree(REPO / "device_packs" / "hdd_3_5", folder)
    return folder


def test_hdd_pack_tests_pass() -> None:
    result = egrap("test", "hdd_3_5")
    assert result.returncode == 0, result.stdout
    assert result.stdout.splitlines()[-1] == "15 passed, 0 failed"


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
    assert lines[-1] == "14 passed, 1 failed"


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
