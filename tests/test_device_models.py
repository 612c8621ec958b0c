"""Device models: the three bundled drives validate, match the paper's counts, and bad models are refused."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from engine.errors import InvalidInputError
from engine.pack.loader import locate_pack
from engine.pack.model import Pack
from engine.pack.yaml_source import load_document, parse_document
from engine.validation.device_model_check import check_device_model, model_files
from sim.model import load_device_model
from tests.conftest import screw_variant

MODELS = ("samsung", "seagate", "western_digital")
MODEL_DIR = Path(__file__).resolve().parents[1] / "device_packs" / "hdd_3_5" / "models"


def test_the_three_models_are_bundled() -> None:
    assert [f.stem for f in model_files(locate_pack("hdd_3_5").parent)] == sorted(MODELS)


@pytest.mark.parametrize("name", MODELS)
def test_model_matches_the_paper(hdd_pack: Pack, name: str) -> None:
    model = load_device_model(name, hdd_pack)
    layer_of = {label: hdd_pack.labels[label].layer for label in hdd_pack.labels}
    screws = model.screws()
    by_layer = {layer: sum(1 for s in screws if layer_of[s.label] == layer) for layer in ("L1", "L2", "L3")}
    assert by_layer == {"L1": 7, "L2": 12, "L3": 5}
    assert model.size == (0.147, 0.1016, 0.0261)
    assert {p.label for p in model.parts.values() if not p.is_screw} == {
        "lid", "platter_holder", "platter", "actuator", "pcb", "case"}
    variants = {screw_variant(s).name for s in screws}
    assert len(variants) <= 4
    declared = yaml.safe_load((MODEL_DIR / f"{name}.yaml").read_text())["screw_variants"]
    assert {declared[variant]["drive"] for variant in variants} == {"torx_t8"}  # the paper's T8 screws
    first_line = (MODEL_DIR / f"{name}.yaml").read_text().splitlines()[0]
    assert first_line == "# yaml-language-server: $schema=../../schema/device-model.schema.json"


def test_the_models_have_their_own_layouts(hdd_pack: Pack) -> None:
    layouts = [tuple(sorted(p.center for p in load_device_model(n, hdd_pack).screws())) for n in MODELS]
    assert len(set(layouts)) == 3


def test_all_four_screw_variants_differ_in_head_and_shank() -> None:
    data = yaml.safe_load((MODEL_DIR / "samsung.yaml").read_text())
    variants = data["screw_variants"].values()
    assert len({v["head_diameter"] for v in variants}) == 4
    assert len({v["shank_length"] for v in variants}) == 4


def _problems(pack: Pack, edit: Callable[[dict[str, Any]], None]) -> list[str]:
    data = yaml.safe_load((MODEL_DIR / "samsung.yaml").read_text())
    edit(data)
    document = parse_document(yaml.safe_dump(data, sort_keys=False), "model.yaml")
    return [p.format() for p in check_device_model(document, pack)]


def test_undeclared_label_is_located_with_a_suggestion(hdd_pack: Pack) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["parts"]["lid"]["label"] = "lidd"
    (message,) = _problems(hdd_pack, edit)
    assert "parts.lid.label: label 'lidd' is not declared by pack 'hdd_3_5'; did you mean 'lid'?" in message
    assert message.startswith("model.yaml:")


def test_missing_host_and_variant_are_reported(hdd_pack: Pack) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["parts"]["lid_screw_1"]["host"] = "lidd"
        d["parts"]["lid_screw_2"]["variant"] = "t8_nope"
    messages = _problems(hdd_pack, edit)
    assert any("parts.lid_screw_1.host: host 'lidd' is not a part of this model; did you mean 'lid'?" in m
               for m in messages)
    assert any("parts.lid_screw_2.variant: screw variant 't8_nope' is not declared" in m for m in messages)


def test_screw_off_its_host_and_part_outside_the_device(hdd_pack: Pack) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["parts"]["holder_screw_1"]["at"] = [0.05, 0.05]
        d["parts"]["pcb"]["center"] = [0.06, 0.0, 0.0022]
    messages = _problems(hdd_pack, edit)
    assert any("parts.holder_screw_1.at: screw at [0.05, 0.05] is outside its host 'platter_holder'" in m
               for m in messages)
    assert any("parts.pcb.center: part 'pcb'" in m and "sticks out of the device envelope" in m for m in messages)


def test_host_cycle_and_two_roots(hdd_pack: Pack) -> None:
    def cycle(d: dict[str, Any]) -> None:
        d["parts"]["case"]["host"] = "lid"
        d["parts"]["pcb"].pop("host")
    assert any("parts.case.host: hosts form a cycle: case -> lid -> case" in m for m in _problems(hdd_pack, cycle))

    def two_roots(d: dict[str, Any]) -> None:
        d["parts"]["pcb"].pop("host")
    (message,) = _problems(hdd_pack, two_roots)
    assert "exactly one part must have no host (the chassis that sits in the holder); found 2: case, pcb" in message


def test_a_part_labelled_with_a_label_of_the_other_side_is_refused(hdd_pack: Pack) -> None:
    def screw_of_the_top_on_the_board(d: dict[str, Any]) -> None:
        d["parts"]["case_bottom_screw_1"]["label"] = "screw"  # a lid screw's label, on the bottom's board
    (message,) = _problems(hdd_pack, screw_of_the_top_on_the_board)
    assert ("parts.case_bottom_screw_1.label: part 'case_bottom_screw_1' is labelled 'screw', a label of side "
            "'top', but its host 'pcb' ('pcb') is of side 'bottom'") in message

    def board_labelled_as_a_part_of_the_top(d: dict[str, Any]) -> None:
        d["parts"]["pcb"]["label"] = "actuator"
        for part in d["parts"].values():
            if part.get("host") == "pcb":
                part["label"] = "actuator_screw"  # its screws follow it, so only the board's faces disagree
    (message,) = _problems(hdd_pack, board_labelled_as_a_part_of_the_top)
    assert ("parts.pcb.label: part 'pcb' is labelled 'actuator', a label of side 'top', whose parts are picked "
            "from the device's top face, but its suction faces only bottom") in message


def test_shape_errors_come_from_the_schema(hdd_pack: Pack) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["parts"]["lid"]["colour"] = "red"
    (message,) = _problems(hdd_pack, edit)
    assert "parts.lid.colour: unknown key 'colour'; allowed keys:" in message


def test_validate_reports_a_broken_model_in_the_pack_folder(tmp_path: Path, hdd_pack: Pack) -> None:
    import shutil

    from egrap.validation import validate_target
    pack_dir = tmp_path / "hdd_3_5"
    shutil.copytree(locate_pack("hdd_3_5").parent, pack_dir)
    broken = pack_dir / "models" / "seagate.yaml"
    broken.write_text(broken.read_text().replace("label: pcb", "label: pcbb"))
    primitives = ["approach", "align", "seat", "rotate", "retract", "pick", "lift", "place", "release", "flip", "scan"]
    results = {Path(f).name: problems for f, problems, _ in validate_target(pack_dir / "pack.yaml", primitives, None)}
    assert results["samsung.yaml"] == ()
    (problem,) = results["seagate.yaml"]
    assert "label 'pcbb' is not declared" in problem.message


def test_loading_a_bad_model_raises_with_every_problem(tmp_path: Path, hdd_pack: Pack) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text((MODEL_DIR / "samsung.yaml").read_text().replace("label: pcb", "label: pcbb")
                   .replace("label: lid\n", "label: lidd\n"))
    with pytest.raises(InvalidInputError) as caught:
        load_device_model(bad, hdd_pack)
    assert len(caught.value.problems) == 2
    assert load_document(MODEL_DIR / "samsung.yaml").data["pack"] == "hdd_3_5"
