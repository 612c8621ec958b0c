"""What the pack expects a device to hold, against what the scans saw: the labels seen fewer times
than their ``expected_count`` says (for the run's device family), and the parts those missing ones
would hold by the pack's precedence rules (a lid over its screws, a case over the screws threaded
into it), which the loop keeps from being lifted until the count is seen or re-scans looked for them.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from engine.pack.model import Count, Pack
from engine.scene.model import PartInstance


@dataclass(frozen=True)
class Shortfall:
    """A label seen fewer times than the pack expects of the device."""

    label: str
    expected: Count
    seen: int

    def format(self) -> str:
        """``expected 7 screw, saw 6``."""
        return f"expected {self.expected.format()} {self.label}, saw {self.seen}"


def shortfalls(pack: Pack, device: str | None, seen: Iterable[PartInstance]) -> list[Shortfall]:
    """Each label of ``pack`` with fewer parts in ``seen`` (every part the scans saw, by id) than
    ``device``'s count (None: the pack's default count) says at least."""
    found = Counter(p.label for p in {p.id: p for p in seen}.values())
    counts = {name: label.expects(device) for name, label in pack.labels.items()}
    return [Shortfall(name, count, found[name]) for name, count in counts.items()
            if count is not None and found[name] < count.low]


def missing_holds(pack: Pack, device: str | None, seen: Iterable[PartInstance],
                  holds: Mapping[str, frozenset[str]] | None = None) -> dict[str, list[Shortfall]]:
    """For each label whose parts missing expected parts would hold, what is missing: the labels
    ``seen`` (every part the scans saw) has fewer of than ``device``'s count says (None: the
    pack's default count), through ``holds`` (``held_by(pack)``, computed if not given)."""
    holds = held_by(pack) if holds is None else holds
    held: dict[str, list[Shortfall]] = {}
    for short in shortfalls(pack, device, seen):
        for label in holds[short.label]:
            held.setdefault(label, []).append(short)
    return held


def held_parts(pack: Pack, device: str | None, seen: Iterable[PartInstance]) -> dict[str, str]:
    """Each part of ``seen`` that missing expected parts would hold, and why (``expected 8
    bottom_cover_screw, saw 7``)."""
    parts = list(seen)
    missing = missing_holds(pack, device, parts)
    return {p.id: "; ".join(s.format() for s in missing[p.label]) for p in parts if p.label in missing}


def held_by(pack: Pack) -> Mapping[str, frozenset[str]]:
    """For each label with an ``expected_count``, the other labels its precedence rules say it holds."""
    return {name: frozenset(other for other in pack.labels if other != name and pack.holding_rules(name, other))
            for name, label in pack.labels.items() if label.expected_count is not None}
