"""The teardown loop: perceive, refresh the graph, schedule and dispatch on the concurrent executor,
take the outcomes back, re-scan, repeat, until the graph is empty on every side or nothing can
progress; then, if work is left, stop safely (every arm stopped, home where the executor can take
it) with the reason stated and the record kept.

The loop is the scheduler's perceived run (``Scheduler.run_perceived``): one scheduler, whose parts
come from a ``Scanner`` instead of a scene. This module wires it to a journal and to whoever
listens, carries a resumed run's record on, and audits the whole timeline on its own
(``engine.audit``) against every part the scans saw.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

from engine.actions import Action
from engine.audit import AuditReport, audit_run
from engine.cell import Cell
from engine.errors import EgrapError
from engine.executor import Executor, Outcome
from engine.journal import JournalState
from engine.pack_model import Pack
from engine.scanner import RunListener, Scanner
from engine.scene import PartInstance, Scene
from engine.scheduler import RunResult, Scheduler
from engine.sides import starting_side
from engine.timeline import Interval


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


@dataclass(frozen=True)
class TeardownResult:
    """A teardown: this session's run, with a resumed run's earlier record folded in."""

    run: RunResult                    # this session's (its times on this session's clock)
    intervals: tuple[Interval, ...]   # the whole run's, earlier sessions included, on one clock
    removed: tuple[str, ...]          # every part whose removal completed, in order
    seen: Scene                       # every part any scan saw (what the audit checks against)
    audit: AuditReport
    stopped: str | None               # why the arms were stopped at the end (None: complete)
    parked: tuple[str, ...]           # arms taken home after the stop

    @property
    def complete(self) -> bool:
        return self.run.complete and self.audit.passed

    @property
    def makespan(self) -> float:
        return max((i.end for i in self.intervals), default=0.0)


def run_teardown(pack: Pack, cell: Cell, executor: Executor, scanner: Scanner, *,
                 listener: RunListener | None = None, resume: JournalState | None = None,
                 recovery: bool = True) -> TeardownResult:
    """Take the device loaded into ``executor`` apart, parts known only from ``scanner``.

    ``resume`` is an earlier, killed run's journal: the executor rebuilds the device to it when it
    can (``Rebuilds``), the run goes on from its side and its completed removals, and the re-scan
    reconciles the record with what is seen. ``recovery=False`` runs without retries or re-scan
    recoveries (a failure blocks its part at once: the bench's baseline). Ctrl-C stops every arm,
    tells ``listener`` how each action in flight ended (stopped), and re-raises."""
    if executor.device is None:
        raise EgrapError(f"executor '{executor.name}' has no device: load_device before the loop")
    state = resume or JournalState()
    if resume is not None and isinstance(executor, Rebuilds):
        executor.replay(resume)
    scheduler = Scheduler(pack, cell, executor)
    try:
        run = scheduler.run_perceived(scanner, listener=listener, resume=state.resumed(), recovery=recovery)
    except KeyboardInterrupt:
        executor.stop_all("interrupted (Ctrl-C)")
        _report_stopped(executor, scheduler.in_flight, listener)
        raise
    stopped: str | None = None
    parked: tuple[str, ...] = ()
    if not run.complete:
        stopped = "; ".join(f"{p}: {why}" for p, why in {**run.blocked, **run.waiting}.items())
        executor.stop_all(f"no recovery left: {stopped}")
        if isinstance(executor, Parks):
            parked = tuple(executor.home_all())
    offset = state.offset
    intervals = (*state.intervals, *(replace(i, start=i.start + offset, end=i.end + offset) for i in run.intervals))
    seen = {**state.seen, **{p.id: p for p in run.seen}}
    scene = Scene(tuple(seen.values()), starting_side(pack, state.config.get("side")), source=scanner.source)
    removed = tuple(dict.fromkeys((*state.removed, *run.removed)))
    audit = audit_run(pack, scene, cell, intervals)
    return TeardownResult(run, intervals, removed, scene, audit, stopped, parked)


def _report_stopped(executor: Executor, in_flight: dict[str, Action], listener: RunListener | None) -> None:
    """The outcomes of the actions ``stop_all`` ended, told to ``listener`` (the journal keeps them)."""
    while (outcome := executor.wait_next(0.0)) is not None:
        action = in_flight.pop(outcome.arm, None)
        if action is not None and listener is not None:
            listener.finished(action, outcome)
