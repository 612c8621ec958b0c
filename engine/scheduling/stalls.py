"""Why work is left once nothing more can start: for each ready part no arm took, what stands in
its way (an idle arm standing in its job's space, the space another arm keeps, no free arm to
hold, no arm in reach), and for a job that waited for space, whose space that was; said so a user
can act on it (move a home or a bin, lower the margin)."""
from __future__ import annotations

import math

from engine.actions.factory import Action
from engine.actions.workspace import Box, box_overlaps
from engine.geometry import Vec3
from engine.scheduling.decisions import Decisions
from engine.scheduling.reservations import Reservations
from engine.scheduling.state import AT_HOME, Progress, RunState

NEVER_STARTED = "never started"  # how the reason of a ready part no arm ever took begins
STARTED = "started"  # how the reason of a ready part whose chain is under way begins
STUCK = (NEVER_STARTED, STARTED)  # the beginnings of every reason for ready work no arm took


def _shown(pose: Vec3) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in pose) + ")"


class StallReasons:
    """Explains, on a run's final state, why work that could be done was not."""

    def __init__(self, state: RunState, reservations: Reservations, decisions: Decisions):
        self.state, self.reservations, self.decisions = state, reservations, decisions
        self.started = {part for _, part in state.started}  # every part some job was started on

    def why_not_taken(self, part_id: str) -> str:
        """Why the ready part ``part_id`` was left: how far its chain got ("never started", or
        "started" with the actions done), then for each arm that could take its next job what
        kept it from starting (out of reach of every arm with its capability alone, for a part
        never started)."""
        state = self.state
        part = state.graph.instance(part_id)
        progress = state.progress.setdefault(part_id, Progress())
        chain = state.pack.labels[part.label].actions
        capability = state.pack.templates[progress.template(chain)].capability
        done = progress.index or part_id in self.started
        how_far = f"{STARTED} ({progress.index} of {len(chain)} actions done)" if done else NEVER_STARTED
        arms = sorted(a.name for a in state.cell.arms_with(capability))
        reaching = [arm for arm in arms if self.decisions.reaches(arm, part.position)]
        if not reaching:
            reach = f"out of reach of every arm with '{capability}'"
            return f"{how_far}; {reach}" if done else reach
        if state.stopped is not None or state.safety_stop is not None:
            return f"{how_far}: the run stopped first ({state.stopped or state.safety_stop})"
        return f"{how_far}: " + "; ".join(self._obstacle(arm, part_id) for arm in reaching)

    def taken_space(self, arm: str, action: Action) -> str:
        """Whose space ``action`` of ``arm`` (a job's next action, waiting for its space) meets: the
        arms standing in it and the arms keeping it for their own jobs."""
        boxes = [box for space in self.reservations.spaces(arm, (action,)) for box in space]
        standing = self.reservations.standing()
        owners = [self._stands(other) for other in sorted(standing)
                  if other != arm and box_overlaps(standing[other], boxes)]
        owners += [self._keeps(other) for other in sorted(self._keepers())
                   if other != arm and any(box_overlaps(kept, boxes) for kept in self._kept_by(other))]
        return ", ".join(owners) or "space no arm holds now"

    def _obstacle(self, arm: str, part_id: str) -> str:
        """What kept ``arm`` from starting the part's next job: the real test the decisions make
        (``Reservations.clear_start``), asked once more on the final state, its refusal said."""
        state, reservations = self.state, self.reservations
        job = self.decisions.next_job(part_id)
        what = f"{job[0].template} on {arm}"
        if arm not in state.free_arms():
            return f"{what}: {arm} is still busy"
        holder = None
        if job[0].hold is not None:
            hold = job[0].hold
            holders = self.decisions.holders(state.free_arms(), arm, hold)
            if not holders:
                with_tool = f" and tool '{hold.tool}'" if hold.tool else ""
                return f"{what} needs another free arm with '{hold.capability}'{with_tool} to hold, and none is free"
            holder = holders[0]
        arm, job, holder = self.decisions.with_tool_change(arm, job, holder)
        reservations.new_decision([])
        in_the_way: set[str] = set()
        start = reservations.clear_start(arm, part_id, job, holder, reservations.busy(), len(job),
                                         reservations.standing(), in_the_way, ())
        if in_the_way:
            standing = reservations.standing()
            spaces = reservations.spaces(arm, job)
            meeting = next((action for action, space in zip(job, spaces, strict=True)
                            if any(box_overlaps(standing[other], list(space)) for other in in_the_way)), job[0])
            return (f"{meeting.template} on {arm} needs the space where "
                    + " and ".join(map(self._stands, sorted(in_the_way))))
        turned_down = reservations.turned_down.get((arm, part_id, holder, len(job)))
        if turned_down is not None:
            keepers = [other for other in sorted(self._keepers())
                       if any(kept is turned_down[0] for kept in self._kept_by(other))]
            return f"{what} needs space " + (" and ".join(map(self._keeps, keepers)) or "another arm keeps")
        if start is None:
            return f"{what} would leave {arm} standing where a job decided before it has yet to go"
        return f"{what} has its space clear now, yet no decision took it"

    def _stands(self, arm: str) -> str:
        """Where the idle ``arm`` stands, and how wide its standing space is."""
        state = self.state
        pose, tool = state.pose[arm], state.arms[arm].tool
        at_home = math.dist(pose, state.arms[arm].home) <= AT_HOME
        where = f"at its home {_shown(pose)}" if at_home else f"at {_shown(pose)}"
        return (f"{arm} stands idle {where} (its tool's radius {tool.radius:g} m plus the cell's safety "
                f"margin {state.cell.margin:g} m round it)")

    def _keepers(self) -> set[str]:
        state = self.state
        return {*state.reserved, *state.claimed, *state.deferred, *state.queued}

    def _kept_by(self, arm: str) -> list[Box]:
        """The boxes ``arm`` keeps: reserved, claimed at the rack, deferred, or queued behind a hold."""
        state = self.state
        queued = state.queued[arm][1] if arm in state.queued else []
        owed = (state.reserved.get(arm, []), state.claimed.get(arm, []), state.deferred.get(arm, []), queued)
        return [box for spaces in owed for space in spaces for box in space]

    def _keeps(self, arm: str) -> str:
        job = self.state.running.get(arm) or self.state.holding.get(arm)
        for_what = f" for its job on {job.part}" if job is not None and job.part is not None else ""
        return f"{arm} keeps{for_what}"
