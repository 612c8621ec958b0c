"""Offline planning of a whole scene: the order, the flips between sides, the actions."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

from engine.actions import Action, ActionFactory
from engine.geometry import Vec3
from engine.pack_model import Pack
from engine.part_graph import Edge, PartGraph
from engine.scene import PartInstance, Scene
from engine.sequencer import Sequencer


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

    @property
    def order(self) -> list[str]:
        return [step.name for step in self.steps]

    @property
    def part_order(self) -> list[str]:
        return [step.part for step in self.steps if step.part is not None]


def sides_in_order(pack: Pack) -> list[str]:
    seen: list[str] = []
    for layer in pack.layers:
        if layer.side not in seen:
            seen.append(layer.side)
    return seen


def _centroid(parts: list[PartInstance]) -> Vec3:
    n = len(parts) or 1
    return tuple(sum(p.position[i] for p in parts) / n for i in range(3))  # type: ignore[return-value]


def plan_scene(pack: Pack, scene: Scene, bin_poses: Mapping[str, Vec3] | None = None) -> Plan:
    """Sequence every part of ``scene``; parts of another side enter once the device is turned."""
    factory = ActionFactory(pack, bin_poses)
    sequencer = Sequencer(pack)
    sides = sides_in_order(pack)
    side = scene.side or sides[0]
    pending: dict[str, list[PartInstance]] = {}
    for part in scene.instances:
        pending.setdefault(pack.side_of(part.label), []).append(part)
    graph = PartGraph(pack)
    steps: list[PlanStep] = []
    here = scene.start
    visible = pending.pop(side, [])
    graph.add(visible)
    initial_ready = tuple(sorted(graph.ready))
    while True:
        for part_id in sequencer.order(graph, here, side):
            part = graph.instance(part_id)
            steps.append(PlanStep("part", part_id, part_id, part.label, side, factory.for_part(graph, part_id)))
            graph.remove([part_id])
            here = part.position
        later = [s for s in sides[sides.index(side) + 1:] + sides[:sides.index(side)] if s in pending]
        if not later or len(graph):
            break
        device = _centroid(visible)
        actions = factory.for_reorientation(side, later[0], device)
        steps.append(PlanStep("reorient", f"device:{side}->{later[0]}", None, None, side, actions))
        side = later[0]
        visible = pending.pop(side)
        graph.add(visible)
    unfinished = {p: _why_stuck(graph, p) for p in sorted(graph.graph.nodes)}
    unfinished.update({p.id: f"on side '{s}', never reached" for s, parts in pending.items() for p in parts})
    return Plan(pack.name, scene.instances, tuple(graph.edges_ever()), initial_ready, tuple(steps), unfinished)


def _why_stuck(graph: PartGraph, part_id: str) -> str:
    if part_id in graph.blocked:
        return f"blocked: {graph.blocked[part_id]}"
    waits = [e.source for e in graph.predecessors(part_id)]
    return f"waits for {', '.join(waits)}" if waits else "not reachable from the current side"
