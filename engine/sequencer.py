"""Precedence-feasible orders of the parts in a graph, with the pack's tie-breaks."""
from __future__ import annotations

from typing import Callable, Iterable

from engine.geometry import Vec3
from engine.pack_model import Pack
from engine.part_graph import PartGraph
from engine.tour import short_tour

SHORT_MOVE = "short_move"


def remaining_work(graph: PartGraph, parts: Iterable[str]) -> dict[str, int]:
    """For each part, the number of parts on the longest chain it starts (itself included).

    A cycle among parts (geometry the rules cannot order) is cut where it closes, so this
    always ends; the parts on it never become ready and a run reports them as waiting.
    """
    memo: dict[str, int] = {}
    open_nodes: set[str] = set()
    g = graph.graph
    for root in parts:
        stack = [(root, False)]
        while stack:
            node, expanded = stack.pop()
            if expanded:
                open_nodes.discard(node)
                memo[node] = 1 + max((memo.get(s, 0) for s in g.successors(node)), default=0)
                continue
            if node in memo or node in open_nodes:
                continue
            open_nodes.add(node)
            stack.append((node, True))
            stack.extend((s, False) for s in g.successors(node) if s not in memo and s not in open_nodes)
    return memo


class Sequencer:
    """Orders ready parts: keys from the pack's tie_breaks, then a short tour among equals."""

    def __init__(self, pack: Pack):
        self.pack = pack
        self.keys = [k for k in pack.tie_breaks if k != SHORT_MOVE]
        self.short_move = SHORT_MOVE in pack.tie_breaks

    def key_function(self, graph: PartGraph, parts: Iterable[str]) -> Callable[[str], tuple]:
        """Sort key for parts (smaller first), from every tie-break except short_move."""
        labels = self.pack.labels
        work = remaining_work(graph, parts) if "critical_path" in self.keys else {}
        getters = {
            "priority": lambda p: labels[graph.instance(p).label].priority,
            "critical_path": lambda p: -work[p],
        }
        chosen = [getters[k] for k in self.keys]
        return lambda p: tuple(get(p) for get in chosen)

    def arrange(self, graph: PartGraph, group: list[str], start: Vec3) -> list[str]:
        """Parts that tie on every key, as a short tour from ``start`` (or by id)."""
        group = sorted(group)
        if not self.short_move or len(group) < 2:
            return group
        points = [graph.instance(p).position for p in group]
        return [group[i] for i in short_tour(start, points)]

    def order(self, graph: PartGraph, start: Vec3, side: str | None = None) -> list[str]:
        """Every part that can go, in a precedence-feasible order; the graph is left as it is."""
        g = graph.graph
        eligible = {p for p in g.nodes if p not in graph.blocked
                    and (side is None or self.pack.side_of(graph.instance(p).label) == side)}
        indegree = {p: g.in_degree(p) for p in eligible}
        ready = {p for p in graph.ready if p in eligible}
        key = self.key_function(graph, eligible)
        order: list[str] = []
        here = start
        while ready:
            best = min(key(p) for p in ready)
            group = [p for p in ready if key(p) == best]
            for part in self.arrange(graph, group, here):
                ready.discard(part)
                order.append(part)
                here = graph.instance(part).position
                freed = []
                for succ in g.successors(part):
                    if succ in indegree:
                        indegree[succ] -= 1
                        if indegree[succ] == 0:
                            freed.append(succ)
                ready.update(freed)
                if any(key(p) < best for p in freed):
                    break  # a more urgent part just became ready: choose again
        return order
