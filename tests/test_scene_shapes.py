"""A part whose footprint a rule tests must have one: refused where it is read, or by the live graph."""
from __future__ import annotations

from pathlib import Path

import pytest

from engine.errors import InvalidInputError, InvalidPartError
from engine.graph.part_graph import PartGraph
from engine.graph.rules import compile_rule
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.scene.loader import parse_scene
from engine.scene.model import PartInstance
from engine.validation.pack_tests import run_test_file
from tests.conftest import DRIVE, egrap

P = PartInstance.make
SCREWS = "\n".join(f"  - {{id: s{i}, label: screw, position: [{x}, {y}, 0.027]}}"
                   for i, (x, y) in enumerate([(-0.068, -0.046), (0.068, 0.046)], 1))


def scene(lid: str) -> str:
    return f"egrap_scene: 1\ninstances:\n  - {{id: lid, label: lid, position: [0, 0, 0.026]{lid}}}\n{SCREWS}\n"


def problems(text: str, pack: Pack) -> list[str]:
    with pytest.raises(InvalidInputError) as caught:
        parse_scene(text, pack, "scene.yaml")
    return [p.format() for p in caught.value.problems]


def test_the_lid_without_a_footprint_is_refused_by_plan_schedule_not_lifted_at_once() -> None:
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", "tests/data/lid_without_footprint.yaml", "--schedule")
    assert result.returncode == 1
    assert "Schedule" not in result.stdout
    assert result.stderr.splitlines() == [
        "tests/data/lid_without_footprint.yaml:6:5: instances[0]: part 'lid' (lid) has no footprint, but rule "
        "'lid_screws_hold_lid' (within_footprint) tests which parts lie inside its footprint; give it a "
        "footprint ({extent: [x, y]} or {polygon: [[x, y], ...]}) or declare labels.lid.default_extent in "
        "pack 'hdd_3_5'"]


@pytest.mark.parametrize("footprint, fault", [
    (", footprint: {extent: [0, 0]}", "has no area: its footprint is a single point"),
    (", footprint: {extent: [0.147, 0]}", "has no area: its footprint is a line"),
    (", footprint: {polygon: [[0, 0], [0.05, 0.05], [0.1, 0.1]]}", "has no area: its footprint is a line"),
    (", footprint: {polygon: [[0, 0], [0, 0], [0, 0]]}", "has no area: its footprint is a single point"),
    (", footprint: {extent: [0.00001, 0.0001]}", "has almost no area: its footprint covers 1e-09 m^2"),
])
def test_a_degenerate_host_footprint_is_refused_where_it_is_written(drive_pack: Pack, footprint: str,
                                                                      fault: str) -> None:
    found = problems(scene(footprint), drive_pack)
    assert len(found) == 1
    assert "instances[0].footprint: part 'lid' (lid) " + fault in found[0]
    assert found[0].endswith("give it a footprint with an area")


def test_parts_no_rule_tests_the_outline_of_may_be_points(drive_pack: Pack) -> None:
    parts = parse_scene(scene(", footprint: {extent: [0.147, 0.1016]}"), drive_pack).instances
    assert [p.id for p in parts] == ["lid", "s1", "s2"]
    graph = PartGraph(drive_pack)
    graph.add(parts)
    assert {(e.source, e.target) for e in graph.edges()} == {("s1", "lid"), ("s2", "lid")}


def _pack_with_default(tmp_path: Path, extent: str) -> Pack:
    """The test drive with a default extent for the lid, written into a copy of its pack file."""
    text = (DRIVE / "pack.yaml").read_text()
    marker = "  lid: {category: cover,"
    assert text.count(marker) == 1
    (tmp_path / "pack.yaml").write_text(text.replace(marker, f"  lid: {{default_extent: {extent}, category: cover,"))
    return load_pack(tmp_path / "pack.yaml")


def test_a_label_default_extent_fills_a_missing_footprint(tmp_path: Path) -> None:
    pack = _pack_with_default(tmp_path, "[0.147, 0.1016]")
    assert pack.labels["lid"].default_extent == (0.147, 0.1016)
    lid = parse_scene(scene(""), pack).instances[0]
    assert lid.footprint.bbox == pytest.approx((-0.0735, -0.0508, 0.0735, 0.0508))
    graph = PartGraph(pack)
    graph.add(parse_scene(scene(""), pack).instances)
    assert set(graph.ready) == {"s1", "s2"}


def test_a_default_does_not_excuse_a_zero_footprint_given_explicitly(tmp_path: Path) -> None:
    pack = _pack_with_default(tmp_path, "[0.147, 0.1016]")
    found = problems(scene(", footprint: {extent: [0.147, 0]}"), pack)
    assert len(found) == 1 and "part 'lid' (lid) has no area: its footprint is a line" in found[0]


def test_a_zero_default_extent_is_refused_by_the_pack_schema(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match=r"labels\.lid\.default_extent\[1\]: must be greater than 0; got 0"):
        _pack_with_default(tmp_path, "[0.147, 0]")


def test_the_live_graph_refuses_a_host_without_an_outline_and_adds_nothing(drive_pack: Pack) -> None:
    graph = PartGraph(drive_pack)
    with pytest.raises(InvalidPartError) as caught:
        graph.add([P("s1", "screw", (0.06, 0.04, 0.027)), P("lid", "lid", (0, 0, 0.026))])
    assert str(caught.value) == (
        "part 'lid' (lid) has no area: its footprint is a single point, but rule 'lid_screws_hold_lid' "
        "(within_footprint) tests which parts lie inside its footprint; give it a footprint with an area")
    assert len(graph) == 0


def test_the_covering_part_of_a_covers_rule_needs_an_outline_the_covered_one_not(drive_pack: Pack) -> None:
    graph = PartGraph(drive_pack)
    with pytest.raises(InvalidPartError, match=r"part 'holder' \(platter_holder\) has no area.*"
                                               "'holder_clamps_platter' \\(covers\\) tests which parts its "
                                               "footprint lies over"):
        graph.add([P("holder", "platter_holder", (0, 0, 0.02), (0.0, 0.03))])
    graph.add([P("holder", "platter_holder", (0, 0, 0.02), (0.03, 0.03)), P("platter", "platter", (0, 0, 0.01))])
    assert {(e.source, e.target) for e in graph.edges()} == {("holder", "platter")}


@pytest.mark.parametrize("rule, shaped, other", [
    ("lid_screws_hold_lid", P("lid", "lid", (0, 0, 0.026), (0.1, 0.1)), P("s", "screw", (0.02, 0.01, 0.027))),
    ("holder_clamps_platter", P("h", "platter_holder", (0, 0, 0.02), (0.03, 0.03)),
     P("p", "platter", (0.005, 0, 0.01), (0.09, 0.09))),
])
def test_the_shaped_end_is_the_one_whose_outline_makes_the_edge(drive_pack: Pack, rule: str,
                                                                shaped: PartInstance, other: PartInstance) -> None:
    """What the shape check guards is real: without the outline on that end the rule makes no edge."""
    compiled = compile_rule(drive_pack, rule)
    assert compiled.edges_among([shaped, other])
    end = drive_pack.rule(rule).relation.shaped_end
    assert shaped.label in (compiled.after if end == "after" else compiled.before)
    point = P(shaped.id, shaped.label, shaped.position)
    assert compiled.edges_among([point, other]) == []


def test_a_pack_test_that_adds_a_host_without_footprint_fails_with_the_reason(drive_pack: Pack,
                                                                                tmp_path: Path) -> None:
    file = tmp_path / "t.yaml"
    file.write_text("egrap_pack_test: 1\ntests:\n  - name: late lid\n"
                    "    instances: [{id: s1, label: screw, position: [0, 0, 0.027]}]\n"
                    "    then:\n      - add: [{id: lid, label: lid, position: [0, 0, 0.026]}]\n"
                    "        expect: {not_ready: [lid]}\n")
    [result] = run_test_file(drive_pack, file, "t.yaml")
    assert not result.passed
    assert "t.yaml:6:15: tests[0].then[0].add[0]: part 'lid' (lid) has no footprint" in result.failures[0].got


def test_quaternions_near_unit_are_normalised_and_others_refused(drive_pack: Pack) -> None:
    text = scene(", footprint: {extent: [0.1, 0.1]}, orientation: [0, 0, 0, 0.995]")
    lid = parse_scene(text, drive_pack).instances[0]
    assert lid.orientation == (0.0, 0.0, 0.0, 1.0)
    for quat, length in (("[0, 0, 0, 0]", "0"), ("[0, 0, 0.5, 0.5]", "0.707")):
        found = problems(scene(f", footprint: {{extent: [0.1, 0.1]}}, orientation: {quat}"), drive_pack)
        assert len(found) == 1
        assert "instances[0].orientation: orientation " in found[0] and f"has length {length}" in found[0]
    with pytest.raises(InvalidPartError, match="part 'x' \\(screw\\): orientation \\[0, 0, 0, 0\\] is no rotation"):
        P("x", "screw", (0, 0, 0), orientation=(0, 0, 0, 0))


def test_scene_coordinates_are_bounded(drive_pack: Pack) -> None:
    found = problems("egrap_scene: 1\nstart: [0, 0, 20]\ninstances:\n"
                     "  - {label: screw, position: [0, -10.5, 0]}\n"
                     "  - {label: lid, position: [0, 0, 0], footprint: {polygon: [[0, 0], [11, 0], [0, 1]]}}\n",
                     drive_pack)
    assert found == ["scene.yaml:2:15: start[2]: must be at most 10; got 20",
                     "scene.yaml:4:34: instances[0].position[1]: must be at least -10; got -10.5",
                     "scene.yaml:5:70: instances[1].footprint.polygon[1][0]: must be at most 10; got 11"]


def test_exponent_numbers_as_python_json_writes_them_are_coordinates(drive_pack: Pack) -> None:
    text = ('{"egrap_scene": 1, "instances": [{"id": "s", "label": "screw", "position": [1e-05, -2.5E-3, 2.7e-2]}]}')
    [screw] = parse_scene(text, drive_pack).instances
    assert screw.position == (1e-05, -0.0025, 0.027)
