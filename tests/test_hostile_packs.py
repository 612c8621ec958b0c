"""One-token slips and hostile packs: each gets located errors, never an unexpected error (exit 3)."""
from __future__ import annotations

from pathlib import Path

import pytest

from engine.pack.loader import validate_pack_file
from tests.conftest import MINIMAL_PACK, egrap

REPO = Path(__file__).resolve().parents[1]
BASE = MINIMAL_PACK.read_text()
# The minimal pack with a second side: the board lies under, reached by turning the remote over.
TWO_SIDED = (BASE.replace("layers:\n  - {name: top, side: front}\n",
                          "layers:\n  - {name: top, side: front}\n  - {name: under, side: back}\n"
                          "reorientations:\n  - {from: front, to: back, template: turn}\n")
             .replace("    priority: 3\n    layer: top\n", "    priority: 3\n    layer: under\n")
             # a rule from the front only to the back would link nothing, and is refused: the covers
             # rule keeps a front-side end (stacked covers), so the board is in a rule all the same
             .replace("after: {category: board}", "after: {category: [cover, board]}")
             + "  turn:\n    capability: vacuum\n    steps:\n      - {primitive: flip, axis: x, angle: 180}\n")
CHARACTER = ("character U+{:04X} is not allowed in a YAML file; remove it "
             "(in a double-quoted string write it as \"\\x{:02x}\")")
NO_HOLD = ("but a reorientation runs on one arm and no second arm is scheduled to hold for it; use a template "
           "without 'hold' here")

# (case, base text, text to replace, replacement, every error as "line:col: path: message")
SLIPS = [
    ("layer_without_name", TWO_SIDED, "  - {name: under, side: back}", "  - {side: back}",
     ["15:5: layers[1]: missing required key 'name'", "32:12: labels.board.layer: undeclared layer 'under'"]),
    ("list_as_layer_name", TWO_SIDED, "{name: under,", "{name: [under],",
     ["15:12: layers[1].name: expected a string, got a list", "32:12: labels.board.layer: undeclared layer 'under'"]),
    ("map_as_layer_name", TWO_SIDED, "{name: under,", "{name: {u: 1},",
     ["15:12: layers[1].name: expected a string, got a mapping",
      "32:12: labels.board.layer: undeclared layer 'under'"]),
    ("map_as_layer_side", TWO_SIDED, "side: back}", "side: {b: 1}}",
     ["15:25: layers[1].side: expected a string, got a mapping",
      "17:23: reorientations[0].to: undeclared side 'back'"]),
    ("list_as_reorientation_side", TWO_SIDED, "{from: front, to: back", "{from: [front], to: back",
     ["17:12: reorientations[0].from: expected a string, got a list"]),
    ("map_and_list_as_reorientation_sides", TWO_SIDED, "{from: front, to: back", "{from: {f: 1}, to: [back]",
     ["17:12: reorientations[0].from: expected a string, got a mapping",
      "17:24: reorientations[0].to: expected a string, got a list"]),
    ("list_as_reorientation_template", TWO_SIDED, "template: turn}", "template: [turn]}",
     ["17:39: reorientations[0].template: expected a string, got a list"]),
    ("list_as_rule_name", BASE, "  - name: screws_hold_shell", "  - name: [screws_hold_shell]",
     ["32:11: rules[0].name: expected a string, got a list"]),
    ("map_as_selector_label", BASE, "before: {label: screw}", "before: {label: {x: screw}}",
     ["34:21: rules[0].before.label: expected a name or a list of names, got a mapping"]),
    ("list_as_selector", BASE, "after: {label: shell}", "after: [shell]",
     ["35:12: rules[0].after: expected a mapping, got a list"]),
    ("null_selector", BASE, "after: {label: shell}", "after:", ["35:11: rules[0].after: expected a mapping, got null"]),
    ("list_as_extends", BASE, "  drop_shell:\n    capability: vacuum\n", "  drop_shell:\n    extends: [take]\n",
     ["64:5: templates.drop_shell: missing required key 'capability' (neither here nor in a template it extends)",
      "64:14: templates.drop_shell.extends: expected a string, got a list"]),
    ("control_character_in_a_key", BASE, "  shell:\n", "  sh\x07ell:\n", [f"21:5: $: {CHARACTER.format(7, 7)}"]),
    ("control_character_in_a_value", BASE, "title: TV remote", "title: TV\x01 remote",
     [f"4:10: $: {CHARACTER.format(1, 1)}"]),
    ("nul_character", BASE, "title: TV remote", "title: TV\x00 remote", [f"4:10: $: {CHARACTER.format(0, 0)}"]),
    ("version_as_string", BASE, "egrap_pack: 1", "egrap_pack: '1'",
     ["2:13: egrap_pack: the version must be a whole number such as 1; got a string '1'"]),
    ("version_as_float", BASE, "egrap_pack: 1", "egrap_pack: 1.0",
     ["2:13: egrap_pack: the version must be a whole number such as 1; got a number 1.0"]),
    ("label_longer_than_a_yaml_key", BASE, "  board:\n", "  " + "b" * 1100 + ":\n",
     ["26:3: $: this key is too long: 1,100 characters (YAML reads at most 1,024 as a key, and a name may "
      "have at most 64); use a shorter name"]),
    ("label_longer_than_a_name", BASE, "  board:\n", "  " + "b" * 70 + ":\n",
     [f"26:3: labels.{'b' * 70}: '{'b' * 40}'... is too long: 70 characters; a name may have at most 64"]),
    ("hold_on_a_reorientation", TWO_SIDED, "  turn:\n    capability: vacuum\n",
     "  turn:\n    capability: vacuum\n    hold: {capability: vacuum}\n",
     [f"17:39: reorientations[0].template: template 'turn' has a 'hold', {NO_HOLD}"]),
    ("inherited_hold_on_a_reorientation", TWO_SIDED,
     "  turn:\n    capability: vacuum\n    steps:\n      - {primitive: flip, axis: x, angle: 180}\n",
     "  turn:\n    extends: held\n  held:\n    capability: vacuum\n    hold: {capability: vacuum}\n"
     "    steps:\n      - {primitive: flip, axis: x, angle: 180}\n",
     [f"17:39: reorientations[0].template: template 'turn' inherits a 'hold', {NO_HOLD}"]),
]


def test_the_two_sided_base_is_valid(tmp_path: Path) -> None:
    file = tmp_path / "pack.yaml"
    file.write_text(TWO_SIDED)
    assert validate_pack_file(file).errors == ()


@pytest.mark.parametrize("case, base, old, new, expected", SLIPS, ids=[c[0] for c in SLIPS])
def test_a_one_token_slip_gets_located_errors(tmp_path: Path, case: str, base: str, old: str, new: str,
                                              expected: list[str]) -> None:
    assert base.count(old) == 1, f"case {case} must edit exactly one place"
    file = tmp_path / "pack.yaml"
    file.write_text(base.replace(old, new))
    report = validate_pack_file(file)
    assert report.pack is None
    assert [p.format().removeprefix(f"{file}:") for p in report.errors] == expected


def test_validate_exits_1_not_3_on_a_slip_that_used_to_crash(tmp_path: Path) -> None:
    (tmp_path / "pack.yaml").write_text(TWO_SIDED.replace("  - {name: under, side: back}", "  - {side: back}"))
    result = egrap("validate", str(tmp_path))
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert "layers[1]: missing required key 'name'" in result.stdout


def test_a_rule_over_a_whole_layer_is_checked_once_not_cycle_by_cycle(tmp_path: Path) -> None:
    """Twelve labels under one rule: a 'covers' rule orders them top-down (no cycle can arise from
    covers alone); an 'all' rule would put each label before itself, reported once."""
    labels = "".join(f"  part_{i}: {{category: board, priority: 1, layer: top, actions: [take, drop_board]}}\n"
                     for i in range(12))
    text = BASE[:BASE.index("labels:\n")] + "labels:\n" + labels + (
        "rules:\n  - {name: layer_rule, kind: precedence, before: {layer: top}, after: {layer: top}, "
        "relation: {type: RELATION}}\n") + BASE[BASE.index("tie_breaks:"):]
    file = tmp_path / "pack.yaml"
    file.write_text(text.replace("RELATION", "covers"))
    assert validate_pack_file(file).errors == ()
    file.write_text(text.replace("RELATION", "all"))
    assert [p.message for p in validate_pack_file(file).errors] == [
        "the rules form a cycle, so no order exists: part_0 -> part_0 (layer_rule)"]


def test_a_deep_extends_chain_resolves_every_inherited_key(tmp_path: Path) -> None:
    chain = "".join(f"  t_{i}:\n    extends: t_{i - 1}\n" for i in range(1, 1501))
    text = (BASE.replace("actions: [take, drop_board]", "actions: [t_1500, drop_board]")
            + chain.replace("  t_1:\n    extends: t_0\n", "  t_1:\n    extends: take\n    description: one\n"))
    file = tmp_path / "pack.yaml"
    file.write_text(text)
    report = validate_pack_file(file)
    assert report.errors == ()
    assert report.pack is not None
    deepest = report.pack.templates["t_1500"]
    assert (deepest.capability, deepest.description) == ("vacuum", "one")
    assert [s.primitive for s in deepest.steps] == ["approach", "pick", "lift"]


def test_the_rule_checks_components_are_networkxs() -> None:
    """The rule-cycle check finds its strongly connected components without networkx (so that
    ``egrap validate`` need not load it); on random graphs they are networkx's."""
    import random

    import networkx as nx

    from engine.pack.checks import strongly_connected

    for seed in range(200):
        rng = random.Random(seed)
        graph: dict[int, set[int]] = {node: set() for node in range(rng.randint(1, 40))}
        for _ in range(rng.randint(0, 80)):
            graph[rng.randrange(len(graph))].add(rng.randrange(len(graph)))
        expected = nx.DiGraph([(a, b) for a, successors in graph.items() for b in successors])
        expected.add_nodes_from(graph)
        assert (sorted(sorted(c) for c in strongly_connected(graph))
                == sorted(sorted(c) for c in nx.strongly_connected_components(expected))), seed
