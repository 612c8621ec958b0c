"""``egrap validate`` as a user runs it: exit codes, text and JSON output."""
from __future__ import annotations

import json
from pathlib import Path

from tests.conftest import MINIMAL_PACK, REPO, egrap


def test_bundled_pack_is_valid_by_name_and_by_path() -> None:
    by_name = egrap("validate", "hdd_3_5")
    by_path = egrap("validate", "device_packs/hdd_3_5")
    assert by_name.returncode == 0 and by_path.returncode == 0
    expected = [
        "device_packs/hdd_3_5/pack.yaml: valid (pack 'hdd_3_5': 10 labels, 8 rules, 10 templates, 3 layers)",
        "device_packs/hdd_3_5/scenes/full_teardown.yaml: valid (scene: 30 parts)",
        "device_packs/hdd_3_5/scenes/l1_lid.yaml: valid (scene: 8 parts)",
        "device_packs/hdd_3_5/scenes/l2_internals.yaml: valid (scene: 15 parts)",
        "device_packs/hdd_3_5/scenes/l3_bottom.yaml: valid (scene: 7 parts)",
        "device_packs/hdd_3_5/tests/full_teardown.yaml: valid (1 rule test)",
        "device_packs/hdd_3_5/tests/l1_lid.yaml: valid (6 rule tests)",
        "device_packs/hdd_3_5/tests/l2_internals.yaml: valid (6 rule tests)",
        "device_packs/hdd_3_5/tests/l3_bottom.yaml: valid (2 rule tests)",
        "device_packs/hdd_3_5/tests/stacked_platters.yaml: valid (2 rule tests)",
    ]
    assert by_name.stdout.splitlines() == expected
    assert by_path.stdout.splitlines() == expected


def test_broken_scene_in_a_pack_folder_is_reported(tmp_path: Path) -> None:
    import shutil
    folder = tmp_path / "hdd_copy"
    shutil.copytree(REPO / "device_packs" / "hdd_3_5", folder)
    scene = folder / "scenes" / "l1_lid.yaml"
    scene.write_text(scene.read_text().replace("label: lid,", "label: lidd,"))
    result = egrap("validate", str(folder), cwd=tmp_path)
    assert result.returncode == 1
    assert ("hdd_copy/scenes/l1_lid.yaml:9:22: instances[0].label: label 'lidd' is not declared by pack "
            "'hdd_3_5'; did you mean 'lid'?") in result.stdout


def test_broken_pack_exits_1_with_every_problem(tmp_path: Path) -> None:
    file = tmp_path / "pack.yaml"
    file.write_text(MINIMAL_PACK.read_text().replace("priority: 3", "priority: 0")
                    .replace("bin: screws", "bin: screwz"))
    result = egrap("validate", str(file), cwd=tmp_path)
    assert result.returncode == 1
    assert result.stdout.splitlines() == [
        "pack.yaml:28:15: labels.board.priority: must be at least 1; got 0",
        "pack.yaml:55:33: templates.drop_screw.steps[0].bin: undeclared bin 'screwz'; did you mean 'screws'?",
        "pack.yaml: invalid (2 errors, 0 warnings)",
    ]


def test_json_format_is_machine_readable(tmp_path: Path) -> None:
    file = tmp_path / "pack.yaml"
    file.write_text(MINIMAL_PACK.read_text().replace("kind: access", "kind: acces"))
    result = egrap("validate", str(file), "--format", "json", cwd=tmp_path)
    assert result.returncode == 1
    (entry,) = json.loads(result.stdout)
    assert entry["valid"] is False
    assert entry["problems"] == [{"file": "pack.yaml", "line": 38, "col": 11, "path": "rules[1].kind",
                                  "message": "must be one of 'precedence', 'access'; got 'acces'; "
                                             "did you mean 'access'?", "severity": "error"}]


def test_usage_errors_exit_2() -> None:
    missing = egrap("validate", "hdd_35")
    assert missing.returncode == 2
    assert missing.stderr.strip() == ("error: no such path or pack 'hdd_35'; did you mean 'hdd_3_5'? "
                                      "(packs found: hdd_3_5)")
    assert egrap("validate").returncode == 2
    assert egrap("validate", "hdd_3_5", "--format", "xml").returncode == 2


def test_help_lists_the_commands() -> None:
    result = egrap("--help")
    assert result.returncode == 0
    assert "validate" in result.stdout
