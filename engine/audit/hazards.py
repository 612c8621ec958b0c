"""The audit's own hazard check: every interval on or near a hazardous part re-judged against the
pack's hazards, from the records alone.

Part of the safety audit (``engine.audit.checks``), and like it independent of the scheduler: an
operation breaks a hazard when it works on a hazardous part, or on a part of its layer within the
hazard's ``within`` of its footprint while it is still in place (not yet removed by its
label's last action), with a forbidden primitive, force or tool (the template's, else the one its
arm carried), or at all under ``contact``; a hold on such a part breaks it with a forbidden tool
or under ``contact``. A hazard with ``until`` counts while a guarding part is still in the device,
on any side, or for the whole run when a guarding label is expected and no part of it is in the
scene."""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

from engine.pack.model import Hazard, Pack
from engine.records import Interval
from engine.scene.model import PartInstance

EPS = 1e-9  # seconds: what two times may differ by and still count as equal
HOLDS = ("take_hold", "holding", "let_go")


@dataclass(frozen=True, slots=True)
class Worked:
    """One interval the check judges: what it was (``operate`` or a hold kind) and the tool its
    arm carried when it started."""

    interval: Interval
    kind: str
    carried: str | None


@dataclass(frozen=True, slots=True)
class HazardFinding:
    """One interval that broke a hazard, and how."""

    hazard: str
    interval: Interval
    message: str


class HazardAudit:
    """The hazards of ``pack`` over a run's ``parts`` (the scene's, every side) and the interval
    that removed each (``removal``)."""

    def __init__(self, pack: Pack, parts: Mapping[str, PartInstance], removal: Mapping[str, Interval]):
        self.pack, self.parts, self.removal = pack, parts, removal
        self.in_scene = Counter(p.label for p in parts.values())
        self.checks = 0

    def findings(self, worked: Sequence[Worked]) -> Iterator[HazardFinding]:
        """Every breach among ``worked`` (operations and holds on parts), in their order."""
        for item in worked:
            if item.interval.part is None or item.kind not in ("operate", *HOLDS):
                continue
            for hazard in self.pack.hazards:
                finding = self._judge(hazard, item)
                if finding is not None:
                    yield finding

    def _judge(self, hazard: Hazard, item: Worked) -> HazardFinding | None:
        interval = item.interval
        part = self.parts[interval.part]  # type: ignore[index]
        hazardous = self._hazardous_near(hazard, part, interval.start)
        if hazardous is None:
            return None
        self.checks += 1
        how = self._how(hazard, item)
        if how is None:
            return None
        why_in_force = self._in_force(hazard, interval.start)
        if why_in_force is None:
            return None
        where = "on" if hazardous.id == part.id else (
            f"within {hazard.within:g} m of" if hazard.within > 0 else "inside the footprint of")
        return HazardFinding(hazard.name, interval, f"{interval.action} at {interval.start:.2f} s works {where} "
                             f"{hazardous.id} and {how}{why_in_force}; hazard '{hazard.name}' forbids it")

    def _in_place(self, part: PartInstance, at: float) -> bool:
        gone = self.removal.get(part.id)
        return gone is None or gone.end > at + EPS

    def _hazardous_near(self, hazard: Hazard, part: PartInstance, at: float) -> PartInstance | None:
        if hazard.part.matches(self.pack.labels[part.label]):
            return part
        layer = self.pack.labels[part.label].layer
        return next((p for p in self.parts.values() if hazard.part.matches(self.pack.labels[p.label])
                     and self.pack.labels[p.label].layer == layer and self._in_place(p, at)
                     and p.footprint.distance_outside(part.xy) <= hazard.within), None)

    def _how(self, hazard: Hazard, item: Worked) -> str | None:
        forbid = hazard.forbid
        if item.kind in HOLDS:
            held = self.pack.templates.get(item.interval.held_template or "")
            return forbid.hold_breach(held.hold.motion if held is not None and held.hold is not None else None,
                                      item.carried)
        template = self.pack.templates[item.interval.template]
        return forbid.tool_breach(template.tool or item.carried) or next(
            (b for step in template.steps if (b := forbid.step_breach(step.primitive, step.params)) is not None),
            None)

    def _in_force(self, hazard: Hazard, at: float) -> str | None:
        if hazard.until is None:
            return ""
        left = [p.id for p in self.parts.values()
                if hazard.until.matches(self.pack.labels[p.label]) and self._in_place(p, at)]
        if left:
            return f" while {', '.join(sorted(left)[:5])} {'is' if len(left) == 1 else 'are'} still in the device"
        unseen = self.pack.unseen_guards(hazard.until, self.in_scene)
        if unseen:
            return f" while {', '.join(unseen)} (expected) was never seen"
        return None
