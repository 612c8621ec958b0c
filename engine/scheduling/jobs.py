"""Jobs: a decided job started on the executor, its outcomes taken back by the role of the action
that ended, and what follows in it: the next action, a tool change's move onto the rest, a
deferring job's turn, a hold taken and let go, the move home after a failure, the release.

A template that needs a hold has a second arm hold around the operation (hold-operate): the
holder lets go once the operating arm has moved off the part, or as the operation ends where the
let-go's space is clear of what that arm still has reserved; after a failed held action the
operating arm goes home before the holder lets go."""
from __future__ import annotations

import math
from collections.abc import Callable

from engine.actions.factory import RETREAT, TRANSIT, Action, ActionFactory
from engine.actions.roles import Role
from engine.actions.workspace import any_overlap, box_overlaps
from engine.errors import EgrapError
from engine.protocols.executor import ExecutorStopped
from engine.records import FailureReason, Interval, Outcome
from engine.scheduling.endings import JobEndings
from engine.scheduling.reservations import Reservations
from engine.scheduling.state import AT_HOME, Job, RunState, Start
from engine.scheduling.windows import Windows

CLEAR_TOLERANCE = 2e-3  # m: a move clear of a hold that stops this near where it was sent lets the holder go
Next = Callable[[str, Action, Outcome, bool], bool]  # (arm, action that ended, its outcome, space still owed)


class Jobs:
    """Runs decided jobs on the executor and takes their outcomes back."""

    def __init__(self, state: RunState, reservations: Reservations, factory: ActionFactory, endings: JobEndings):
        self.state, self.reservations, self.factory, self.endings = state, reservations, factory, endings
        self.windows = Windows(state)
        self.after: dict[Role, Next] = {  # what follows an action, by its role (else the job's next action)
            Role.LET_GO: self._let_go_ended, Role.TRANSIT: self._arrived,
            Role.RETREAT: self._home, Role.TAKE_HOLD: self._hold_taken}

    def start(self, start: Start) -> None:
        """Reserve the arms and the space, then start the job's first action (or the grip); a job
        a safety rule forbids now stops the run instead."""
        if self.state.stopped is not None:
            return
        breach = next((b for b in map(self._safety_breach, start.actions) if b is not None), None)
        if breach is not None:
            self._safety_halt(*breach)
            return
        self.send(*self.reserve(start))

    def reserve(self, start: Start) -> tuple[str, Action]:
        """Record the decided job and reserve its arms and space; the arm that moves first and its
        action (the holder's grip, for a held job)."""
        state = self.state
        record = Job(start.arm, start.part, start.actions, start.to_side)
        if start.part is not None:
            state.queue.drop(start.part)
            state.started.append((start.arm, start.part))
            self.windows.started(start)
        if start.queued:  # the arm finishes its job first; its space is kept for it meanwhile
            state.queued[start.arm] = (record, list(start.spaces))
        else:
            state.running[start.arm] = record
            state.reserved[start.arm] = list(start.spaces[:1] if start.defers else start.spaces)
        if start.defers:  # the later actions' space is taken when each is due (_take_turn)
            state.deferred[start.arm], state.rank[start.arm] = list(start.spaces[1:]), next(state.ranks)
        if start.holder is None:
            return start.arm, start.actions[0]
        take, record.let_go = self.reservations.hold_pair(start.actions[0])
        record.holder = start.holder
        state.holding[start.holder] = record
        state.reserved[start.holder] = list(start.hold_spaces)
        return start.holder, take

    def run_alone(self, arm: str, action: Action) -> Outcome:
        """Run ``action`` on idle ``arm`` with nothing else running, outside any job, and wait for
        its outcome; recorded as every outcome is (the interval, where the arm ends, the listener)."""
        state = self.state
        self.send(arm, action)
        outcome = state.refused.popleft() if state.refused else state.executor.wait_next()
        if outcome is None:
            raise EgrapError(f"executor '{state.executor.name}' gave no outcome for {action.id} on {arm}")
        self._record(outcome)
        return outcome

    def send(self, arm: str, action: Action) -> None:
        """Start ``action`` on ``arm``; a start the stopped executor refuses comes back as a stopped outcome."""
        state = self.state
        state.in_flight[arm] = action
        state.listener.started(arm, action, state.executor.clock())
        try:
            state.executor.start(state.arms[arm], action, state.pose[arm])
        except ExecutorStopped as exc:  # stopped between an outcome and this start: nothing is sent
            state.refused.append(Outcome(action.id, arm, False, 0.0, None, FailureReason.STOPPED, str(exc),
                                         started_at=state.executor.clock()))

    def _safety_breach(self, action: Action) -> tuple[str, str] | None:
        """Why a safety rule forbids ``action`` now: a part it guards would be touched while a part
        that must be gone first is still in the device (on any side); None when none does."""
        state = self.state
        if action.part is None or action.role is Role.TOOL_CHANGE:
            return None
        label = state.pack.labels[action.label or ""]
        for rule in state.pack.safety_rules:
            if not rule.after.matches(label):
                continue
            left = sorted(name for name, count in state.present.items()
                          if count - (name == label.name) > 0 and rule.before.matches(state.pack.labels[name]))
            if left:
                count = sum(state.present[n] for n in left)
                shown = ", ".join(f"{state.present[n] - (n == label.name)} {n}" for n in left)
                return rule.name, (f"safety rule '{rule.name}': {action.id} would touch {action.part} "
                                   f"({label.name}) while {shown} {'is' if count == 1 else 'are'} still in the "
                                   f"device; the run stops rather than wait")
        return None

    def _safety_halt(self, rule: str, why: str) -> None:
        """Stop every arm and start nothing more: a safety rule does not wait, it stops the run."""
        self.state.safety_stop = self.state.stopped = why
        self.state.blocked[f"safety:{rule}"] = why
        self.state.executor.stop_all(why)

    def on_outcome(self, outcome: Outcome) -> bool:
        """Record an outcome and go on with what follows it (``after``); True when an arm came free."""
        state = self.state
        arm = outcome.arm
        action = self._record(outcome)
        if outcome.success:
            self._mount(arm, action)
        owed = state.reserved.get(arm)
        if owed:
            owed.pop(0)  # that action is over: the space it swept is free again
        return self.after.get(action.role, self._next_action)(arm, action, outcome, bool(owed))

    def _record(self, outcome: Outcome) -> Action:
        """An outcome taken back: its action is no longer in flight, its arm where it ended, its
        interval recorded and told; the action it ended."""
        state, arm = self.state, outcome.arm
        action = state.in_flight.pop(arm)
        state.moves.append((action, state.pose[arm]))
        state.pose[arm] = outcome.end_pose or state.pose[arm]
        state.intervals.append(Interval.ran(action, outcome, outcome.started_at, outcome.finished_at))
        state.listener.finished(action, outcome)
        if outcome.reason is FailureReason.STOPPED and state.stopped is None:
            state.stopped = outcome.detail or "the executor stopped every arm"
        return action

    def _let_go_ended(self, arm: str, action: Action, outcome: Outcome, owed: bool) -> bool:
        """The holder let go: it is free, its part back in the queue if still ready."""
        held = self.state.holding.pop(arm)
        del self.state.reserved[arm]
        if held.part is not None:
            self.state.dirty.add(held.part)  # no longer worked on: back in the queue if still ready
        return True

    def _home(self, arm: str, action: Action, outcome: Outcome, owed: bool) -> bool:
        """A move home ended: after a held job's failure, to make way, or an idle arm's (then free)."""
        if self.state.running[arm].holder is not None:  # it got clear of a held part after a failure
            self._cleared(arm, outcome)
            return True
        if arm in self.state.making_way:
            return self._made_way(arm, outcome)
        del self.state.running[arm]
        self.state.reserved.pop(arm, None)
        self._start_queued(arm)
        return True

    def _hold_taken(self, arm: str, action: Action, outcome: Outcome, owed: bool) -> bool:
        """The holder took hold: the operation starts (or starts once its arm is free); a grip that
        failed ends the job."""
        state = self.state
        job = state.holding[arm]
        if outcome.success and state.stopped is None:
            job.held_since = outcome.finished_at
            if state.running.get(job.arm) is job:  # else its arm is finishing a job: it starts then
                self.send(job.arm, job.actions[0])
            return self._space_freed()
        job.outcomes.append((action, outcome))
        self._let_go(job)
        if state.running.get(job.arm) is job:
            self.release(job.arm)
        else:
            del state.queued[job.arm]
            self.endings.close(job)
        return True

    def _next_action(self, arm: str, action: Action, outcome: Outcome, owed: bool) -> bool:
        """An action of the job ended: the next starts (in its space, or once that space is clear),
        the holder lets go once the operating arm is off the part, or the job ends."""
        state = self.state
        job = state.running[arm]
        job.outcomes.append((action, outcome))
        more = outcome.success and len(job.outcomes) < len(job.actions) and state.stopped is None
        if job.holder is not None and not job.let_go_sent and not outcome.success \
                and outcome.reason is not FailureReason.STOPPED and state.stopped is None:
            return self._get_clear(arm)  # it stopped beside the holding arm: home first, then the holder lets go
        if job.holder is not None and not job.let_go_sent and (len(job.outcomes) > 1 or not more
                                                               or self.reservations.lets_go_apart(job)):
            self._let_go(job)  # the operating arm has moved off the part (or stops here): let go
        if more:
            if owed and action.role is Role.TOOL_CHANGE:  # its space was kept: the move onto the rest goes alone
                rest = job.actions[len(job.outcomes):]
                state.reserved[arm] = list(self.reservations.spaces(arm, (self.factory.transit(rest[0]), *rest)))
                self.send(arm, self.factory.transit(rest[0]))
            elif owed:
                self._go_next(arm, job)
            elif arm in state.deferred:
                self._take_turn(arm)
            else:  # after a tool change: the rest of the job reserves its space now
                self._go_on(arm)
            return self._space_freed()
        self.release(arm)
        return True

    def _go_next(self, arm: str, job: Job) -> None:
        """The job's next action starts, its space reserved already. Where the holder still holds
        and may let go only once this arm is off the part (a held screw carried to its bin), the
        move onto that action goes first, as a transit only as far as the point clear of the
        holder (``Reservations.clearing_point``): the holder lets go there while the action goes
        on (``_arrived``), unless that move would sweep space another arm has reserved."""
        state = self.state
        action = job.actions[len(job.outcomes)]
        point = self.reservations.clearing_point(job)
        if point is not None:
            clear = self.factory.transit(action, to=point)
            spaces = self.reservations.spaces(arm, (clear, *job.actions[len(job.outcomes):]))
            apart = {arm, job.holder}
            others = [box for other, kept in (*state.reserved.items(), *((a, k) for a, (_, k) in state.queued.items()))
                      if other not in apart for space in kept for box in space]
            standing = [box for other, box in self.reservations.standing().items() if other not in apart]
            boxes = [box for space in spaces for box in space]
            if not any_overlap(boxes, [*others, *standing]):
                state.reserved[arm] = list(spaces)
                self.send(arm, clear)
                return
        self.send(arm, action)

    def _off_the_part(self, arm: str, job: Job, clear: Action) -> None:
        """A held job's move clear of the holder ended: the rest of the job's space is reserved from
        where the arm stopped, and the holder lets go now where the arm stopped where it was sent
        (within CLEAR_TOLERANCE) and the let-go's space is clear of that rest."""
        state = self.state
        state.reserved[arm] = list(self.reservations.spaces(arm, job.actions[len(job.outcomes):]))
        if math.dist(state.pose[arm], clear.target) <= CLEAR_TOLERANCE and self.reservations.lets_go_apart(job):
            self._let_go(job)

    def _made_way(self, arm: str, outcome: Outcome) -> bool:
        """A waiting arm's move home (``Scheduler._make_way``) ended: its job waits there for its
        next action's space again. A move that failed leaves it, part in hand, somewhere on its
        way: the run stops there and the part is blocked with why. True: the other arms may go on."""
        state = self.state
        state.making_way.discard(arm)
        state.reserved[arm] = []
        if outcome.success or state.stopped is not None:
            state.waiting.add(arm)
            return True
        job = state.running[arm]
        why = (f"{arm} could not go home with {job.part} to make way "
               f"({outcome.reason.value}: {outcome.detail}); the run stops")  # type: ignore[union-attr]
        state.stopped = why
        state.executor.stop_all(why)
        self.release(arm)
        state.blocked[job.part or job.actions[0].id] = why
        if job.part is not None:
            state.graph.mark_blocked(job.part, why)
        return True

    def _go_on(self, arm: str) -> None:
        """After a tool change, the rest of the arm's job reserves its space (from the rack) and
        starts, or, where another arm's reservation overlaps it, the arm waits at the rack with that
        space claimed until it is clear. The move from the rack onto the rest goes alone (a
        transit), so its space is given back once the arm is there. A deferring job of another arm
        goes first: the rest neither crosses its later actions' space nor leaves the arm standing
        in it."""
        state = self.state
        job = state.running[arm]
        rest = job.actions[len(job.outcomes):]
        transit = self.factory.transit(rest[0])
        spaces = self.reservations.spaces(arm, (transit, *rest))
        others = [box for other, owed in state.reserved.items() if other != arm for space in owed for box in space]
        later = self.reservations.deferred_space((), arm)
        boxes = [box for space in spaces for box in space]
        in_the_way = {a for a, box in self.reservations.standing().items() if a != arm and box_overlaps(box, boxes)}
        if in_the_way or any_overlap(boxes, [*others, *later]) \
                or any_overlap(self.reservations.stops(arm, rest), later):
            state.claimed[arm] = list(spaces)
            state.in_the_way |= in_the_way
            return
        state.claimed.pop(arm, None)
        state.reserved[arm] = list(spaces)
        self.send(arm, transit)

    def _take_turn(self, arm: str) -> None:
        """The next action of a deferring job, now due, reserves its space and starts, if that space
        (its move from where the arm is included) is clear of every other arm's reserved space, of
        the later actions of deferring jobs decided before it, and of where other arms stand; else
        the arm waits where it is (other jobs keep clear of its tool there) and an idle arm in the
        way goes home."""
        state = self.state
        job = state.running[arm]
        action = job.actions[len(job.outcomes)]
        space = self.reservations.spaces(arm, (action,))[0]
        rank = state.rank[arm]
        owed = [*(spaces for other, spaces in state.reserved.items() if other != arm),
                *(spaces for other, (_, spaces) in state.queued.items() if other != arm),
                *(spaces for other, spaces in state.deferred.items() if other != arm and state.rank[other] < rank)]
        in_the_way = {a for a, box in self.reservations.standing().items() if a != arm and box_overlaps(box, space)}
        if in_the_way or any_overlap(space, [box for spaces in owed for kept in spaces for box in kept]):
            state.waiting.add(arm)
            state.in_the_way |= in_the_way
            return
        state.waiting.discard(arm)
        later = state.deferred[arm]
        later.pop(0)
        if not later:
            del state.deferred[arm], state.rank[arm]
        state.reserved[arm] = [space]
        self.send(arm, action)

    def _arrived(self, arm: str, action: Action, outcome: Outcome, owed: bool) -> bool:
        """A transit ended: the job's next action starts where it left the arm (its space is
        reserved already; after a move clear of a hold, the holder lets go meanwhile); a transit
        stopped, or stopped on its way, ends the job there (its part back in the queue, or blocked
        by the stop; a hold still on is let go once the arm got clear of it). True when the arm
        came free."""
        state = self.state
        job = state.running[arm]
        held = job.holder is not None and not job.let_go_sent  # a move clear of the holder (_go_next)
        if outcome.success and state.stopped is None:
            if held:
                self._off_the_part(arm, job, action)
            self.send(arm, job.actions[len(job.outcomes)])
            return self._space_freed()
        if held and outcome.reason is not FailureReason.STOPPED and state.stopped is None:
            return self._get_clear(arm)  # it stopped beside the holding arm: home first, then the holder lets go
        if held:
            self._let_go(job)
        self.release(arm)
        if outcome.reason is FailureReason.STOPPED and job.part is not None:
            state.blocked[job.part] = f"{TRANSIT} stopped: {outcome.detail}"
            state.graph.mark_blocked(job.part, state.blocked[job.part])
        return True

    def go_on_waiting(self) -> bool:
        """Start the jobs waiting at the rack and the next actions of deferring jobs, where their
        space is clear now (none once the executor has stopped: those jobs end there), and the moves
        home of arms waiting to get clear of a held part; True when a job ended or an idle arm
        stands in the way."""
        state = self.state
        ended = False
        for arm in sorted(state.clearing):
            ended = self._get_clear(arm) or ended
        for arm in sorted(state.waiting, key=state.rank.__getitem__):
            if state.stopped is not None:  # the job ends where it waits
                self.release(arm)
                ended = True
            else:
                self._take_turn(arm)
        for arm in list(state.claimed):
            if state.stopped is not None:
                del state.claimed[arm]
                self.release(arm)
                ended = True
            else:
                self._go_on(arm)
        return ended or bool(state.in_the_way)

    def _mount(self, arm: str, action: Action) -> None:
        """What the arm carries after a successful tool change (inserted, or a step of a template)."""
        for step in action.steps:
            if step.tool is not None:
                self.state.tools[arm] = step.tool

    def _get_clear(self, arm: str) -> bool:
        """After an action of a held job failed, its arm goes home before the holding arm lets go:
        its tool stands wherever the failure left it (beside the hold: a bit lifted off a screw
        head), where the let-go would sweep past it. The move home goes once it is clear of every
        other arm's reserved space and of where idle arms stand (the holder aside: the move leaves
        the part they share); until then the arm waits there and the holder holds. An arm home
        already, or a run the executor has stopped, lets go now and the job ends (True)."""
        state = self.state
        job = state.running[arm]
        if state.stopped is not None or math.dist(state.pose[arm], state.arms[arm].home) <= AT_HOME:
            state.clearing.discard(arm)
            self._let_go(job)
            self.release(arm)
            return True
        retreat = self.factory.retreat(state.arms[arm], state.retreats + 1, job.part)
        spaces = self.reservations.spaces(arm, (retreat,))
        mine, apart = [box for space in spaces for box in space], {arm, job.holder or arm}
        owed = [*state.reserved.items(), *((other, kept) for other, (_, kept) in state.queued.items())]
        others = [box for other, kept in owed if other not in apart for space in kept for box in space]
        in_the_way = self.reservations.home_crosses(arm, mine, apart)
        if in_the_way or any_overlap(mine, others):
            state.clearing.add(arm)
            state.in_the_way |= in_the_way
            state.reserved[arm] = []  # it stands where it stopped (the other arms' decisions see that)
            return False
        state.clearing.discard(arm)
        state.retreats += 1
        state.reserved[arm] = list(spaces)
        self.send(arm, retreat)
        return False

    def _cleared(self, arm: str, outcome: Outcome) -> None:
        """The move home after a failed held action ended: the holder lets go and the job ends. A
        move home that failed leaves the arm somewhere on its way, where letting go may not be
        safe: the run stops there, the holder keeps its hold, the part is blocked with why."""
        state = self.state
        job = state.running[arm]
        why = f"{RETREAT} stopped: {outcome.detail}"
        if not outcome.success and state.stopped is None:
            why = (f"{arm} could not get clear of {job.part} after {job.outcomes[-1][0].id} failed "
                   f"({outcome.reason.value}: {outcome.detail}); the holding arm keeps its hold")  # type: ignore[union-attr]
            state.stopped = why
            state.executor.stop_all(why)
        self._let_go(job)
        self.release(arm)
        if not outcome.success:
            state.blocked[job.part or job.actions[0].id] = why
            if job.part is not None:
                state.graph.mark_blocked(job.part, why)

    def _space_freed(self) -> bool:
        """An action ended inside a job and gave back its space: worth a decision if an arm is free."""
        return bool(self.state.free_arms())

    def _let_go(self, job: Job) -> None:
        """Record the holding interval (if the hold was taken), then let go."""
        state = self.state
        holder, let_go = job.holder, job.let_go
        assert holder is not None and let_go is not None  # only a held job lets go
        job.let_go_sent = True
        if job.held_since is not None and state.now > job.held_since:
            state.intervals.append(Interval.holding(holder, job.actions[0], job.held_since, state.now))
            state.moves.append(None)
            state.listener.held(state.intervals[-1])
        if state.stopped is None:
            self.send(holder, let_go)
        else:
            del state.holding[holder]
            state.reserved.pop(holder, None)

    def release(self, arm: str) -> None:
        """The arm's job ends (what it still owed is not run): its space is free, its part settled."""
        state = self.state
        job = state.running.pop(arm)
        state.reserved.pop(arm, None)  # what the job still owed is not run
        state.deferred.pop(arm, None)
        state.rank.pop(arm, None)
        state.waiting.discard(arm)
        self.endings.close(job)
        self._start_queued(arm)

    def _start_queued(self, arm: str) -> None:
        """The held job decided while the arm finished a job (or its move home): on now, once the
        hold is taken."""
        state = self.state
        if arm in state.queued:
            queued, spaces = state.queued.pop(arm)
            state.running[arm], state.reserved[arm] = queued, spaces
            if queued.held_since is not None and state.stopped is None:
                self.send(arm, queued.actions[0])
