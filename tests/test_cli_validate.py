"""``egrap validate`` as a user runs it: exit codes, text and JSON output."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.conftest import DRIVE, MINIMAL_PACK, REPO, egrap


def test_the_shipped_pack_is_valid_by_name_and_by_path() -> None:
    by_name = egrap("validate", "hdd_3_5")
    by_path = egrap("validate", "device_packs/hdd_3_5")
    assert by_name.returncode == 0 and by_path.returncode == 0
    assert by_name.stdout == by_path.stdout
    shipped = REPO / "device_packs" / "hdd_3_5"
    files = sorted(str(f.relative_to(REPO)) for f in shipped.rglob("*.yaml"))
    lines = by_name.stdout.splitlines()
    assert sorted(line.split(": ")[0] for line in lines) == files  # every file of the pack, each checked
    assert all(line.split(": ", 1)[1].startswith("valid (") for line in lines)


def test_validate_sums_up_each_file_of_a_pack_folder() -> None:
    result = egrap("validate", "tests/data/drive")
    assert result.returncode == 0
    assert result.stdout.splitlines() == [
        "tests/data/drive/pack.yaml: valid (pack 'test_drive': 10 labels, 8 rules, 10 templates, 3 layers)",
        "tests/data/drive/scenes/full_teardown.yaml: valid (scene: 30 parts)",
        "tests/data/drive/scenes/l1_lid.yaml: valid (scene: 8 parts)",
        "tests/data/drive/scenes/l2_internals.yaml: valid (scene: 15 parts)",
        "tests/data/drive/scenes/l3_bottom.yaml: valid (scene: 7 parts)",
        "tests/data/drive/tests/layers.yaml: valid (3 rule tests)",
    ]


def test_broken_scene_in_a_pack_folder_is_reported(tmp_path: Path) -> None:
    folder = tmp_path / "drive_copy"
    shutil.copytree(DRIVE, folder)
    (folder / "scenes" / "broken.yaml").write_text(
        "egrap_scene: 1\nside: top\ninstances:\n"
        "  - {id: screw_1, label: screw, position: [0, 0, 0.027]}\n"
        "  - {id: lid, label: lidd, position: [0, 0, 0.026], footprint: {extent: [0.1, 0.1]}}\n")
    result = egrap("validate", str(folder), cwd=tmp_path)
    assert result.returncode == 1
    assert ("drive_copy/scenes/broken.yaml:5:22: instances[1].label: label 'lidd' is not declared by pack "
            "'test_drive'; did you mean 'lid'?") in result.stdout.splitlines()
    assert "drive_copy/scenes/l1_lid.yaml: valid (scene: 8 parts)" in result.stdout  # the others still checked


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
                                  "message": "must be one of 'precedence', 'access', 'safety'; got 'acces'; "
                                             "did you mean 'access'?", "severity": "error"}]


def test_usage_errors_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shutil.copytree(DRIVE, tmp_path / "packs" / "test_drive")
    monkeypatch.setenv("EGRAP_PACK_PATH", str(tmp_path / "packs"))
    missing = egrap("validate", "test_drve")
    assert missing.returncode == 2
    message, found = missing.stderr.strip().split(" (packs found: ")
    assert message == "error: no such path or pack 'test_drve'; did you mean 'test_drive'?"
    bundled = {d.name for d in (REPO / "device_packs").iterdir() if (d / "pack.yaml").is_file()}
    assert found.removesuffix(")").split(", ") == sorted(bundled | {"test_drive"})
    assert egrap("validate").returncode == 2
    assert egrap("validate", "tests/data/drive", "--format", "xml").returncode == 2


def test_help_lists_the_commands() -> None:
    result = egrap("--help")
    assert result.returncode == 0
    assert "validate" in result.stdout
