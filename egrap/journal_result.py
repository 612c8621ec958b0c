"""A finished run's result read back from its journal alone, so a run killed after its ``end``
record still gets its report, timeline, Gantt chart and graphs (``egrap teardown --resume``).

The intervals, removals, parts seen, re-opens, recoveries and vanishings are the journal's; the
audit is run again on them; the graphs' edges are the rules' among the parts seen, side by side
(the live run records the edges as parts arrive, so a rebuilt graph may hold an edge to a part that
was gone before the other was seen); the scanner, the number of scans and the faults that struck
are the ``end`` record's.
"""
from __future__ import annotations

from engine.audit.checks import audit_run
from engine.cell.model import Cell
from engine.graph.part_graph import Edge, PartGraph
from engine.loop.journal import JournalState
from engine.loop.teardown import TeardownResult
from engine.loop.verdict import Verdict, judge
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.model import PartInstance, Scene
from engine.scene.sides import sides_in_order, split_by_side


def rule_edges(pack: Pack, parts: list[PartInstance]) -> tuple[Edge, ...]:
    """The edges the pack's rules draw among ``parts``, each side's parts apart."""
    edges: list[Edge] = []
    for side_parts in split_by_side(pack, parts).values():
        graph = PartGraph(pack)
        graph.add(side_parts)
        edges += graph.edges()
    return tuple(sorted(edges))


def result_from_journal(state: JournalState, pack: Pack, cell: Cell, simulated: bool, source: str,
                        scans: int, verdict: Verdict | None, device: str | None = None) -> TeardownResult:
    """The result of the run ``state`` records as ended, its audit run again (by the verdict's truth
    where it has one, else by the counts ``pack`` expects of ``device``); ``source`` is what saw,
    ``scans`` how many scans it made and ``verdict`` whether the device was left empty (all three
    the ``end`` record's; a journal written before verdicts were kept is judged by the pack's
    expected counts against the parts it saw)."""
    seen = list(state.seen.values())
    run = RunResult(tuple(state.intervals), tuple(state.removed), {}, {}, rule_edges(pack, seen), (), simulated,
                    seen=tuple(seen), scans=scans, reopened=tuple(state.reopened),
                    recoveries=tuple(state.recoveries), vanished=tuple(state.vanished))
    scene = Scene(tuple(seen), sides_in_order(pack)[0], source=source)
    judged = verdict if verdict is not None else judge(None, pack, seen, device)
    truth = judged.truth.instances if judged.truth is not None else None
    audit = audit_run(pack, scene, cell, state.intervals, truth=truth, device=device, scans=state.scans)
    stopped = None if judged.passed else judged.stop_reason()
    return TeardownResult(run, tuple(state.intervals), tuple(state.removed), scene, audit, judged, stopped, ())
