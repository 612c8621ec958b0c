"""Each relation on scenes where it must link some pairs and not others, rule by rule.

The rules are the test drive's (tests/data/drive/pack.yaml); the parameters each test relies on are
stated here and checked against the pack first, so the geometry below brackets them on both sides."""
from __future__ import annotations

import pytest

from engine.graph.rules import compile_rule
from engine.pack.model import Pack
from engine.scene.model import PartInstance

P = PartInstance.make
MARGIN = 0.002          # within_footprint: lid_screws_hold_lid, case_bottom_screws_hold_pcb
MAX_DISTANCE = 0.05     # nearest: actuator_screws_hold_actuator
MIN_OVERLAP = 0.1       # covers: holder_clamps_platter, a share of the covered part's area


@pytest.mark.parametrize(("rule", "key", "value"), [
    ("lid_screws_hold_lid", "margin", MARGIN), ("case_bottom_screws_hold_pcb", "margin", MARGIN),
    ("actuator_screws_hold_actuator", "max_distance", MAX_DISTANCE),
    ("holder_clamps_platter", "min_overlap", MIN_OVERLAP)])
def test_the_drive_states_the_parameters_these_tests_use(drive_pack: Pack, rule: str, key: str,
                                                         value: float) -> None:
    assert getattr(drive_pack.rule(rule).relation, key) == value


def test_within_footprint_links_screws_on_the_lid_and_within_the_margin_only(drive_pack: Pack) -> None:
    rule = compile_rule(drive_pack, "lid_screws_hold_lid")
    half = 0.147 / 2
    parts = [P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016)),
             P("on", "screw", (0.07, 0.04, 0.027)),
             P("edge", "screw", (half + 0.75 * MARGIN, 0.0, 0.027)),   # outside the edge, inside the margin
             P("off", "screw", (half + 1.25 * MARGIN, 0.0, 0.027))]    # just beyond the margin
    assert rule.edges_among(parts) == [("edge", "lid"), ("on", "lid")]


def test_within_footprint_links_each_screw_to_its_own_host(drive_pack: Pack) -> None:
    rule = compile_rule(drive_pack, "case_bottom_screws_hold_pcb")
    parts = [P("pcb_a", "pcb", (-0.04, 0, 0.027), (0.06, 0.08)),
             P("pcb_b", "pcb", (0.04, 0, 0.027), (0.06, 0.08)),
             P("a1", "case_bottom_screw", (-0.06, 0.03, 0.028)),
             P("a2", "case_bottom_screw", (-0.02, -0.03, 0.028)),
             P("b1", "case_bottom_screw", (0.06, 0.03, 0.028))]
    assert rule.edges_among(parts) == [("a1", "pcb_a"), ("a2", "pcb_a"), ("b1", "pcb_b")]


def test_within_footprint_follows_a_rotated_footprint(drive_pack: Pack) -> None:
    rule = compile_rule(drive_pack, "lid_screws_hold_lid")
    quarter_turn = (0.0, 0.0, 0.7071068, 0.7071068)
    lid = P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016), orientation=quarter_turn)
    along_y = P("y", "screw", (0.0, 0.07, 0.027))  # inside only once the lid is turned
    along_x = P("x", "screw", (0.07, 0.0, 0.027))
    assert rule.edges_among([lid, along_y, along_x]) == [("y", "lid")]


def test_nearest_links_each_screw_to_the_closest_actuator_within_reach(drive_pack: Pack) -> None:
    rule = compile_rule(drive_pack, "actuator_screws_hold_actuator")
    z = 0.02
    parts = [P("act_a", "actuator", (0.0, 0.0, z)),
             P("act_b", "actuator", (0.06, 0.0, z)),
             P("s_a", "actuator_screw", (0.01, 0.0, z)),
             P("s_b", "actuator_screw", (0.05, 0.01, z)),
             P("reach", "actuator_screw", (0.06 + 0.98 * MAX_DISTANCE, 0.0, z)),  # just within reach of act_b
             P("far", "actuator_screw", (-1.02 * MAX_DISTANCE, 0.0, z))]          # just beyond act_a
    assert rule.edges_among(parts) == [("reach", "act_b"), ("s_a", "act_a"), ("s_b", "act_b")]


def test_covers_needs_height_and_enough_overlap(drive_pack: Pack) -> None:
    rule = compile_rule(drive_pack, "holder_clamps_platter")
    holder, platter = 0.04, 0.1           # square sides; the holder overlaps a platter by holder * width
    needed = MIN_OVERLAP * platter ** 2   # of the covered platter's area

    def beside(width: float) -> float:  # the platter's x at which the overlap is `width` wide
        return (holder + platter) / 2 - width

    parts = [P("holder", "platter_holder", (0.0, 0.0, 0.021), (holder, holder)),
             P("under", "platter", (0.0, 0.0, 0.016), (platter, platter)),
             P("beside", "platter", (0.2, 0.0, 0.016), (platter, platter)),         # no overlap
             P("above", "platter", (0.0, 0.0, 0.030), (platter, platter)),          # the holder is below it
             P("sliver", "platter", (beside(0.9 * needed / holder), 0.0, 0.016), (platter, platter)),
             P("enough", "platter", (0.0, beside(1.1 * needed / holder), 0.016), (platter, platter))]
    assert rule.edges_among(parts) == [("holder", "enough"), ("holder", "under")]


def test_all_links_every_pair_of_the_selected_classes(drive_pack: Pack) -> None:
    rule = compile_rule(drive_pack, "lid_blocks_internals")
    parts = [P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016)),
             P("platter", "platter", (0.5, 0.5, 0.0)),
             P("hs", "platter_holder_screw", (-0.5, 0.0, 0.0)),
             P("pcb", "pcb", (0, 0, 0.0)),          # L3: not an internal part
             P("screw", "screw", (0, 0, 0.027))]    # L1: not an internal part
    assert rule.edges_among(parts) == [("lid", "hs"), ("lid", "platter")]


def test_selectors_match_by_category(minimal_pack: Pack) -> None:
    rule = compile_rule(minimal_pack, "shell_covers_board")
    parts = [P("shell", "shell", (0, 0, 0.02), (0.05, 0.2)), P("board", "board", (0, 0, 0.01), (0.04, 0.15)),
             P("screw", "screw", (0, 0, 0.03), (0.05, 0.2))]   # above the board, but not a cover
    assert rule.edges_among(parts) == [("shell", "board")]
