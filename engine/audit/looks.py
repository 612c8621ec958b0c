"""The audit's own look-after-reveal check: no part is lifted or carried off from an area a removal
uncovered before a scan has looked at that area since, re-derived from the records alone.

Part of the safety audit (``engine.audit.checks``), and like it independent of the loop and the
scheduler. A part reveals when the pack says it blocks or lies over others: its label is the
``before`` end of an ``access`` rule or of a ``covers`` relation (read off the pack's rules here).
Its removal (the successful end of its label's last action; again after a re-open) uncovers the
area of its footprint on its side. Every lift or carry (a template with a ``pick``, ``lift``,
``pry``, ``grasp`` or ``pull`` step, or a ``place`` into a bin) of a part of that side whose
footprint overlaps that area (a part with no area: whose position lies in it) that starts after the
removal ended must start after a scan that began after the removal ended and was over by then. A
revealing part with no area cannot say what it uncovered: its whole side counts as uncovered."""
from __future__ import annotations

import bisect
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

from engine.pack.model import Pack, Template
from engine.records import Interval
from engine.scene.model import PartInstance

GRAIN = 1e-5  # seconds: a journal keeps times to the microsecond; closer than this is the same instant
TAKES = frozenset({"pick", "lift", "pry", "grasp", "pull"})  # steps that take a part off where it lies
Scan = tuple[float, float]  # (start, end) of one scan, on the run's clock


def takes(template: Template) -> bool:
    """A template that takes its part off where it lies (a pick, lift, pry, grasp or pull step)."""
    return any(step.primitive in TAKES for step in template.steps)


def carries(template: Template) -> bool:
    """A template that carries its part off (a place into a bin)."""
    return any(step.primitive == "place" and step.params.get("bin") for step in template.steps)


def revealing_rules(pack: Pack) -> dict[str, str]:
    """Each label whose parts, once removed, uncover what lies under them, with the first rule
    that says so (an ``access`` rule or a ``covers`` relation it is the ``before`` end of)."""
    found: dict[str, str] = {}
    for rule in pack.rules:
        if rule.kind == "access" or rule.relation.type == "covers":
            for name in pack.labels_matching(rule.before):
                found.setdefault(name, rule.name)
    return found


@dataclass(frozen=True, slots=True)
class Reveal:
    """One removal that uncovered an area: the part removed, the rule that makes it reveal and the
    interval that removed it."""

    part: PartInstance
    rule: str
    removal: Interval


@dataclass(frozen=True, slots=True)
class UnlookedLift:
    """A lift (``lifted``; else a carry) of ``part`` (``interval``) from the area ``reveal``
    uncovered, with no look at that area between the two; ``last_look`` is the latest scan over by
    the time the lift started (None: none was)."""

    part: str
    reveal: Reveal
    interval: Interval
    lifted: bool
    last_look: Scan | None

    def message(self) -> str:
        """The finding as the audit tells it: the part, the reveal and the times."""
        before = (f"the last scan before it ran {self.last_look[0]:.2f}-{self.last_look[1]:.2f} s"
                  if self.last_look else "no scan ran before it")
        revealer = self.reveal.part.id
        return (f"{self.part} is {'lifted' if self.lifted else 'carried'} ({self.interval.template}) at "
                f"{self.interval.start:.2f} s from the area {revealer} uncovered, its removal ended at "
                f"{self.reveal.removal.end:.2f} s, and no scan began after that and ended before "
                f"({before}); rule '{self.reveal.rule}' makes {revealer} reveal what lies under it")


class LookAudit:
    """The look-after-reveal check of ``pack`` over a run's ``parts`` (the scene's, every side), the
    ``scans`` on its record and its operations (``operate`` intervals, in start order)."""

    def __init__(self, pack: Pack, parts: Mapping[str, PartInstance], scans: Sequence[Scan]):
        self.pack, self.parts = pack, parts
        looks = sorted(scans, key=lambda s: s[1])
        self.ends = [end for _, end in looks]
        self.latest: list[Scan] = []  # for each scan by end, the one that began latest of those over by then
        for scan in looks:
            self.latest.append(scan if not self.latest or scan[0] >= self.latest[-1][0] else self.latest[-1])
        self.rules = revealing_rules(pack)
        self.checks = 0

    def findings(self, operations: Sequence[Interval], removal: Mapping[str, Interval]) -> Iterator[UnlookedLift]:
        """Each part's first lift or carry, per reveal, that no look followed the reveal before;
        ``removal`` is the interval that first removed each part (the audit's precedence check)."""
        reveals = list(self._reveals(operations, removal))
        flagged: set[tuple[str, str, float]] = set()
        for interval in operations:
            template = self.pack.templates[interval.template]
            lifted = takes(template)
            if interval.part is None or not (lifted or carries(template)):
                continue
            part = self.parts[interval.part]
            for reveal in reveals:
                if reveal.part.id == part.id or reveal.removal.end > interval.start + GRAIN \
                        or not self._uncovers(reveal.part, part):
                    continue
                self.checks += 1
                look = self._last_look(interval.start)
                key = (part.id, reveal.part.id, reveal.removal.end)
                if (look is None or look[0] < reveal.removal.end - GRAIN) and key not in flagged:
                    flagged.add(key)
                    yield UnlookedLift(part.id, reveal, interval, lifted, look)

    def _reveals(self, operations: Sequence[Interval], removal: Mapping[str, Interval]) -> Iterator[Reveal]:
        """Every removal of a revealing part: its first, and each later success of its label's last
        action (a part re-opened and removed again uncovers its area again)."""
        for interval in operations:
            part = self.parts.get(interval.part or "")
            first = removal.get(part.id) if part is not None else None
            if part is None or first is None or part.label not in self.rules or interval.outcome != "success" \
                    or interval.template != self.pack.labels[part.label].actions[-1] or interval.end < first.end:
                continue
            yield Reveal(part, self.rules[part.label], interval)

    def _uncovers(self, revealer: PartInstance, part: PartInstance) -> bool:
        """Whether the area under ``revealer`` takes in ``part``: on one side, their footprints
        overlap (``part`` with no area: its position lies in it; ``revealer`` with none: its side)."""
        if self.pack.side_of(revealer.label) != self.pack.side_of(part.label):
            return False
        area = revealer.footprint
        if area.area <= 0.0:
            return True
        if part.footprint.area <= 0.0:
            return area.distance_outside(part.xy) == 0.0
        return area.overlap_area(part.footprint) > 0.0

    def _last_look(self, at: float) -> Scan | None:
        """Of the scans over by ``at``, the one that began latest (None: none was over)."""
        over = bisect.bisect_right(self.ends, at + GRAIN)
        return self.latest[over - 1] if over else None
