"""An independent safety audit of a run: the timeline re-checked against the pack, scene and cell.

``audit_run`` runs the checks, one method of ``_Audit`` each (inputs, precedence and sequence, one action per
arm, holds, capability, sides, safety, hazards, tools, time windows, workspace, and for a perceived run the
look after each reveal), and reports each violation; it shares no code with the scheduler, the part graph,
the rule compiler, the action factory or the loop.
"""
from __future__ import annotations

import bisect
import itertools
import math
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

from engine.audit.fallbacks import chain_tries
from engine.audit.hazards import HazardAudit, Worked
from engine.audit.looks import LookAudit, Scan
from engine.audit.space import SAMPLE, Paths, Standing, closest, standing
from engine.cell.model import Cell
from engine.errors import SafetyViolation
from engine.pack.model import Count, Pack, Rule
from engine.records import Interval
from engine.scene.model import PartInstance, Scene

EPS = 1e-9  # seconds and metres: what two floats may differ by and still count as equal

RoleKind = Literal["operate", "take_hold", "holding", "let_go", "reorient", "tool_change", "retreat", "transit"]
HOLD_KINDS = ("take_hold", "holding", "let_go")


@dataclass(frozen=True, slots=True)
class IntervalRole:
    """What an interval was: an operation, one of the holding arm's three, or a reorientation."""

    kind: RoleKind
    held_action: str | None = None    # hold kinds: the action the hold was for
    held_template: str | None = None  # hold kinds: that action's template
    turn: tuple[str, str] | None = None  # reorient: (from side, to side); None if unreadable


def read_roles(timeline: Sequence[Interval]) -> list[IntervalRole]:
    """What each interval was, read off its typed fields (``role``, ``held``, the sides)."""
    roles = []
    for interval in timeline:
        turn = (interval.from_side, interval.to_side) if interval.from_side and interval.to_side else None
        roles.append(IntervalRole(interval.role.value, interval.held, interval.held_template, turn))
    return roles


def _held_with(idle: Standing, interval: Interval, role: IntervalRole) -> bool:
    """A hold piece working together with an idle arm on a held part: one of the part the arm
    worked last, or waits to work next. Where the arm's last interval, on that part, failed, its
    tool stopped on its way, beside the hold, not where its template takes it: only the
    holding itself (the holder keeps still where the operation worked) goes together with it; a
    let-go, or a new hold, is checked against where it stands."""
    if role.kind not in HOLD_KINDS or interval.part is None:
        return False
    if interval.part == idle.between[0] and idle.failed:
        return role.kind == "holding"
    return interval.part in idle.between


def _worked_together(a: Interval, a_role: IntervalRole, b: Interval, b_role: IntervalRole) -> bool:
    """Two intervals of one held part that work it together: the holding with anything done to the
    part, and a take-hold or let-go with the held operation itself or a move home after it. A
    let-go beside the part's next action (the screw carried to its bin) moves while the other tool
    moves, and is checked like any two tools."""
    if a.part is None or a.part != b.part:
        return False
    for piece_role, other, other_role in ((a_role, b, b_role), (b_role, a, a_role)):
        if piece_role.kind in HOLD_KINDS:
            return (piece_role.kind == "holding" or other.action == piece_role.held_action
                    or other_role.kind == "retreat")
    return False


@dataclass(frozen=True, slots=True)
class Violation:
    """One broken rule: which check, which rule (a pack rule or template where there is one),
    the intervals involved and what is wrong."""

    check: str
    rule: str
    intervals: tuple[Interval, ...]
    message: str

    def format(self) -> str:
        shown = "; ".join(f"{i.arm} {i.action} {i.start:.2f}-{i.end:.2f} s" for i in self.intervals)
        return f"{self.check} [{self.rule}]: {self.message}" + (f" [{shown}]" if shown else "")


@dataclass(frozen=True, slots=True)
class WindowWait:
    """One time window as the run met it: how long ``part``'s ``template`` started after ``after``
    (on ``opener``: the part itself or a related part) ended, against the ``seconds`` it may."""

    part: str
    template: str
    after: str
    opener: str
    seconds: float
    waited: float

    @property
    def kept(self) -> bool:
        return self.waited <= self.seconds + EPS

    def as_dict(self) -> dict[str, Any]:
        """The wait as a report keeps it (seconds rounded to the millisecond)."""
        return {"part": self.part, "template": self.template, "after": self.after, "opener": self.opener,
                "window_s": self.seconds, "waited_s": round(self.waited, 3), "kept": self.kept}


@dataclass(frozen=True)
class AuditReport:
    violations: tuple[Violation, ...]
    checks: int  # individual conditions verified
    windows: tuple[WindowWait, ...] = ()  # every time window checked, part by part

    @property
    def passed(self) -> bool:
        return not self.violations

    def summary(self) -> str:
        if self.passed:
            return f"passed, {self.checks} checks"
        return f"failed, {self._counts()}"

    def _counts(self) -> str:
        n = len(self.violations)
        return f"{n} violation{'s' * (n != 1)} in {self.checks} checks"

    def raise_if_failed(self) -> None:
        """Raise SafetyViolation listing every violation, unless the run passed."""
        if self.violations:
            raise SafetyViolation((v.format() for v in self.violations), self._counts())


def audit_run(pack: Pack, scene: Scene, cell: Cell, intervals: Iterable[Interval], *,
              truth: Sequence[PartInstance] | None = None, device: str | None = None,
              scans: Sequence[Scan] | None = None) -> AuditReport:
    """Check a run's ``intervals`` against ``pack``, every part of ``scene`` (all sides, and any
    part revealed during the run) and ``cell``.

    Where there is a ``truth`` (the world's parts, a simulator's), each of its parts that no part of
    ``scene`` stands for (the same id, or the same label within TRUTH_MATCH) is checked as present
    too: a part worked on over a fastener no scan saw breaks the rule that puts the fastener first.
    Where there is none (a real cell), the pack's expectations stand in: a part worked on while a
    label whose parts hold it by a precedence rule was seen fewer times than ``device``'s
    ``expected_count`` (None: the pack's default count) breaks that rule (check ``expected_count``).

    ``scans`` are the (start, end) of every scan a perceived run's record holds: a lift or carry of a
    part from the area a revealing part's removal uncovered, with no scan begun after that removal
    and over before it, breaks the look after that reveal (check ``look_after_reveal``,
    ``engine.audit.looks``). None: not a perceived run (a schedule of a known scene), no look to check.

    The audit shares no code with the scheduler, the part graph, the rule compiler or the action
    factory: it re-derives from the pack's rules, the scene's parts and the cell's arms what a safe
    run must satisfy, and checks the intervals against it. It does not check reach, retry policies,
    where an idle arm waits, or that the run is complete."""
    if truth is not None:
        return _Audit(pack, replace(scene, instances=(*scene.instances, *unseen_parts(scene.instances, truth))),
                      cell, tuple(intervals), {}, scans).run()
    expected = {name: count for name, label in pack.labels.items() if (count := label.expects(device)) is not None}
    return _Audit(pack, scene, cell, tuple(intervals), expected, scans).run()


TRUTH_MATCH = 0.01  # m: a seen part this near a true part of its label is that part


def unseen_parts(seen: Sequence[PartInstance], truth: Sequence[PartInstance]) -> list[PartInstance]:
    """Each true part no seen part stands for (the same id, or the same label within TRUTH_MATCH)."""
    ids = {p.id for p in seen}
    return [t for t in truth if t.id not in ids and not any(
        p.label == t.label and math.dist(p.position[:2], t.position[:2]) <= TRUTH_MATCH for p in seen)]


# -- the audit ---------------------------------------------------------------------------------
class _Audit:
    def __init__(self, pack: Pack, scene: Scene, cell: Cell, intervals: tuple[Interval, ...],
                 expected: Mapping[str, Count], scans: Sequence[Scan] | None):
        self.pack, self.cell, self.expected, self.scans = pack, cell, expected, scans
        self.parts = {p.id: p for p in scene.instances}
        self.start_side = scene.side or pack.layers[0].side
        self.timeline = sorted(intervals, key=lambda i: (i.start, i.end, i.arm))
        self.roles = read_roles(self.timeline)
        self.first_work: dict[str, Interval] = {}  # each part's first interval
        self.removal: dict[str, Interval] = {}  # the interval that removed each part
        self.violations: list[Violation] = []
        self.checks = 0
        self.waits: list[WindowWait] = []
        self.linked_before: dict[str, set[str]] = {}  # part of a label with a related window -> its rules' A parts
        self.related_labels = {name for name, label in pack.labels.items() if any(
            (window := pack.templates[t].within) is not None and window.after not in label.actions[:i]
            for i, t in enumerate(label.actions))}
        self.carried: list[str | None] = []  # for each known interval, the tool its arm carried as it started

    def flag(self, check: str, rule: str, intervals: Sequence[Interval], message: str) -> None:
        """Record a violation of ``check`` (its name, ``precedence``), against ``rule`` (the pack's
        rule or template, or the cell's margin), by ``intervals``, told in ``message``."""
        self.violations.append(Violation(check, rule, tuple(intervals), message))

    def run(self) -> AuditReport:
        known = self._check_inputs()
        for interval, _ in known:  # in start order
            if interval.part is not None:
                self.first_work.setdefault(interval.part, interval)
        self._check_arms()
        self._check_capabilities(known)
        self._check_holds(known)
        self._check_sides(known)
        self._check_precedence(known)
        self._check_expected_counts()
        self._check_safety(known)
        self._check_tools(known)
        self._check_windows(known)
        self._check_hazards(known)
        self._check_looks(known)
        self._check_workspaces(known)
        in_time = sorted(self.violations, key=lambda v: (min((i.start for i in v.intervals), default=0.0),
                                                         v.check, v.message))
        return AuditReport(tuple(in_time), self.checks, tuple(self.waits))

    # -- inputs --------------------------------------------------------------------------------
    def _check_inputs(self) -> list[tuple[Interval, IntervalRole]]:
        """Intervals the other checks can judge; the rest are violations themselves."""
        known = []
        for interval, role in zip(self.timeline, self.roles, strict=True):
            self.checks += 1
            if interval.arm not in self.cell.arms:
                self.flag("input", "cell", [interval], f"arm '{interval.arm}' is not an arm of cell "
                          f"'{self.cell.name}'")
            elif interval.part is not None and interval.part not in self.parts:
                self.flag("input", "scene", [interval], f"part '{interval.part}' is not a part of the scene")
            elif role.kind in ("operate", "reorient") and interval.template not in self.pack.templates:
                self.flag("input", "pack", [interval], f"template '{interval.template}' is not a "
                          f"template of pack '{self.pack.name}'")
            elif interval.end < interval.start - EPS:
                self.flag("input", "time", [interval], "the interval ends before it starts")
            else:
                known.append((interval, role))
        return known

    # -- one action per arm --------------------------------------------------------------------
    def _check_arms(self) -> None:
        """**one action per arm**: intervals on one arm never overlap."""
        by_arm: dict[str, list[Interval]] = {}
        for interval in self.timeline:
            by_arm.setdefault(interval.arm, []).append(interval)
        for arm, mine in by_arm.items():
            busy_until: Interval | None = None
            for interval in mine:  # in start order
                self.checks += 1
                if busy_until is not None and interval.start < busy_until.end - EPS:
                    self.flag("one_action_per_arm", "one action per arm", [busy_until, interval],
                              f"arm '{arm}' starts {interval.action} before {busy_until.action} ends")
                if busy_until is None or interval.end > busy_until.end:
                    busy_until = interval

    # -- capability ----------------------------------------------------------------------------
    def _check_capabilities(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**capability**: every interval ran on an arm with the capability the pack's template asks
        for (the hold's capability for the holding arm), read off the template name, never off the
        interval's own capability field."""
        for interval, role in known:
            self.checks += 1
            has = self.cell.arms[interval.arm].capabilities
            if role.kind in ("tool_change", "retreat"):
                continue  # a change is judged by the tools check; a move home asks for nothing
            if role.kind == "transit":  # a move onto an action: the arm may run that action
                template = self.pack.templates.get(role.held_template or "")
                if template is None:
                    self.flag("capability", role.held_template or "?", [interval], f"{interval.action} moves "
                              f"onto an action of template '{role.held_template}', which the pack does not have")
                elif template.capability not in has:
                    self.flag("capability", template.name, [interval], f"arm '{interval.arm}' "
                              f"[{', '.join(sorted(has))}] has no '{template.capability}', which "
                              f"{template.name} asks for")
                continue
            if role.kind in ("operate", "reorient"):
                needed = self.pack.templates[interval.template].capability
                rule = interval.template
            else:
                held = self.pack.templates.get(role.held_template or "")
                if held is None or held.hold is None:
                    self.flag("capability", role.held_template or "?", [interval], f"{interval.action} "
                              f"holds for template '{role.held_template}', which asks for no hold")
                    continue
                needed, rule = held.hold.capability, f"{held.name}.hold"
            if needed not in has:
                self.flag("capability", rule, [interval], f"arm '{interval.arm}' "
                          f"[{', '.join(sorted(has))}] has no '{needed}', which {rule} asks for")

    # -- holds ---------------------------------------------------------------------------------
    def _check_holds(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**holds**: every operation whose template asks for a hold is covered, from start to end, by
        a holding interval on another arm."""
        holding: dict[str, list[Interval]] = {}
        for interval, role in known:
            if role.kind == "holding":
                holding.setdefault(role.held_action or "", []).append(interval)
        for interval, role in known:
            template = self.pack.templates[interval.template] if role.kind == "operate" else None
            if template is None or template.hold is None or interval.duration <= EPS:
                continue
            self.checks += 1
            if not any(h.arm != interval.arm and h.start <= interval.start + EPS and h.end >= interval.end - EPS
                       for h in holding.get(interval.action, ())):
                self.flag("hold", template.name, [interval, *holding.get(interval.action, ())],
                          f"{interval.action} needs another arm holding with '{template.hold.capability}' "
                          f"from start to end, and none did")

    # -- sides ---------------------------------------------------------------------------------
    def _check_sides(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**sides**: a part is worked on only while its side is up (the scene's side first, then each
        successful reorientation, which must start from the side that is up and be one the pack
        declares), and never while the device is being turned."""
        up, turned_at, sides = self.start_side, [0.0], [self.start_side]
        turns = [(i, r) for i, r in known if r.kind == "reorient"]
        for interval, role in turns:
            self.checks += 1
            declared = role.turn and self.pack.reorientation(*role.turn)
            if role.turn is None or not declared or declared.template != interval.template:
                self.flag("side", "reorientations", [interval], f"{interval.action} is not a reorientation "
                          f"pack '{self.pack.name}' declares")
                continue
            if role.turn[0] != up:
                self.flag("side", interval.template, [interval], f"{interval.action} turns the device from "
                          f"'{role.turn[0]}', but '{up}' is up")
            if interval.outcome == "success":
                up = role.turn[1]
                turned_at.append(interval.end)
                sides.append(up)
        for interval, role in known:
            if role.kind == "reorient" or interval.part is None:
                continue  # a tool change for a turn is at the rack, before the device is touched
            self.checks += 1
            part = self.parts[interval.part]
            side = self.pack.side_of(part.label)
            now_up = sides[bisect.bisect_right(turned_at, interval.start + EPS) - 1]
            if now_up != side:
                self.flag("side", f"layer {self.pack.labels[part.label].layer} is on side '{side}'", [interval],
                          f"{part.id} (side '{side}') is worked on while side '{now_up}' is up")
            for turn, _ in turns:
                if turn.start < interval.end - EPS and interval.start < turn.end - EPS:
                    self.flag("side", turn.template, [interval, turn],
                              f"{part.id} is worked on while the device is being turned")

    # -- workspaces ----------------------------------------------------------------------------
    def _check_workspaces(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**workspace**: the tools of two arms at work at once stay the cell's margin apart over their
        whole paths, re-derived on their own (``engine.audit.space``); a held part's hold and its
        actions on the other arm work together and are not checked against each other, unless that
        arm's action on the part failed and it stands where it stopped: a let-go (or a new hold) then
        is checked against it. Where a failed action stopped is the executor's report
        (``Interval.stopped_at``), taken where it lies on the path the audit re-derives for that
        action; without a report, or off that path, the tool may be anywhere along it."""
        sweeps = Paths(self.pack, self.cell, self.parts).sweeps([(i, r.kind) for i, r in known])
        margin = self.cell.margin
        active: list[int] = []
        for k in sorted(range(len(known)), key=lambda k: known[k][0].start):
            interval, role = known[k]
            active = [j for j in active if known[j][0].end > interval.start + EPS]
            if interval.duration <= EPS or role.kind == "reorient":
                continue  # nothing may run while the device turns: the side check sees to that
            for j in active:
                other, other_role = known[j]
                if other.arm == interval.arm or _worked_together(other, other_role, interval, role):
                    continue  # one arm; or a held part, worked by both arms together
                self.checks += 1
                gap = closest(sweeps[j], sweeps[k], margin + SAMPLE)
                if gap is not None:
                    self.flag("workspace", "cell margin", [other, interval],
                              f"the tools of '{other.arm}' and '{interval.arm}' come within {gap * 1000:.0f} mm "
                              f"of each other while both work; the cell's margin is {margin * 1000:.0f} mm")
            active.append(k)
        for idle in standing(self.cell, [i for i, _ in known], sweeps):  # an idle arm is still there
            for k, (interval, role) in enumerate(known):
                if (interval.arm == idle.arm or interval.duration <= EPS or role.kind == "reorient"
                        or interval.end <= idle.start + EPS or interval.start >= idle.end - EPS
                        or _held_with(idle, interval, role) or interval.part in idle.holds):
                    continue  # one arm, no time together; or a held part, worked by both arms together
                self.checks += 1
                gap = closest(idle.sweep, sweeps[k], margin + SAMPLE)
                if gap is not None:
                    self.flag("workspace", "cell margin", [interval],
                              f"the tool of '{interval.arm}' comes within {gap * 1000:.0f} mm of arm '{idle.arm}', "
                              f"standing idle from {idle.start:.2f} s to {idle.end:.2f} s; the cell's margin is "
                              f"{margin * 1000:.0f} mm")

    # -- precedence ----------------------------------------------------------------------------
    def _check_precedence(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**precedence**: for every pair (A, B) that a pack rule links, no interval naming B (its
        operations and the holds taken for them, failed tries included) starts before A was removed,
        that is before the successful end of the last action of A's label.

        Rules link parts of one side only (the engine builds its graph from the side that is up), and
        all the parts of a side are taken as present together, the way the scheduler adds them.
        ``all``, ``within_footprint`` and ``covers`` are therefore checked for every linked pair of a
        side. ``nearest`` is dynamic in the engine (an A re-targets when a nearer B is seen later); the
        audit links each A to its nearest B among all the side's parts it is given, which is the
        engine's final choice. A part revealed during the run counts as present from the moment its
        side is up, which can only make the audit stricter. A relation that needs a shape it does not
        get (a ``within_footprint`` host, or a ``covers`` upper part, with no area) is a violation:
        the pair cannot be verified.

        **sequence**: ``sequence`` rules are re-derived here, with the audit's own ordering of each
        side's parts, and checked pair by pair like the others."""
        first_work = self.first_work
        removal = self.removal = self._removals(known)
        for rule in self.pack.rules:
            if rule.kind == "safety":
                continue  # checked on its own, across sides
            for a_parts, b_parts in self._sides(rule):
                if rule.relation.type == "all":
                    self._note_links((a, b) for b in b_parts if b.label in self.related_labels for a in a_parts)
                    self._check_all(rule, a_parts, b_parts, first_work, removal)
                    continue
                for a, b in self._linked(rule, a_parts, b_parts):
                    self._note_links([(a, b)])
                    work = first_work.get(b.id)
                    if work is not None:
                        self.checks += 1
                        gone = removal.get(a.id)
                        if gone is None or gone.end > work.start + EPS:
                            self._flag_order(rule, a, b, work, gone)

    def _note_links(self, pairs: Iterable[tuple[PartInstance, PartInstance]]) -> None:
        """Keep the (A, B) pairs a rule links whose B has a window a related part opens."""
        for a, b in pairs:
            if a.id != b.id and b.label in self.related_labels:
                self.linked_before.setdefault(b.id, set()).add(a.id)

    def _check_expected_counts(self) -> None:
        """**expected_count**: with no truth, no part is worked on while a label whose parts hold it
        by a precedence rule was seen fewer times than the pack expects (the missing ones may hold it)."""
        found = Counter(p.label for p in self.parts.values())
        short = {label: count for label, count in self.expected.items() if found[label] < count.low}
        for part in self.parts.values():
            work = self.first_work.get(part.id)
            if work is None:
                continue
            for label, count in short.items():
                for rule in self.pack.holding_rules(label, part.label) if label != part.label else ():
                    self.checks += 1
                    self.flag("expected_count", rule.name, [work], f"{part.id} ({part.label}) is worked on at "
                              f"{work.start:.2f} s with {found[label]} {label} seen where the pack expects "
                              f"{count.format()}; rule '{rule.name}' puts every {label} first")

    def _check_all(self, rule: Rule, a_parts: list[PartInstance], b_parts: list[PartInstance],
                   first_work: dict[str, Interval], removal: dict[str, Interval]) -> None:
        """Every A before every B: each B against the A's removed last (or never), not pair by pair."""
        def gone_at(a: PartInstance) -> float:
            return removal[a.id].end if a.id in removal else math.inf

        latest = sorted(a_parts, key=gone_at, reverse=True)
        ends = sorted(gone_at(a) for a in a_parts)
        a_ids = {a.id for a in a_parts}
        for b in b_parts:
            work = first_work.get(b.id)
            if work is None:
                continue
            self.checks += 1
            worst = next((a for a in latest[:2] if a.id != b.id), None)
            if worst is None or gone_at(worst) <= work.start + EPS:
                continue
            late = len(ends) - bisect.bisect_right(ends, work.start + EPS)
            late -= b.id in a_ids and gone_at(b) > work.start + EPS  # b itself is no A of its own
            self._flag_order(rule, worst, b, work, removal.get(worst.id),
                             f" (and {late - 1} more)" if late > 1 else "")

    def _flag_order(self, rule: Rule, a: PartInstance, b: PartInstance, work: Interval,
                    gone: Interval | None, more: str = "") -> None:
        when = f"removed at {gone.end:.2f} s" if gone else "never removed"
        self.flag("precedence", rule.name, [work, *([gone] if gone else [])],
                  f"{b.id} is worked on at {work.start:.2f} s while {a.id} is in place ({when}){more}; "
                  f"rule '{rule.name}' puts {a.id} first")

    def _removals(self, known: list[tuple[Interval, IntervalRole]]) -> dict[str, Interval]:
        """The interval that removed each part: its label's last action (or the fallback that took
        its place), once all before it succeeded. **fallbacks**: a try after a failure runs the same
        template again or the fallback its template names for the failure's reason, never another
        (a chain neither skips to an alternative nor goes back to one it left)."""
        removed: dict[str, Interval] = {}
        label_of = {part_id: part.label for part_id, part in self.parts.items()}
        for tried in chain_tries(self.pack, label_of, (interval for interval, _ in known)):
            interval, label = tried.interval, label_of[tried.interval.part or ""]
            asked = " or ".join(f"'{t}'" for t in tried.allowed)
            if not tried.fits and tried.previous is not None:
                self.flag("fallback", tried.previous.template, [tried.previous, interval],
                          f"{interval.action} ran '{interval.template}' after {tried.previous.action} failed "
                          f"({tried.previous.outcome}), where label '{label}' asks for {asked} next")
            elif not tried.fits and interval.outcome == "success":
                self.flag("precedence", label, [interval], f"{interval.action} ran where label "
                          f"'{label}' asks for {asked} next")
            elif tried.fits and interval.outcome == "success" \
                    and tried.step + 1 == len(self.pack.labels[label].actions):
                removed[interval.part or ""] = interval
        return removed

    def _sides(self, rule: Rule) -> Iterator[tuple[list[PartInstance], list[PartInstance]]]:
        """The rule's A parts and B parts, side by side: rules link parts of one side only."""
        before = set(self.pack.labels_matching(rule.before))
        after = set(self.pack.labels_matching(rule.after))
        by_side: dict[str, tuple[list[PartInstance], list[PartInstance]]] = {}
        for part in self.parts.values():
            side = by_side.setdefault(self.pack.side_of(part.label), ([], []))
            if part.label in before:
                side[0].append(part)
            if part.label in after:
                side[1].append(part)
        yield from by_side.values()

    def _linked(self, rule: Rule, a_parts: list[PartInstance],
                b_parts: list[PartInstance]) -> Iterator[tuple[PartInstance, PartInstance]]:
        """Every (A, B) of one side that a geometric rule links; shapes it needs and lacks are flagged."""
        relation = rule.relation
        pairs: Iterable[tuple[PartInstance, PartInstance]]
        if relation.type == "within_footprint":
            hosts = self._with_area(rule, b_parts, "host")
            pairs = ((a, b) for a, b in _boxes_meeting(a_parts, hosts, relation.margin)
                     if b.footprint.distance_outside(a.xy) <= relation.margin)
        elif relation.type == "covers":
            uppers = self._with_area(rule, a_parts, "upper part")
            pairs = ((a, b) for a, b in _boxes_meeting(uppers, b_parts, 0.0) if _covers(rule, a, b))
        elif relation.type == "sequence":
            chain = _in_sequence(a_parts, relation.by)
            pairs = itertools.pairwise(chain)
        else:
            pairs = _nearest_pairs(a_parts, b_parts, relation.max_distance)
        return ((a, b) for a, b in pairs if a.id != b.id)

    def _with_area(self, rule: Rule, parts: list[PartInstance], role: str) -> list[PartInstance]:
        fine = []
        for part in parts:
            self.checks += 1
            if part.footprint.area > EPS * EPS:
                fine.append(part)
            else:
                work = self.first_work.get(part.id)
                self.flag("precedence", rule.name, [work] if work else [], f"rule '{rule.name}' needs the "
                          f"footprint of {role} {part.id}, which has no area: which parts must go before it "
                          f"cannot be verified")
        return fine


    # -- safety rules --------------------------------------------------------------------------
    def _check_safety(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**safety**: for every ``safety`` rule, no interval on a part it guards (its ``after`` end)
        starts while a part of its ``before`` end is still in the device, on any side (removed: the
        successful end of its label's last action), nor at all when a ``before`` label is expected
        (an ``expected_count``) and no part of it is in the scene: a guard never seen never passes."""
        removal = self.removal  # the precedence check has worked it out
        for rule in self.pack.rules:
            if rule.kind != "safety":
                continue
            guards = [p for p in self.parts.values() if rule.before.matches(self.pack.labels[p.label])]
            unseen = self.pack.unseen_guards(rule.before, Counter(p.label for p in self.parts.values()))
            for interval, role in known:
                if interval.part is None or role.kind in ("reorient", "tool_change", "transit"):
                    continue
                part = self.parts[interval.part]
                if not rule.after.matches(self.pack.labels[part.label]):
                    continue
                self.checks += 1
                left = [g for g in guards if g.id != part.id and (g.id not in removal or
                                                                  removal[g.id].end > interval.start + EPS)]
                if unseen:
                    self.flag("safety", rule.name, [interval], f"{part.id} is touched at {interval.start:.2f} s "
                              f"while {', '.join(unseen)} (expected) was never seen; safety rule '{rule.name}' "
                              "lets no guarded part pass unseen")
                if left:
                    self.flag("safety", rule.name, [interval], f"{part.id} is touched at {interval.start:.2f} s "
                              f"while {', '.join(g.id for g in left[:5])} {'is' if len(left) == 1 else 'are'} "
                              f"still in the device; safety rule '{rule.name}' forbids it")

    # -- hazards -------------------------------------------------------------------------------
    def _check_hazards(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**hazard**: no operation or hold on or near a hazardous part does what a hazard forbids
        while it is in force (``engine.audit.hazards``)."""
        if not self.pack.hazards:
            return
        audit = HazardAudit(self.pack, self.parts, self.removal)
        worked = [Worked(interval, role.kind, carried)
                  for (interval, role), carried in zip(known, self.carried, strict=True)]
        for finding in audit.findings(worked):
            self.flag("hazard", finding.hazard, [finding.interval], finding.message)
        self.checks += audit.checks

    # -- looks after reveals --------------------------------------------------------------------
    def _check_looks(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**look_after_reveal**: in a perceived run (its ``scans`` given), no part is lifted or
        carried off from the area a revealing part's removal uncovered before a scan looked at it
        since (``engine.audit.looks``)."""
        if self.scans is None:
            return
        audit = LookAudit(self.pack, self.parts, self.scans)
        operations = [interval for interval, role in known if role.kind == "operate"]
        for finding in audit.findings(operations, self.removal):
            self.flag("look_after_reveal", finding.reveal.rule, [finding.interval, finding.reveal.removal],
                      finding.message())
        self.checks += audit.checks

    # -- tools ---------------------------------------------------------------------------------
    def _check_tools(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**tools**: a tool change mounts a tool of the cell's rack that the arm may carry; an
        operation whose template names a ``tool`` runs with that tool on the arm, and every piece of
        a hold whose ``hold`` names a ``tool`` (taking hold, holding, letting go) with that tool on
        the holding arm (the cell's ``mounted_tool`` first, then each successful tool change or
        ``tool_change`` step)."""
        mounted = {name: arm.mounted_tool for name, arm in self.cell.arms.items()}
        rack = self.cell.tool_rack
        for interval, role in known:  # in start order
            self.carried.append(mounted.get(interval.arm))
            if role.kind == "tool_change":
                self.checks += 1
                tool = interval.tool
                if rack is None or tool is None or tool not in rack.tools \
                        or interval.arm not in rack.tools[tool].arms:
                    self.flag("tool", f"tool_rack.{tool}", [interval], f"arm '{interval.arm}' mounts tool "
                              f"'{tool}', which the rack of cell '{self.cell.name}' does not give it")
                elif interval.outcome == "success":
                    mounted[interval.arm] = tool
                continue
            if role.kind in HOLD_KINDS:
                self._check_hold_tool(interval, role, mounted[interval.arm])
                continue
            if role.kind not in ("operate", "reorient"):
                continue
            template = self.pack.templates[interval.template]
            if template.tool is not None:
                self.checks += 1
                if mounted[interval.arm] != template.tool:
                    self.flag("tool", template.name, [interval], f"{interval.action} needs tool "
                              f"'{template.tool}' and arm '{interval.arm}' carries "
                              f"{repr(mounted[interval.arm]) if mounted[interval.arm] else 'none of the rack'}")
            if interval.outcome == "success":
                for step in template.steps:
                    if step.primitive == "tool_change":
                        mounted[interval.arm] = step.params["tool"]


    def _check_hold_tool(self, interval: Interval, role: IntervalRole, carried: str | None) -> None:
        """A piece of a hold whose template's ``hold`` names a tool ran with that tool on its arm
        (``carried``: the tool the arm carried as it started, from the tool changes before it)."""
        held = self.pack.templates.get(role.held_template or "")
        tool = held.hold.tool if held is not None and held.hold is not None else None
        if tool is None:
            return  # a hold with any tool (a hold for no such template is the capability check's)
        self.checks += 1
        if carried != tool:
            self.flag("tool", f"{held.name}.hold", [interval],  # type: ignore[union-attr]
                      f"{interval.action} holds {interval.part} for {role.held_action}, whose hold needs "
                      f"tool '{tool}', and arm '{interval.arm}' carries "
                      f"{repr(carried) if carried else 'none of the rack'}")

    # -- time windows --------------------------------------------------------------------------
    def _check_windows(self, known: list[tuple[Interval, IntervalRole]]) -> None:
        """**time windows**: for every template with a ``within`` and every part whose label's chain
        runs it after its ``after``, the part's first try of it that follows a successful ``after``
        starts at most ``seconds`` after that ``after`` ended (read off the pack's chains here)."""
        windowed = {name: t.within for name, t in self.pack.templates.items() if t.within is not None}
        if not windowed:
            return
        by_part: dict[str, list[Interval]] = {}
        for interval, role in known:  # in start order
            if role.kind == "operate" and interval.part is not None:
                by_part.setdefault(interval.part, []).append(interval)
        for part_id, work in by_part.items():
            chain = self.pack.labels[self.parts[part_id].label].actions
            opened: dict[str, Interval] = {}  # template -> the part's last successful interval of it
            for interval in work:
                window = windowed.get(interval.template)
                opening = opened.pop(window.after, None) if window is not None else None
                if window is not None and opening is not None and window.after in chain:
                    self._check_wait(part_id, opening, interval, window.seconds)
                if interval.outcome == "success":
                    opened[interval.template] = interval
            if self.parts[part_id].label in self.related_labels:
                self._check_related_windows(part_id, chain, work, by_part)

    def _check_related_windows(self, part_id: str, chain: Sequence[str], work: list[Interval],
                               by_part: dict[str, list[Interval]]) -> None:
        """A window that a related part opens (its ``after`` is not in the chain before it): the
        part's first try of the windowed action starts at most ``seconds`` after the latest
        successful ``after`` that ended before it on a part a rule puts before this one
        (``linked_before``, worked out by the precedence check)."""
        for end, name in enumerate(chain):
            window = self.pack.templates[name].within
            first = next((i for i in work if i.template == name), None)
            if window is None or window.after in chain[:end] or first is None:
                continue
            openings = [i for other in sorted(self.linked_before.get(part_id, ())) for i in by_part.get(other, ())
                        if i.template == window.after and i.outcome == "success" and i.end <= first.start + EPS]
            if not openings:
                continue  # nothing opened it: what came first is the precedence check's to judge
            self._check_wait(part_id, max(openings, key=lambda i: i.end), first, window.seconds)

    def _check_wait(self, part_id: str, opening: Interval, windowed: Interval, seconds: float) -> None:
        """One window: ``windowed`` starts at most ``seconds`` after ``opening`` ended; kept as a wait."""
        self.checks += 1
        wait = WindowWait(part_id, windowed.template, opening.template, opening.part or "", seconds,
                          windowed.start - opening.end)
        self.waits.append(wait)
        if not wait.kept:
            self.flag("time_window", windowed.template, [opening, windowed],
                      f"{windowed.action} on {part_id} starts {wait.waited:.2f} s after {opening.action} ended; "
                      f"template '{windowed.template}' must start within {seconds:g} s of '{opening.template}'")


# -- relations, on their own -------------------------------------------------------------------
def _in_sequence(parts: Sequence[PartInstance], by: str) -> list[PartInstance]:
    """The order a sequence relation asks for, worked out here on its own (see the pack guide)."""
    def natural(text: str) -> list[tuple[int, Any]]:
        out: list[tuple[int, Any]] = []
        digits = ""
        for ch in text + "\0":
            if ch.isdigit():
                digits += ch
                continue
            if digits:
                out.append((0, int(digits)))
                digits = ""
            if ch != "\0":
                out.append((1, ch))
        return out

    ordered = sorted(parts, key=lambda p: natural(p.id))
    if by == "sequence":
        return sorted(ordered, key=lambda p: (p.sequence is None, p.sequence or 0))
    if by in ("x", "y"):
        return sorted(ordered, key=lambda p: p.position["xy".index(by)])
    if by == "id" or not ordered:
        return ordered
    centre = (sum(p.position[0] for p in ordered) / len(ordered), sum(p.position[1] for p in ordered) / len(ordered))
    ring = sorted(ordered, key=lambda p: round(math.degrees(math.atan2(p.position[1] - centre[1],
                                                                        p.position[0] - centre[0])) % 360.0, 6) % 360.0)
    if by == "angle" or len(ring) < 3:
        return ring
    n = len(ring)
    if n % 2:
        return [ring[(i * (n // 2)) % n] for i in range(n)]
    out = []
    for i in range(n // 2):
        out += [ring[i], ring[i + n // 2]]
    return out

def _covers(rule: Rule, a: PartInstance, b: PartInstance) -> bool:
    """A lies more than min_height above B and overlaps at least min_overlap of B's area (B with no
    area: A's outline contains B's position)."""
    if a.position[2] - b.position[2] <= rule.relation.min_height:
        return False
    area = b.footprint.area
    if area == 0:
        return a.footprint.distance_outside(b.xy) == 0
    overlap = a.footprint.overlap_area(b.footprint)
    return overlap > 0 and overlap >= rule.relation.min_overlap * area


def _boxes_meeting(a_parts: Sequence[PartInstance], b_parts: Sequence[PartInstance],
                   margin: float) -> Iterator[tuple[PartInstance, PartInstance]]:
    """Pairs whose footprint boxes meet once B's is grown by ``margin``: a sweep along x."""
    b_sorted = sorted(b_parts, key=lambda p: p.footprint.bbox[0])
    active: list[PartInstance] = []
    next_b = 0
    for a in sorted(a_parts, key=lambda p: p.footprint.bbox[0]):
        ax0, ay0, ax1, ay1 = a.footprint.bbox
        while next_b < len(b_sorted) and b_sorted[next_b].footprint.bbox[0] - margin <= ax1:
            active.append(b_sorted[next_b])
            next_b += 1
        active = [b for b in active if b.footprint.bbox[2] + margin >= ax0]
        for b in active:
            bx0, by0, _, by1 = b.footprint.bbox
            if by0 - margin <= ay1 and ay0 <= by1 + margin and bx0 - margin <= ax1:
                yield a, b


def _nearest_pairs(a_parts: Sequence[PartInstance], b_parts: Sequence[PartInstance],
                   limit: float) -> Iterator[tuple[PartInstance, PartInstance]]:
    """Each A with its nearest B (3D distance, ties by id) if that is at most ``limit`` away."""
    b_sorted = sorted(b_parts, key=lambda p: p.position[0])
    xs = [p.position[0] for p in b_sorted]
    for a in a_parts:
        lo = bisect.bisect_left(xs, a.position[0] - limit)
        hi = bisect.bisect_right(xs, a.position[0] + limit)
        best = min(((math.dist(a.position, b.position), b.id, b) for b in b_sorted[lo:hi] if b.id != a.id),
                   key=lambda c: (c[0], c[1]), default=None)
        if best is not None and best[0] <= limit:
            yield a, best[2]
