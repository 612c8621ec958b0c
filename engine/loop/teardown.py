"""The teardown loop: perceive, refresh the graph, schedule and dispatch on the concurrent executor,
take the outcomes back, re-scan, repeat, until the graph is empty on every side or nothing can
progress; then, if work is left, stop safely (every arm stopped, home where the executor can take
it) with the reason stated and the record kept.

The loop is a perceived run of the scheduler (``run_perceived``): its parts come from a ``Scanner``
instead of a scene, and the loop's ``Reconciler`` re-scans, reconciles and recovers where the
scheduler reports a failure or no ready work. ``run_teardown`` wires it to a journal and to whoever
listens, carries a resumed run's record on, audits the whole timeline on its own
(``engine.audit.checks``) against every part the scans saw and the world's truth where there is one
(else the pack's expected counts), its scans included (the look after each reveal), and asks the
world whether the device is empty (``engine.loop.verdict``): a run is complete only when the world's count (or, with no
truth, the pack's expected counts) says so.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from contextlib import suppress
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

from engine.actions.factory import Action, Turn
from engine.audit.checks import AuditReport, audit_run
from engine.cell.model import Cell
from engine.errors import EgrapError
from engine.loop.expectations import Shortfall, held_by, missing_holds, shortfalls
from engine.loop.journal import REPICKED, JournalState
from engine.loop.reveals import revealed_labels
from engine.loop.verdict import Verdict, judge
from engine.pack.model import Pack
from engine.protocols.executor import Executor
from engine.protocols.scanner import LooksAgain, RunListener, Scanner, ScansArea
from engine.records import FailureReason, Interval, Outcome, Resumed, RunResult, Tries
from engine.scene.model import PartInstance, Scene
from engine.scene.sides import next_side, sides_in_order, starting_side
from engine.scheduling.endings import Lookout
from engine.scheduling.scheduler import Scheduler
from engine.scheduling.state import AT_HOME, Job, Progress, RunState

MOVED = 5e-4  # m: an untouched part a scan sees this far from where the graph has it has moved
MAX_RECOVERIES = 3  # failures of one part a re-scan may explain before the retry policy decides alone
MAX_REOPENS = 3  # times one part may be re-opened (reported done, still seen) before the run stops
LOOKS_AGAIN = 2  # re-scans for parts the pack expects and no scan saw, before what they hold is given up on
Area = tuple[tuple[float, float, float, float], float]  # a world x/y box (xmin, ymin, xmax, ymax) and its height
REPICK_ON = frozenset({FailureReason.LOST_SUCTION.value, FailureReason.SLIP.value})  # re-scan, pick again


@runtime_checkable
class Parks(Protocol):
    """An executor that can take its arms home after ``stop_all`` (a sim, a real cell's controller)."""

    def home_all(self) -> list[str]:
        """Take every arm that is not home back home; the arms moved."""
        ...


@runtime_checkable
class Rebuilds(Protocol):
    """An executor that can rebuild a device to the state a journal records (a simulation does; a
    real cell does not need to: its device is what it is, and the re-scan sees it)."""

    def replay(self, state: JournalState) -> None:
        """Put the loaded device in the state the journal says the run left it in."""
        ...


class Listeners(RunListener):
    """Several listeners told the same things, in order."""

    def __init__(self, *listeners: RunListener):
        self.listeners = listeners

    def started(self, arm: str, action: Action, at: float) -> None:
        for listener in self.listeners:
            listener.started(arm, action, at)

    def finished(self, action: Action, outcome: Outcome) -> None:
        for listener in self.listeners:
            listener.finished(action, outcome)

    def held(self, interval: Interval) -> None:
        for listener in self.listeners:
            listener.held(interval)

    def removed(self, part_id: str, at: float) -> None:
        for listener in self.listeners:
            listener.removed(part_id, at)

    def turned(self, side: str, at: float) -> None:
        for listener in self.listeners:
            listener.turned(side, at)

    def seen(self, parts: Sequence[PartInstance], at: float) -> None:
        for listener in self.listeners:
            listener.seen(parts, at)

    def reopened(self, part_id: str, why: str, at: float) -> None:
        for listener in self.listeners:
            listener.reopened(part_id, why, at)

    def vanished(self, part_id: str, at: float) -> None:
        for listener in self.listeners:
            listener.vanished(part_id, at)

    def recovered(self, part_id: str, how: str, at: float) -> None:
        for listener in self.listeners:
            listener.recovered(part_id, how, at)

    def scanning(self, side: str, at: float) -> None:
        for listener in self.listeners:
            listener.scanning(side, at)

    def scanned(self, side: str, start: float, end: float) -> None:
        for listener in self.listeners:
            listener.scanned(side, start, end)


class Reconciler(Lookout):
    """The loop's side of a perceived run: it re-scans the side that is up when a job fails, the
    device turns, a removal may reveal something (``removed``) or the ready work runs out,
    reconciles the graph with what it sees, and explains what failures it can (``recovers``).

    It holds back every untouched part that a label seen fewer times than the pack expects of
    ``device`` (its family; None: the pack's default counts) would hold by a precedence rule; when
    nothing else can go, it looks again (``settled``), and after LOOKS_AGAIN looks that still miss
    them it takes the arms home and stops the run, never lifting what they may hold."""

    def __init__(self, scheduler: Scheduler, scanner: Scanner, device: str | None = None):
        self.scheduler, self.scanner, self.device = scheduler, scanner, device
        self.reveals = revealed_labels(scheduler.pack)  # label -> the labels its removal may reveal
        self.holds = held_by(scheduler.pack)
        self.looks = 0  # re-scans for missing expected parts since parts were first held back for them
        self.looked_at: float | None = None  # the clock when the last scan's view was reconciled
        self.area_looked = False  # whether that scan looked at an area only
        self.seen: dict[str, PartInstance] = {}
        self.scans = 0
        self.reopened: list[tuple[str, str]] = []
        self.recoveries: list[tuple[str, str]] = []
        self.recovered: Counter[str] = Counter()
        self.repicked: Counter[str] = Counter()
        self.vanished: list[str] = []
        self.reopens: Counter[str] = Counter()

    @property
    def state(self) -> RunState:
        """The run the scheduler is on (made when it starts)."""
        return self.scheduler.state

    def job_failed(self, part_id: str) -> None:
        self.rescan(part_id)

    def turned(self) -> None:
        self.rescan()

    def out_of_work(self) -> None:
        """No ready work is left: look again, unless nothing happened since the last look and it was a
        whole one (after an area scan, this is the whole look that checks the side)."""
        if self.looked_at != self.state.executor.clock() or self.area_looked:
            self.rescan()

    def removed(self, part_id: str) -> None:
        """A part is out: where the pack says its removal may reveal others, look before the next
        ready part goes (before the first scan, that scan is what comes next): at the area it lay
        in where the scanner can look at part of the device (``ScansArea``), but a whole scan where
        it may reveal parts of a layer no scan has seen a part of (the first look at a layer), or
        where nothing else is left in the graph and no label it may reveal is unseen yet (the last
        look at the side)."""
        part = self.seen.get(part_id)
        if not (self.scans and part is not None and part.label in self.reveals):
            return
        state, labels = self.state, self.reveals[part.label]
        seen = {p.label for p in self.seen.values()}
        first_look = {state.pack.labels[label].layer for label in labels} - {state.pack.labels[label].layer
                                                                            for label in seen}
        left = any(p.id not in state.removed for p in state.graph.instances()) or not labels <= seen
        if isinstance(self.scanner, ScansArea) and left and not first_look:
            box = part.footprint.bbox
            self.rescan(area=((box[0], box[1], box[2], box[3]), part.position[2]))
        else:
            self.rescan()

    def rescan(self, failed: str | None = None, again: bool = False,
               area: Area | None = None) -> None:
        """Scan the side that is up and reconcile: new parts enter the graph, a part reported done
        but still seen is re-opened (unless its chain leaves it in place and the scan sees it in the
        state that left: unplugged, loosened), an untouched part that moved is replaced at its new pose, an
        untouched part no longer seen leaves. Parts an arm works on now are left alone; ``failed``, the
        part whose failure the scan is for, does not leave unseen (its failure is decided on next).
        A scan the executor's stop cut short (or found stopped) is no view of the device: nothing is
        reconciled from it, and the run stops. ``again``: a look for expected parts no scan saw, from
        the scanner's other viewpoints where it has them (``LooksAgain``). ``area``: a look at that
        world x/y box at that height only (``ScansArea``): an untouched part elsewhere that it does
        not see stays."""
        state = self.state
        at = state.executor.clock()
        state.listener.scanning(state.side, at)
        try:
            view = {p.id: p for p in self._look(again, area)}
        finally:  # a scan that raised ended too
            state.listener.scanned(state.side, at, state.executor.clock())
        self.scans += 1
        if state.executor.stopped:
            state.stopped = state.stopped or f"stopped during a scan: {state.executor.stop_reason}"
            return
        working = state.worked_on()
        done = set(state.removed)
        fresh: list[PartInstance] = []
        out_of_tries: dict[str, str] = {}  # re-opened parts with no try left: why
        for part in view.values():
            if part.id in working:
                continue
            if part.id in state.graph:
                if self._untouched(part.id) \
                        and math.dist(part.position, state.graph.instance(part.id).position) > MOVED:
                    state.graph.remove([part.id])  # it moved (a slip): replaced where it is now
                    state.graph.add([part])
                    state.next_jobs.pop(part.id, None)
                    state.dirty.add(part.id)
                continue
            if part.id in done and part.state is not None and state.pack.stays_in_place(part.label):
                continue  # seen as its chain leaves it in place (unplugged, loosened): done, not re-opened
            if part.id in done and (why := self._reopen(part, at)):
                out_of_tries[part.id] = why
            fresh.append(part)
        for part_id in [p for p in state.graph.ready if p not in view and p not in working and p != failed
                        and self._untouched(p) and _inside(state.graph.instance(p), area)]:
            state.present[state.graph.instance(part_id).label] -= 1
            state.graph.remove([part_id])
            state.progress.pop(part_id, None)
            self.vanished.append(part_id)
            state.listener.vanished(part_id, at)
        if fresh:
            first = [p for p in fresh if p.id not in self.seen]
            self.seen.update((p.id, p) for p in fresh)
            state.visible.extend(fresh)
            state.observe(fresh)
            if first:
                state.listener.seen(first, at)
        for part_id, why in out_of_tries.items():
            state.blocked[part_id] = why
            state.graph.mark_blocked(part_id, why)
        self._hold_back_unseen()
        self.looked_at = state.executor.clock()
        self.area_looked = area is not None

    def _look(self, again: bool, area: Area | None) -> Sequence[PartInstance]:
        """What the scanner sees on the side up: from its other viewpoints (``again``), at ``area``
        only, or a whole scan."""
        side = self.state.side
        if again and isinstance(self.scanner, LooksAgain):
            return self.scanner.look_again(side)
        if area is not None and isinstance(self.scanner, ScansArea):
            return self.scanner.scan_area(side, *area)
        return self.scanner.scan(side)

    def _missing(self) -> dict[str, list[Shortfall]]:
        """For each label whose parts a missing expected part would hold, what is missing."""
        return missing_holds(self.state.pack, self.device, self.seen.values(), self.holds)

    def _hold_back_unseen(self) -> None:
        """Hold back each untouched part that missing expected parts would hold, and the turn while
        parts the pack expects on the side that is up are missing (turned over, what that side holds
        would go out with the case); let the rest go."""
        state, missing = self.state, self._missing()
        working = state.worked_on()
        for part in list(state.graph.instances()):
            why = missing.get(part.label)
            if why and part.id not in working and self._untouched(part.id):
                state.graph.hold_back(part.id, f"{'; '.join(s.format() for s in why)} (a re-scan looks for the rest)")
            elif part.id in state.graph.held_back:
                state.graph.let_through(part.id)
        up_here = [s for s in shortfalls(state.pack, self.device, self.seen.values())
                   if state.pack.side_of(s.label) == state.side]
        turns = next_side(state.pack, state.side, state.pending) is not None
        state.turn_held = "; ".join(s.format() for s in up_here) if up_here and turns else None
        if not state.graph.held_back and state.turn_held is None:
            self.looks = 0

    def settled(self) -> bool:
        """Nothing runs and nothing can start. Where parts are held back for expected parts no scan
        saw, look again (up to LOOKS_AGAIN times, from the scanner's other viewpoints where it has
        them); when they are still missing, every arm goes home and the run stops with the reason,
        each held part blocked by it (never lifted)."""
        state = self.state
        held_turn = state.turn_held if not len(state.graph) else None  # the side is done but for them
        if not (state.graph.held_back or held_turn) or state.stopped is not None:
            return False
        if self.looks < LOOKS_AGAIN:
            self.looks += 1
            self.rescan(again=True)
            return True
        missing = self._missing()
        held = sorted(state.graph.held_back)
        views = " from other viewpoints" if isinstance(self.scanner, LooksAgain) else ""
        _home_each(self.scheduler, [arm for arm in state.arms
                                    if math.dist(state.pose[arm], state.arms[arm].home) > AT_HOME], None)
        if held_turn and not held:
            turn = Turn(state.side, next_side(state.pack, state.side, state.pending) or state.side)
            why = (f"{held_turn} after {self.looks} re-scans{views} looked for them: the device not turned over "
                   f"from '{state.side}' (what that side holds goes out first)")
            state.turn_stopped = (turn.name, why)
            state.stopped = state.stopped or f"the pack expects parts no scan saw: {why}"
            state.executor.stop_all(state.stopped)
            return False
        for part_id in held:
            label = state.graph.instance(part_id).label
            why = "; ".join(f"{s.format()} after {self.looks} re-scans{views} looked for them: {part_id} not lifted "
                            f"(rule {', '.join(r.name for r in state.pack.holding_rules(s.label, label))})"
                            for s in missing[label])
            state.graph.let_through(part_id)
            state.blocked[part_id] = why
            state.graph.mark_blocked(part_id, why)
        stop = f"the pack expects parts no scan saw: {state.blocked[held[0]]}"
        state.stopped = state.stopped or stop
        state.executor.stop_all(stop)
        return False

    def _reopen(self, part: PartInstance, at: float) -> str | None:
        """A part reported removed is still seen: it is open again under its id, its chain from the
        start. Each re-open is a try of the chain's first action that did not take the part out; when
        that action's retry policy has no try left (or the run does not retry), why it is blocked. A
        part re-opened more than MAX_REOPENS times while its policy has tries left stops the run (every
        arm), with the reason."""
        state, times = self.state, self.reopens[part.id] + 1
        why = "still in the device after its removal was reported"
        state.removed.remove(part.id)
        state.progress.pop(part.id, None)
        self.reopened.append((part.id, why))
        state.listener.reopened(part.id, why, at)
        self.reopens[part.id] = times
        first = state.pack.templates[state.pack.labels[part.label].actions[0]]
        if not (state.recovery and first.retry.has_try_after(times - 1)):
            return f"{first.name}: {why}, {times} time{'s' * (times != 1)}"
        if times > MAX_REOPENS:  # tries left, but the same thing again and again: stop, never a livelock
            stop = (f"{part.id} ({part.label}) re-opened {times} times: {why}; its chain "
                    f"({', '.join(state.pack.labels[part.label].actions)}) neither takes it out nor leaves it in a "
                    f"state a scan tells apart (unplugged, loosened); the run stops")
            state.stopped = state.stopped or stop
            state.executor.stop_all(stop)
            return stop
        return None

    def _untouched(self, part_id: str) -> bool:
        """No action of the part's chain has succeeded yet (it still lies where the scan sees it)."""
        return self.state.progress.get(part_id, Progress()).index == 0


    def recovers(self, part_id: str, reason: str) -> bool:
        """A failure that a re-scan explains, tried again without counting as a try: the part now
        waits for a part found since it started (a fastener that still holds it), or it slipped
        from the cup and is picked again, once, at the pose the re-scan gives."""
        state = self.state
        if not state.recovery or self.recovered[part_id] >= MAX_RECOVERIES:
            return False
        waits = [e.source for e in state.graph.predecessors(part_id)]
        if waits:
            how = f"{reason}: re-scan found {', '.join(waits)} still in the way; {part_id} waits and is tried again"
        elif reason in REPICK_ON and not self.repicked[part_id]:
            self.repicked[part_id] += 1  # once: the policy's offsets are for a pick that missed
            how = f"{reason}: re-scan; {part_id} {REPICKED}"  # the journal's reader counts re-picks by it
        else:
            return False
        self.recovered[part_id] += 1
        self.recoveries.append((part_id, how))
        state.listener.recovered(part_id, how, state.executor.clock())
        state.graph.mark_failed(part_id, reason)
        return True

class ScanTimes(RunListener):
    """The (start, end) of every scan of a session, on its clock: what the audit checks each look
    after a reveal by."""

    def __init__(self) -> None:
        self.spans: list[tuple[float, float]] = []

    def scanned(self, side: str, start: float, end: float) -> None:
        self.spans.append((start, end))


def _inside(part: PartInstance, area: Area | None) -> bool:
    """Whether ``part``'s position lies in ``area``'s box (every part does in a whole scan's: None)."""
    if area is None:
        return True
    (xmin, ymin, xmax, ymax), _ = area
    return xmin <= part.position[0] <= xmax and ymin <= part.position[1] <= ymax


class RevealWatch(RunListener):
    """Tells the reconciler of each removal, after the run's own listeners have heard of it."""

    def __init__(self, reconciler: Reconciler):
        self.reconciler = reconciler

    def removed(self, part_id: str, at: float) -> None:
        self.reconciler.removed(part_id)


def run_perceived(scheduler: Scheduler, scanner: Scanner, *, listener: RunListener | None = None,
                  resume: Resumed | None = None, recovery: bool = True, device: str | None = None) -> RunResult:
    """The closed loop run by ``scheduler`` (whose executor holds the device), telling ``listener``
    of every start and end: parts enter the graph from ``scanner``'s scans only (at the start, after
    every turn, after a failed job, after a removal that may reveal others, whenever the arms run
    out of ready work), parts reported done but still seen are re-opened, a failure a re-scan
    explains waits for what it found and is tried again. The device must already be loaded into
    the executor (the loop does not know it); ``resume`` continues a run from what its journal says
    was done. ``recovery=False`` (the bench's baseline) turns off the re-scan recoveries and the
    templates' retries: a failed action blocks its part (or the turn) at once. ``device``: the device
    family whose ``expected_count`` holds back what unseen parts would hold (None: the pack's default)."""
    scheduler.refuse_unsupported()
    executor = scheduler.executor
    if executor.device is None:
        raise EgrapError(f"executor '{executor.name}' has no device in the cell: load it "
                         f"(load_device) before a perceived run")
    resume = resume or Resumed()
    reconciler = Reconciler(scheduler, scanner, device)
    scheduler.reset(Scene((), resume.side, source=scanner.source), load=False,
                    listener=Listeners(listener or RunListener(), RevealWatch(reconciler)),
                    lookout=reconciler, recovery=recovery)
    _take_up(scheduler, reconciler, resume)
    reconciler.rescan()
    return replace(scheduler.cycle(), seen=tuple(reconciler.seen.values()), scans=reconciler.scans,
                   reopened=tuple(reconciler.reopened), recoveries=tuple(reconciler.recoveries),
                   vanished=tuple(reconciler.vanished))


def _take_up(scheduler: Scheduler, reconciler: Reconciler, resume: Resumed) -> None:
    """A resumed run starts from where the record left the parts and the arms: the removals done,
    every part seen and not removed in the graph again (a part part-way through its chain at the
    action it reached; an untouched one stays until a re-scan explains its absence, as in a run
    never killed), the budgets spent, each arm's tool, each arm that is not home taken home
    before the first re-scan and the first job (``Jobs.run_alone``), and then each part left on a
    tool finished by its arm. Every part the record saw counts towards the pack's expected counts."""
    state, executor = scheduler.state, scheduler.executor
    reconciler.seen.update((p.id, p) for p in resume.seen)  # as a run never killed: counted once seen
    state.removed.extend(resume.removed)
    removed = set(resume.removed)
    state.seen.update(p.label for p in resume.seen if p.id in removed)  # a guard removed before the kill
    order = sides_in_order(state.pack)
    state.pending = {s: list[PartInstance]() for s in order[order.index(state.side) + 1:] if s not in resume.visited}
    tries = resume.tries
    carried: list[tuple[PartInstance, int, str]] = []
    for part, done, arm in resume.underway:  # known from the record; a scan may not see it (on a tool)
        if done >= len(state.pack.labels[part.label].actions):  # its last action was on record
            state.removed.append(part.id)
            state.listener.removed(part.id, executor.clock())
            continue
        carried.append((part, done, arm))
        state.progress[part.id] = _progress_on_record(state, part, done, tries)
        reconciler.seen[part.id] = part
        state.observe([part])
    for part in resume.present:
        if part.id in tries.attempts:
            state.progress[part.id] = _progress_on_record(state, part, 0, tries)
        reconciler.seen[part.id] = part
    state.observe(resume.present)
    state.hold_failures.update(tries.holds)
    state.turn_attempt = tries.turn
    reconciler.reopens.update(tries.reopens)
    reconciler.recovered.update(tries.recovered)
    reconciler.repicked.update(tries.repicked)
    state.tools.update(resume.tools)
    state.pose.update(resume.poses)
    _take_arms_home(scheduler, resume.holds, resume.adrift)
    for part, done, arm in carried:
        _finish_carried(scheduler, part.id, done, arm)


def _progress_on_record(state: RunState, part: PartInstance, done: int, tries: Tries) -> Progress:
    """Where the record leaves a resumed part's chain: at its ``done``-th action, whose next try the
    record's last failure of it decides as the run would have (``Pack.next_try``: the same template's
    next try, or the fallback that takes over; one a re-scan explained is tried again as it was), so
    a resume neither restarts a fallback chain nor forgets an alternative used."""
    attempt, failure = tries.attempts.get(part.id, 0), tries.failures.get(part.id)
    if failure is None or failure[0] not in state.pack.templates:
        return Progress(done, attempt)
    template, reason = failure
    if reason is not None and state.recovery:
        template, attempt = state.pack.next_try(part.label, template, reason, attempt - 1) or (template, attempt)
    own = state.pack.labels[part.label].actions[done]
    return Progress(done, attempt, None if template == own else template)


def _take_arms_home(scheduler: Scheduler, holds: Sequence[tuple[Interval, PartInstance]],
                    adrift: frozenset[str]) -> None:
    """Each arm the record left away from home (beside the device after a flip, where an action
    stopped, holding, or ``adrift``: killed mid-action, where it stands not on record) goes home,
    one at a time, an arm whose straight move home crosses another standing arm after that one. A
    hold the record left open is kept while the other arms get clear of its part (the holding goes
    on in the record), then let go, as after a held action's failure; a move that fails stops the
    run."""
    state = scheduler.state
    holders = {take.arm: (take, part) for take, part in holds}
    held = {part.id for _, part in holds if part.id not in state.removed}  # a part gone is no longer held
    away = [arm for arm in state.arms
            if arm not in holders and (arm in adrift or math.dist(state.pose[arm], state.arms[arm].home) > AT_HOME)]
    _home_each(scheduler, away, next(iter(held), None))
    start = state.executor.clock()
    for holder, (take, part) in holders.items():
        if state.stopped is not None:
            return
        state.intervals.append(replace(Interval.held_until(take, start), start=start))
        state.moves.append(None)
        state.listener.held(state.intervals[-1])
        operation = scheduler.factory.resolve(state.pack.templates[take.held_template or ""], part, take.attempt)
        let_go = scheduler.factory.hold_pair(operation)[1]
        _run_or_stop(scheduler, holder, let_go if part.id in held else replace(let_go, part=None))  # gone: off it
    _home_each(scheduler, [a for a in holders if math.dist(state.pose[a], state.arms[a].home) > AT_HOME], None)


def _finish_carried(scheduler: Scheduler, part_id: str, done: int, arm: str) -> None:
    """The rest of the chain of a part the record left part-way on ``arm`` (a screw out and on its
    bit, not yet dropped), run alone by that arm before any other work, as the job that began it
    would have gone on; it ends as any job does (the part removed, or its failure decided on)."""
    state = scheduler.state
    if state.stopped is not None:
        return
    progress = state.progress[part_id]
    actions = scheduler.factory.for_part(state.graph, part_id, progress.attempt, done, progress.fallback)
    job = Job(arm, part_id, actions)
    for action in actions:
        outcome = scheduler.jobs.run_alone(arm, action)
        job.outcomes.append((action, outcome))
        if not outcome.success:
            break
    scheduler.jobs.endings.close(job)


def _home_each(scheduler: Scheduler, away: list[str], clear_of: str | None) -> None:
    """Take the arms ``away`` home, those whose move home crosses another standing arm last
    (``clear_of``: the held part they get clear of)."""
    state, factory, reservations = scheduler.state, scheduler.factory, scheduler.reservations

    def crosses(arm: str) -> bool:
        spaces = reservations.spaces(arm, (factory.retreat(state.arms[arm], state.retreats + 1),))
        return bool(reservations.home_crosses(arm, [box for space in spaces for box in space], ()))

    while away and state.stopped is None:
        arm = next((a for a in away if not crosses(a)), away[0])
        away.remove(arm)
        state.retreats += 1
        _run_or_stop(scheduler, arm, factory.retreat(state.arms[arm], state.retreats, clear_of))


def _run_or_stop(scheduler: Scheduler, arm: str, action: Action) -> None:
    """Run ``action`` alone on ``arm``; if it fails, the resumed run stops there."""
    state = scheduler.state
    outcome = scheduler.jobs.run_alone(arm, action)
    if not outcome.success and state.stopped is None:
        state.stopped = f"{arm}: {action.id} failed before the resumed run went on: {outcome.detail}"
        scheduler.executor.stop_all(state.stopped)


@dataclass(frozen=True)
class TeardownResult:
    """A teardown: this session's run, with a resumed run's earlier record folded in."""

    run: RunResult                    # this session's (its times on this session's clock)
    intervals: tuple[Interval, ...]   # the whole run's, earlier sessions included, on one clock
    removed: tuple[str, ...]          # every part whose removal completed, in order
    seen: Scene                       # every part any scan saw (what the audit checks against)
    audit: AuditReport
    verdict: Verdict                  # whether the device is empty: the world's count, or the pack's expectations
    stopped: str | None               # why the arms were stopped at the end (None: complete)
    parked: tuple[str, ...]           # arms taken home after the stop

    @property
    def complete(self) -> bool:
        return self.run.complete and self.audit.passed and self.verdict.passed

    @property
    def makespan(self) -> float:
        return max((i.end for i in self.intervals), default=0.0)


def run_teardown(pack: Pack, cell: Cell, executor: Executor, scanner: Scanner, *,
                 listener: RunListener | None = None, resume: JournalState | None = None,
                 recovery: bool = True, device: str | None = None) -> TeardownResult:
    """Take the device loaded into ``executor`` apart by ``pack``'s rules in ``cell``, parts known
    only from ``scanner``.

    ``resume`` is an earlier, killed run's journal: the executor rebuilds the device to it when it
    can (``Rebuilds``), the run goes on from its side and its completed removals, and the re-scan
    reconciles the record with what is seen. ``recovery=False`` runs without retries or re-scan
    recoveries (a failure blocks its part at once: the bench's baseline). Ctrl-C stops every arm,
    tells ``listener`` how each action in flight ended (stopped), and re-raises; so does any error
    (a journal line that cannot be written: the disk full), told to ``listener`` where it still can.
    ``device`` names the device family whose ``expected_count`` the pack gives (None: its default)."""
    if executor.device is None:
        raise EgrapError(f"executor '{executor.name}' has no device: load_device before the loop")
    state = resume or JournalState()
    if resume is not None and isinstance(executor, Rebuilds):
        executor.replay(resume)
    scheduler = Scheduler(pack, cell, executor)
    looks = ScanTimes()
    try:
        run = run_perceived(scheduler, scanner, listener=Listeners(listener or RunListener(), looks),
                            resume=state.resumed(), recovery=recovery, device=device)
    except KeyboardInterrupt:
        executor.stop_all("interrupted (Ctrl-C)")
        _report_stopped(executor, scheduler.state.in_flight, listener)
        raise
    except Exception as failure:  # a record that cannot be written, a back-end's error: no arm goes on
        executor.stop_all(f"stopped by an error: {failure}")
        with suppress(Exception):  # the listener may be what failed; the error raised is the first one
            _report_stopped(executor, scheduler.state.in_flight, listener)
        raise
    seen = {**state.seen, **{p.id: p for p in run.seen}}
    verdict = judge(executor, pack, seen.values(), device)
    stopped: str | None = None
    parked: tuple[str, ...] = ()
    if not run.complete:
        stopped = "; ".join(f"{p}: {why}" for p, why in {**run.blocked, **run.waiting}.items())
        executor.stop_all(f"no recovery left: {stopped}")
    elif not verdict.passed:
        stopped = verdict.stop_reason()
        executor.stop_all(stopped)
    if stopped is not None and isinstance(executor, Parks):
        parked = tuple(executor.home_all())
    offset = state.offset
    intervals = (*state.intervals, *(replace(i, start=i.start + offset, end=i.end + offset) for i in run.intervals))
    scene = Scene(tuple(seen.values()), starting_side(pack, state.config.get("side")), source=scanner.source)
    removed = tuple(dict.fromkeys((*state.removed, *run.removed)))
    truth = verdict.truth.instances if verdict.truth is not None else None  # else the pack's expectations
    scans = (*state.scans, *((start + offset, end + offset) for start, end in looks.spans))
    audit = audit_run(pack, scene, cell, intervals, truth=truth, device=device, scans=scans)
    return TeardownResult(run, intervals, removed, scene, audit, verdict, stopped, parked)


def _report_stopped(executor: Executor, in_flight: dict[str, Action], listener: RunListener | None) -> None:
    """The outcomes of the actions ``stop_all`` ended, told to ``listener`` (the journal keeps them)."""
    while (outcome := executor.wait_next(0.0)) is not None:
        action = in_flight.pop(outcome.arm, None)
        if action is not None and listener is not None:
            listener.finished(action, outcome)
