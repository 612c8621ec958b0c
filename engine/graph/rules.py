"""Class-level rules compiled into edge generators.

Each compiled rule, given the instances just added (or removed), returns only
the edges that involve them, as an :class:`EdgeDelta`.  Candidate pairs come
from a spatial index, never from an all-pairs loop.
"""
from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

from engine.errors import EgrapError, InvalidPartError
from engine.geometry import distance
from engine.pack.model import Pack, Rule
from engine.scene.model import PartInstance
from engine.scene.sequences import sequence_order
from engine.spatial import BBox, GridIndex

Pair = tuple[str, str]


@dataclass(slots=True)
class EdgeDelta:
    add: set[Pair] = field(default_factory=set)
    remove: set[Pair] = field(default_factory=set)


class PartIndex:
    """The present instances, by id and in one spatial index per label."""

    def __init__(self, cell_size: float = 0.05):
        self.cell_size = cell_size
        self.instances: dict[str, PartInstance] = {}
        self._grids: dict[str, GridIndex] = {}

    def __contains__(self, part_id: str) -> bool:
        return part_id in self.instances

    def add(self, part: PartInstance) -> None:
        self.instances[part.id] = part
        grid = self._grids.get(part.label)
        if grid is None:
            grid = self._grids[part.label] = GridIndex(self.cell_size)
        grid.insert(part.id, part.footprint.bbox)

    def remove(self, part_id: str) -> PartInstance:
        part = self.instances.pop(part_id)
        self._grids[part.label].remove(part_id)
        return part

    def of_labels(self, labels: Iterable[str]) -> Iterator[PartInstance]:
        for label in labels:
            for part_id in self._grids.get(label, ()):
                yield self.instances[part_id]

    def overlapping(self, labels: Iterable[str], box: BBox) -> Iterator[PartInstance]:
        for label in labels:
            grid = self._grids.get(label)
            if grid:
                for part_id in grid.overlapping(box):
                    yield self.instances[part_id]

    def near(self, labels: Iterable[str], part: PartInstance, radius: float) -> Iterator[PartInstance]:
        x, y = part.xy
        return self.overlapping(labels, (x - radius, y - radius, x + radius, y + radius))


def _grow(box: BBox, margin: float) -> BBox:
    return (box[0] - margin, box[1] - margin, box[2] + margin, box[3] + margin)


class CompiledRule(ABC):
    """One pack rule, ready to generate the edges of instances as they come and go."""

    def __init__(self, rule: Rule, before: frozenset[str], after: frozenset[str]):
        self.rule = rule
        self.name = rule.name
        self.before = before
        self.after = after

    @property
    def labels(self) -> frozenset[str]:
        return self.before | self.after

    @abstractmethod
    def on_added(self, index: PartIndex, new: Sequence[PartInstance]) -> EdgeDelta:
        """Edges involving ``new`` (already in ``index``), and any edges they replace."""

    def on_removed(self, index: PartIndex, gone: Sequence[PartInstance]) -> EdgeDelta:
        """Edges that appear because ``gone`` left (edges *of* ``gone`` vanish with them)."""
        return EdgeDelta()

    def require(self, new: Sequence[PartInstance]) -> None:  # noqa: B027 - a hook: most rules order any part
        """Refuse (InvalidPartError) parts this rule cannot order, before any of them is added."""

    def edges_among(self, instances: Iterable[PartInstance], cell_size: float = 0.05) -> list[Pair]:
        """Apply this rule alone to a handful of instances (for unit tests of a pack rule)."""
        index = PartIndex(cell_size)
        parts = list(instances)
        for part in parts:
            index.add(part)
        return sorted(self.on_added(index, parts).add)


class PairwiseRule(CompiledRule):
    """A relation decided pair by pair; subclasses give the candidates and the test."""

    def on_added(self, index: PartIndex, new: Sequence[PartInstance]) -> EdgeDelta:
        delta = EdgeDelta()
        new_ids = {p.id for p in new}
        for part in new:
            if part.label in self.before:  # pairs with every present B, new ones included
                delta.add.update((part.id, b.id) for b in self.candidates_after(index, part)
                                 if b.id != part.id and self.links(part, b))
            if part.label in self.after:  # pairs with the A's that were already there
                delta.add.update((a.id, part.id) for a in self.candidates_before(index, part)
                                 if a.id not in new_ids and self.links(a, part))
        return delta

    @abstractmethod
    def candidates_after(self, index: PartIndex, a: PartInstance) -> Iterable[PartInstance]: ...

    @abstractmethod
    def candidates_before(self, index: PartIndex, b: PartInstance) -> Iterable[PartInstance]: ...

    @abstractmethod
    def links(self, a: PartInstance, b: PartInstance) -> bool:
        """Whether ``a`` must go before ``b`` under this rule."""


class AllRule(PairwiseRule):
    """Every A before every B."""

    def candidates_after(self, index: PartIndex, a: PartInstance) -> Iterable[PartInstance]:
        return index.of_labels(self.after)

    def candidates_before(self, index: PartIndex, b: PartInstance) -> Iterable[PartInstance]:
        return index.of_labels(self.before)

    def links(self, a: PartInstance, b: PartInstance) -> bool:
        return True


class WithinFootprintRule(PairwiseRule):
    """A before B when A's position lies inside B's footprint grown by the margin."""

    def candidates_after(self, index: PartIndex, a: PartInstance) -> Iterable[PartInstance]:
        return index.near(self.after, a, self.rule.relation.margin)

    def candidates_before(self, index: PartIndex, b: PartInstance) -> Iterable[PartInstance]:
        return index.overlapping(self.before, _grow(b.footprint.bbox, self.rule.relation.margin))

    def links(self, a: PartInstance, b: PartInstance) -> bool:
        return b.footprint.distance_outside(a.xy) <= self.rule.relation.margin


class CoversRule(PairwiseRule):
    """A before B when A lies above B and their footprints overlap enough."""

    def candidates_after(self, index: PartIndex, a: PartInstance) -> Iterable[PartInstance]:
        return index.overlapping(self.after, a.footprint.bbox)

    def candidates_before(self, index: PartIndex, b: PartInstance) -> Iterable[PartInstance]:
        return index.overlapping(self.before, b.footprint.bbox)

    def links(self, a: PartInstance, b: PartInstance) -> bool:
        relation = self.rule.relation
        if a.position[2] - b.position[2] <= relation.min_height:
            return False
        lower_area = b.footprint.area
        if lower_area == 0:
            return a.footprint.distance_outside(b.xy) == 0
        overlap = a.footprint.overlap_area(b.footprint)
        return overlap > 0 and overlap >= relation.min_overlap * lower_area


class NearestRule(CompiledRule):
    """Each A before its nearest B (3D distance, ties by id), if one lies within max_distance."""

    def __init__(self, rule: Rule, before: frozenset[str], after: frozenset[str]):
        super().__init__(rule, before, after)
        self.target: dict[str, tuple[float, str]] = {}
        self.sources: dict[str, set[str]] = {}

    def _nearest(self, index: PartIndex, a: PartInstance) -> tuple[float, str] | None:
        """The closest B within max_distance, searching outwards in growing squares."""
        limit = self.rule.relation.max_distance
        radius = min(index.cell_size, limit)
        while True:
            best = min(((distance(a.position, b.position), b.id) for b in index.near(self.after, a, radius)
                        if b.id != a.id), default=None)
            if best is not None and best[0] <= radius:
                return best  # nothing outside the square can be closer than its half-width
            if radius >= limit:
                return None
            radius = min(2 * radius, limit)

    def _link(self, a_id: str, choice: tuple[float, str], delta: EdgeDelta) -> None:
        old = self.target.get(a_id)
        if old is not None:
            self.sources[old[1]].discard(a_id)
            if (a_id, old[1]) in delta.add:  # made earlier in this same delta: just take it back
                delta.add.discard((a_id, old[1]))
            else:
                delta.remove.add((a_id, old[1]))
        self.target[a_id] = choice
        self.sources.setdefault(choice[1], set()).add(a_id)
        delta.add.add((a_id, choice[1]))
        delta.remove.discard((a_id, choice[1]))

    def on_added(self, index: PartIndex, new: Sequence[PartInstance]) -> EdgeDelta:
        delta = EdgeDelta()
        new_ids = {p.id for p in new}
        for part in new:
            if part.label in self.before:
                choice = self._nearest(index, part)
                if choice is not None:
                    self._link(part.id, choice, delta)
        limit = self.rule.relation.max_distance
        for part in new:
            if part.label not in self.after:
                continue
            for a in index.near(self.before, part, limit):
                if a.id in new_ids or a.id == part.id:
                    continue
                choice = (distance(a.position, part.position), part.id)
                current = self.target.get(a.id)
                if choice[0] <= limit and (current is None or choice < current):
                    self._link(a.id, choice, delta)
        return delta

    def on_removed(self, index: PartIndex, gone: Sequence[PartInstance]) -> EdgeDelta:
        delta = EdgeDelta()
        for part in gone:
            old = self.target.pop(part.id, None)
            if old is not None:
                self.sources[old[1]].discard(part.id)
        for part in gone:
            for a_id in sorted(self.sources.pop(part.id, ())):
                del self.target[a_id]
                choice = self._nearest(index, index.instances[a_id])
                if choice is not None:
                    self._link(a_id, choice, delta)
        return delta


class SequenceRule(CompiledRule):
    """The parts of its labels one after another: each waits for the one before it in the order.

    The order is worked out over every part of the labels seen so far (removed ones included),
    so it stays the same as parts go; parts seen later take their place in it."""

    def __init__(self, rule: Rule, before: frozenset[str], after: frozenset[str]):
        super().__init__(rule, before, after)
        self.seen: dict[str, PartInstance] = {}
        self.linked: set[Pair] = set()

    def require(self, new: Sequence[PartInstance]) -> None:
        if self.rule.relation.by != "sequence":
            return
        unnumbered = [p.id for p in new if p.label in self.before and p.sequence is None]
        if unnumbered:
            raise InvalidPartError(f"rule '{self.name}' orders {', '.join(sorted(self.before))} parts by "
                                   f"their sequence number, and {', '.join(unnumbered)} "
                                   f"{'has' if len(unnumbered) == 1 else 'have'} none; give each its number")

    def on_added(self, index: PartIndex, new: Sequence[PartInstance]) -> EdgeDelta:
        mine = [part for part in new if part.label in self.before]
        if not mine:
            return EdgeDelta()
        self.require(mine)
        self.seen.update((part.id, part) for part in mine)
        return self._relink(index)

    def on_removed(self, index: PartIndex, gone: Sequence[PartInstance]) -> EdgeDelta:
        gone_ids = {part.id for part in gone}
        if not gone_ids & self.seen.keys():
            return EdgeDelta()
        self.linked = {pair for pair in self.linked if not gone_ids & set(pair)}  # left with their parts
        return self._relink(index)

    def _relink(self, index: PartIndex) -> EdgeDelta:
        present = [p.id for p in sequence_order(list(self.seen.values()), self.rule.relation.by) if p.id in index]
        wanted = set(itertools.pairwise(present))
        delta = EdgeDelta(add=wanted - self.linked, remove=self.linked - wanted)
        self.linked = wanted
        return delta


_RELATIONS: dict[str, type[CompiledRule]] = {
    "all": AllRule,
    "within_footprint": WithinFootprintRule,
    "covers": CoversRule,
    "nearest": NearestRule,
    "sequence": SequenceRule,
}


def compile_rule(pack: Pack, name: str) -> CompiledRule:
    """One named rule of a pack, compiled on its own (fresh state)."""
    rule = pack.rule(name)
    if not rule.orders:
        raise EgrapError(f"rule '{name}' of pack '{pack.name}' is a safety rule: it makes no edges, "
                         f"the scheduler checks it before each action starts")
    return _RELATIONS[rule.relation.type](rule, frozenset(pack.labels_matching(rule.before)),
                                          frozenset(pack.labels_matching(rule.after)))


def compile_rules(pack: Pack) -> list[CompiledRule]:
    """Every rule of a pack that makes edges, in pack order, each with fresh state (a safety rule
    makes none: the scheduler checks it before an action starts)."""
    return [compile_rule(pack, rule.name) for rule in pack.ordering_rules]
