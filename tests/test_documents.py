"""Packs, scenes, cells and pack tests are read the same way: limits, version key, then shape."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from engine.cell.loader import bundled_cells_root, load_cell
from engine.errors import InvalidInputError
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.scene.loader import load_scene
from engine.validation.pack_tests import load_test_document
from tests.conftest import MINIMAL_PACK

CELL = (bundled_cells_root() / "paper_testbed.yaml").read_text()
SCENE = "egrap_scene: 1\ninstances:\n  - {label: screw, position: [0, 0, 0]}\n"
PACK_TEST = "egrap_pack_test: 1\ntests:\n  - {name: t, instances: [], expect: {edge_count: 0}}\n"


def _problems(read: Callable[[Path], object], file: Path) -> list[str]:
    with pytest.raises(InvalidInputError) as caught:
        read(file)
    return [p.format().removeprefix(f"{file}:") for p in caught.value.problems]


def _readers(pack: Pack) -> dict[str, tuple[str, str, Callable[[Path], object]]]:
    """kind -> (version key, a valid file's text, the loader the CLI uses)."""
    return {
        "pack": ("egrap_pack", MINIMAL_PACK.read_text(), load_pack),
        "scene": ("egrap_scene", SCENE, lambda f: load_scene(f, pack)),
        "cell": ("egrap_cell", CELL, lambda f: load_cell(f, display_name=str(f))),
        "pack test": ("egrap_pack_test", PACK_TEST, lambda f: load_test_document(f, str(f))),
    }


@pytest.mark.parametrize("kind", ["pack", "scene", "cell", "pack test"])
def test_every_kind_of_file_checks_its_version_the_same_way(hdd_pack: Pack, tmp_path: Path, kind: str) -> None:
    key, text, read = _readers(hdd_pack)[kind]
    line = text.splitlines().index(f"{key}: 1") + 1
    file = tmp_path / "file.yaml"
    cases = {f"{key}: '1'": f"{line}:{len(key) + 3}: {key}: the version must be a whole number such as 1; "
                            "got a string '1'",
             f"{key}: 1.0": f"{line}:{len(key) + 3}: {key}: the version must be a whole number such as 1; "
                            "got a number 1.0",
             f"{key}: 9": f"{line}:{len(key) + 3}: {key}: unsupported version 9; this eGRAP reads "
                          f"{'versions 1, 2 and 3' if kind == 'pack' else 'version 1'}",
             "": f"{line}:1: $: missing version key '{key}' "
                 f"(supported: {'1, 2, 3' if kind == 'pack' else '1'})"}  # where the data starts
    for replacement, expected in cases.items():
        file.write_text(text.replace(f"{key}: 1\n", f"{replacement}\n" if replacement else ""))
        assert _problems(read, file) == [expected], replacement
    file.write_text(text)
    read(file)  # the valid text loads


@pytest.mark.parametrize("kind", ["scene", "cell", "pack test"])
def test_a_misplaced_version_key_and_shape_problems_come_out_together(hdd_pack: Pack, tmp_path: Path,
                                                                      kind: str) -> None:
    key, text, read = _readers(hdd_pack)[kind]
    lines = [line for line in text.splitlines() if line != f"{key}: 1"]
    first = next(i for i, line in enumerate(lines) if line and not line.startswith("#"))
    lines[first:first] = ["surplus: 1"]
    file = tmp_path / "file.yaml"
    file.write_text("\n".join(lines) + f"\n{key}: 1\n")
    found = _problems(read, file)
    assert found[0].endswith(f"{key}: the version key '{key}' must be the first key")
    assert any(f"{first + 1}:1: surplus: unknown key 'surplus'" in p for p in found[1:])


def test_a_scene_too_big_for_a_pack_limit_is_still_read_as_a_scene(hdd_pack: Pack, tmp_path: Path) -> None:
    """Scenes have their own, larger size limit (64 MB); packs, cells and tests 1 MB."""
    file = tmp_path / "scene.yaml"
    file.write_text(SCENE + "# padding\n" * 120_000)
    assert len(load_scene(file, hdd_pack).instances) == 1
    assert _problems(lambda f: load_test_document(f, str(f)), file) == [
        "1:1: $: file is 1.2 MB; the limit for this kind of file is 1 MB"]
