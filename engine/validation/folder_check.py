"""Validation of the data files that travel with a pack: its scenes, rule tests and device models."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from engine.errors import InvalidInputError, Problem
from engine.pack.model import Pack
from engine.scene.loader import instances_from_data, load_scene
from engine.scene.sides import sides_in_order
from engine.suggest import did_you_mean
from engine.validation.device_model_check import load_device_model_document, model_files
from engine.validation.pack_tests import check_test_ids, discover, load_test_document

SCENES_DIR = "scenes"


def check_pack_folder(pack: Pack, pack_dir: Path,
                      shown: Callable[[Path], str]) -> list[tuple[str, tuple[Problem, ...], str]]:
    """(file, problems, summary) for every scene, test file and device model in the pack's folder."""
    results: list[tuple[str, tuple[Problem, ...], str]] = []
    for file in sorted((pack_dir / SCENES_DIR).glob("*.yaml")) + sorted((pack_dir / SCENES_DIR).glob("*.json")):
        try:
            scene = load_scene(file, pack, display_name=shown(file))
            results.append((shown(file), (), f"scene: {len(scene.instances)} parts"))
        except InvalidInputError as exc:
            results.append((shown(file), exc.problems, ""))
    for file in discover(pack_dir):
        results.append(_check_test_file(pack, file, shown(file)))
    for file in model_files(pack_dir):
        try:
            model = load_device_model_document(file, pack, display_name=shown(file))
            results.append((shown(file), (), f"device model: {len(model.data['parts'])} parts"))
        except InvalidInputError as exc:
            results.append((shown(file), exc.problems, ""))
    return results


def _check_test_file(pack: Pack, file: Path, name: str) -> tuple[str, tuple[Problem, ...], str]:
    try:
        document = load_test_document(file, name)
    except InvalidInputError as exc:
        return (name, exc.problems, "")
    problems: list[Problem] = []
    tests = document.data["tests"]
    for i, test in enumerate(tests):
        if "scene" in test and not (file.parent / test["scene"]).is_file():
            scenes = [p.name for p in (file.parent / Path(test["scene"]).parent).glob("*.yaml")]
            problems.append(document.problem(("tests", i, "scene"), f"no such scene file '{test['scene']}'"
                                             f"{did_you_mean(Path(test['scene']).name, scenes)}"))
        if "instances" in test:
            problems += instances_from_data(document, pack, ("tests", i, "instances"))[1]
        sides = sides_in_order(pack)
        if "side" in test and test["side"] not in sides:
            problems.append(document.problem(("tests", i, "side"), f"side '{test['side']}' is not a side of pack "
                                             f"'{pack.name}' (sides: {', '.join(sides)})"
                                             f"{did_you_mean(test['side'], sides)}"))
        for j, event in enumerate(test.get("then", ())):
            if "add" in event:
                problems += instances_from_data(document, pack, ("tests", i, "then", j, "add"))[1]
    problems += check_test_ids(pack, document, file.parent)
    return (name, tuple(problems), f"{len(tests)} rule test{'s' * (len(tests) != 1)}")
