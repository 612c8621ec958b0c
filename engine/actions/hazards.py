"""What the pack's hazards, and the guards of its safety rules, forbid a job now: the reason a
decision holds a job back, or None.

A hazard forbids an action on or near a hazardous part (the part itself, or a part of its layer
within the hazard's ``within`` of its footprint) that uses a forbidden primitive, tool or
force, or (``contact``) touches it at all; with ``until``, only while a guarding part is in the
device or is expected (an ``expected_count``) and not seen yet. A safety rule whose guarding label
is expected and not seen yet holds back the work it guards, where it would otherwise pass."""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.graph.part_graph import PartGraph
from engine.pack.model import Hazard, Pack
from engine.scene.model import PartInstance


class HazardGuard:
    """The checks of one pack's hazards and safety guards, asked of each job before it is decided."""

    def __init__(self, pack: Pack):
        self.pack = pack
        self.active = bool(pack.hazards) or any(
            pack.unseen_guards(rule.before, {}) for rule in pack.safety_rules)

    def held_back(self, job: Sequence[Action], carried: str | None, holder_tool: str | None, graph: PartGraph,
                  present: Mapping[str, int], seen: Mapping[str, int]) -> str | None:
        """Why ``job`` may not start now, or None. ``carried``: the tool its arm carries before it;
        ``holder_tool``: the holding arm's tool, for a held job; ``graph``: the parts of the side that
        is up; ``present`` and ``seen``: parts in the device and parts seen so far, by label."""
        if not self.active:
            return None
        for action in job:
            if action.role is Role.TOOL_CHANGE:
                carried = action.tool
                continue
            if action.part is None or action.label is None:
                continue
            why = self._unseen_safety_guard(action, seen) or self._hazard(
                action, action.tool or carried, holder_tool, graph, present, seen)
            if why is not None:
                return why
        return None

    def _unseen_safety_guard(self, action: Action, seen: Mapping[str, int]) -> str | None:
        label = self.pack.labels[action.label or ""]
        for rule in self.pack.safety_rules:
            if rule.after.matches(label):
                unseen = self.pack.unseen_guards(rule.before, seen)
                if unseen:
                    return (f"safety rule '{rule.name}': {action.part} waits for {_expected(self.pack, unseen)}, "
                            f"expected and not seen yet; it never passes unseen")
        return None

    def _hazard(self, action: Action, tool: str | None, holder_tool: str | None, graph: PartGraph,
                present: Mapping[str, int], seen: Mapping[str, int]) -> str | None:
        worked = graph.instance(action.part or "")
        for hazard in self.pack.hazards:
            why = self._breach(hazard, action, tool, holder_tool)
            in_force = None if why is None else _in_force(hazard, present, seen, self.pack)
            hazardous = None if in_force is None else _near(hazard, worked, graph.instances(), self.pack)
            if hazardous is not None:
                return (f"hazard '{hazard.name}': {action.id} works {where(hazard, worked, hazardous)} "
                        f"{hazardous.id} ({hazardous.label}) and {why}{in_force}")
        return None

    @staticmethod
    def _breach(hazard: Hazard, action: Action, tool: str | None, holder_tool: str | None) -> str | None:
        """Why ``hazard`` forbids ``action`` run with ``tool`` (and held with ``holder_tool``), or None."""
        forbid = hazard.forbid
        why = forbid.tool_breach(tool) or next(
            (b for step in action.steps if (b := forbid.step_breach(step.primitive, step.params)) is not None), None)
        if why is None and action.hold is not None:
            why = forbid.hold_breach(action.hold.motion, holder_tool)
        return why


def where(hazard: Hazard, worked: PartInstance, hazardous: PartInstance) -> str:
    """How the worked part lies to the hazardous one, in words: on it, inside its outline, or near it."""
    if hazardous.id == worked.id:
        return "on"
    return f"within {hazard.within:g} m of" if hazard.within > 0 else "inside the footprint of"


def _near(hazard: Hazard, worked: PartInstance, parts: Iterable[PartInstance], pack: Pack) -> PartInstance | None:
    """The hazardous part ``worked`` is, or lies within the hazard's reach of in its own layer (None:
    none); a part of another layer lies over or under it, with the device between."""
    label = pack.labels[worked.label]
    if hazard.part.matches(label):
        return worked
    return next((p for p in parts if hazard.part.matches(pack.labels[p.label])
                 and pack.labels[p.label].layer == label.layer
                 and p.footprint.distance_outside(worked.xy) <= hazard.within), None)


def _in_force(hazard: Hazard, present: Mapping[str, int], seen: Mapping[str, int], pack: Pack) -> str | None:
    """'' when the hazard holds for good, the words for what keeps it in force now, or None: lifted."""
    if hazard.until is None:
        return ""
    left = sorted(n for n in pack.labels_matching(hazard.until) if present.get(n, 0) > 0)
    if left:
        return f", while {', '.join(left)} {'is' if len(left) == 1 else 'are'} still in the device"
    unseen = pack.unseen_guards(hazard.until, seen)
    if unseen:
        return f", while {_expected(pack, unseen)} (expected) has not been seen; it never passes unseen"
    return None


def _expected(pack: Pack, labels: Sequence[str]) -> str:
    return ", ".join(f"{_count(pack, n)} {n}" for n in labels)


def _count(pack: Pack, label: str) -> str:
    count = pack.labels[label].expects()
    return count.format() if count is not None else "some"
