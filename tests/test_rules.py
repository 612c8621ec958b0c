"""Each relation on scenes where it must link some pairs and not others, rule by rule."""
from __future__ import annotations

from engine.pack_model import Pack
from engine.rules import compile_rule
from engine.scene import PartInstance

P = PartInstance.make


def test_within_footprint_links_screws_on_the_lid_only(hdd_pack: Pack) -> None:
    rule = compile_rule(hdd_pack, "lid_screws_hold_lid")
    parts = [P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016)),
             P("on", "screw", (0.07, 0.04, 0.027)),
             P("edge", "screw", (0.0755, 0.0, 0.027)),     # 2 mm outside the edge, inside the 3 mm margin
             P("off", "screw", (0.080, 0.0, 0.027))]       # 6.5 mm outside: no
    assert rule.edges_among(parts) == [("edge", "lid"), ("on", "lid")]


def test_within_footprint_links_each_screw_to_its_own_host(hdd_pack: Pack) -> None:
    rule = compile_rule(hdd_pack, "case_bottom_screws_hold_pcb")
    parts = [P("pcb_a", "pcb", (-0.04, 0, 0.027), (0.06, 0.08)),
             P("pcb_b", "pcb", (0.04, 0, 0.027), (0.06, 0.08)),
             P("a1", "case_bottom_screw", (-0.06, 0.03, 0.028)),
             P("a2", "case_bottom_screw", (-0.02, -0.03, 0.028)),
             P("b1", "case_bottom_screw", (0.06, 0.03, 0.028))]
    assert rule.edges_among(parts) == [("a1", "pcb_a"), ("a2", "pcb_a"), ("b1", "pcb_b")]


def test_within_footprint_follows_a_rotated_footprint(hdd_pack: Pack) -> None:
    rule = compile_rule(hdd_pack, "lid_screws_hold_lid")
    quarter_turn = (0.0, 0.0, 0.7071068, 0.7071068)
    lid = P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016), orientation=quarter_turn)
    along_y = P("y", "screw", (0.0, 0.07, 0.027))  # inside only once the lid is turned
    along_x = P("x", "screw", (0.07, 0.0, 0.027))
    assert rule.edges_among([lid, along_y, along_x]) == [("y", "lid")]


def test_nearest_links_each_screw_to_the_closest_actuator_within_reach(hdd_pack: Pack) -> None:
    rule = compile_rule(hdd_pack, "actuator_screws_hold_actuator")
    parts = [P("act_a", "actuator", (0.0, 0.0, 0.018)),
             P("act_b", "actuator", (0.06, 0.0, 0.018)),
             P("s_a", "actuator_screw", (0.01, 0.0, 0.02)),
             P("s_b", "actuator_screw", (0.05, 0.01, 0.02)),
             P("far", "actuator_screw", (0.30, 0.0, 0.02))]  # beyond max_distance 0.08
    assert rule.edges_among(parts) == [("s_a", "act_a"), ("s_b", "act_b")]


def test_covers_needs_height_and_overlap(hdd_pack: Pack) -> None:
    rule = compile_rule(hdd_pack, "holder_clamps_platter")
    parts = [P("holder", "platter_holder", (0.0, 0.0, 0.021), (0.03, 0.03)),
             P("under", "platter", (0.0, 0.0, 0.016), (0.095, 0.095)),
             P("beside", "platter", (0.2, 0.0, 0.016), (0.095, 0.095)),      # no overlap
             P("above", "platter", (0.0, 0.0, 0.030), (0.095, 0.095)),       # holder is below it
             P("sliver", "platter", (0.092, 0.0, 0.016), (0.095, 0.095))]    # overlap < 5 % of its area
    assert rule.edges_among(parts) == [("holder", "under")]


def test_all_links_every_pair_of_the_selected_classes(hdd_pack: Pack) -> None:
    rule = compile_rule(hdd_pack, "lid_blocks_internals")
    parts = [P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016)),
             P("platter", "platter", (0.5, 0.5, 0.0)),
             P("hs", "platter_holder_screw", (-0.5, 0.0, 0.0)),
             P("pcb", "pcb", (0, 0, 0.0)),          # L3: not an internal part
             P("screw", "screw", (0, 0, 0.027))]    # L1: not an internal part
    assert rule.edges_among(parts) == [("lid", "hs"), ("lid", "platter")]


def test_selectors_match_by_category(minimal_pack: Pack) -> None:
    rule = compile_rule(minimal_pack, "shell_covers_board")
    parts = [P("shell", "shell", (0, 0, 0.02), (0.05, 0.2)), P("board", "board", (0, 0, 0.01), (0.04, 0.15))]
    assert rule.edges_among(parts) == [("shell", "board")]
