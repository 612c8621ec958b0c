"""The live part graph: nodes are present instances, edges say which must go first.

Updates are incremental: adding instances computes only their edges, removing
one touches only its neighbours, and the ready set (present, unblocked, no
incoming edge) is maintained as the graph changes rather than re-scanned.
"""
from __future__ import annotations

import gc
from collections.abc import Iterable, Iterator, Set
from contextlib import contextmanager

import networkx as nx

from engine.errors import EgrapError
from engine.graph.edge import Edge
from engine.graph.rules import EdgeDelta, PartIndex, compile_rules
from engine.pack.model import Pack
from engine.scene.model import PartInstance
from engine.scene.shape_check import require_shapes

_LARGE_BATCH = 1000


@contextmanager
def _collector_paused(pause: bool) -> Iterator[None]:
    """Large builds allocate many objects and free none: cyclic GC passes would only cost time."""
    was_enabled = gc.isenabled()
    if pause:
        gc.disable()
    try:
        yield
    finally:
        if pause and was_enabled:
            gc.enable()


class _ReadOnlySet(Set[str]):
    """A live, read-only view of a set."""

    __slots__ = ("_items",)

    def __init__(self, items: set[str]):
        self._items = items

    def __contains__(self, item: object) -> bool:
        return item in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)


class PartGraph:
    """Precedence and access edges among the present parts of one device."""

    def __init__(self, pack: Pack, *, cell_size: float = 0.05):
        self.pack = pack
        self.rules = compile_rules(pack)
        self.index = PartIndex(cell_size)
        self.graph = nx.DiGraph()
        self._ready: set[str] = set()
        self.blocked: dict[str, str] = {}
        self.held_back: dict[str, str] = {}  # parts kept from starting for now, and why (the loop's expectations)
        self.failures: dict[str, list[str]] = {}
        self._departed: dict[tuple[str, str], set[str]] = {}  # edges that left with their parts
        self.edge_version = 0  # changes whenever a present part's chain of successors may have changed
        self._ready_changes: set[str] | None = None  # parts whose readiness may have changed, if tracked

    # -- queries -----------------------------------------------------------------------------
    def __contains__(self, part_id: object) -> bool:
        return part_id in self.index.instances

    def __len__(self) -> int:
        return len(self.index.instances)

    @property
    def ready(self) -> Set[str]:
        """Present, unblocked parts with no incoming edge (a live view)."""
        return _ReadOnlySet(self._ready)

    def instance(self, part_id: str) -> PartInstance:
        return self.index.instances[part_id]

    def instances(self) -> Iterable[PartInstance]:
        return self.index.instances.values()

    def predecessors(self, part_id: str) -> list[Edge]:
        """The edges into ``part_id``: what must still go before it."""
        return sorted(Edge(a, part_id, tuple(sorted(self.graph[a][part_id]["rules"])))
                      for a in self.graph.predecessors(part_id))

    def why_not_ready(self, part_id: str) -> str | None:
        """Why a present part is not ready (blocked, or what must still go first, by the rules that
        put it first: ``waits for screw_1, screw_2 (lid_screws_hold_lid)``); None if it is. The one
        explanation the planner and the scheduler both give."""
        self._require(part_id)
        if part_id in self.blocked:
            return f"blocked: {self.blocked[part_id]}"
        if part_id in self.held_back:
            return f"held back: {self.held_back[part_id]}"
        by_rules: dict[tuple[str, ...], list[str]] = {}
        for edge in self.predecessors(part_id):
            by_rules.setdefault(edge.rules, []).append(edge.source)
        waits = [f"{', '.join(sources)} ({'/'.join(rules)})" for rules, sources in by_rules.items()]
        return f"waits for {'; '.join(waits)}" if waits else None

    def edges(self) -> list[Edge]:
        return sorted(Edge(a, b, tuple(sorted(d["rules"]))) for a, b, d in self.graph.edges(data=True))

    def edge_record(self) -> list[Edge]:
        """The edges present now and those that left with a removed part: what every removal had to
        respect (an edge a rule withdrew, such as a re-linked 'nearest', is not on record)."""
        record = {pair: set(rules) for pair, rules in self._departed.items()}
        for a, b, data in self.graph.edges(data=True):
            record.setdefault((a, b), set()).update(data["rules"])
        return sorted(Edge(a, b, tuple(sorted(rules))) for (a, b), rules in record.items())

    def track_ready_changes(self) -> None:
        """From now on, note every part whose readiness may change (see ``take_ready_changes``)."""
        self._ready_changes = set()

    def take_ready_changes(self) -> set[str]:
        """The parts whose readiness may have changed since the last call (present or not)."""
        if self._ready_changes is None:
            raise EgrapError("ready changes are not tracked on this graph: call track_ready_changes() first")
        changed, self._ready_changes = self._ready_changes, set()
        return changed

    def _note(self, part_ids: Iterable[str]) -> None:
        if self._ready_changes is not None:
            self._ready_changes.update(part_ids)

    # -- updates -----------------------------------------------------------------------------
    def add(self, parts: Iterable[PartInstance]) -> None:
        """Insert newly observed parts; only edges that involve them are computed. A part whose
        footprint a rule tests must have one with an area (InvalidPartError, nothing added)."""
        new = list(parts)
        require_shapes(self.pack, new)
        for rule in self.rules:
            rule.require(new)
        with _collector_paused(len(new) > _LARGE_BATCH):
            self._add(new)

    def _add(self, new: list[PartInstance]) -> None:
        by_label: dict[str, list[PartInstance]] = {}
        seen: set[str] = set()
        for part in new:
            if part.id in self.index or part.id in seen:
                raise EgrapError(f"part '{part.id}' is already in the graph")
            seen.add(part.id)
            if part.label not in self.pack.labels:
                raise EgrapError(f"label '{part.label}' is not declared by pack '{self.pack.name}'")
            by_label.setdefault(part.label, []).append(part)
        for part in new:
            self.index.add(part)
        ids = [part.id for part in new]
        self.graph.add_nodes_from(ids)
        self._ready.update(ids)
        self._note(ids)
        self.edge_version += 1
        for rule in self.rules:
            mine = [part for label in sorted(rule.labels & by_label.keys()) for part in by_label[label]]
            if mine:
                self._apply(rule.name, rule.on_added(self.index, mine))

    def remove(self, part_ids: Iterable[str]) -> set[str]:
        """Take parts out (removed by an action, or no longer seen); returns the newly ready ones."""
        ids = list(dict.fromkeys(part_ids))
        missing = [p for p in ids if p not in self.index]
        if missing:
            raise EgrapError(f"no part {', '.join(repr(p) for p in missing)} in the graph")
        gone = []
        touched: set[str] = set()
        departed = self._departed
        for part_id in ids:
            successors = self.graph.succ[part_id]
            for b, data in successors.items():
                departed[(part_id, b)] = data["rules"]  # the set leaves the graph with the edge
            for a, data in self.graph.pred[part_id].items():
                departed[(a, part_id)] = data["rules"]
            touched.update(successors)
            if self.graph.pred[part_id]:
                self.edge_version += 1  # the parts before it lose a link of their chains
            self.graph.remove_node(part_id)
            self._ready.discard(part_id)
            self.blocked.pop(part_id, None)
            self.held_back.pop(part_id, None)
            self.failures.pop(part_id, None)
            gone.append(self.index.remove(part_id))
        labels = {part.label for part in gone}
        for rule in self.rules:
            if rule.labels & labels:
                self._apply(rule.name, rule.on_removed(self.index, gone))
        newly = {p for p in touched if p in self.index and self._is_free(p)}
        self._ready |= newly
        self._note(ids)
        self._note(newly)
        return newly

    def mark_failed(self, part_id: str, reason: str) -> int:
        """Record a failed attempt (the part stays ready for a retry); returns the failure count."""
        self._require(part_id)
        self.failures.setdefault(part_id, []).append(reason)
        return len(self.failures[part_id])

    def mark_blocked(self, part_id: str, reason: str) -> None:
        """Give up on a part: it leaves the ready set and its successors keep waiting."""
        self._require(part_id)
        self.blocked[part_id] = reason
        self._ready.discard(part_id)
        self._note((part_id,))

    def hold_back(self, part_id: str, why: str) -> None:
        """Keep a part from being ready until ``let_through`` (what holds it may not all be seen yet)."""
        self._require(part_id)
        self.held_back[part_id] = why
        self._ready.discard(part_id)
        self._note((part_id,))

    def let_through(self, part_id: str) -> None:
        """A part held back may go again (ready once nothing else keeps it)."""
        self._require(part_id)
        if self.held_back.pop(part_id, None) is not None and self._is_free(part_id):
            self._ready.add(part_id)
        self._note((part_id,))

    # -- internals ---------------------------------------------------------------------------
    def _require(self, part_id: str) -> None:
        if part_id not in self.index:
            raise EgrapError(f"no part '{part_id}' in the graph")

    def _is_free(self, part_id: str) -> bool:
        return part_id not in self.blocked and part_id not in self.held_back and self.graph.in_degree(part_id) == 0

    def _apply(self, rule: str, delta: EdgeDelta) -> None:
        graph = self.graph
        if delta.add or delta.remove:
            self.edge_version += 1
            self._note(b for _, b in delta.add | delta.remove)
        for a, b in delta.remove:
            rules = graph[a][b]["rules"]
            rules.discard(rule)
            if not rules:
                graph.remove_edge(a, b)
                if self._is_free(b):
                    self._ready.add(b)
        fresh = []
        for a, b in delta.add:
            if graph.has_edge(a, b):
                graph[a][b]["rules"].add(rule)
            else:
                fresh.append((a, b, {"rules": {rule}}))
        graph.add_edges_from(fresh)
        self._ready.difference_update(b for _, b, _ in fresh)
