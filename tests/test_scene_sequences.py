"""A scene against the pack's ``sequence`` rules: two parts with one number under a rule that orders
by the numbers, and two rules that order the same parts both ways, are refused as the scene is read,
located at the part, naming the rules (``engine/scene/sequences.py``)."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from engine.errors import InvalidInputError
from engine.pack.loader import load_pack
from engine.scene.loader import load_scene
from tests.conftest import REPO, egrap

LAPTOP = REPO / "device_packs" / "laptop_14"
SCENE = LAPTOP / "scenes" / "l2_internals.yaml"
BY_NUMBER = "relation: {type: sequence, by: sequence}\n"
ACROSS = ("  - name: heatsink_screws_across\n    kind: precedence\n    before: {label: heatsink_screw}\n"
          "    after: {label: heatsink_screw}\n    relation: {type: sequence, by: x}\n")


@pytest.fixture
def pack_folder(tmp_path: Path) -> Path:
    """A copy of the laptop pack to edit."""
    return Path(shutil.copytree(LAPTOP, tmp_path / "laptop_14"))


def _line(file: Path, text: str) -> int:
    return next(i + 1 for i, line in enumerate(file.read_text().splitlines()) if text in line)


def test_the_shipped_scenes_number_their_parts_once_and_in_one_order() -> None:
    pack = load_pack(LAPTOP / "pack.yaml")
    scene = load_scene(SCENE, pack)
    assert sorted(p.sequence or 0 for p in scene.instances if p.label == "heatsink_screw") == [1, 2, 3, 4]


def test_two_parts_with_one_sequence_number_are_refused_located(pack_folder: Path) -> None:
    scene = pack_folder / "scenes" / "l2_internals.yaml"
    scene.write_text(scene.read_text().replace("sequence: 3}", "sequence: 1}"))
    with pytest.raises(InvalidInputError) as refused:
        load_scene(scene, load_pack(pack_folder / "pack.yaml"))
    (problem,) = refused.value.problems
    assert problem.line == _line(scene, "heatsink_screw_b")
    assert problem.message == ("part 'heatsink_screw_b' (heatsink_screw) has sequence number 1, as part "
                               "'heatsink_screw_a' does; rule 'heatsink_screws_in_their_order' orders "
                               "heatsink_screw parts by their numbers, so give each its own")


def test_two_sequence_rules_that_order_a_scene_both_ways_are_refused_with_the_cycle(pack_folder: Path) -> None:
    pack_file = pack_folder / "pack.yaml"
    text = pack_file.read_text()
    pack_file.write_text(text.replace(BY_NUMBER, BY_NUMBER + ACROSS, 1))
    scene = pack_folder / "scenes" / "l2_internals.yaml"
    result = egrap("plan", "--pack", str(pack_file), "--scene", str(scene))
    assert result.returncode == 1 and "Traceback" not in result.stderr
    # by number a, c, b, d; along x a, d, b, c: b and c are ordered both ways
    expected = (f"{re.escape(str(scene))}:{_line(scene, 'heatsink_screw_b')}:\\d+: instances\\[\\d+\\]: "
                "rules 'heatsink_screws_across', 'heatsink_screws_in_their_order' order these parts both ways, "
                "so no order exists: heatsink_screw_b -> heatsink_screw_c \\(heatsink_screws_across\\), "
                "heatsink_screw_c -> heatsink_screw_b \\(heatsink_screws_in_their_order\\); give one rule the "
                "order of these parts")
    assert re.search(expected, result.stderr), result.stderr


def test_two_sequence_rules_that_agree_on_a_scene_are_no_cycle(pack_folder: Path) -> None:
    pack_file = pack_folder / "pack.yaml"
    pack_file.write_text(pack_file.read_text().replace(BY_NUMBER, BY_NUMBER + ACROSS.replace("by: x", "by: id"), 1))
    scene = pack_folder / "scenes" / "l2_internals.yaml"
    scene.write_text(scene.read_text().replace("sequence: 3}", "sequence: 9}").replace("sequence: 2}", "sequence: 3}")
                     .replace("sequence: 9}", "sequence: 2}"))  # numbered a, b, c, d: the ids' order too
    assert len(load_scene(scene, load_pack(pack_file)).instances) > 4
