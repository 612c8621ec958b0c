"""What an ended job leaves: its part's progress, a failure's retry or block, the device turned;
and what it reports upward to whoever looks again at the device (a ``Lookout``)."""
from __future__ import annotations

from engine.actions.factory import Action, Turn
from engine.actions.roles import Role
from engine.records import FailureReason, Outcome
from engine.scene.sides import next_side
from engine.scheduling.state import Job, RunState


class Lookout:
    """Told when a job failed, the device turned or the ready work ran out, and asked whether a
    failure is explained (the teardown loop re-scans, ``engine.loop.teardown``). This one looks nowhere: a
    scene's parts are known whole."""

    def job_failed(self, part_id: str) -> None:
        """A job on ``part_id`` failed; its failure is decided on next."""

    def turned(self) -> None:
        """The device was turned over: a new side is up."""

    def out_of_work(self) -> None:
        """A job succeeded and no ready part is left that no arm works on."""

    def recovers(self, part_id: str, reason: str) -> bool:
        """Whether the failure (``reason``) of ``part_id`` is explained and tried again, not counted as a try."""
        return False

    def settled(self) -> bool:
        """Nothing runs and nothing more can start: whether the lookout looked again (then the
        scheduler decides again), or the run ends here."""
        return False


class JobEndings:
    """Settles each ended job on the run's state."""

    def __init__(self, state: RunState, lookout: Lookout):
        self.state, self.lookout = state, lookout

    def close(self, job: Job) -> None:
        """What a job that ended leaves: its part's progress, a failure's retry or block, a re-scan."""
        state = self.state
        if job.part is not None:
            state.dirty.add(job.part)
        for _, outcome in job.outcomes:
            state.observe(outcome.observations)
        action, outcome = job.outcomes[-1]
        if not outcome.success and outcome.reason is not FailureReason.STOPPED and job.part is not None:
            self.lookout.job_failed(job.part)  # a failure: look again before deciding what it means
        if outcome.reason is FailureReason.STOPPED:
            state.blocked[job.part or action.id] = f"{action.template} stopped: {outcome.detail}"
            if job.part is not None:
                state.graph.mark_blocked(job.part, state.blocked[job.part])
        elif action.role is Role.TOOL_CHANGE:
            if not outcome.success and job.part is None and job.to_side is None:
                state.jammed.add((job.arm, action.tool))  # a change ahead of need: not tried ahead again
            elif not outcome.success:
                self._tool_change_failed(job.part, action, outcome)
        elif job.part is None:
            self._turned(job, action, outcome)
        elif outcome.success:
            self._advance(job.part, job.operations_done)
        elif action.role is Role.TAKE_HOLD:
            self._hold_failed(job.part, job.actions[0], outcome)
        else:
            self._failed(job.part, action, outcome, succeeded=job.operations_done)
        if outcome.success and state.stopped is None and not state.ready_left():
            self.lookout.out_of_work()  # what is there to see now?

    def _tool_change_failed(self, part_id: str | None, action: Action, outcome: Outcome) -> None:
        """A tool change that fails blocks what it was for (a part, or the turn of the device: a
        change for the turn names the side it turns to)."""
        state = self.state
        why = f"{action.id} failed: {outcome.reason.value}"  # type: ignore[union-attr]
        if part_id is None:
            turn = Turn(state.side, next_side(state.pack, state.side, state.pending) or state.side)
            state.turn_stopped = (turn.name, why)
            return
        state.blocked[part_id] = why
        state.graph.mark_blocked(part_id, why)

    def _advance(self, part_id: str, done: int) -> None:
        """``done`` more actions of the part's chain succeeded: on to the next, or the part is removed."""
        state = self.state
        progress = state.progress[part_id]
        progress.index += done
        progress.attempt, progress.fallback = 0, None
        label = state.graph.instance(part_id).label
        if progress.index >= len(state.pack.labels[label].actions):
            state.present[label] -= 1
            state.graph.remove([part_id])
            state.removed.append(part_id)
            del state.progress[part_id]
            state.next_jobs.pop(part_id, None)
            state.listener.removed(part_id, state.executor.clock())

    def _failed(self, part_id: str, action: Action, outcome: Outcome, succeeded: int) -> None:
        """Re-queue with the next pose offset while tries remain, else with the template's fallback
        for the failure's reason (``Pack.next_try``); else block the part."""
        state = self.state
        progress = state.progress[part_id]
        progress.index += succeeded
        reason = outcome.reason.value  # type: ignore[union-attr]
        if self.lookout.recovers(part_id, reason):
            return
        label = action.label or ""
        then = state.pack.next_try(label, action.template, reason, action.attempt) if state.recovery else None
        if then is not None:
            template, progress.attempt = then
            own = template == state.pack.labels[label].actions[progress.index]
            progress.fallback = None if own else template
            state.graph.mark_failed(part_id, reason)
            return
        why = action.retry.gave_up(action.template, reason, action.attempt)
        state.blocked[part_id] = why
        state.graph.mark_blocked(part_id, why)

    def _hold_failed(self, part_id: str, held: Action, outcome: Outcome) -> None:
        """The other arm could not take hold: try again (same pose) as often as the operation may."""
        state = self.state
        count = state.hold_failures[part_id] = state.hold_failures.get(part_id, 0) + 1
        reason = outcome.reason.value  # type: ignore[union-attr]
        if state.recovery and held.retry.has_try_after(count - 1):  # a grip is retried at the same pose, for any reason
            state.graph.mark_failed(part_id, f"hold: {reason}")
            return
        why = f"hold for {held.template} failed: {reason}, {count} time{'s' * (count != 1)}"
        state.blocked[part_id] = why
        state.graph.mark_blocked(part_id, why)

    def _turned(self, job: Job, action: Action, outcome: Outcome) -> None:
        """A reorientation ended: the new side's parts enter the graph, or the turn is tried again or stops."""
        state = self.state
        if not outcome.success:
            reason = outcome.reason.value  # type: ignore[union-attr]
            if state.recovery and action.retry.may_retry(reason, action.attempt):
                state.turn_attempt = action.attempt + 1
            else:
                state.turn_stopped = (action.turn.name,  # type: ignore[union-attr]
                                      action.retry.gave_up(action.template, reason, action.attempt))
            return
        state.side, state.turn_attempt = job.to_side, 0  # type: ignore[assignment]
        state.visible = state.pending.pop(state.side, [])
        state.graph.add(state.visible)
        state.block_in_graph()
        state.listener.turned(state.side, state.executor.clock())
        self.lookout.turned()
