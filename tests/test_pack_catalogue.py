"""A catalogue of broken packs: each must be reported with its exact message and line."""
from __future__ import annotations

from pathlib import Path

import pytest

from engine.pack.loader import validate_pack_file
from tests.conftest import MINIMAL_PACK

BASE = MINIMAL_PACK.read_text()

# (case id, text to replace in the minimal pack, replacement, expected "line:col: path: message")
CATALOGUE = [
    ("unknown_key", "    priority: 2\n", "    prioirty: 2\n",
     ["23:5: labels.shell.prioirty: unknown key 'prioirty'; did you mean 'priority'?",
      "22:5: labels.shell: missing required key 'priority'"]),
    ("wrong_type", "    priority: 3\n", "    priority: high\n",
     ["28:15: labels.board.priority: expected an integer, got a string 'high'"]),
    ("out_of_range", "margin: 0.002", "margin: 0.5",
     ["36:48: rules[0].relation.margin: must be at most 0.1; got 0.5"]),
    ("missing_required", "    category: board\n", "",
     ["27:5: labels.board: missing required key 'category'",
      "39:12: rules[1].after: selector matches no label"]),
    ("undeclared_label", "before: {label: screw}", "before: {label: scerw}",
     ["34:21: rules[0].before.label: undeclared label 'scerw'; did you mean 'screw'?"]),
    ("undeclared_category", "after: {category: board}", "after: {category: boards}",
     ["40:23: rules[1].after.category: undeclared category 'boards'; did you mean 'board'?"]),
    ("undeclared_layer", "    layer: top\n    actions: [take, drop_board]",
     "    layer: tpo\n    actions: [take, drop_board]",
     ["29:12: labels.board.layer: undeclared layer 'tpo'; did you mean 'top'?"]),
    ("label_without_action", "actions: [take, drop_board]", "actions: []",
     ["30:14: labels.board.actions: label 'board' has no action: list the templates that remove it"]),
    ("unknown_step", "{primitive: rotate, direction", "{primitive: rotat, direction",
     ["49:21: templates.unscrew.steps[2].primitive: no executor knows the step 'rotat'; did you "
      "mean 'rotate'? (known: align, approach, cut, flip, grasp, heat, lift, pick, place, pry, pull, release, "
      "retract, rotate, scan, seat, tool_change)"]),
    ("rule_cycle", "tie_breaks:", "  - name: board_first\n    kind: precedence\n    before: {label: board}\n"
     "    after: {label: screw}\n    relation: {type: all}\ntie_breaks:",
     ["32:5: rules[0]: the rules form a cycle, so no order exists: screw -> shell (screws_hold_shell), "
      "shell -> board (shell_covers_board), board -> screw (board_first)"]),
    ("same_class_nearest", "tie_breaks:", "  - name: screw_chain\n    kind: precedence\n    before: {label: screw}\n"
     "    after: {label: screw}\n    relation: {type: nearest, max_distance: 0.01}\ntie_breaks:",
     ["42:5: rules[2]: the rules form a cycle, so no order exists: screw -> screw (screw_chain)"]),
    ("unreached_label", "rules:", "  sticker:\n    category: fastener\n    priority: 4\n    layer: top\n"
     "    actions: [take, drop_shell]\nrules:",
     ["31:3: labels.sticker: label 'sticker' is in no rule, so nothing orders it against the other parts"]),
    ("duplicate_key", "    priority: 1\n", "    priority: 1\n    priority: 2\n",
     ["19:5: labels.screw.priority: duplicate key 'priority' (first defined at line 18)"]),
    ("unsupported_version", "egrap_pack: 1", "egrap_pack: 7",
     ["2:13: egrap_pack: unsupported version 7; this eGRAP reads versions 1, 2 and 3"]),
    ("version_not_first", "egrap_pack: 1\nname: remote\n", "name: remote\negrap_pack: 1\n",
     ["3:1: egrap_pack: the version key 'egrap_pack' must be the first key"]),
    ("undeclared_template", "actions: [unscrew, drop_screw]", "actions: [unscrew, drop_scerw]",
     ["20:24: labels.screw.actions[1]: undeclared template 'drop_scerw'; did you mean 'drop_screw'?"]),
    ("undeclared_bin", "{primitive: place, bin: screws}", "{primitive: place, bin: screw}",
     ["55:33: templates.drop_screw.steps[0].bin: undeclared bin 'screw'; did you mean 'screws'?"]),
    ("python_tag", "title: TV remote control", "title: !!python/object/apply:os.system [echo]",
     ["4:8: title: tag '!!python/object/apply:os.system' is not allowed; files hold plain data only"]),
    ("too_few_retry_offsets", "retry: {tries: 2,", "retry: {tries: 3,",
     ["51:57: templates.unscrew.retry.offsets: retry allows 3 tries but gives 1 pose offset; give one for each "
      "retry (2)"]),
    ("enum_typo", "kind: access", "kind: acess",
     ["38:11: rules[1].kind: must be one of 'precedence', 'access', 'safety'; got 'acess'; did you mean 'access'?"]),
    ("bad_name", "  shell:\n", "  Shell:\n",
     ["21:3: labels.Shell: 'Shell' is not a valid name: use lower-case letters, digits and '_', "
      "starting with a letter; did you mean 'shell'?",
      "35:20: rules[0].after.label: undeclared label 'shell'"]),
    ("param_of_other_relation", "relation: {type: covers}", "relation: {type: covers, margin: 0.1}",
     ["41:30: rules[1].relation.margin: unknown key 'margin'; allowed keys: min_height, min_overlap, type"]),
    ("both_duration_and_turns", "direction: loosen, duration: 3}", "direction: loosen, duration: 3, turns: 2}",
     ["49:9: templates.unscrew.steps[2]: give only one of 'duration' or 'turns', not duration and turns"]),
    ("extends_cycle", "  drop_screw:\n    capability: screwdriver\n",
     "  drop_screw:\n    extends: drop_screw\n    capability: screwdriver\n",
     ["53:14: templates.drop_screw.extends: template 'drop_screw' extends itself: drop_screw -> drop_screw"]),
    ("missing_reorientation", "  - {name: top, side: front}\n",
     "  - {name: top, side: front}\n  - {name: bottom, side: back}\n",
     ["15:26: layers[1].side: layers top (front) and bottom (back) need a reorientation from 'front' "
      "to 'back'"]),
    ("short_move_not_last", "tie_breaks: [priority, short_move]", "tie_breaks: [short_move, priority]",
     ["42:14: tie_breaks[0]: 'short_move' orders the parts that tie on every other key, so it must come last"]),
    ("yaml_syntax", "  - {name: top, side: front}\n", "  - {name: top, side: front\n",
     ["15:7: $: YAML syntax error: while parsing a flow mapping, did not find expected ',' or '}'"]),
]


@pytest.mark.parametrize("case, old, new, expected", CATALOGUE, ids=[c[0] for c in CATALOGUE])
def test_broken_pack_is_reported_exactly(tmp_path: Path, case: str, old: str, new: str,
                                         expected: list[str]) -> None:
    assert BASE.count(old) == 1, f"catalogue case {case} must edit exactly one place"
    file = tmp_path / "pack.yaml"
    file.write_text(BASE.replace(old, new))
    report = validate_pack_file(file)
    shown = [p.format().removeprefix(f"{file}:") for p in report.errors]
    assert report.pack is None
    assert sorted(shown) == sorted(expected)


def test_unused_template_is_a_warning_not_an_error(tmp_path: Path) -> None:
    file = tmp_path / "pack.yaml"
    file.write_text(BASE + "  spare:\n    capability: vacuum\n    steps: [{primitive: release}]\n")
    report = validate_pack_file(file)
    assert report.pack is not None
    assert [p.format().removeprefix(f"{file}:") for p in report.problems] == [
        "73:3: templates.spare: warning: template 'spare' is used by no label or reorientation"]
