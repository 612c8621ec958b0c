"""The live graph: incremental updates agree with a rebuild, the ready set stays right."""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine.errors import EgrapError
from engine.graph.part_graph import PartGraph
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.scene.model import PartInstance
from engine.scene.shape_check import rules_testing_shape
from tests.conftest import DRIVE

DRIVE_PACK = load_pack(DRIVE)  # the test drive: every relation, two rules on one pair
LABELS = sorted(DRIVE_PACK.labels)
P = PartInstance.make


def _snapshot(graph: PartGraph) -> tuple[list, set]:
    return graph.edges(), set(graph.ready)


def _rebuilt(pack: Pack, graph: PartGraph) -> PartGraph:
    fresh = PartGraph(pack)
    fresh.add(sorted(graph.instances(), key=lambda p: p.id))
    return fresh


SHAPED = {label for label in LABELS if rules_testing_shape(DRIVE_PACK, label)}  # outlines a rule tests need an area
coordinate = st.floats(-0.06, 0.06, allow_nan=False).map(lambda v: round(v, 3))
part = st.builds(lambda label, x, y, z, ex, ey: (label, (x, y, round(z / 4, 3)),
                                                 (ex or 0.005, ey or 0.005) if label in SHAPED else (ex, ey)),
                 st.sampled_from(LABELS), coordinate, coordinate, coordinate,
                 st.sampled_from([0.0, 0.005, 0.03, 0.1]), st.sampled_from([0.0, 0.005, 0.03, 0.1]))
operation = st.one_of(st.tuples(st.just("add"), st.lists(part, min_size=1, max_size=6)),
                      st.tuples(st.just("remove"), st.integers(0, 1000), st.integers(1, 3)))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(operation, min_size=1, max_size=14))
def test_any_adds_and_removes_match_a_rebuild(operations: list) -> None:
    graph = PartGraph(DRIVE_PACK)
    serial = 0
    for op in operations:
        if op[0] == "add":
            batch = []
            for label, position, extent in op[1]:
                serial += 1
                batch.append(P(f"p{serial}", label, position, extent))
            graph.add(batch)
        elif len(graph):
            ids = sorted(p.id for p in graph.instances())
            start, count = op[1] % len(ids), op[2]
            graph.remove(ids[start:start + count])
        assert _snapshot(graph) == _snapshot(_rebuilt(DRIVE_PACK, graph))


def test_a_part_listed_twice_in_one_removal_is_removed_once(drive_pack: Pack) -> None:
    graph = PartGraph(drive_pack)
    graph.add([P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016)), P("s1", "screw", (0.06, 0.04, 0.027))])
    assert graph.remove(["s1", "s1"]) == {"lid"}
    assert set(graph.ready) == {"lid"}


def test_remaining_work_ends_even_on_a_cycle(drive_pack: Pack) -> None:
    from engine.order.sequencer import remaining_work

    graph = PartGraph(drive_pack)
    graph.add([P("a", "screw", (0, 0, 0)), P("b", "screw", (0.01, 0, 0)), P("c", "screw", (0.02, 0, 0))])
    # a valid pack cannot make a cycle (the validator refuses class cycles); inject one to be sure
    graph.graph.add_edges_from([("a", "b"), ("b", "a"), ("b", "c")])
    work = remaining_work(graph, ["a"])
    assert work == {"c": 1, "b": 2, "a": 3}


def test_removing_the_last_screw_readies_the_lid(drive_pack: Pack) -> None:
    graph = PartGraph(drive_pack)
    graph.add([P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016)),
               P("s1", "screw", (0.06, 0.04, 0.027)), P("s2", "screw", (-0.06, 0.04, 0.027))])
    assert set(graph.ready) == {"s1", "s2"}
    assert graph.remove(["s1"]) == set()
    assert graph.remove(["s2"]) == {"lid"}
    assert set(graph.ready) == {"lid"}


def test_a_blocked_part_leaves_the_ready_set_and_its_successor_waits(drive_pack: Pack) -> None:
    graph = PartGraph(drive_pack)
    graph.add([P("lid", "lid", (0, 0, 0.026), (0.147, 0.1016)), P("s1", "screw", (0.06, 0.04, 0.027))])
    assert graph.mark_failed("s1", "failed_engagement") == 1
    assert "s1" in graph.ready  # a failure is retried: still ready
    graph.mark_blocked("s1", "no engagement after 4 tries")
    assert set(graph.ready) == set()
    assert [e.source for e in graph.predecessors("lid")] == ["s1"]


def test_edges_from_two_rules_on_one_pair_keep_both_names(drive_pack: Pack) -> None:
    # the drive links pcb -> case by pcb_before_case (all) and, where the board lies on the case,
    # by pcb_lies_on_case (covers)
    assert {r.name for r in drive_pack.rules if r.before.labels == {"pcb"} and r.after.labels == {"case"}} == {
        "pcb_before_case", "pcb_lies_on_case"}
    graph = PartGraph(drive_pack)
    graph.add([P("case", "case", (0, 0, 0), (0.147, 0.1016)), P("pcb", "pcb", (0.01, 0, 0.027), (0.1, 0.07)),
               P("spare_pcb", "pcb", (0.5, 0, 0.027), (0.1, 0.07))])  # beside the case: not on it
    assert {(e.source, e.target): e.rules for e in graph.edges()} == {
        ("pcb", "case"): ("pcb_before_case", "pcb_lies_on_case"),
        ("spare_pcb", "case"): ("pcb_before_case",)}
    graph.remove(["spare_pcb"])
    assert [(e.source, e.rules) for e in graph.predecessors("case")] == [
        ("pcb", ("pcb_before_case", "pcb_lies_on_case"))]


def test_bad_updates_are_refused(drive_pack: Pack) -> None:
    graph = PartGraph(drive_pack)
    graph.add([P("s1", "screw", (0, 0, 0))])
    with pytest.raises(EgrapError, match="part 's1' is already in the graph"):
        graph.add([P("s1", "screw", (0, 0, 0))])
    with pytest.raises(EgrapError, match="no part 'nope' in the graph"):
        graph.remove(["nope"])
    with pytest.raises(EgrapError, match="part 'twin' is already in the graph"):
        graph.add([P("twin", "screw", (0, 0, 0)), P("twin", "screw", (1, 0, 0))])
    assert "twin" not in graph  # a refused batch changes nothing
    with pytest.raises(EgrapError, match="no part 'nope' in the graph"):
        graph.remove(["s1", "nope"])
    assert "s1" in graph
    with pytest.raises(EgrapError, match="no part 'ghost' in the graph"):
        graph.mark_blocked("ghost", "why")
    with pytest.raises(EgrapError, match="label 'bolt' is not declared by pack 'test_drive'"):
        graph.add([P("b", "bolt", (0, 0, 0))])
