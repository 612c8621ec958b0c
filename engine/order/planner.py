"""Offline planning of a whole scene: the order, the flips between sides, the actions."""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from engine.actions.factory import Action, ActionFactory
from engine.cell.loader import missing_bin
from engine.geometry import Vec3
from engine.graph.edge import Edge
from engine.graph.part_graph import PartGraph
from engine.order.sequencer import Sequencer
from engine.pack.model import Count, Pack
from engine.scene.model import PartInstance, Scene
from engine.scene.sides import centroid, next_side, split_by_side, starting_side


@dataclass(frozen=True)
class PlanStep:
    """One entry of the order: a part and its actions, or a reorientation of the device."""

    kind: str  # "part" or "reorient"
    name: str  # the part id, or "device:<from>-><to>"
    part: str | None
    label: str | None
    side: str
    actions: tuple[Action, ...]


@dataclass(frozen=True)
class Plan:
    pack: str
    instances: tuple[PartInstance, ...]
    edges: tuple[Edge, ...]
    initial_ready: tuple[str, ...]
    steps: tuple[PlanStep, ...]
    unfinished: Mapping[str, str] = field(default_factory=dict)
    missing_bins: Mapping[str, str] = field(default_factory=dict)  # bin -> why it has no pose

    @property
    def order(self) -> list[str]:
        return [step.name for step in self.steps]

    @property
    def part_order(self) -> list[str]:
        return [step.part for step in self.steps if step.part is not None]


def label_counts(pack: Pack, instances: Iterable[PartInstance]) -> dict[str, tuple[int, Count]]:
    """For each label that declares an ``expected_count`` (its default, for any device) and whose
    layer is in view (some part of that layer was found): (parts found, parts expected)."""
    found = Counter(part.label for part in instances)
    layers = {pack.labels[label].layer for label in found}
    counts = {name: label.expects() for name, label in pack.labels.items() if label.layer in layers}
    return {name: (found[name], count) for name, count in counts.items() if count is not None}


def plan_scene(pack: Pack, scene: Scene, bin_poses: Mapping[str, Vec3] | None = None,
               blocked: Mapping[str, str] | None = None) -> Plan:
    """Sequence every part of ``scene`` by the rules of ``pack``; parts of another side enter once the
    device is turned. ``bin_poses``: the cell's bins by name (None: no cell, bins left unresolved;
    with them, a bin of the pack missing there is reported in the plan). ``blocked`` parts
    (part -> why) are never planned and hold up what comes after them."""
    factory = ActionFactory(pack, bin_poses)
    sequencer = Sequencer(pack)
    side = starting_side(pack, scene.side)
    pending = split_by_side(pack, scene.instances)
    graph = PartGraph(pack)
    steps: list[PlanStep] = []
    here = scene.start
    stuck: dict[str, str] = {}

    def observe(parts: list[PartInstance]) -> None:
        graph.add(parts)
        for part_id, why in (blocked or {}).items():
            if part_id in graph:
                graph.mark_blocked(part_id, why)

    visible = pending.pop(side, [])
    observe(visible)
    initial_ready = tuple(sorted(graph.ready))
    while True:
        for part_id in sequencer.order(graph, here, side):
            part = graph.instance(part_id)
            steps.append(PlanStep("part", part_id, part_id, part.label, side, factory.for_part(graph, part_id)))
            graph.remove([part_id])
            here = part.position
        turn_to = next_side(pack, side, pending)
        if turn_to is None or len(graph):
            break
        if pack.reorientation(side, turn_to) is None:
            stuck = {p.id: f"on side '{turn_to}'; pack '{pack.name}' has no reorientation from '{side}' "
                           f"to '{turn_to}'" for p in pending[turn_to]}
            break
        actions = factory.for_reorientation(side, turn_to, centroid(visible, (0.0, 0.0, 0.0)))
        steps.append(PlanStep("reorient", actions[0].turn.name, None, None, side, actions))  # type: ignore[union-attr]
        side = turn_to
        visible = pending.pop(side)
        observe(visible)
    unfinished = {p: graph.why_not_ready(p) or "not reachable from the current side" for p in sorted(graph.graph.nodes)}
    unfinished.update({p.id: f"on side '{s}', never reached" for s, parts in pending.items() for p in parts})
    unfinished.update(stuck)
    missing = {} if bin_poses is None else {
        name: missing_bin(name, None, bin_poses) for name in sorted(pack.bins) if name not in bin_poses}
    return Plan(pack.name, scene.instances, tuple(graph.edge_record()), initial_ready, tuple(steps), unfinished,
                missing)

