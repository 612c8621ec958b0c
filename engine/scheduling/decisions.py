"""Decisions: which free arm takes which ready part's next job.

``Decisions`` holds the candidates best first, the greedy assignment with its look-ahead, and the
index of ready parts the candidates are drawn from.
"""
from __future__ import annotations

import heapq
import itertools
import math
import operator
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import replace

from engine.actions.factory import Action, ActionFactory, ResolvedHold, Turn
from engine.actions.hazards import HazardGuard
from engine.actions.roles import Role
from engine.actions.workspace import Box, any_overlap, box_overlaps
from engine.geometry import Vec3, add, rotate
from engine.order.sequencer import OrderingPolicy
from engine.pack.model import Hold
from engine.scene.sides import centroid, next_side
from engine.scheduling.ahead import ToolsAhead
from engine.scheduling.reservations import Reservations
from engine.scheduling.state import ON_THE_SPOT, Progress, RunState, Start
from engine.scheduling.windows import Windows
from engine.spatial import PointGrid

Order = Mapping[tuple[str, str], int]  # a planned order: the rank of each (arm, part) job
TOOL_CHANGE_PENALTY = 10.0  # m of travel a tool change is worth when choosing among equal parts
_MOVES = {"approach", "retract", "pick", "seat", "align", "rotate", "lift", "place"}  # steps that move the tool
LOOKAHEAD_CANDIDATES = 6  # first choices a decision tries for an arm the greedy choice leaves idle
SPACE_REJECTIONS = 16  # candidates an arm may find in taken space before it waits for the next decision
PLANNED_CANDIDATES = 12  # candidates a decision looks through for the one a planned order ranks first
LOOKAHEAD_MAX_READY = 200  # with more parts ready than this, the greedy choice stands (decision time)
WEIGHED_NEAREST = 24  # parts nearest an arm whose move now is weighed against the move it saves later


def _travel(a: Vec3, b: Vec3) -> float:
    return math.dist(a, b)


class Decisions:
    """The choice of jobs at each decision point, over the run's state and its reservations."""

    def __init__(self, state: RunState, reservations: Reservations, factory: ActionFactory,
                 policy: OrderingPolicy, order: Order):
        """``order``: a planned order to follow, a rank per (arm, part) (empty: none)."""
        self.state, self.reservations, self.factory = state, reservations, factory
        self.policy, self.order = policy, order
        self.hazards = HazardGuard(state.pack)
        self.job_ends: dict[tuple[str, int, str | None], Vec3 | None] = {}
        self.part_keys: dict[tuple[str, int], tuple[int, ...]] = {}
        self.queued_with = -1  # the work version the queue's keys were made with
        self.finishing: list[str] = []
        self.held_back: list[tuple[str, set[str]]] = []
        self.awaited: tuple[int, list[Box]] | None = None
        self.windows = Windows(state)
        self.ahead = ToolsAhead(state, reservations, factory, self.part_key)

    def _finishing(self) -> list[str]:
        """Arms on the last action of a job that leaves nothing open (no hold to let go of, no job
        queued after it): a held job may be decided for them now, the other arm taking hold while
        they finish."""
        state = self.state
        return [arm for arm, job in state.running.items()
                if arm in state.in_flight and arm not in state.queued and arm not in state.claimed
                and state.in_flight[arm] is job.actions[-1] and (job.holder is None or job.let_go_sent)]

    def candidates(self, free: list[str], taken: set[str], employing: set[str] | None = None,
                   finishing: Iterable[str] = ()) -> Iterator[tuple[str, str, str | None]]:
        """(arm, part, holding arm) for every arm of ``free`` (idle now) that could take a ready part's
        next job, best first by (part key, try, travel if the pack lists short_move, part id, arm):
        the pack's tie-breaks (``engine.order.sequencer.OrderingPolicy``, the ordering ``egrap plan``
        uses), then the part that unlocks the longer chain (``_part_key``), retries after fresh work,
        the move that saves most for ``short_move`` (``nearest_first``), then id and arm. Keys come
        from the templates and the part's pose, nothing is resolved yet. Arms the caller adds to
        ``taken`` between items are offered nothing more; with ``employing``, only jobs that
        employ one of those arms (as the operating or the holding arm) are offered. Arms ``finishing``
        a job are offered held jobs only (their holder free now)."""
        self._sync()
        finishing = [a for a in finishing if a not in free]
        kept_for = self.state.kept_for  # arm -> the part whose time window it is kept for
        for _, groups in self.state.queue.levels():
            heads: list[tuple[float, str, str, int]] = []
            streams: list[tuple[Iterator[tuple[float, str]], str, str | None]] = []
            for template_name, job_end, grid in groups:
                template = self.state.pack.templates[template_name]
                for arm in (*free, *finishing) if template.hold is not None else free:
                    if arm in taken or template.capability not in self.state.arms[arm].capabilities:
                        continue
                    holder = None
                    if template.hold is not None:
                        holders = self.holders(free, arm, template.hold)
                        holder = next((h for h in holders if h not in kept_for), holders[0] if holders else None)
                        if holder is None:
                            continue
                    if employing is not None and arm not in employing and holder not in employing:
                        continue
                    stream = self.nearest_first(grid, arm, job_end, template.tool)
                    kept = {kept_for[a] for a in (arm, holder) if a in kept_for}
                    if len(kept) > 1:
                        continue  # the two arms are kept for two windows
                    if kept:  # kept for a time window: the work of its two parts only
                        allowed = {part for window in kept for part in (window.part, window.opener)}
                        stream = ((travel, p) for travel, p in stream if p in allowed)
                    streams.append((stream, arm, holder))
                    self._advance_stream(heads, streams, len(streams) - 1)
            heapq.heapify(heads)
            while heads:
                _, part_id, arm, k = heapq.heappop(heads)
                holder = streams[k][2]
                if arm in taken or holder in taken:
                    continue  # nothing more for this arm (or its holder) at all
                yield arm, part_id, holder
                self._advance_stream(heads, streams, k, push=True)

    def nearest_first(self, grid: PointGrid[str], arm: str, job_end: Vec3 | None,
                      tool: str | None) -> Iterator[tuple[float, str]]:
        """The parts of ``grid`` (one group's ready parts, by position) that ``arm`` reaches, the
        shortest move first (by id without short_move). ``job_end``: the one place where each of the
        group's jobs ends (a bin), or None; ``tool``: the tool the group's template needs, if any.

        A move is weighed by what it costs now less what it would cost later: when each of the
        group's jobs ends at one place (a bin) and the arm is elsewhere, every job left after this
        one will start from there, so the part worth taking now is the one that saves most against
        being reached from there (near the arm, far from the bin). From that place itself every
        part costs the same later, and the nearest goes first. Only the WEIGHED_NEAREST parts
        nearest the arm are weighed so (all of them in a device of usual size); the rest follow
        nearest first, so a decision among thousands of parts stays short. Parts whose template
        needs another tool than the arm carries come after those that do not."""
        here = self.state.pose[arm]
        if self.policy.short_move and job_end is not None and math.dist(here, job_end) > ON_THE_SPOT:
            ordered: Iterable[tuple[float, str]] = self._weighed(grid, here, job_end)
        elif self.policy.short_move:
            ordered = grid.nearest_first(here)
        else:
            ordered = ((0.0, p) for p in sorted(grid))
        change = TOOL_CHANGE_PENALTY if tool is not None and tool != self.state.tools[arm] else 0.0
        base, reach, point = self.state.arms[arm].base, self.state.arms[arm].reach, grid.point
        # reaches, with the arm's base and reach read once for the whole stream
        return ((travel + change, p) for travel, p in ordered if _travel(base, point(p)) <= reach)

    @staticmethod
    def _weighed(grid: PointGrid[str], here: Vec3, job_end: Vec3) -> Iterator[tuple[float, str]]:
        """The nearest parts by move now less move later (from ``job_end``), then the others."""
        nearest = grid.nearest_first(here)
        weighed = sorted((d - math.dist(job_end, grid.point(p)), p)
                         for d, p in itertools.islice(nearest, WEIGHED_NEAREST))
        yield from weighed
        floor = weighed[-1][0] if weighed else -math.inf
        for d, p in nearest:  # never ahead of a weighed part
            yield max(floor, d - math.dist(job_end, grid.point(p))), p

    @staticmethod
    def _advance_stream(heads: list[tuple[float, str, str, int]],
                        streams: list[tuple[Iterator[tuple[float, str]], str, str | None]], k: int,
                        push: bool = False) -> None:
        item = next(streams[k][0], None)
        if item is not None:
            head = (item[0], item[1], streams[k][1], k)
            if push:
                heapq.heappush(heads, head)
            else:
                heads.append(head)

    def _sync(self) -> None:
        """Bring the queue up to date with the graph: what became ready or stopped being ready, and
        every key again when the critical path may have changed. Ready parts wait in this index, kept
        up to date as the graph changes, grouped by key and on a grid, so a decision looks at a few
        parts, not all of them."""
        state = self.state
        changed = state.graph.take_ready_changes() | state.dirty
        state.dirty = set()
        if self.queued_with != state.work.version:
            changed |= set(state.queue.group_of) | set(state.graph.ready)
            self.queued_with = state.work.version
        running = state.worked_on()
        ready = state.graph.ready
        for part_id in changed:
            if part_id in ready and part_id not in running:
                self._enqueue(part_id)
            else:
                state.queue.drop(part_id)

    def _enqueue(self, part_id: str) -> None:
        state = self.state
        part = state.graph.instance(part_id)
        progress = state.progress.get(part_id)
        if progress is None:
            progress = state.progress[part_id] = Progress()
        template_name = progress.template(state.pack.labels[part.label].actions)
        target = part.position if progress.attempt == 0 else add(part.position, rotate(
            part.orientation, state.pack.templates[template_name].retry.offset_for(progress.attempt)))
        key = self._part_key(part.label, state.work(part_id))
        state.queue.put(part_id, (key, progress.attempt, template_name,
                                  self.job_end(part.label, progress.index, progress.fallback)), target)

    def _part_key(self, label: str, work: int) -> tuple[int, ...]:
        """The queue's key of a part of ``label`` that starts a chain of ``work`` parts: the pack's
        keys, then what it unlocks (the longer chain first); made once per (label, work)."""
        key = self.part_keys.get((label, work))
        if key is None:
            key = self.part_keys[(label, work)] = (*self.policy.part_key(label, work), -work)
        return key

    def job_end(self, label: str, index: int, fallback: str | None = None) -> Vec3 | None:
        """Where the job that starts at the label's ``index``-th action (or at ``fallback`` in its
        place) leaves the arm, when that is a bin (the same for every part of the label); None when
        it ends at the part."""
        state = self.state
        if (label, index, fallback) not in self.job_ends:
            names = state.pack.labels[label].actions[index:]
            names = (fallback, *names[1:]) if fallback is not None else names
            capability = state.pack.templates[names[0]].capability
            job = (*names[:1], *itertools.takewhile(
                lambda n: state.pack.templates[n].capability == capability and state.pack.templates[n].hold is None,
                names[1:]))
            last = next((step for step in reversed(state.pack.templates[job[-1]].steps)
                         if step.primitive in _MOVES), None)
            bin_name = last.params.get("bin") if last is not None and last.primitive == "place" else None
            self.job_ends[(label, index, fallback)] = state.cell.bins.get(bin_name) if bin_name else None
        return self.job_ends[(label, index, fallback)]

    def next_job(self, part_id: str) -> tuple[Action, ...]:
        """The part's next actions that need one capability, resolved once per (step, try)."""
        progress = self.state.progress[part_id]
        step = (progress.index, progress.attempt, progress.fallback)
        cached = self.state.next_jobs.get(part_id)
        if cached is None or cached[0] != step:
            chain = self.factory.for_part(self.state.graph, part_id, progress.attempt, progress.index,
                                          progress.fallback)
            # one arm, back to back; an action that needs a hold starts a job of its own
            job = chain[:1] + tuple(itertools.takewhile(
                lambda a: a.capability == chain[0].capability and a.hold is None
                and a.tool in (None, chain[0].tool), chain[1:]))
            cached = self.state.next_jobs[part_id] = (step, job)
        return cached[1]

    def holders(self, arms: Iterable[str], arm: str, hold: Hold | ResolvedHold) -> list[str]:
        """The arms of ``arms`` (``arm`` aside) that can hold with ``hold``: its capability, and its
        tool on or one the rack gives them."""
        state = self.state
        return [h for h in arms if h != arm and hold.capability in state.arms[h].capabilities
                and (hold.tool is None or state.tools[h] == hold.tool or state.cell.can_mount(h, hold.tool))]

    def with_tool_change(self, arm: str, job: tuple[Action, ...],
                         holder: str | None) -> tuple[str, tuple[Action, ...], str | None]:
        """``job`` (held by ``holder``) as ``arm`` runs it: behind a tool change where the arm carries
        another tool than the job's. The change and the work it is for go together, so the arm does
        not change back; a held operation's change is a job of its own (the hold wraps the
        operation alone), and so is the holding arm's, where it carries another tool than the
        hold's: then the job is that change, on the holder. The arm that runs it, the job, its holder."""
        if job[0].tool is not None and job[0].tool != self.state.tools[arm]:
            change = self.factory.tool_change(job[0], job[0].tool)
            return arm, ((change,) if holder is not None else (change, *job)), None
        hold = job[0].hold
        if holder is not None and hold is not None and hold.tool not in (None, self.state.tools[holder]):
            return holder, (self.factory.tool_change(job[0], hold.tool, hold.capability),), None
        return arm, job, holder

    def reaches(self, arm: str, target: Vec3) -> bool:
        """Whether ``target`` lies within ``arm``'s reach of its base."""
        return _travel(self.state.arms[arm].base, target) <= self.state.arms[arm].reach

    def decide(self, free: list[str], rejections: float = SPACE_REJECTIONS) -> list[Start]:
        """The best jobs, one per arm, whose workspaces stay clear of every running job.

        First the greedy choice: candidates best first, each arm its best job whose space is clear
        (``engine.scheduling.reservations``). With a planned order (``engine.scheduling.pilot``) the
        ready job it ranks first goes first where its space is clear (``_planned_first``).
        If that leaves a free arm idle, the decision looks one step further: it tries each of the
        first few candidates that would employ that arm as the first choice, the rest greedy after
        it, and keeps the choice whose parts unlock longer chains of work, then the one that employs
        more arms (a fastener that gates nothing waits while a part that opens the device goes; a
        held screw waits for a screw that opens more). ``rejections``: see ``_assign``.
        """
        busy = self.reservations.busy()
        self.windows.tidy()
        self.finishing = self._finishing()
        self.held_back = []
        self.reservations.new_decision(self.finishing)
        planned = self._planned_first(free)
        self.awaited = self._awaited(free)  # the same for every try of this decision
        best = self._assign(free, busy, planned, rejections)
        if planned is not None and not any((s.arm, s.part) == planned[:2] for s in best):
            self.held_back, planned = [], None  # the planned job's space is taken: decide as if unplanned
            best = self._assign(free, busy, None, rejections)
        held_back = self.held_back
        idle = set(free) - {a for start in best for a in (start.arm, start.holder) if a}
        if idle and planned is None and len(self.state.queue.group_of) <= LOOKAHEAD_MAX_READY:
            value = self._value(best)
            for candidate in itertools.islice(self.candidates(free, set(), employing=idle, finishing=self.finishing),
                                              LOOKAHEAD_CANDIDATES):
                other = self._assign(free, busy, candidate, rejections)
                if self._value(other) > value:
                    best, value = other, self._value(other)
        best = self.reservations.give_way(best, held_back)
        employed = {a for start in best for a in (start.arm, start.holder) if a}
        best += self.changes_ahead(best, [a for a in free if a not in employed])
        employed |= {start.arm for start in best}
        return best + self.reservations.retreats(free, best, {a for a in free if a not in employed})

    def changes_ahead(self, decided: list[Start], idle: list[str]) -> list[Start]:
        """The tool changes the free arms of ``idle`` (this decision gives them nothing) make ahead of
        the work they will likely need them for (``engine.scheduling.ahead``)."""
        return self.ahead.changes({arm: self._waiting_for(arm) for arm in idle if self.ahead.has_rack(arm)}, decided)

    def _waiting_for(self, arm: str) -> list[str]:
        """The ready parts whose next job ``arm`` could run but for the space it needs (no hazard holds
        them back), of its first SPACE_REJECTIONS candidates, as a decision looks at them."""
        holds = self.state.hazard_holds
        return [part for _, part, _ in itertools.islice(self.candidates([arm], set()), SPACE_REJECTIONS)
                if part not in holds]

    def part_key(self, part_id: str) -> tuple[int, ...]:
        """The queue's key of a part (``_part_key``): the pack's keys, then the longer chain first."""
        return self._part_key(self.state.graph.instance(part_id).label, self.state.work(part_id))

    def _planned_first(self, free: list[str]) -> tuple[str, str, str | None] | None:
        """Of the first PLANNED_CANDIDATES candidates, the one the planned order ranks first."""
        if not self.order:
            return None
        ranked = ((self.order.get(candidate[:2]), candidate) for candidate in itertools.islice(
            self.candidates(free, set(), finishing=self.finishing), PLANNED_CANDIDATES))
        return min(((rank, candidate) for rank, candidate in ranked if rank is not None),
                   key=operator.itemgetter(0), default=(None, None))[1]

    def _value(self, decided: list[Start]) -> tuple[int, int]:
        """How good a decision is: the chains of work its parts unlock, then the arms it employs. A
        job that keeps both arms on one part (a hold) is worth no more than a job of one arm that
        opens more of the device: holding first would leave that work, and the other arm, waiting."""
        arms = sum(1 + (start.holder is not None) for start in decided)
        return sum(self.state.work(start.part) for start in decided if start.part is not None), arms

    def _assign(self, free: list[str], busy: list[Box], first: tuple[str, str, str | None] | None,
                rejections: float = SPACE_REJECTIONS) -> list[Start]:
        """Greedy: ``first`` (if its space is clear), then for every arm left its best clear job.
        An arm whose best ``rejections`` candidates all lie in taken space waits for the next
        decision (an arm comes free or the space does), so a decision stays short at any size."""
        state = self.state
        taken_arms: set[str] = set()  # arms with a job, or that wait
        taken_parts: set[str] = set()
        decided: list[Start] = []
        rejected: dict[str, int] = {}
        busy = list(busy)
        reservations, own_boxes = self.reservations, self.reservations.own_boxes
        standing, in_the_way = reservations.standing(), set[str]()
        awaited = self.awaited
        candidates = self.candidates(free, taken_arms, finishing=self.finishing)
        for arm, part_id, holder in itertools.chain([first] if first else [], candidates):
            if len(taken_arms) >= len(free):
                break  # every free arm has its job, or waits
            if part_id in taken_parts or arm in taken_arms or holder in taken_arms:
                continue
            job = self.next_job(part_id)
            if awaited is not None and self.order.get((arm, part_id), math.inf) > awaited[0] \
                    and any_overlap([box for action in job for box in own_boxes(arm, action)], awaited[1]):
                continue  # the plan has a busy arm's job go first here
            if arm in self.finishing and (holder is None or job[0].tool not in (None, state.tools[arm])):
                continue  # an arm still at work is given a held job only, with its tool on
            if self._held_back_by_hazard(part_id, job, arm, holder):
                continue
            arm, job, holder = self.with_tool_change(arm, job, holder)
            before = set(in_the_way)
            start = reservations.clear_start(arm, part_id, job, holder, busy, len(job), standing, in_the_way, decided)
            if start is None and in_the_way - before:
                self.held_back.append((part_id, in_the_way - before))
            if start is None and job[0].role is Role.TOOL_CHANGE and len(job) > 1 and not rejected.get(arm):
                start = reservations.clear_start(arm, part_id, job, holder, busy, 1,  # the rest waits at the rack
                                                 standing, in_the_way, decided)
            if start is None and holder is None:
                start = reservations.overtaking(arm, part_id, job, busy, standing, decided)
            if start is None:  # another arm works (or stands) in that space now
                rejected[arm] = rejected.get(arm, 0) + 1
                if rejected[arm] >= rejections:
                    taken_arms.add(arm)
                continue
            window = self.windows.opened(part_id, start.actions)
            if window is not None:  # it opens a time window: an arm that can run what must follow is kept
                keeper = self.windows.keeper(window, arm, holder, (a for a in free if a not in taken_arms))
                if keeper is None:
                    continue  # none is free for it now: the job waits rather than miss its window
                start = replace(start, keeps=self.windows.with_arm(window, keeper))
                if keeper not in (arm, holder):
                    taken_arms.add(keeper)
            boxes = start.boxes
            decided.append(start)
            busy.extend(boxes)
            taken_arms.update(a for a in (arm, holder) if a)
            taken_parts.add(part_id)
            for moved in (arm, holder):
                standing.pop(moved or "", None)  # it leaves where it stands: its move is in its space
        return decided

    def _held_back_by_hazard(self, part_id: str, job: tuple[Action, ...], arm: str, holder: str | None) -> bool:
        """Whether a hazard or a guard expected and not seen holds the job back now (noted, with why,
        in ``RunState.hazard_holds``, what the run reports of a part that never started)."""
        state = self.state
        if not self.hazards.active:
            return False
        hold_tool = job[0].hold.tool if job[0].hold is not None else None
        why = self.hazards.held_back(job, state.tools[arm], (hold_tool or state.tools[holder]) if holder else None,
                                     state.graph, state.present, state.seen)
        if why is None:
            state.hazard_holds.pop(part_id, None)
            return False
        state.hazard_holds[part_id] = why
        return True

    def _awaited(self, free: list[str]) -> tuple[int, list[Box]] | None:
        """The planned job ranked first among the ready jobs of arms at work now, its rank and the
        boxes round its own poses: a free arm leaves that space to it rather than start a job the
        plan ranks later there (the plan has the other arm go first, the free arm waits)."""
        if not self.order:
            return None
        busy = [arm for arm in self.state.arms if arm not in free]
        ranked = [(rank, arm, part_id) for part_id in self.state.queue.group_of for arm in busy
                  if (rank := self.order.get((arm, part_id))) is not None]
        if not ranked:
            return None
        rank, arm, part_id = min(ranked)
        return rank, [box for action in self.next_job(part_id) for box in self.reservations.own_boxes(arm, action)]

    def decide_turn(self, free: list[str]) -> list[Start]:
        """Turn the device once every arm is free, if another side has parts waiting and no part the
        pack expects on this side is still unseen (``turn_held``: the loop looks for it first)."""
        state = self.state
        turn_to = next_side(state.pack, state.side, state.pending)
        if turn_to is None or state.turn_stopped or state.turn_held or len(free) < len(state.arms):
            return []
        name = Turn(state.side, turn_to).name
        if state.pack.reorientation(state.side, turn_to) is None:
            state.turn_stopped = (name, f"pack '{state.pack.name}' has no reorientation from '{state.side}' "
                                  f"to '{turn_to}'")
            return []
        (flip,) = self.factory.for_reorientation(state.side, turn_to, centroid(state.visible, state.cell.holder),
                                                 state.turn_attempt)
        arm = min((a for a in free if flip.capability in state.arms[a].capabilities),
                  key=lambda a: _travel(state.pose[a], flip.target), default=None)
        if arm is None:
            state.turn_stopped = (name, f"no arm of cell '{state.cell.name}' has '{flip.capability}'")
            return []
        if flip.tool is not None and flip.tool != state.tools[arm]:
            change = self.factory.tool_change(flip, flip.tool)
            return [Start(arm, None, (change,), None, self.reservations.spaces(arm, (change,)), to_side=turn_to)]
        start = Start(arm, None, (flip,), None, self.reservations.spaces(arm, (flip,)), to_side=turn_to)
        standing = self.reservations.standing()
        in_the_way = {a for a, box in standing.items() if a != arm and box_overlaps(box, start.boxes)}
        retreats = self.reservations.retreats(free, [], in_the_way)
        return retreats or [start]  # with an arm in the way, the turn waits for it to be home
