"""Pack format 2 as the validator reads it: each new feature accepted, and each misuse refused, located."""
from __future__ import annotations

from pathlib import Path

import pytest

from engine.pack.loader import load_pack, validate_pack_file
from engine.pack.model import Count
from tests.conftest import MINIMAL_PACK

BASE = MINIMAL_PACK.read_text()
V2 = BASE.replace("egrap_pack: 1", "egrap_pack: 2")
PRY = ("  pry_shell:\n    capability: vacuum\n    steps:\n"
       "      - {primitive: pry, point: [0.05, 0, 0], angle: 20, depth: 0.002, force: 25,"
       " release_check: {min_opening: 0.002}, orientation: {pitch: 30}}\n")


def problems(tmp_path: Path, text: str, *, warnings: bool = False) -> list[str]:
    file = tmp_path / "pack.yaml"
    file.write_text(text)
    report = validate_pack_file(file)
    shown = report.problems if warnings else report.errors
    return [p.format().removeprefix(f"{file}:") for p in shown]


def with_template(text: str, template: str) -> str:
    """The pack with one more template, used by the shell so it is no unused template."""
    name = template.split(":")[0].strip()
    return (text.replace("actions: [take, drop_shell]", f"actions: [{name}, take, drop_shell]") + template)


def test_the_minimal_pack_reads_as_version_1_and_2(tmp_path: Path) -> None:
    one = load_pack(MINIMAL_PACK)
    (tmp_path / "pack.yaml").write_text(V2)
    two = load_pack(tmp_path / "pack.yaml")
    assert (one.version, two.version) == (1, 2)
    assert one.labels == two.labels and one.rules == two.rules and one.templates == two.templates


@pytest.mark.parametrize("step", [
    "{primitive: pry, point: [0.05, 0, 0], angle: 20, depth: 0.002, force: 25}",
    "{primitive: grasp, gripper: parallel, width: 0.05, force: 20, orientation: {approach: -z}}",
    "{primitive: pull, axis: [0, -1, 0], travel: 0.01, force: 15}",
    "{primitive: tool_change, tool: torx_t5}",
    "{primitive: approach, offset: [0, 0, 0.02], orientation: {roll: 10, pitch: -20, yaw: 90}}",
    "{primitive: approach, offset: [0, 0, 0.02], orientation: {approach: [0, 0.5, -0.8]}}",
])
def test_each_new_step_is_accepted_in_version_2(tmp_path: Path, step: str) -> None:
    template = f"  extra:\n    capability: vacuum\n    steps:\n      - {step}\n"
    assert problems(tmp_path, with_template(V2, template)) == []


def test_a_version_1_pack_using_a_version_2_feature_is_told_to_say_2(tmp_path: Path) -> None:
    found = problems(tmp_path, with_template(BASE, PRY))
    assert found == [
        "76:21: templates.pry_shell.steps[0].primitive: the 'pry' step is new in pack format 2; set "
        "'egrap_pack: 2' (a version 1 pack means the same as version 2)",
        "76:120: templates.pry_shell.steps[0].orientation: a step's 'orientation' is new in pack format 2; "
        "set 'egrap_pack: 2' (a version 1 pack means the same as version 2)"]
    assert problems(tmp_path, with_template(V2, PRY)) == []


@pytest.mark.parametrize("step, expected", [
    ("{primitive: pry, point: [0.05, 0, 0], angle: 20, depth: 0.002}",
     "76:9: templates.extra.steps[0]: missing required key 'force'"),
    ("{primitive: pry, point: [0.05, 0, 0], angle: 120, depth: 0.002, force: 5}",
     "76:54: templates.extra.steps[0].angle: must be at most 90; got 120"),
    ("{primitive: grasp, gripper: paralel, width: 0.05, force: 20}",
     "76:37: templates.extra.steps[0].gripper: must be one of 'parallel', 'finger'; got 'paralel'; "
     "did you mean 'parallel'?"),
    ("{primitive: pull, axis: [0, 0, 0], travel: 0.01, force: 15}",
     "76:33: templates.extra.steps[0].axis: a pull needs a direction: [0, 0, 0] has none "
     "(e.g. [-1, 0, 0]: along the part's -x)"),
    ("{primitive: pull, axis: [1e-300, 0, 0], travel: 0.01, force: 15}",
     "76:33: templates.extra.steps[0].axis: a pull needs a direction: [1e-300, 0, 0] is too short to give one "
     "(length 1e-300, under 1e-09) (e.g. [-1, 0, 0]: along the part's -x)"),
    ("{primitive: approach, offset: [0, 0, 0.02], orientation: {approach: [0, 0, -1e-12]}}",
     "76:77: templates.extra.steps[0].orientation.approach: an approach axis needs a direction: "
     "[0, 0, -1e-12] is too short to give one (length 1e-12, under 1e-09) (e.g. [0, 0, -1]: straight down)"),
    ("{primitive: tool_change}", "76:9: templates.extra.steps[0]: missing required key 'tool'"),
    ("{primitive: approach, offset: [0, 0, 0.02], orientation: {approach: z, roll: 5}}",
     "76:66: templates.extra.steps[0].orientation: give the orientation as roll/pitch/yaw or as an "
     "approach axis, not both (approach with roll)"),
    ("{primitive: approach, offset: [0, 0, 0.02], orientation: {approach: [0, 0, 0]}}",
     "76:77: templates.extra.steps[0].orientation.approach: an approach axis needs a direction: "
     "[0, 0, 0] has none (e.g. [0, 0, -1]: straight down)"),
    ("{primitive: rotate, direction: loosen, turns: 2, orientation: {yaw: 5}}",
     "76:58: templates.extra.steps[0].orientation: unknown key 'orientation'; did you mean 'duration'?"),
])
def test_a_misused_step_is_refused_located(tmp_path: Path, step: str, expected: str) -> None:
    template = f"  extra:\n    capability: vacuum\n    steps:\n      - {step}\n"
    assert problems(tmp_path, with_template(V2, template)) == [expected]


def test_an_except_selector_takes_labels_out(tmp_path: Path) -> None:
    text = V2.replace("before: {category: cover}\n    after: {category: board}",
                      "before: {category: cover}\n    after: {layer: top, except: {label: [screw, shell]}}")
    file = tmp_path / "pack.yaml"
    file.write_text(text)
    pack = load_pack(file)
    assert pack.labels_matching(pack.rule("shell_covers_board").after) == ("board",)
    emptied = V2.replace("after: {category: board}", "after: {category: board, except: {layer: top}}")
    assert problems(tmp_path, emptied) == ["40:12: rules[1].after: selector matches no label once 'except' takes "
                                           "its labels out"]
    misspelt = V2.replace("after: {category: board}", "after: {category: board, except: {label: shel}}")
    assert problems(tmp_path, misspelt) == ["40:46: rules[1].after.except.label: undeclared label 'shel'; "
                                            "did you mean 'shell'?"]


TWO_SIDES = (V2.replace("layers:\n  - {name: top, side: front}\n",
                        "layers:\n  - {name: top, side: front}\n  - {name: under, side: back}\n"
                        "reorientations:\n  - {from: front, to: back, template: turn}\n")
             .replace("    priority: 3\n    layer: top\n", "    priority: 3\n    layer: under\n")
             + "  turn:\n    capability: vacuum\n    steps:\n      - {primitive: flip, axis: x}\n")


def test_a_rule_whose_ends_never_share_a_side_is_refused(tmp_path: Path) -> None:
    assert problems(tmp_path, TWO_SIDES) == [
        "40:5: rules[1]: rule 'shell_covers_board' puts parts on side 'front' before parts on side 'back', but "
        "the device is taken apart one side at a time and parts of different sides are never in one graph, so "
        "it would link nothing; the layer order already decides which side goes first, and a 'safety' rule "
        "holds across a reorientation"]


def test_a_rule_that_only_partly_crosses_sides_is_warned_of(tmp_path: Path) -> None:
    text = TWO_SIDES.replace("after: {category: board}", "after: {category: [cover, board]}")
    assert problems(tmp_path, text) == []
    assert problems(tmp_path, text, warnings=True) == [
        "40:5: rules[1]: warning: rule 'shell_covers_board' links labels of different sides, which never meet "
        "in one graph, so these pairs get no edge: shell -> board"]


def test_a_safety_rule_holds_across_sides_and_takes_only_all(tmp_path: Path) -> None:
    safety = (TWO_SIDES.replace("kind: access\n    before: {category: cover}",
                                "kind: safety\n    before: {category: cover}")
              .replace("relation: {type: covers}", "relation: {type: all}"))
    assert problems(tmp_path, safety) == []
    near = safety.replace("kind: safety\n    before: {category: cover}\n    after: {category: board}\n"
                          "    relation: {type: all}",
                          "kind: safety\n    before: {category: cover}\n    after: {category: board}\n"
                          "    relation: {type: nearest, max_distance: 0.1}")
    assert problems(tmp_path, near) == [
        "44:22: rules[1].relation.type: a 'safety' rule holds while any 'before' part is left anywhere in the "
        "device, so its relation is 'all', not 'nearest'"]


def test_a_safety_rule_whose_label_guards_itself_is_refused(tmp_path: Path) -> None:
    rule = ("  - name: screws_guard_screws\n    kind: safety\n    before: {label: screw}\n"
            "    after: {category: fastener}\n    relation: {type: all}\ntie_breaks:")
    assert problems(tmp_path, V2.replace("tie_breaks:", rule)) == [
        "45:12: rules[2].after: safety rule 'screws_guard_screws' can never be met: no screw part may be started "
        "while a screw part is left, and that part is one itself; a label cannot guard its own parts (order them "
        "with a 'sequence' rule instead)"]


def test_a_sequence_rule_orders_one_set_of_labels(tmp_path: Path) -> None:
    rule = ("  - name: screws_in_turn\n    kind: precedence\n    before: {label: screw}\n"
            "    after: {label: screw}\n    relation: {type: sequence, by: star}\ntie_breaks:")
    assert problems(tmp_path, V2.replace("tie_breaks:", rule)) == []  # a label at both ends is no cycle here
    mixed = rule.replace("after: {label: screw}", "after: {label: shell}")
    assert problems(tmp_path, V2.replace("tie_breaks:", mixed)) == [
        "45:12: rules[2].after: a 'sequence' rule orders parts among themselves, so 'before' and 'after' must "
        "select the same labels; before selects screw, after shell"]
    unknown = rule.replace("by: star", "by: spiral")
    assert problems(tmp_path, V2.replace("tie_breaks:", unknown))[0].startswith(
        "46:36: rules[2].relation.by: must be one of 'id', 'sequence', 'star', 'angle', 'x', 'y'; got 'spiral'")


def test_detector_classes_map_to_declared_labels(tmp_path: Path) -> None:
    good = V2.replace("tie_breaks:", "detector_classes:\n  Remote_Screw: screw\ntie_breaks:")
    assert problems(tmp_path, good) == []
    bad = V2.replace("tie_breaks:", "detector_classes:\n  Remote_Screw: scerw\n  shell: board\ntie_breaks:")
    assert problems(tmp_path, bad) == [
        "43:17: detector_classes.Remote_Screw: undeclared label 'scerw'; did you mean 'screw'?",
        "44:3: detector_classes.shell: 'shell' is a label of its own, so it cannot stand for 'board'"]


def test_the_packs_detector_is_format_2_and_its_weights_are_beside_the_pack(tmp_path: Path) -> None:
    named = "detector: {backend: onnx, weights: detector/model.onnx, labels: [screw, board]}\ntie_breaks:"
    assert problems(tmp_path, BASE.replace("tie_breaks:", named)) == [
        "42:1: detector: 'detector' is new in pack format 2; set 'egrap_pack: 2' (a version 1 pack means the "
        "same as version 2)"]
    assert problems(tmp_path, V2.replace("tie_breaks:", named)) == []
    detector = load_pack(tmp_path / "pack.yaml").detector
    assert detector is not None and detector.backend == "onnx" and detector.labels == ("screw", "board")
    assert detector.weights == str((tmp_path / "detector" / "model.onnx").resolve())
    no_backend = V2.replace("tie_breaks:", "detector: {weights: model.onnx}\ntie_breaks:")
    assert problems(tmp_path, no_backend)[0].startswith("42:11: detector: missing required key 'backend'")


def test_an_expected_count_and_a_template_tool_are_read(tmp_path: Path) -> None:
    text = V2.replace("    priority: 1\n    layer: top\n", "    priority: 1\n    layer: top\n    expected_count: 4\n"
                      ).replace("  unscrew:\n", "  unscrew:\n    tool: phillips_ph1\n")
    file = tmp_path / "pack.yaml"
    file.write_text(text)
    pack = load_pack(file)
    assert pack.labels["screw"].expects() == Count(4, 4) and pack.templates["unscrew"].tool == "phillips_ph1"
