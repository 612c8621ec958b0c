"""The order of ready parts: the pack's tie-breaks, read in one place for the planner and the scheduler."""
from __future__ import annotations

from collections.abc import Callable, Iterable

from engine.geometry import Vec3
from engine.graph.part_graph import PartGraph
from engine.order.tour import short_tour
from engine.pack.model import Pack

PRIORITY, CRITICAL_PATH, SHORT_MOVE = "priority", "critical_path", "short_move"


def remaining_work(graph: PartGraph, parts: Iterable[str], memo: dict[str, int] | None = None) -> dict[str, int]:
    """For each part, the number of parts on the longest chain it starts (itself included).

    A cycle among parts (geometry the rules cannot order) is cut where it closes, so this
    always ends; the parts on it never become ready and a run reports them as waiting.
    ``memo`` (values already known for this graph) is extended and returned.
    """
    memo = {} if memo is None else memo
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


class OrderingPolicy:
    """The pack's ``tie_breaks`` as one ordering, shared by ``egrap plan`` and ``--schedule``.

    Ready parts compare by ``part_key``: every tie-break except ``short_move``, in the pack's
    order (``priority``: the label's priority, lower first; ``critical_path``: the longer chain of
    parts a part starts first). Parts that tie on all of them go as a short move if the pack lists
    ``short_move`` (the planner: a short tour from the tool; the scheduler: the least travel from
    the arm's pose), and then by id.

    The scheduler adds keys of its own, nowhere else: among parts that tie on ``part_key``, the
    one that unlocks the longer chain of parts (its look-ahead), then fresh work before retries
    (a part's try count); its ``short_move`` weighs a move against the one it saves later; and
    after the id, the arm's name, so that one part offered to two arms is decided the same way
    every run.
    """

    def __init__(self, pack: Pack):
        self.pack = pack
        self.keys = tuple(k for k in pack.tie_breaks if k != SHORT_MOVE)
        unknown = sorted(set(self.keys) - {PRIORITY, CRITICAL_PATH})
        if unknown:
            raise ValueError(f"pack '{pack.name}': unknown tie-break {', '.join(unknown)}")
        self.short_move = SHORT_MOVE in pack.tie_breaks
        self.uses_work = CRITICAL_PATH in self.keys

    def part_key(self, label: str, work: int) -> tuple[int, ...]:
        """The key of a part with ``label`` that starts a chain of ``work`` parts (smaller goes first)."""
        values = {PRIORITY: self.pack.labels[label].priority, CRITICAL_PATH: -work}
        return tuple(values[k] for k in self.keys)


class WorkCache:
    """``remaining_work`` of a graph's parts, recomputed only when the graph's edges change."""

    def __init__(self, graph: PartGraph):
        self.graph = graph
        self._version = -1
        self._memo: dict[str, int] = {}

    @property
    def version(self) -> int:
        """Changes whenever earlier answers may no longer hold."""
        return self.graph.edge_version

    def __call__(self, part_id: str) -> int:
        if self._version != self.graph.edge_version:
            self._memo, self._version = {}, self.graph.edge_version
        found = self._memo.get(part_id)
        if found is None:
            found = remaining_work(self.graph, (part_id,), self._memo)[part_id]
        return found


class Sequencer:
    """Orders the parts of a graph: ``OrderingPolicy`` keys, then a short tour among equals."""

    def __init__(self, pack: Pack):
        self.pack = pack
        self.policy = OrderingPolicy(pack)

    def key_function(self, graph: PartGraph) -> Callable[[str], tuple]:
        """Sort key for parts (smaller first), from every tie-break except short_move."""
        policy = self.policy
        work = WorkCache(graph) if policy.uses_work else (lambda _: 0)
        return lambda p: policy.part_key(graph.instance(p).label, work(p))

    def arrange(self, graph: PartGraph, group: list[str], start: Vec3) -> list[str]:
        """Parts that tie on every key, as a short tour from ``start`` (or by id)."""
        group = sorted(group)
        if not self.policy.short_move or len(group) < 2:
            return group
        points = [graph.instance(p).position for p in group]
        return [group[i] for i in short_tour(start, points)]

    def order(self, graph: PartGraph, start: Vec3, side: str | None = None) -> list[str]:
        """Every part that can go, in a precedence-feasible order; the graph is left as it is."""
        g = graph.graph
        eligible = {p for p in g.nodes if p not in graph.blocked
                    and (side is None or self.pack.side_of(graph.instance(p).label) == side)}
        indegree = {p: g.in_degree(p) for p in eligible}
        key = self.key_function(graph)
        ready: dict[tuple, set[str]] = {}  # the ready parts, by key
        for part in graph.ready:
            if part in eligible:
                ready.setdefault(key(part), set()).add(part)
        order: list[str] = []
        here = start
        while ready:
            best = min(ready)
            group = self.arrange(graph, list(ready.pop(best)), here)
            for n, part in enumerate(group):
                order.append(part)
                here = graph.instance(part).position
                urgent = False
                for succ in g.successors(part):
                    if succ in indegree:
                        indegree[succ] -= 1
                        if indegree[succ] == 0:
                            succ_key = key(succ)
                            ready.setdefault(succ_key, set()).add(succ)
                            urgent = urgent or succ_key < best
                if urgent:  # a more urgent part just became ready: choose again
                    if n + 1 < len(group):
                        ready.setdefault(best, set()).update(group[n + 1:])
                    break
        return order
