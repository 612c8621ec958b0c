"""Reservations: the space each arm owes. A job reserves the space of every action it will run
(tool-swept boxes plus the cell's margin, the move onto each action included) and gives each back
as that action ends; two jobs run at once only where their spaces do not overlap. Here too: where
idle arms stand, deferral (a job of one arm reserving each later action's space when it is due),
going ahead of a deferring job, giving way, the moves home, and the guard against an arm waiting
for ever."""
from __future__ import annotations

import math
import operator
from collections.abc import Iterable, Mapping, Sequence

from engine.actions.factory import Action, ActionFactory
from engine.actions.roles import Role
from engine.actions.travel import end_pose
from engine.actions.workspace import (
    Box,
    action_boxes,
    action_space,
    any_overlap,
    box_overlaps,
    first_overlap,
    move_passes,
    standing_box,
)
from engine.geometry import Vec3
from engine.scheduling.state import AT_HOME, Job, RunState, Spaces, Start

HOLDS_AHEAD = 4  # ready held parts nearest a hold let go whose next take-hold its arm's move off the part avoids
HOLDS_NEAR = 0.1  # m round a hold let go where its holder's next holds are looked for
CLEARING_STEP = 0.01  # m between the points tried on a held job's move off its part (clearing_point)
SPACE_MEMO = 4096  # spaces (and hold pieces) of jobs kept from one decision to the next (dropped all at once beyond)


def _step_poses(actions: Iterable[Action]) -> list[Vec3]:
    """Every pose the steps of ``actions`` take the tool to, in order (a step that fails stops the
    tool where it took it, so these are the places a failure may leave an arm)."""
    return [step.pose for action in actions for step in action.steps if step.pose is not None]


class Reservations:
    """The space each arm owes and where each stands, asked by the decisions and by the jobs."""

    def __init__(self, state: RunState, factory: ActionFactory):
        self.state, self.factory = state, factory
        self.box_memo: dict[tuple[str, str], tuple[Box, ...]] = {}  # (arm, action id) -> its own box
        self.space_memo: dict[tuple[str, Vec3, tuple[int, ...]], tuple[tuple[Action, ...], Spaces]] = {}
        self.hold_pairs: dict[int, tuple[Action, tuple[Action, Action]]] = {}  # id(held action) -> its hold pieces
        self.new_decision([])

    def new_decision(self, finishing: list[str]) -> None:
        """Forget what the last decision turned down; ``finishing``: the arms it may give a held job
        as they finish their own (``Decisions.decide``)."""
        self.finishing = finishing
        # (arm, part, holder, actions reserved) -> a taken box its space met, and the idle arms it
        # stood clear of (None: its own box met the taken one, before they were looked at)
        self.turned_down: dict[tuple[str, str, str | None, int], tuple[Box, frozenset[str] | None]] = {}

    def spaces(self, arm: str, actions: Iterable[Action], here: Vec3 | None = None) -> Spaces:
        """Each action's space when ``arm`` runs them back to back from where it is now (or ``here``).
        Kept for the same actions (these very objects) from the same place: an arm that waits is
        offered the same jobs decision after decision."""
        actions, here = tuple(actions), here or self.state.pose[arm]
        key = (arm, here, tuple(map(id, actions)))
        kept = self.space_memo.get(key)
        if kept is not None and all(map(operator.is_, kept[0], actions)):  # the ids matched: these very actions
            return kept[1]
        tool, spaces = self.state.arms[arm].tool, []
        for action in actions:
            spaces.append(action_space(action, here, tool, self.state.cell.margin, self.own_boxes(arm, action)))
            here = end_pose(action, here)
        if len(self.space_memo) >= SPACE_MEMO:
            self.space_memo.clear()
        kept = self.space_memo[key] = (actions, tuple(spaces))
        return kept[1]

    def hold_pair(self, action: Action) -> tuple[Action, Action]:
        """The holding arm's take-hold and let-go around ``action``, made once for that very action
        (so their spaces are kept too, ``spaces``)."""
        kept = self.hold_pairs.get(id(action))
        if kept is None or kept[0] is not action:
            if len(self.hold_pairs) >= SPACE_MEMO:
                self.hold_pairs.clear()
            kept = self.hold_pairs[id(action)] = (action, self.factory.hold_pair(action))
        return kept[1]

    def own_boxes(self, arm: str, action: Action) -> tuple[Box, ...]:
        """The box round ``action``'s own poses on ``arm`` (an action id always resolves alike)."""
        key = (arm, action.id)
        boxes = self.box_memo.get(key)
        if boxes is None:
            boxes = self.box_memo[key] = action_boxes((action,), self.state.arms[arm].tool, self.state.cell.margin)
        return boxes

    def busy(self, claims: bool = True) -> list[Box]:
        """The space every arm has reserved (what its running and owed actions sweep), and (with
        ``claims``) the space an arm waits for at the rack and the space the later actions of a
        deferring job will take when due (so no new job takes it first)."""
        state = self.state
        queued = {arm: spaces for arm, (_, spaces) in state.queued.items()}
        owed = (state.reserved, state.claimed, state.deferred, queued) if claims else (state.reserved, queued)
        return [box for kept in owed for spaces in kept.values() for space in spaces for box in space]

    def give_way(self, decided: list[Start], held_back: list[tuple[str, set[str]]]) -> list[Start]:
        """An arm standing where a better job (by the pack's keys) of another arm would go, on a part
        that lies on the part of its own job, gives way: it goes home instead (left idle), and does
        not lift a part with another still on it (a screw on the case, though no rule of the pack
        says so)."""
        loiterers = set()
        for waiting, blockers in held_back:
            on = self.state.graph.instance(waiting).xy
            for start in decided:
                if start.arm in blockers and start.holder is None and start.part is not None \
                        and self.state.queue.level(start.part) > self.state.queue.level(waiting) \
                        and self.state.graph.instance(start.part).footprint.distance_outside(on) == 0.0:
                    loiterers.add(start.arm)
        return [start for start in decided if start.arm not in loiterers]

    def standing(self) -> dict[str, Box]:
        """Where each arm that runs no action and holds nothing stands: its tool's space at its pose
        (an idle arm, or one waiting at the rack). No other arm's job may sweep through it."""
        state = self.state
        return {a: standing_box(state.pose[a], state.arms[a].tool, state.cell.margin) for a in state.arms
                if a not in state.in_flight and a not in state.holding}

    def retreats(self, free: list[str], decided: list[Start], idle: set[str]) -> list[Start]:
        """The free arms of ``idle`` that this decision gives nothing go home (unless they are
        there), where their move home is clear of every reserved space (the space a job waiting at
        the rack claims aside: that job waits for this arm to leave it, so it may cross it) and of
        where the other arms stand: out of the other arm's way, and nearer their next job than a bin
        at the edge of the cell. A holder that let go while the job it held goes on (``Jobs._go_next``)
        waits where it let go, clear of that job, for what the job's end makes ready (the part the
        held screw freed); a job that needs its space sends it home (``in_the_way``)."""
        state = self.state
        state.in_the_way = set()
        moving = {a for start in decided for a in (start.arm, start.holder) if a}
        taken = [*self.busy(claims=False), *(box for start in decided for box in start.boxes)]
        later = self.deferred_space(decided, "")
        retreats = []
        waiting_by = {job.holder for job in state.running.values() if job.let_go_sent}
        for arm in sorted(idle):
            if arm not in free or arm in moving or arm in waiting_by \
                    or math.dist(state.pose[arm], state.arms[arm].home) <= AT_HOME:
                continue
            state.retreats += 1
            retreat = self.factory.retreat(state.arms[arm], state.retreats)
            spaces = self.clear_alone(arm, retreat, state.arms[arm].home, taken, moving, later)
            if spaces is not None:
                retreats.append(Start(arm, None, (retreat,), None, spaces))
                taken.extend(box for space in spaces for box in space)
        return retreats

    def clear_alone(self, arm: str, action: Action, to: Vec3, taken: list[Box], moving: set[str],
                    later: list[Box]) -> Spaces | None:
        """The spaces of ``action``, an idle ``arm``'s straight move of its own to ``to`` (home, or
        the rack for a change ahead of need), where they are clear of ``taken``, of where the arms
        standing still (but ``moving``) stand, and its stops of ``later`` (the later space of
        deferring jobs); else None."""
        spaces = self.spaces(arm, (action,))
        boxes = [box for space in spaces for box in space]
        if any_overlap(boxes, taken) or self.home_crosses(arm, boxes, moving, to) \
                or any_overlap(self.stops(arm, (action,)), later):
            return None
        return spaces

    def home_crosses(self, arm: str, boxes: list[Box], apart: Iterable[str], to: Vec3 | None = None) -> set[str]:
        """The arms standing still (but ``apart``) that ``arm``'s straight move home (or to ``to``),
        whose space is ``boxes``, would pass too close to: where their boxes meet, the tools themselves
        are tested (``move_passes``), so two idle arms whose boxes each meet the other's move home do
        not both wait for ever when one of them can pass."""
        state = self.state
        here, tool, margin = state.pose[arm], state.arms[arm].tool, state.cell.margin
        end = state.arms[arm].home if to is None else to
        return {other for other, box in self.standing().items()
                if other != arm and other not in apart and box_overlaps(box, boxes)
                and not move_passes(here, end, tool, state.pose[other], state.arms[other].tool, margin)}

    def clear_start(self, arm: str, part_id: str, job: tuple[Action, ...], holder: str | None,
                    busy: list[Box], reserve: int, standing: Mapping[str, Box],
                    in_the_way: set[str], decided: Sequence[Start]) -> Start | None:
        """The job as a start reserving the space of its first ``reserve`` actions (and its holder's),
        if that space is clear of ``busy`` and of where the other arms stand; else None (an arm
        standing in a space otherwise clear is added to ``in_the_way``). A job of one arm with no
        hold defers its later actions (``_deferral``): only its first action's space must be clear.

        ``arm``, ``part_id``, ``job``, ``holder``: the arm, the part, the job's actions and the holding
        arm (None: no hold); ``busy``: the space reserved by the work under way; ``standing``: the box
        where each idle arm stands, by arm; ``decided``: the starts decided before in this decision."""
        key, stands = (arm, part_id, holder, reserve), {a for a in standing if a not in (arm, holder)}
        if self.still_turned_down(key, busy, stands):
            return None
        here, others = None, busy
        if arm in self.finishing:  # its job starts where its last action ends; its own space is no bar
            here = end_pose(self.state.in_flight[arm], self.state.pose[arm])
            mine = {id(box) for space in self.state.reserved.get(arm, ()) for box in space}
            others = [box for box in busy if id(box) not in mine]
        deferring = self._may_defer(job, holder, reserve, here, decided)
        checked = 1 if deferring else reserve
        own = [box for action in job[:checked] for box in self.own_boxes(arm, action)]
        met = first_overlap(own, others)
        if met is not None:
            self.turned_down[key] = (met, None)
            return None
        blocking = {a for a in stands if box_overlaps(standing[a], own)}
        if blocking:  # an idle arm stands right where the job works: no need to work out its moves
            in_the_way |= blocking
            return None
        spaces = self.spaces(arm, job[:reserve], here)
        moves = [box for space in spaces[:checked] for box in space]
        met = first_overlap(moves, others)
        hold_spaces: Spaces = ()
        holds: list[Box] = []
        if met is None and holder:  # the holder's space matters only once the operating arm's is clear
            hold_spaces = self.spaces(holder, self.hold_pair(job[0]))
            holds = [box for space in hold_spaces for box in space]
            met = first_overlap(holds, busy)
        if met is not None:
            self.turned_down[key] = (met, frozenset(stands))
            return None
        blocking = {a for a in stands if box_overlaps(standing[a], moves) or box_overlaps(standing[a], holds)}
        in_the_way |= blocking
        if blocking or self._stops_in_the_way(arm, job[:reserve], holder, decided, here):
            return None
        if deferring and self._deferral(arm, job, spaces, decided):
            return Start(arm, part_id, job, holder, spaces, defers=True)
        if deferring:  # it may not defer: all of its space is reserved now, as for any other job
            rest = [box for space in spaces[1:] for box in space]
            blocking = {a for a in stands if box_overlaps(standing[a], rest)}
            in_the_way |= blocking
            if blocking or any_overlap(rest, others):
                return None
        return Start(arm, part_id, job, holder, spaces, hold_spaces, queued=here is not None)

    def _may_defer(self, job: tuple[Action, ...], holder: str | None, reserve: int, here: Vec3 | None,
                   decided: Sequence[Start] = ()) -> bool:
        """Whether a job could reserve its later actions' space only when each is due: a job of one
        arm (no hold, here or elsewhere in the cell, no job queued behind a hold) of several actions
        on its part, none of them a tool change, decided for an arm that is free while no other arm
        changes tools, or is decided to (an arm waiting at the rack could wait for it in turn)."""
        state = self.state
        under_way = (*(j.actions for j in state.running.values()), *(d.actions for d in decided))
        return (holder is None and here is None and reserve == len(job) > 1 and not state.holding
                and not state.queued and not state.claimed and all(action.role is Role.OPERATE for action in job)
                and not any(actions[0].role is Role.TOOL_CHANGE for actions in under_way))

    def stops(self, arm: str, actions: Iterable[Action], here: Vec3 | None = None) -> list[Box]:
        """Where ``arm`` may stand still after each of ``actions`` (run from ``here``, else from where
        it is): its tool's box at each action's end, the last where it waits idle after them."""
        here, tool, stops = here or self.state.pose[arm], self.state.arms[arm].tool, []
        for action in actions:
            here = end_pose(action, here)
            stops.append(standing_box(here, tool, self.state.cell.margin))
        return stops

    def deferred_space(self, decided: Sequence[Start], but: str, passed: Iterable[str] = ()) -> list[Box]:
        """The later actions' space of the deferring jobs of every arm but ``but`` (running, or
        decided before in this decision): they were decided first, so they go first (the running
        ones of ``passed`` aside: the job in question goes ahead of them, ``overtaking``)."""
        passed = set(passed)
        owed = [*((a, spaces) for a, spaces in self.state.deferred.items() if a not in passed),
                *((start.arm, start.spaces[1:]) for start in decided if start.defers)]
        return [box for a, spaces in owed if a != but for space in spaces for box in space]

    def _stops_in_the_way(self, arm: str, job: tuple[Action, ...], holder: str | None,
                          decided: Sequence[Start], here: Vec3 | None = None, passed: Iterable[str] = ()) -> bool:
        """Whether the job would leave its arm (or its holder) standing, between its actions, after
        them or where a failed step stops it, where a deferring job decided before it has yet to go:
        that job would wait for an arm that waits for it, or for an idle arm that has nowhere else
        to be."""
        later = self.deferred_space(decided, arm, passed)
        if not later:
            return False
        stops = [*self.stops(arm, job, here), *self._failure_stops(arm, job)]
        if holder is not None:
            pair = self.hold_pair(job[0])
            stops += [*self.stops(holder, pair), *self._failure_stops(holder, pair)]
        return any_overlap(stops, later)

    def overtaking(self, arm: str, part_id: str, job: tuple[Action, ...], busy: list[Box],
                   standing: Mapping[str, Box], decided: Sequence[Start]) -> Start | None:
        """The job as a start that goes ahead of deferring jobs whose arms are still on their
        current action: it reserves all its space now, clear of everything but their later
        actions' space, and their next action waits for it (``Jobs._take_turn``). Only where that wait
        ends: every place the job may leave its arm standing in their later space (a step pose,
        where a failure stops it, or its end) has a move home that crosses none of the places
        they may wait at, and home is clear of that space. None where it may not go ahead (a job
        with a tool change, or for an arm still at work, never does).

        ``arm``, ``part_id``, ``job``: the arm, the part and the job's actions (it has no holder);
        ``busy``: the space reserved by the work under way; ``standing``: the box where each idle arm
        stands, by arm; ``decided``: the starts decided before in this decision."""
        state = self.state
        if not state.deferred or arm in self.finishing or any(action.role is not Role.OPERATE for action in job):
            return None
        ahead = {other: [box for space in later for box in space] for other, later in state.deferred.items()
                 if other != arm and other in state.in_flight}
        if not ahead:
            return None
        theirs = {id(box) for boxes in ahead.values() for box in boxes}
        others = [box for box in busy if id(box) not in theirs]
        spaces = self.spaces(arm, job)
        boxes = [box for space in spaces for box in space]
        passed = [other for other, later in ahead.items() if any_overlap(boxes, later)]
        if not passed or any_overlap(boxes, others) \
                or any(box_overlaps(box, boxes) for a, box in standing.items() if a != arm) \
                or self._stops_in_the_way(arm, job, None, decided, passed=ahead):
            return None  # not in their way at all (nothing to go ahead of), or in another's
        places = _step_poses(job)
        for other in passed:
            waits = self.stops(other, state.running[other].actions[len(state.running[other].outcomes):-1])
            if not self._gets_out(arm, places, ahead[other], waits):
                return None
        return Start(arm, part_id, job, None, spaces)

    def _failure_stops(self, arm: str, actions: Iterable[Action]) -> list[Box]:
        """Where a failure may leave ``arm`` standing: its tool's box at every step pose of
        ``actions`` (a step that fails stops the tool where it took it)."""
        tool = self.state.arms[arm].tool
        return [standing_box(pose, tool, self.state.cell.margin) for pose in _step_poses(actions)]

    def _deferral(self, arm: str, job: tuple[Action, ...], spaces: Spaces, decided: Sequence[Start]) -> bool:
        """Whether the job may defer its later actions' space (taken when each is due, the arm
        waiting where the action before left it while another arm has it): only if every other arm
        that may stand idle in that space (where its job ends, where a failed step of it would stop
        it, or where it is now) can get out of it, by a move home that crosses none of the places
        this job may wait at and ends clear of its space. Else it could wait there for ever."""
        later = [box for space in spaces[1:] for box in space]
        waits = self.stops(arm, job[:-1])
        return all(self._gets_out(other, places, later, waits)
                   for other, places in self._idle_places(decided).items() if other != arm)

    def _gets_out(self, arm: str, places: Iterable[Vec3], space: list[Box], waits: list[Box]) -> bool:
        """Whether ``arm``, left standing at any of ``places`` inside ``space``, can get out of it:
        its home lies clear of that space, and its move home from each such place crosses none of
        ``waits`` (where an arm that waits for that space may stand)."""
        state = self.state
        tool, home, margin = state.arms[arm].tool, state.arms[arm].home, state.cell.margin
        inside = [place for place in places if box_overlaps(standing_box(place, tool, margin), space)]
        if not inside:
            return True
        if box_overlaps(standing_box(home, tool, margin), space):
            return False
        retreat = self.factory.retreat(state.arms[arm], state.retreats + 1)
        return not any(any_overlap([box for kept in self.spaces(arm, (retreat,), place) for box in kept], waits)
                       for place in inside)

    def _idle_places(self, decided: Sequence[Start]) -> dict[str, list[Vec3]]:
        """Where each arm may stand idle once what it runs, or was decided to run, now is over: where
        that work ends, and every step pose of it (a failed step stops the tool there)."""
        work = [*((arm, job.actions[len(job.outcomes):]) for arm, job in self.state.running.items()),
                *((start.arm, start.actions) for start in decided)]
        places: dict[str, list[Vec3]] = {}
        for arm, actions in work:
            places.setdefault(arm, []).extend(_step_poses(actions))
        return {arm: places.get(arm) or [pose] for arm, pose in self.state.pose.items()}

    def still_turned_down(self, key: tuple[str, str, str | None, int], busy: list[Box], stands: set[str]) -> bool:
        """Whether a job this decision found in taken space would be found there again, with nothing
        added to ``in_the_way``: a taken box it met is taken still, and every idle arm that stands
        now stood clear of the job's own box then (or that box met the taken one, which is tested
        first). Within one decision a job, its space and where each idle arm stands do not change
        (the looks ahead only take space and move arms in different ways), so the full test would
        turn it down again the same way."""
        kept = self.turned_down.get(key)
        if kept is None:
            return False
        met, clear_of = kept
        return any(box is met for box in busy) and (clear_of is None or stands <= clear_of)

    def clearing_point(self, job: Job) -> Vec3 | None:
        """Where the operating arm of a held job, its held operation done, is clear of the holding
        arm: the first point (every CLEARING_STEP) on its move onto the job's next action from
        which the rest of that action's space is clear of what the holder still has reserved (its
        let-go), so the holder may let go there while that action goes on. None where no point
        short of the action's first pose is (or the job has no next action, or no hold on)."""
        state = self.state
        hold = [box for space in state.reserved.get(job.holder or "", []) for box in space]
        if job.holder is None or job.let_go_sent or not hold or len(job.outcomes) >= len(job.actions):
            return None
        action, here = job.actions[len(job.outcomes)], state.pose[job.arm]
        first = next((s.pose for s in action.steps if s.pose is not None), None)
        if first is None:
            return None
        tool, margin, own = state.arms[job.arm].tool, state.cell.margin, self.own_boxes(job.arm, action)
        pieces = math.ceil(math.dist(here, first) / CLEARING_STEP)
        points = [(here[0] + (first[0] - here[0]) * f, here[1] + (first[1] - here[1]) * f,
                   here[2] + (first[2] - here[2]) * f) for f in (k / pieces for k in range(1, pieces))]
        for keep_clear in ([*hold, *self._next_holds(job)], hold):  # clear of the holder's next hold too, if it can be
            point = next((p for p in points if not any_overlap(action_space(action, p, tool, margin, own), keep_clear)),
                         None)
            if point is not None:
                return point
        return None

    def _next_holds(self, job: Job) -> list[Box]:
        """The space the holder of ``job`` would sweep taking its next hold from where its let-go
        leaves it: the take-holds of the HOLDS_AHEAD ready parts nearest the held one, within
        HOLDS_NEAR of it (no arm on them), whose next action needs a hold."""
        state = self.state
        if job.holder is None or job.let_go is None or job.part is None:
            return []
        here, worked, ready = state.graph.instance(job.part), state.worked_on(), state.graph.ready
        labels = [name for name, label in state.pack.labels.items()
                  if any(state.pack.templates[action].hold is not None for action in label.actions)]
        held = []
        for part in state.graph.index.near(labels, here, HOLDS_NEAR):
            progress = state.progress.get(part.id)
            names = state.pack.labels[part.label].actions
            if part.id in ready and part.id not in worked and progress is not None and progress.index < len(names) \
                    and state.pack.templates[names[progress.index]].hold is not None:
                held.append((math.dist(here.position, part.position), part.id, progress))
        at, boxes = end_pose(job.let_go, state.pose[job.holder]), []
        for _, part_id, progress in sorted(held)[:HOLDS_AHEAD]:
            action = self.factory.for_part(state.graph, part_id, progress.attempt, progress.index)[0]
            boxes += [box for space in self.spaces(job.holder, self.hold_pair(action)[:1], at) for box in space]
        return boxes

    def lets_go_apart(self, job: Job) -> bool:
        """Whether the holder may let go as the held operation ends, while the operating arm goes
        on with the job (the screw carried to its bin): the let-go's space is clear of what that
        arm still has reserved."""
        rest, hold = self.state.reserved.get(job.arm, []), self.state.reserved.get(job.holder or "", [])
        return bool(rest and hold) and not any_overlap([box for space in hold for box in space],
                                                       [box for space in rest for box in space])
