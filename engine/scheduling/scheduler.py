"""The dual-arm scheduler: runs a scene on an Executor's concurrent protocol, on its clock.

Each decision point (an arm frees up, the graph changes, an action ends inside a job) goes round
one cycle: decide (``decisions``), reserve and start (``jobs``, in the space ``reservations``
keeps), take each outcome back (``Jobs.on_outcome``), release a job that ended (``endings``
settles its part). The layers share one ``RunState``; the reservation and decision policies are
collaborators, so a test can hand in others (``engine.scheduling.doubles``)."""
from __future__ import annotations

import math
import time
from collections.abc import Mapping

from engine.actions.factory import ActionFactory
from engine.actions.workspace import any_overlap
from engine.cell.model import Cell
from engine.order.sequencer import OrderingPolicy
from engine.pack.model import Pack
from engine.protocols.executor import Executor, UnsupportedAction
from engine.protocols.scanner import RunListener
from engine.records import Outcome, RunResult
from engine.scene.model import PartInstance, Scene
from engine.scheduling.decisions import Decisions, Order
from engine.scheduling.endings import JobEndings, Lookout
from engine.scheduling.jobs import Jobs
from engine.scheduling.reservations import Reservations
from engine.scheduling.stalls import StallReasons
from engine.scheduling.state import ON_THE_SPOT, RunState

STALLED = "waited for space no other arm gave up"  # why a part is blocked whose job could never go on


class Scheduler:
    """Runs every part of a scene to completion (or to a clear stop) on a cell's arms."""

    def __init__(self, pack: Pack, cell: Cell, executor: Executor, factory: ActionFactory | None = None,
                 order: Order | None = None, *, reservations: type[Reservations] = Reservations,
                 decisions: type[Decisions] = Decisions):
        """``order``: a planned order to follow (``engine.scheduling.pilot``), a rank per (arm, part): at each
        decision the ready job ranked first goes first, where its space is clear. ``reservations``
        and ``decisions``: the policies each run is made with (the tests hand in others)."""
        self.pack, self.cell, self.executor = pack, cell, executor
        self.order: Order = order or {}
        self.factory = factory or ActionFactory(pack, cell.bins, cell.tool_slots())
        self.policy = OrderingPolicy(pack)
        self.reservations_kind, self.decisions_kind = reservations, decisions

    def run(self, scene: Scene, blocked: Mapping[str, str] | None = None) -> RunResult:
        """Dispatch on the executor's concurrent protocol and take each outcome back as it comes,
        until nothing runs and nothing more can start. ``blocked`` parts (part -> why) are never
        started, on whatever side they are, and hold up what comes after them."""
        self.refuse_unsupported()
        state = self.reset(scene)
        state.blocked.update(blocked or {})
        state.block_in_graph()
        return self.cycle()

    def reset(self, scene: Scene, *, load: bool = True, listener: RunListener | None = None,
              lookout: Lookout | None = None, recovery: bool = True) -> RunState:
        """A fresh run of ``scene`` (loaded into the executor unless ``load`` is False), told to
        ``listener``, its failures and lack of work reported to ``lookout``; ``recovery=False``:
        a failure is final, no retry."""
        if load:
            self.executor.load_device(self.pack, scene.instances)  # every part there, on every side
        self.state = RunState(self.pack, self.cell, self.executor, scene, listener or RunListener(), recovery)
        self.reservations = self.reservations_kind(self.state, self.factory)
        self.decisions = self.decisions_kind(self.state, self.reservations, self.factory, self.policy, self.order)
        self.lookout = lookout or Lookout()
        self.jobs = Jobs(self.state, self.reservations, self.factory, JobEndings(self.state, self.lookout))
        return self.state

    def cycle(self) -> RunResult:
        """Decide, start, take the outcomes back and decide again, until nothing runs, nothing
        more can start and the lookout does not look again; then what the run did and left."""
        self.dispatch()
        while True:
            while (outcome := self._next_outcome()) is not None:
                self.state.now = self.executor.clock()
                changed = self.jobs.on_outcome(outcome)
                if self.jobs.go_on_waiting() or changed:  # an arm came free or the graph changed: decide again
                    self.dispatch()
            if self._make_way():
                continue
            if not self.lookout.settled():
                break
            self.dispatch()  # the lookout looked again: what it found may be ready
        self._stalled()
        return self._result()

    def dispatch(self) -> None:
        """Decide (timed on its own), then start what was decided."""
        state = self.state
        if state.stopped is not None:
            return
        started = time.perf_counter()
        free = state.free_arms()
        side_cleared = not len(state.graph)  # the graph holds only the side that is up
        decided = (self.decisions.decide_turn(free) if side_cleared else self.decisions.decide(free)) if free else []
        if not decided and free and not side_cleared and not state.in_flight:
            # nothing runs, so no space will come free: an arm whose nearest jobs all lie in taken
            # space (where the other, idle arm stands) looks past them instead of waiting for ever
            decided = self.decisions.decide(free, rejections=math.inf)
        state.decision_seconds.append(time.perf_counter() - started)
        for start in decided:
            self.jobs.start(start)

    def refuse_unsupported(self) -> None:
        """Refuse, before anything moves, a pack whose templates need steps the executor lacks."""
        needs: dict[str, set[str]] = {}
        for template in self.pack.templates.values():
            for step in template.steps:
                needs.setdefault(step.primitive, set()).add(template.name)
            if template.tool is not None:
                needs.setdefault("tool_change", set()).add(f"{template.name} (its tool)")
            if template.hold is not None and template.hold.tool is not None:
                needs.setdefault("tool_change", set()).add(f"{template.name} (its hold's tool)")
            if template.hold is not None and template.hold.motion is not None:
                needs.setdefault("lift", set()).add(f"{template.name} (its hold's motion)")
        missing = sorted(set(needs) - self.executor.primitives)
        if missing:
            shown = "; ".join(f"{m} (in {', '.join(sorted(needs[m]))})" for m in missing)
            raise UnsupportedAction(f"executor '{self.executor.name}' cannot run {shown}; it runs "
                                    f"{', '.join(sorted(self.executor.primitives))}")

    def _next_outcome(self) -> Outcome | None:
        return self.state.refused.popleft() if self.state.refused else self.executor.wait_next()

    def _make_way(self) -> bool:
        """Nothing runs, and a deferring job waits for space where an idle arm stands that cannot
        get home past it (an arm stopped there by a failure): the waiting arm goes home first, its
        part in hand, where that move is clear, and its job goes on from there. True when one went."""
        state = self.state
        if state.stopped is not None:
            return False
        for arm in sorted(state.waiting, key=state.rank.__getitem__):
            if math.dist(state.pose[arm], state.arms[arm].home) <= ON_THE_SPOT:
                continue
            retreat = self.factory.retreat(state.arms[arm], state.retreats + 1)
            spaces = self.reservations.spaces(arm, (retreat,))
            boxes = [box for space in spaces for box in space]
            others = [box for other, kept in state.reserved.items() if other != arm for space in kept for box in space]
            if any_overlap(boxes, others) or self.reservations.home_crosses(arm, boxes, ()):
                continue
            state.retreats += 1
            state.waiting.discard(arm)
            state.making_way.add(arm)
            state.reserved[arm] = list(spaces)
            self.jobs.send(arm, retreat)
            return True
        return False

    def _stalled(self) -> None:
        """Jobs still waiting for space once nothing runs can never go on: their parts are blocked,
        saying what they waited for and whose space it was."""
        state = self.state
        reasons = StallReasons(state, self.reservations, self.decisions)
        for arm in sorted(state.waiting):
            job = state.running[arm]
            action = job.actions[len(job.outcomes)]
            taken = reasons.taken_space(arm, action)
            self.jobs.release(arm)
            if job.part is not None:
                state.blocked[job.part] = f"{action.id} on {arm} {STALLED}: {taken}"
                state.graph.mark_blocked(job.part, state.blocked[job.part])

    def _why_waiting(self, part: PartInstance, reasons: StallReasons) -> str:
        """Why a part the run left is waiting: the parts the rules put before it, a hazard in force,
        else why no arm took it."""
        why = self.state.graph.why_not_ready(part.id)
        if why:
            return why
        if part.id in self.state.hazard_holds:
            return self.state.hazard_holds[part.id]
        return reasons.why_not_taken(part.id)

    def _result(self) -> RunResult:
        state = self.state
        waiting: dict[str, str] = {}
        reasons = StallReasons(state, self.reservations, self.decisions)
        for part in sorted(state.graph.instances(), key=lambda p: p.id):
            if part.id not in state.blocked:
                waiting[part.id] = self._why_waiting(part, reasons)
        blocked = dict(state.blocked)
        if state.turn_stopped:
            blocked[state.turn_stopped[0]] = state.turn_stopped[1]
        why_not_turned = ", ".join(sorted(blocked)) or f"parts left on side '{state.side}'"
        for side, parts in state.pending.items():
            for part in parts:
                if part.id not in blocked:  # a part held from the start is blocked, wherever it lies
                    waiting[part.id] = f"on side '{side}'; the device was not turned over ({why_not_turned})"
            if not parts:  # a perceived run: what that side holds is seen only once it is up
                waiting[f"side:{side}"] = f"side '{side}' was never turned up ({why_not_turned})"
        return RunResult(tuple(state.intervals), tuple(state.removed), blocked, waiting,
                         tuple(state.graph.edge_record()), tuple(state.decision_seconds), self.executor.simulated,
                         state.safety_stop, tuple(state.moves), started=tuple(state.started))
