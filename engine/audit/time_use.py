"""Where a run's time goes: each arm's time from the start of the run to its end cut into stretches
of one kind each, read off the run's records alone (its intervals, the seconds each action's steps
took and the spans its scans held the cell), never off the names of a device's parts.

An action's time goes by its steps' primitives (``STEP_KINDS``): fine alignment, rotation, carrying
(moves, lifts, places, a flip), engaging (the tool's contact work: seat, pick, release, pry, grasp,
pull), scanning (a template's own ``scan`` step); a hold's pieces (take hold, holding, let go) are
holding and a tool change is tool changes whatever their steps. Where an arm does nothing its time
is scanning while a scan holds the cell, waiting (for the other arm) while another arm works, and
idle while no arm does. Work whose executor reported no step times is ``untimed``. The stretches
of one arm meet end to end, so a span's kinds add up to its length for every arm."""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise

from engine.actions.roles import Role
from engine.records import Interval

SCANNING, ALIGNMENT, ROTATION, CARRYING, ENGAGING = "scanning", "fine_alignment", "rotation", "carrying", "engaging"
TOOL_CHANGES, HOLDING, WAITING, IDLE, UNTIMED = "tool_changes", "holding", "waiting", "idle", "untimed"
KINDS = (SCANNING, ALIGNMENT, ROTATION, CARRYING, ENGAGING, TOOL_CHANGES, HOLDING, WAITING, IDLE, UNTIMED)
WORKING = frozenset({ALIGNMENT, ROTATION, CARRYING, ENGAGING, TOOL_CHANGES})  # an arm at work, not holding
STEP_KINDS: Mapping[str, str] = {
    "scan": SCANNING, "align": ALIGNMENT, "rotate": ROTATION,
    "approach": CARRYING, "retract": CARRYING, "place": CARRYING, "lift": CARRYING, "flip": CARRYING,
    "seat": ENGAGING, "pick": ENGAGING, "release": ENGAGING, "pry": ENGAGING, "grasp": ENGAGING, "pull": ENGAGING,
    "heat": ENGAGING, "cut": ENGAGING, "tool_change": TOOL_CHANGES,
}
Steps = Sequence[tuple[str, float]]  # (primitive, seconds) of an action's steps, in order
Span = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Stretch:
    """A stretch of one arm's time spent on one kind of thing."""

    arm: str
    start: float
    end: float
    kind: str


def arm_time(intervals: Iterable[Interval], arms: Sequence[str], steps: Mapping[Interval, Steps],
             scans: Iterable[Span]) -> dict[str, list[Stretch]]:
    """Every arm of ``arms`` (the cell's) with its time from 0 to the run's end (its last interval's
    end) as stretches that meet end to end: ``intervals`` the run's, ``steps`` the step times of
    those the executor reported them for, ``scans`` the spans the run's scans held the cell (see
    the module docstring)."""
    intervals = sorted(intervals, key=lambda i: (i.start, i.end))
    end = max((i.end for i in intervals), default=0.0)
    work = {arm: _work(arm, [i for i in intervals if i.arm == arm], steps) for arm in arms}
    looked = _union(scans)
    out: dict[str, list[Stretch]] = {}
    for arm in arms:
        others = _union((s.start, s.end) for other in arms if other != arm for s in work[other])
        stretches: list[Stretch] = []
        at = 0.0
        for stretch in [*work[arm], Stretch(arm, end, end, IDLE)]:
            if stretch.start > at:
                stretches += _gap(arm, at, stretch.start, looked, others)
            if stretch.end > stretch.start:
                stretches.append(stretch)
            at = max(at, stretch.end)
        out[arm] = _merged(stretches)
    return out


def totals(stretches: Iterable[Stretch], start: float, end: float) -> dict[str, float]:
    """Seconds of each kind (every kind of ``KINDS``, zero where none) the stretches spend between
    ``start`` and ``end``."""
    seconds = dict.fromkeys(KINDS, 0.0)
    for s in stretches:
        overlap = min(s.end, end) - max(s.start, start)
        if overlap > 0:
            seconds[s.kind] += overlap
    return seconds


def together(stretches: Mapping[str, Sequence[Stretch]], start: float, end: float) -> float:
    """Seconds between ``start`` and ``end`` in which every arm of ``stretches`` is at work (a kind of
    ``WORKING``: not holding, waiting, scanning or idle)."""
    common = [(start, end)]
    for arm_stretches in stretches.values():
        working = _union((s.start, s.end) for s in arm_stretches if s.kind in WORKING)
        common = [(max(a, c), min(b, d)) for a, b in common for c, d in working if min(b, d) > max(a, c)]
    return sum(high - low for low, high in common)


def _work(arm: str, intervals: Sequence[Interval], steps: Mapping[Interval, Steps]) -> list[Stretch]:
    """The arm's intervals as stretches by kind, in time order, none overlapping the one before."""
    out: list[Stretch] = []
    at = 0.0
    for interval in intervals:
        start = max(interval.start, at)
        if interval.end <= start:
            continue
        out += _pieces(arm, interval, start, steps.get(interval, ()))
        at = interval.end
    return out


def _pieces(arm: str, interval: Interval, start: float, steps: Steps) -> list[Stretch]:
    """One interval from ``start`` to its end, by its role or its steps' kinds (the last step's kind
    to the end where the steps fall short of it: a stop's or a failure's last moments)."""
    whole = _kind_of_role(interval.role)
    if whole is not None or not steps:
        return [Stretch(arm, start, interval.end, whole or UNTIMED)]
    out, at, kind = [], interval.start, UNTIMED
    for primitive, seconds in steps:
        kind = STEP_KINDS.get(primitive, UNTIMED)
        low, high = max(at, start), min(at + seconds, interval.end)
        if high > low:
            out.append(Stretch(arm, low, high, kind))
        at += seconds
    if at < interval.end:
        out.append(Stretch(arm, max(at, start), interval.end, kind))
    return out


def _kind_of_role(role: Role) -> str | None:
    if role.is_hold:
        return HOLDING
    if role is Role.TOOL_CHANGE:
        return TOOL_CHANGES
    return None


def _gap(arm: str, start: float, end: float, looked: list[Span], others: list[Span]) -> list[Stretch]:
    """An arm's time with nothing to do, cut where scans and the other arms' work begin and end."""
    cuts = sorted({start, end, *(t for span in (*looked, *others) for t in span if start < t < end)})
    out = []
    for low, high in pairwise(cuts):
        middle = (low + high) / 2
        kind = SCANNING if _inside(middle, looked) else WAITING if _inside(middle, others) else IDLE
        out.append(Stretch(arm, low, high, kind))
    return out


def _inside(t: float, spans: list[Span]) -> bool:
    return any(low <= t <= high for low, high in spans)


def _union(spans: Iterable[Span]) -> list[Span]:
    """The spans merged where they overlap or touch, in order."""
    out: list[list[float]] = []
    for low, high in sorted(spans):
        if high <= low:
            continue
        if out and low <= out[-1][1]:
            out[-1][1] = max(out[-1][1], high)
        else:
            out.append([low, high])
    return [(low, high) for low, high in out]


def _merged(stretches: list[Stretch]) -> list[Stretch]:
    """Neighbouring stretches of one kind joined."""
    out: list[Stretch] = []
    for s in stretches:
        if out and out[-1].kind == s.kind and abs(out[-1].end - s.start) < 1e-12:
            out[-1] = Stretch(s.arm, out[-1].start, s.end, s.kind)
        else:
            out.append(s)
    return out
