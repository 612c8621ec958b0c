"""Fallback tries read off a run's intervals alone (pack format 3 ``fallbacks``): for each operation
on a part, the step of its label's chain it tried and what that step allowed next (its own action
first; after a failure, the same template again or the fallback the failure's reason calls for);
which alternatives took over, and how often."""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

from engine.actions.roles import Role
from engine.pack.model import Pack
from engine.records import FailureReason, Interval

TRIED = frozenset({"success", *(reason.value for reason in FailureReason)})  # the outcomes of a try an executor reports


@dataclass(frozen=True)
class ChainTry:
    """One try of an operation on a part: the step of the part's chain it tried, the part's try at
    that step before it (None: its first) and the templates the step allowed then."""

    interval: Interval
    step: int
    previous: Interval | None
    allowed: tuple[str, ...]

    @property
    def fits(self) -> bool:
        """Whether the try ran a template its step allowed."""
        return self.interval.template in self.allowed

    @property
    def took_over(self) -> bool:
        """Whether a fallback took over here: an allowed template other than the one that failed before."""
        return self.fits and self.previous is not None and self.interval.template != self.previous.template


def _allowed_after(pack: Pack, label: str, failed: Interval) -> tuple[str, ...]:
    """What a step of a part of ``label`` allows after the try ``failed``: that template again (a
    retry, a try a re-scan explained, a try a stop cut short) and, for a failure, the fallback for
    its reason (the label's for that template, else the template's)."""
    known = failed.template in pack.templates
    fallback = pack.fallback_for(label, failed.template, failed.outcome) if known else None
    return (failed.template,) if fallback is None else (failed.template, fallback)


def chain_tries(pack: Pack, label_of: Mapping[str, str], intervals: Iterable[Interval]) -> Iterator[ChainTry]:
    """Each operation on a part of known label (``label_of``: part -> label) among ``intervals`` (in
    start order), up to the part's removal: its chain's last step succeeding with an allowed template.
    An interval whose outcome no executor reports (a bench's truth timeline marks the unscrews the
    sim says left their screw in) is no try: it is left out.
    A step advances when a try of it succeeds (one that does not fit too: the part went on, and what
    follows is judged from there), and stays after a failure."""
    done: dict[str, int] = {}
    last: dict[str, Interval] = {}  # part -> its last failed try at the step it is on
    for interval in intervals:
        part = interval.part
        if interval.role is not Role.OPERATE or part is None or part not in label_of or interval.outcome not in TRIED:
            continue
        chain = pack.labels[label_of[part]].actions
        step = done.get(part, 0)
        if step >= len(chain):
            continue
        previous = last.get(part)
        allowed = (chain[step],) if previous is None else _allowed_after(pack, label_of[part], previous)
        tried = ChainTry(interval, step, previous, allowed)
        yield tried
        if interval.outcome != "success":
            last[part] = interval
        else:
            done[part] = step + 1
            last.pop(part, None)


def fallbacks_used(pack: Pack, label_of: Mapping[str, str], intervals: Iterable[Interval]) -> dict[str, int]:
    """How often each alternative took over from a failed try (template -> times), by name."""
    timeline = sorted(intervals, key=lambda i: (i.start, i.end, i.arm))
    used = Counter(t.interval.template for t in chain_tries(pack, label_of, timeline) if t.took_over)
    return dict(sorted(used.items()))
