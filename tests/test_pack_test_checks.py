"""`egrap validate` checks a pack test's ids against its scene; events may come without `expect`."""
from __future__ import annotations

import shutil
from pathlib import Path

from engine.pack.model import Pack
from engine.validation.folder_check import check_pack_folder
from engine.validation.pack_tests import run_test_file
from tests.conftest import DRIVE_SCENES

HEAD = "egrap_pack_test: 1\ntests:\n"
LID_SCENE = DRIVE_SCENES / "l1_lid.yaml"  # the test drive's lid and its seven screws


def _validate_tests(pack: Pack, tmp_path: Path, text: str) -> list[str]:
    (tmp_path / "scenes").mkdir()
    (tmp_path / "tests").mkdir()
    shutil.copy(LID_SCENE, tmp_path / "scenes" / "l1_lid.yaml")
    (tmp_path / "tests" / "t.yaml").write_text(HEAD + text)
    results = dict((name, problems) for name, problems, _ in check_pack_folder(pack, tmp_path, lambda f: f.name))
    return [p.format().removeprefix("t.yaml:") for p in results["t.yaml"]]


def test_ids_the_scene_never_has_are_unknown_to_validate(drive_pack: Pack, tmp_path: Path) -> None:
    found = _validate_tests(drive_pack, tmp_path, (
        "  - name: slips\n"
        "    scene: ../scenes/l1_lid.yaml\n"
        "    expect: {edges: [screw_9 -> lid], ready: [scerw_2], actions: {lid: [lift_cover]}}\n"
        "    then:\n"
        "      - remove: [screw_1, screw_77]\n"
        "      - drop: [screw_1]\n"
        "        add: [{id: screw_8, label: screw, position: [0, 0, 0.027]}]\n"
        "        expect: {not_ready: [screw_8, lidd], order_before: [[screw_1, lid]]}\n"))
    assert found == [
        "5:22: tests[0].expect.edges[0]: unknown id 'screw_9': the test's scene has no such part; "
        "did you mean 'screw_7'?",
        "5:47: tests[0].expect.ready[0]: unknown id 'scerw_2': the test's scene has no such part; "
        "did you mean 'screw_2'?",
        "7:27: tests[0].then[0].remove[1]: unknown id 'screw_77': the test's scene has no such part; "
        "did you mean 'screw_7'?",
        "8:16: tests[0].then[1].drop[0]: unknown id 'screw_1': was removed by an earlier event",
        "10:39: tests[0].then[1].expect.not_ready[1]: unknown id 'lidd': the test's scene has no such part; "
        "did you mean 'lid'?",
    ]


def test_inline_instances_and_reorientation_steps_are_known_ids(drive_pack: Pack, tmp_path: Path) -> None:
    found = _validate_tests(drive_pack, tmp_path, (
        "  - name: inline\n"
        "    instances: [{label: screw, position: [0, 0, 0.027]}, {label: pcb, position: [0, 0, 0.01], "
        "footprint: {extent: [0.1, 0.07]}}]\n"
        "    expect: {edges: ['screw#1 -> pcb#1'], order: [pcb#2, device:top->bottom]}\n"))
    assert found == ["5:51: tests[0].expect.order[0]: unknown id 'pcb#2': the test's scene has no such part; "
                     "did you mean 'pcb#1'?"]


def test_events_without_expect_only_have_to_apply(drive_pack: Pack, tmp_path: Path) -> None:
    text = ("  - name: remove the screws, then look\n"
            "    scene: ../scenes/l1_lid.yaml\n"
            "    then:\n"
            "      - remove: [screw_1, screw_2, screw_3, screw_4, screw_5, screw_6]\n"
            "      - remove: [screw_7]\n"
            "        expect: {ready: [lid]}\n"
            "  - name: an event that cannot apply fails\n"
            "    scene: ../scenes/l1_lid.yaml\n"
            "    then:\n"
            "      - block: [lid]\n"
            "      - remove: [lid]\n"
            "      - remove: [lid]\n")
    found = _validate_tests(drive_pack, tmp_path, text)
    assert found == ["14:18: tests[1].then[2].remove[0]: unknown id 'lid': was removed by an earlier event"]
    passed, failed = run_test_file(drive_pack, tmp_path / "tests" / "t.yaml", "t.yaml")
    assert passed.passed
    assert [f.where for f in failed.failures] == ["t.yaml:14:9: tests[1].then[2]"]


def test_a_test_with_neither_expect_nor_then_is_refused(drive_pack: Pack, tmp_path: Path) -> None:
    found = _validate_tests(drive_pack, tmp_path, "  - name: nothing\n    scene: ../scenes/l1_lid.yaml\n"
                                                "    then: [{}]\n  - name: idle\n    scene: ../scenes/l1_lid.yaml\n")
    assert found == ["5:12: tests[0].then[0]: needs at least one of: add, block, drop, expect, remove",
                     "6:5: tests[1]: needs 'expect' or 'then'"]
