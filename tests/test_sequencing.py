"""Sequencer tie-breaks, short tours, resolved actions and their preconditions, the planner."""
from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import replace
from types import MappingProxyType

import pytest

from engine.actions.factory import ActionFactory
from engine.errors import PreconditionError
from engine.graph.part_graph import PartGraph
from engine.order.planner import PlanStep, plan_scene
from engine.order.sequencer import OrderingPolicy, Sequencer
from engine.order.tour import nearest_neighbour, path_length, short_tour, two_opt
from engine.pack.model import Pack, RetryPolicy
from engine.scene.loader import load_scene
from engine.scene.model import PartInstance, Scene
from engine.scene.sides import side_problem
from engine.spatial import PointGrid
from tests.conftest import DRIVE_SCENES, REPO

SHIPPED_SCENES = REPO / "device_packs" / "hdd_3_5" / "scenes"
P = PartInstance.make


def _part_labels(steps: Sequence[PlanStep]) -> list[str]:
    """The labels of ``steps``, each a part's (no reorientation among them)."""
    labels = [s.label for s in steps if s.label is not None]
    assert len(labels) == len(steps), [s.name for s in steps]
    return labels


def test_two_opt_untangles_a_crossing_path() -> None:
    points = [(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)]
    crossed = [0, 1, 2, 3]
    untangled = two_opt((-1.0, 0.0), points, crossed)
    assert path_length((-1.0, 0.0), points, untangled) < path_length((-1.0, 0.0), points, crossed)
    assert math.isclose(path_length((-1.0, 0.0), points, untangled), 4.0)


def test_short_tour_visits_a_row_in_order_from_its_near_end() -> None:
    points = [(x, 0.0) for x in (0.3, 0.1, 0.4, 0.2)]
    assert short_tour((0.0, 0.0), points) == [1, 3, 0, 2]
    assert nearest_neighbour((0.5, 0.0), points) == [2, 0, 3, 1]


def test_fasteners_go_first_then_by_priority(drive_pack: Pack) -> None:
    scene = load_scene(DRIVE_SCENES / "l2_internals.yaml", drive_pack)
    graph = PartGraph(drive_pack)
    graph.add(scene.instances)
    order = Sequencer(drive_pack).order(graph, scene.start)
    labels = [graph.instance(p).label for p in order]
    fasteners = sum(drive_pack.labels[p.label].category == "fastener" for p in scene.instances)
    assert 0 < fasteners < len(labels)
    assert all(drive_pack.labels[label].category == "fastener" for label in labels[:fasteners])
    assert sorted(labels[fasteners:]) == ["actuator", "platter", "platter_holder"]  # priority 3, after 1
    assert order.index("platter_holder") < order.index("platter")
    assert len(graph) == len(scene.instances)  # ordering does not consume the graph


def test_short_move_beats_label_order_for_the_lid_screws(drive_pack: Pack) -> None:
    scene = load_scene(DRIVE_SCENES / "l1_lid.yaml", drive_pack)
    graph = PartGraph(drive_pack)
    graph.add(scene.instances)
    order = Sequencer(drive_pack).order(graph, scene.start)
    screws = [p for p in order if p.startswith("screw")]
    points = [graph.instance(p).position for p in screws]
    by_id = sorted(range(len(screws)), key=lambda i: screws[i])
    assert path_length(scene.start, points, range(len(screws))) < path_length(scene.start, points, by_id)


def test_a_part_that_became_urgent_interrupts_a_tour(minimal_pack: Pack) -> None:
    board_first = replace(minimal_pack.labels["board"], priority=1)  # now more urgent than shells
    pack = replace(minimal_pack, labels=MappingProxyType({**minimal_pack.labels, "board": board_first}))
    graph = PartGraph(pack)
    graph.add([P("shell_a", "shell", (0.0, 0, 0.02), (0.05, 0.2)),
               P("shell_b", "shell", (0.1, 0, 0.02), (0.05, 0.2)),
               P("board", "board", (0.0, 0, 0.01), (0.04, 0.15))])  # under shell_a only
    order = Sequencer(pack).order(graph, (-0.1, 0.0, 0.0))
    assert order == ["shell_a", "board", "shell_b"]  # not shell_a, shell_b, board: the tour was cut


def test_actions_resolve_poses_offsets_and_bins(drive_pack: Pack) -> None:
    # the drive's unscrew_held: approach +25 mm, seat 2 mm deep, hold 50 mm along +x, second retry
    # offset -0.5 mm in x
    graph = PartGraph(drive_pack)
    graph.add([P("s1", "actuator_screw", (0.1, 0.2, 0.03))])
    factory = ActionFactory(drive_pack, bin_poses={"screws": (0.3, -0.2, 0.1)})
    unscrew, drop = factory.for_part(graph, "s1")
    assert unscrew.capability == "screwdriver" and drop.template == "drop_screw"
    approach = unscrew.steps[0]
    assert approach.primitive == "approach" and approach.pose == pytest.approx((0.1, 0.2, 0.055))
    assert unscrew.steps[2].pose == pytest.approx((0.1, 0.2, 0.028))  # seat: 2 mm below the head
    assert unscrew.hold is not None and unscrew.hold.capability == "vacuum"
    assert unscrew.hold.pose == pytest.approx((0.15, 0.2, 0.03))
    assert drop.steps[0].pose == (0.3, -0.2, 0.1)
    retry = factory.for_part(graph, "s1", attempt=2)[0]
    assert retry.id == "s1/unscrew_held#3"
    assert retry.steps[0].pose == pytest.approx((0.0995, 0.2, 0.055))


def test_a_lid_lift_is_refused_while_a_screw_remains(drive_pack: Pack) -> None:
    graph = PartGraph(drive_pack)
    graph.add([P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016)), P("s1", "screw", (0.06, 0.04, 0.027))])
    with pytest.raises(PreconditionError, match=r"cannot act on 'lid': 1 part must go first: "
                                                r"s1 \(lid_screws_hold_lid\)"):
        ActionFactory(drive_pack).for_part(graph, "lid")


@pytest.mark.parametrize("scene, screws, then, in_order", [
    ("l1_lid", 7, ["lid"], ["lid"]),
    ("l2_internals", 12, ["actuator", "platter", "platter_holder"], ["platter_holder", "platter"]),
    ("l3_bottom", 5, ["case", "pcb"], ["pcb", "case"]),
])
def test_the_shipped_hdd_pack_plans_each_layer_in_the_papers_order(hdd_pack: Pack, scene: str, screws: int,
                                                                   then: list[str], in_order: list[str]) -> None:
    """The paper: L1 seven screws, then the lid; L2 twelve screws, then the platter holder before the
    platter, and the actuator once its screws are out; L3 five screws, then the PCB, then the case."""
    plan = plan_scene(hdd_pack, load_scene(SHIPPED_SCENES / f"{scene}.yaml", hdd_pack))
    labels = _part_labels(plan.steps)
    assert all(hdd_pack.labels[label].category == "fastener" for label in labels[:screws])
    assert sorted(labels[screws:]) == then  # exactly that many screws first, then these parts
    assert [label for label in labels if label in in_order] == in_order
    assert not plan.unfinished


def test_the_plan_takes_fasteners_then_their_hosts(drive_pack: Pack) -> None:
    plan = plan_scene(drive_pack, load_scene(DRIVE_SCENES / "l1_lid.yaml", drive_pack))
    assert [s.label for s in plan.steps] == ["screw"] * 7 + ["lid"]
    plan = plan_scene(drive_pack, load_scene(DRIVE_SCENES / "l3_bottom.yaml", drive_pack))
    assert [s.label for s in plan.steps] == ["case_bottom_screw"] * 5 + ["pcb", "case"]
    assert not plan.unfinished


def test_full_teardown_turns_the_drive_over_once_the_top_is_clear(drive_pack: Pack) -> None:
    scene = load_scene(DRIVE_SCENES / "full_teardown.yaml", drive_pack)
    plan = plan_scene(drive_pack, scene)
    kinds = [s.kind for s in plan.steps]
    flip = kinds.index("reorient")
    assert kinds.count("reorient") == 1 and len(plan.steps) == len(scene.instances) + 1
    assert {s.side for s in plan.steps[:flip + 1]} == {"top"}
    assert {drive_pack.side_of(label) for label in _part_labels(plan.steps[flip + 1:])} == {"bottom"}
    assert plan.steps[flip].actions[0].template == drive_pack.reorientations[0].template == "flip_over"
    # the bottom-side parts entered the graph only after the flip: their edges are still recorded
    assert any(e.target == "pcb" for e in plan.edges)


def test_the_minimal_pack_plans_screw_shell_board(minimal_pack: Pack) -> None:
    scene = Scene((P("shell", "shell", (0, 0, 0.02), (0.05, 0.2)), P("board", "board", (0, 0, 0.01), (0.04, 0.15)),
                   P("s1", "screw", (0, 0.09, 0.021))), "front")
    plan = plan_scene(minimal_pack, scene)
    assert plan.part_order == ["s1", "shell", "board"] and not plan.unfinished


@pytest.mark.parametrize("tie_breaks, first_label", [
    (("priority", "short_move"), "actuator_screw"),                      # nearest to the start
    (("priority", "critical_path", "short_move"), "platter_holder_screw"),  # frees a longer chain
])
def test_critical_path_tie_break(drive_pack: Pack, tie_breaks: tuple, first_label: str) -> None:
    pack = replace(drive_pack, tie_breaks=tie_breaks)
    graph = PartGraph(pack)
    graph.add(load_scene(DRIVE_SCENES / "l2_internals.yaml", pack).instances)
    order = Sequencer(pack).order(graph, (0.05, 0.03, 0.03))
    assert graph.instance(order[0]).label == first_label


def _plain_nearest_neighbour(start: tuple, points: list) -> list[int]:
    left, order, here = set(range(len(points))), [], start
    while left:
        nxt = min(left, key=lambda i: (math.dist(here, points[i]), i))
        left.remove(nxt)
        order.append(nxt)
        here = points[nxt]
    return order


@pytest.mark.parametrize("count", [70, 400])
def test_the_grid_tour_is_the_plain_nearest_neighbour_tour(count: int) -> None:
    rng = random.Random(count)
    points = [(rng.uniform(0, 2), rng.uniform(0, 1), rng.choice([0.02, 0.03])) for _ in range(count)]
    points += points[:5]  # equal stops: ties go by index
    start = (0.3, -0.25, 0.2)
    assert nearest_neighbour(start, points) == _plain_nearest_neighbour(start, points)


def test_a_point_grid_lists_points_nearest_first_as_they_come_and_go() -> None:
    rng = random.Random(7)
    grid: PointGrid[str] = PointGrid(0.05)
    present: dict[str, tuple[float, float, float]] = {}
    queries = [(0.22, -0.28, 0.05), (1.5, 0.7, 0.1), (-2.0, 3.0, 0.0)]  # a bin, the middle, far off
    checked = 0
    for _ in range(3000):
        roll = rng.random()
        if roll < 0.55 or not present:
            key = f"p{rng.randrange(500)}"
            present[key] = (rng.uniform(0, 3), rng.uniform(0, 1.5), rng.uniform(0, 0.05))
            grid.insert(key, present[key])
        elif roll < 0.9:
            key = rng.choice(sorted(present))
            del present[key]
            grid.remove(key)
        else:
            query = rng.choice(queries)
            expected = sorted((math.dist(query, p), k) for k, p in present.items())
            listed = grid.nearest_first(query)
            taken = [next(listed) for _ in range(min(len(expected), rng.choice([1, 5, 10**6])))]
            assert taken == expected[:len(taken)]
            checked += 1
    assert checked > 100 and len(grid) > 50


def test_the_ordering_policy_reads_the_packs_tie_breaks_in_order(drive_pack: Pack) -> None:
    chain_first = OrderingPolicy(replace(drive_pack, tie_breaks=("critical_path", "priority", "short_move")))
    priority_only = OrderingPolicy(drive_pack)
    assert chain_first.part_key("lid", 5) == (-5, 2) and chain_first.uses_work and chain_first.short_move
    assert priority_only.part_key("lid", 5) == (2,) and not priority_only.uses_work


def test_a_retry_policy_retries_its_reasons_while_tries_remain() -> None:
    policy = RetryPolicy(tries=3, on=frozenset({"slip"}))
    assert policy.may_retry("slip", 0) and policy.may_retry("slip", 1) and not policy.may_retry("slip", 2)
    assert not policy.may_retry("lost_suction", 0)
    assert RetryPolicy(tries=2).may_retry("anything", 0)  # an empty `on` retries every reason
    assert not RetryPolicy().may_retry("slip", 0)
    assert policy.gave_up("unscrew", "slip", 2) == "unscrew failed: slip on try 3 of 3"


def test_one_side_check_names_the_sides(drive_pack: Pack) -> None:
    assert side_problem(drive_pack, "top") is None
    assert side_problem(drive_pack, "botom") == ("side 'botom' is not a side of pack 'test_drive' "
                                                 "(sides: top, bottom); "
                                               "did you mean 'bottom'?")
