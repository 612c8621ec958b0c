"""The dual-arm scheduler: runs a scene on an Executor's concurrent protocol, on its clock.

At every decision point (an arm frees up, the graph changes, an action ends inside a job) it
takes the ready parts, filters their next actions by each free arm's capabilities, and assigns
the best by the pack's tie-breaks (``engine.sequencer.OrderingPolicy``, the same ordering
``egrap plan`` uses), then its own look-ahead (the part that unlocks the longer chain), retries
after fresh work, the move that saves most for ``short_move``, then id and arm; an arm that
choice leaves idle gets a second look (the choice that unlocks more, then employs more arms).
Ready parts wait in an index kept up to date as the graph changes, grouped by key and on a
grid, so a decision looks at a few parts, not all of them. Two jobs run at once only if their
parts are independent in the graph and their spaces do not overlap: each arm reserves the space
of every action it owes (tool-swept boxes plus the cell's margin, the move onto each action
included) and gives each back when that action ends. A job of one arm with no hold defers: it
reserves each later action's space when that action is due, its arm waiting where it is while
another arm has it (jobs decided first go first, and a job is decided only where no arm could
wait for ever); a job reserved whole may go ahead through that later space while the deferring
arm is still on its current action, where the wait it causes is sure to end. A job that starts
with a tool change may start the change alone, the rest reserving its space at the rack once
clear (meanwhile claimed). With a planned order (``engine.pilot``) the ready job it ranks first
goes first where its space is clear, and a free arm leaves its space to a busy arm's job the plan
ranks before its own.
A template that needs a hold reserves a second arm around the operation (hold-operate); the holder
lets go once the operating arm has moved off the part, or as the operation ends where the let-go's
space is clear of what that arm still has reserved; after a failed held action the operating arm
goes home before the holder lets go.
"""
from __future__ import annotations

import heapq
import itertools
import math
import operator
import time
from collections import Counter, deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

from engine.actions import RETREAT, TRANSIT, Action, ActionFactory, Turn
from engine.cell import Arm, Cell
from engine.errors import EgrapError
from engine.executor import Executor, ExecutorStopped, FailureReason, Outcome, UnsupportedAction
from engine.geometry import Vec3, add, rotate
from engine.pack_model import Pack
from engine.part_graph import Edge, PartGraph
from engine.roles import Role
from engine.scanner import RunListener, Scanner
from engine.scene import PartInstance, Scene
from engine.sequencer import OrderingPolicy, WorkCache
from engine.sides import centroid, next_side, sides_in_order, split_by_side, starting_side
from engine.spatial import PointGrid
from engine.timeline import Interval
from engine.travel import end_pose
from engine.workspace import (
    Box,
    action_boxes,
    action_space,
    any_overlap,
    box_overlaps,
    first_overlap,
    move_passes,
    standing_box,
)


@dataclass
class _Progress:
    index: int = 0    # the next action of the part's chain
    attempt: int = 0  # which try of that action comes next


@dataclass(frozen=True)
class _Start:
    """A decision: which arm runs which actions, with which holding arm, in which space."""

    arm: str
    part: str | None
    actions: tuple[Action, ...]
    holder: str | None
    spaces: tuple[tuple[Box, ...], ...]       # each action's space, the move onto it included
    hold_spaces: tuple[tuple[Box, ...], ...] = ()  # the holder's: take hold, then hold and let go
    to_side: str | None = None
    queued: bool = False  # decided while its arm finishes a job: the holder takes hold meanwhile
    defers: bool = False  # it reserves its first action's space alone, each later action's when due

    @property
    def boxes(self) -> tuple[Box, ...]:
        return tuple(box for space in (*self.spaces, *self.hold_spaces) for box in space)


@dataclass
class _Job:
    arm: str
    part: str | None
    actions: tuple[Action, ...]
    to_side: str | None = None  # set for a reorientation
    outcomes: list[tuple[Action, Outcome]] = field(default_factory=list)
    holder: str | None = None         # the arm holding for the first action, if it needs a hold
    let_go: Action | None = None      # the holder's release
    held_since: float | None = None   # when the holder had taken hold
    let_go_sent: bool = False          # the holder was told to let go

    @property
    def operations_done(self) -> int:
        """How many of the part's own actions (not tool changes, not holds) succeeded in this job."""
        return sum(1 for a, o in self.outcomes if a.role is Role.OPERATE and o.success)


TOOL_CHANGE_PENALTY = 10.0  # m of travel a tool change is worth when choosing among equal parts

# (the part's key: OrderingPolicy.part_key then what it unlocks; try; template of the next job;
#  where that job leaves the arm when it ends at a bin, else None)
Group = tuple[tuple[int, ...], int, str, Vec3 | None]
Level = tuple[tuple[int, ...], int]
Spaces = tuple[tuple[Box, ...], ...]  # each action's space, in order
_MOVES = {"approach", "retract", "pick", "seat", "align", "rotate", "lift", "place"}  # steps that move the tool
ON_THE_SPOT = 1e-3  # m: an arm this close to where a job ends is there
AT_HOME = 5e-3  # m: an arm this close to its home is home (a move home in the sim ends within millimetres)
Order = Mapping[tuple[str, str], int]  # a planned order: the rank of each (arm, part) job
SPACE_MEMO = 4096  # spaces (and hold pieces) of jobs kept from one decision to the next (dropped all at once beyond)
LOOKAHEAD_CANDIDATES = 6  # first choices a decision tries for an arm the greedy choice leaves idle
SPACE_REJECTIONS = 16  # candidates an arm may find in taken space before it waits for the next decision
PLANNED_CANDIDATES = 12  # candidates a decision looks through for the one a planned order ranks first
LOOKAHEAD_MAX_READY = 200  # with more parts ready than this, the greedy choice stands (decision time)
WEIGHED_NEAREST = 24  # parts nearest an arm whose move now is weighed against the move it saves later
MOVED = 5e-4  # m: an untouched part a scan sees this far from where the graph has it has moved
MAX_RECOVERIES = 3  # failures of one part a re-scan may explain before the retry policy decides alone
STALLED = "waited for space no other arm gave up"  # why a part is blocked whose job could never go on
REPICK_ON = frozenset({FailureReason.LOST_SUCTION.value, FailureReason.SLIP.value})  # re-scan, pick again


@dataclass(frozen=True)
class Resumed:
    """Where a perceived run picks up (from its journal): the side up, the sides already turned
    up, and the parts whose removal completed, in order."""

    side: str | None = None
    visited: frozenset[str] = frozenset()
    removed: tuple[str, ...] = ()
    underway: tuple[tuple[PartInstance, int], ...] = ()  # parts part-way through their chain, actions done


class _ReadyParts:
    """The ready parts no arm is working on, by group, each at the target its next try aims for."""

    def __init__(self) -> None:
        self.group_of: dict[str, Group] = {}
        self.groups: dict[Group, PointGrid[str]] = {}

    def put(self, part_id: str, group: Group, target: Vec3) -> None:
        if part_id in self.group_of:
            self.drop(part_id)
        self.group_of[part_id] = group
        grid = self.groups.get(group)
        if grid is None:
            grid = self.groups[group] = PointGrid()
        grid.insert(part_id, target)

    def drop(self, part_id: str) -> None:
        group = self.group_of.pop(part_id, None)
        if group is not None:
            grid = self.groups[group]
            grid.remove(part_id)
            if not len(grid):
                del self.groups[group]

    def levels(self) -> list[tuple[Level, list[tuple[str, Vec3 | None, PointGrid[str]]]]]:
        """(part key, try) levels, best first, each with its groups' templates, job ends and grids."""
        by_level: dict[Level, list[tuple[str, Vec3 | None, PointGrid[str]]]] = {}
        for (key, attempt, template, end), grid in self.groups.items():
            by_level.setdefault((key, attempt), []).append((template, end, grid))
        return sorted(by_level.items(), key=lambda item: item[0])


@dataclass(frozen=True)
class RunResult:
    intervals: tuple[Interval, ...]
    removed: tuple[str, ...]
    blocked: Mapping[str, str]
    waiting: Mapping[str, str]
    edges: tuple[Edge, ...]
    decision_seconds: tuple[float, ...]
    simulated: bool
    safety_stop: str | None = None  # the safety rule that stopped the run, and why
    # for each interval, the action it ran and where its arm started it (None for a holding wait)
    moves: tuple[tuple[Action, Vec3] | None, ...] = ()
    # a perceived run (run_perceived): every part its scans saw, and how it adapted
    seen: tuple[PartInstance, ...] = ()
    scans: int = 0
    reopened: tuple[tuple[str, str], ...] = ()    # (part, why): reported done, still seen
    recoveries: tuple[tuple[str, str], ...] = ()  # (part, how): a failure a re-scan explained
    vanished: tuple[str, ...] = ()                # parts that left the view with nothing done to them
    started: tuple[tuple[str, str], ...] = ()     # (arm, part) of every part's job, in the order started

    @property
    def makespan(self) -> float:
        return max((i.end for i in self.intervals), default=0.0)

    @property
    def complete(self) -> bool:
        return not self.blocked and not self.waiting

    def summary(self) -> str:
        if self.complete:
            return f"all {len(self.removed)} parts removed"
        lines = [f"{len(self.removed)} parts removed; the run stopped with work left:"]
        lines += [f"  blocked  {p}: {why}" for p, why in self.blocked.items()]
        lines += [f"  waiting  {p}: {why}" for p, why in self.waiting.items()]
        return "\n".join(lines)


def _step_poses(actions: Iterable[Action]) -> list[Vec3]:
    """Every pose the steps of ``actions`` take the tool to, in order (a step that fails stops the
    tool where it took it, so these are the places a failure may leave an arm)."""
    return [step.pose for action in actions for step in action.steps if step.pose is not None]


def _travel(a: Vec3, b: Vec3) -> float:
    return math.dist(a, b)


class Scheduler:
    """Runs every part of a scene to completion (or to a clear stop) on a cell's arms."""

    def __init__(self, pack: Pack, cell: Cell, executor: Executor, factory: ActionFactory | None = None,
                 order: Order | None = None):
        """``order``: a planned order to follow (``engine.pilot``), a rank per (arm, part): at each
        decision the ready job ranked first goes first, where its space is clear."""
        self.pack, self.cell, self.executor = pack, cell, executor
        self.order: Order = order or {}
        self.factory = factory or ActionFactory(pack, cell.bins, cell.tool_slots())
        self.arms: dict[str, Arm] = dict(cell.arms)
        self.policy = OrderingPolicy(pack)
        self.scanner: Scanner | None = None
        self.listener = RunListener()
        self.recovery = True  # False (run_perceived): a failure is final, no retry and no re-scan recovery

    # -- the run ---------------------------------------------------------------------------------
    def run(self, scene: Scene) -> RunResult:
        """Dispatch on the executor's concurrent protocol and take each outcome back as it comes,
        until nothing runs and nothing more can start."""
        self._refuse_unsupported()
        self.scanner = None
        self._reset(scene)
        return self._loop()

    def run_perceived(self, scanner: Scanner, *, listener: RunListener | None = None,
                      resume: Resumed | None = None, recovery: bool = True) -> RunResult:
        """The closed loop: parts enter the graph from ``scanner``'s scans only (at the start, after
        every turn, after a failed job, whenever the arms run out of ready work), parts reported done
        but still seen are re-opened, a failure a re-scan explains waits for what it found and is
        tried again. The device must already be loaded into the executor (the loop does not know it);
        ``resume`` continues a run from what its journal says was done. ``recovery=False`` (the
        bench's baseline) turns off the re-scan recoveries and the templates' retries: a failed
        action blocks its part (or the turn) at once."""
        self._refuse_unsupported()
        self.recovery = recovery
        if self.executor.device is None:
            raise EgrapError(f"executor '{self.executor.name}' has no device in the cell: load it "
                             f"(load_device) before a perceived run")
        self.scanner, self.listener = scanner, listener or RunListener()
        resume = resume or Resumed()
        self._reset(Scene((), resume.side, source=scanner.source), load=False)
        self.removed.extend(resume.removed)
        order = sides_in_order(self.pack)
        self.pending = {s: list[PartInstance]() for s in order[order.index(self.side) + 1:] if s not in resume.visited}
        for part, done in resume.underway:  # known from the record; a scan may not see it (on a tool)
            if done >= len(self.pack.labels[part.label].actions):  # its last action was on record
                self.removed.append(part.id)
                self.listener.removed(part.id, self.executor.clock())
                continue
            self.progress[part.id] = _Progress(done)
            self.seen[part.id] = part
            self._observe([part])
        self._rescan()
        return self._loop()

    def _loop(self) -> RunResult:
        self._dispatch()
        while True:
            while (outcome := self._next_outcome()) is not None:
                self.now = self.executor.clock()
                changed = self._take(outcome)
                if self._go_on_waiting() or changed:  # an arm came free or the graph changed: decide again
                    self._dispatch()
            if not self._make_way():
                break
        self._stalled()
        return self._result()

    def _make_way(self) -> bool:
        """Nothing runs, and a deferring job waits for space where an idle arm stands that cannot
        get home past it (an arm stopped there by a failure): the waiting arm goes home first, its
        part in hand, where that move is clear, and its job goes on from there. True when one went."""
        if self.stopped is not None:
            return False
        for arm in sorted(self.waiting, key=self.rank.__getitem__):
            if math.dist(self.pose[arm], self.arms[arm].home) <= ON_THE_SPOT:
                continue
            retreat = self.factory.retreat(self.arms[arm], self.retreats + 1)
            spaces = self._spaces(arm, (retreat,))
            boxes = [box for space in spaces for box in space]
            others = [box for other, kept in self.reserved.items() if other != arm for space in kept for box in space]
            if any_overlap(boxes, others) or self._home_crosses(arm, boxes, ()):
                continue
            self.retreats += 1
            self.waiting.discard(arm)
            self.making_way.add(arm)
            self.reserved[arm] = list(spaces)
            self._launch(arm, retreat)
            return True
        return False

    def _stalled(self) -> None:
        """Jobs still waiting for space once nothing runs can never go on: their parts are blocked,
        saying what they waited for."""
        for arm in sorted(self.waiting):
            job = self.running[arm]
            action = job.actions[len(job.outcomes)]
            self._finish(arm)
            if job.part is not None:
                self.blocked[job.part] = f"{action.id} on {arm} {STALLED}"
                self.graph.mark_blocked(job.part, self.blocked[job.part])

    def _refuse_unsupported(self) -> None:
        """Refuse, before anything moves, a pack whose templates need steps the executor lacks."""
        needs: dict[str, set[str]] = {}
        for template in self.pack.templates.values():
            for step in template.steps:
                needs.setdefault(step.primitive, set()).add(template.name)
            if template.tool is not None:
                needs.setdefault("tool_change", set()).add(f"{template.name} (its tool)")
        missing = sorted(set(needs) - self.executor.primitives)
        if missing:
            shown = "; ".join(f"{m} (in {', '.join(sorted(needs[m]))})" for m in missing)
            raise UnsupportedAction(f"executor '{self.executor.name}' cannot run {shown}; it runs "
                                    f"{', '.join(sorted(self.executor.primitives))}")

    def _next_outcome(self) -> Outcome | None:
        return self.refused.popleft() if self.refused else self.executor.wait_next()

    def _reset(self, scene: Scene, load: bool = True) -> None:
        if load:
            self.executor.load_device(self.pack, scene.instances)  # every part there, on every side
        self.graph = PartGraph(self.pack)
        self.graph.track_ready_changes()
        self.work = WorkCache(self.graph)
        self.queue = _ReadyParts()
        self.job_ends: dict[tuple[str, int], Vec3 | None] = {}
        self.part_keys: dict[tuple[str, int], tuple[int, ...]] = {}
        self.queued_with = -1  # the work version the queue's keys were made with
        self.dirty: set[str] = set()  # parts whose place in the queue may have changed
        self.side = starting_side(self.pack, scene.side)
        self.pending = split_by_side(self.pack, scene.instances)
        self.visible = self.pending.pop(self.side, [])
        self.graph.add(self.visible)
        self.turn_attempt = 0
        self.turn_stopped: tuple[str, str] | None = None  # (reorientation, why) once it cannot go on
        self.hold_failures: dict[str, int] = {}
        self.now = self.executor.clock()
        self.pose = {name: arm.home for name, arm in self.arms.items()}
        self.tools = {name: arm.mounted_tool for name, arm in self.arms.items()}  # what each arm carries
        self.present = Counter(p.label for p in scene.instances)  # parts in the device, every side
        self.safety_stop: str | None = None
        self.running: dict[str, _Job] = {}   # arm -> job it is operating
        self.holding: dict[str, _Job] = {}   # holding arm -> job it holds for
        self.in_flight: dict[str, Action] = {}  # arm -> the action the executor runs on it now
        self.own_boxes: dict[tuple[str, str], tuple[Box, ...]] = {}  # (arm, action id) -> its own box
        self.space_memo: dict[tuple[str, Vec3, tuple[int, ...]], tuple[tuple[Action, ...], Spaces]] = {}
        self.reserved: dict[str, list[tuple[Box, ...]]] = {}  # arm -> spaces of the actions it owes, in order
        self.claimed: dict[str, list[tuple[Box, ...]]] = {}  # arm at the rack -> the space its job waits for
        self.deferred: dict[str, list[tuple[Box, ...]]] = {}  # arm -> its job's later actions' spaces, taken when due
        self.rank: dict[str, int] = {}  # arm -> when its deferring job was decided: earlier jobs go first
        self.ranks = itertools.count()
        self.waiting: set[str] = set()  # arms waiting in a job for the space of its next action
        self.making_way: set[str] = set()  # arms of such jobs going home first (_make_way)
        self.in_the_way: set[str] = set()  # idle arms standing where a job waiting at the rack must go
        self.queued: dict[str, tuple[_Job, list[tuple[Box, ...]]]] = {}  # arm -> held job (and its space) next
        self.hold_pairs: dict[int, tuple[Action, tuple[Action, Action]]] = {}  # id(held action) -> its hold pieces
        self.clearing: set[str] = set()  # arms waiting for a clear move home after a held job's failure
        self.retreats = 0
        self.refused: deque[Outcome] = deque()  # starts the executor refused after a stop
        self.stopped: str | None = None  # why the executor stopped every arm, once it has
        self.progress: dict[str, _Progress] = {}
        self.jobs: dict[str, tuple[tuple[int, int], tuple[Action, ...]]] = {}
        self.intervals: list[Interval] = []
        self.moves: list[tuple[Action, Vec3] | None] = []
        self.removed: list[str] = []
        self.blocked: dict[str, str] = {}
        self.decisions: list[float] = []
        self.seen: dict[str, PartInstance] = {}
        self.scans = 0
        self.reopened: list[tuple[str, str]] = []
        self.recoveries: list[tuple[str, str]] = []
        self.recovered: Counter[str] = Counter()
        self.repicked: Counter[str] = Counter()
        self.vanished: list[str] = []
        self.started: list[tuple[str, str]] = []

    # -- decisions -------------------------------------------------------------------------------
    def _free_arms(self) -> list[str]:
        return [a for a in self.arms if a not in self.running and a not in self.holding]

    def _dispatch(self) -> None:
        """Decide (timed on its own), then start what was decided."""
        if self.stopped is not None:
            return
        started = time.perf_counter()
        free = self._free_arms()
        side_cleared = not len(self.graph)  # the graph holds only the side that is up
        decided = (self._decide_reorientation(free) if side_cleared else self._decide(free, self._finishing())) \
            if free else []
        if not decided and free and not side_cleared and not self.in_flight:
            # nothing runs, so no space will come free: an arm whose nearest jobs all lie in taken
            # space (where the other, idle arm stands) looks past them instead of waiting for ever
            decided = self._decide(free, self._finishing(), rejections=math.inf)
        self.decisions.append(time.perf_counter() - started)
        for start in decided:
            self._start(start)

    def _finishing(self) -> list[str]:
        """Arms on the last action of a job that leaves nothing open (no hold to let go of, no job
        queued after it): a held job may be decided for them now, the other arm taking hold while
        they finish."""
        return [arm for arm, job in self.running.items()
                if arm in self.in_flight and arm not in self.queued and arm not in self.claimed
                and self.in_flight[arm] is job.actions[-1] and (job.holder is None or job.let_go_sent)]

    def _candidates(self, free: list[str], taken: set[str], employing: set[str] | None = None,
                    finishing: Iterable[str] = ()) -> Iterator[tuple[str, str, str | None]]:
        """(arm, part, holding arm) for every free arm that could take a ready part's next job, best
        first by (part key, try, travel if the pack lists short_move, part id, arm); keys come from
        the templates and the part's pose, nothing is resolved yet. Arms the caller adds to
        ``taken`` between items are offered nothing more; with ``employing``, only jobs that
        employ one of those arms (as the operating or the holding arm) are offered. Arms ``finishing``
        a job are offered held jobs only (their holder free now)."""
        self._sync()
        finishing = [a for a in finishing if a not in free]
        for _, groups in self.queue.levels():
            heads: list[tuple[float, str, str, int]] = []
            streams: list[tuple[Iterator[tuple[float, str]], str, str | None]] = []
            for template_name, job_end, grid in groups:
                template = self.pack.templates[template_name]
                for arm in (*free, *finishing) if template.hold is not None else free:
                    if arm in taken or template.capability not in self.arms[arm].capabilities:
                        continue
                    holder = None
                    if template.hold is not None:
                        holder = next((h for h in free if h != arm
                                       and template.hold.capability in self.arms[h].capabilities), None)
                        if holder is None:
                            continue
                    if employing is not None and arm not in employing and holder not in employing:
                        continue
                    streams.append((self._nearest_first(grid, arm, job_end, template.tool), arm, holder))
                    self._advance_stream(heads, streams, len(streams) - 1)
            heapq.heapify(heads)
            while heads:
                _, part_id, arm, k = heapq.heappop(heads)
                holder = streams[k][2]
                if arm in taken or holder in taken:
                    continue  # nothing more for this arm (or its holder) at all
                yield arm, part_id, holder
                self._advance_stream(heads, streams, k, push=True)

    def _nearest_first(self, grid: PointGrid[str], arm: str, job_end: Vec3 | None,
                       tool: str | None) -> Iterator[tuple[float, str]]:
        """The grid's parts the arm reaches, the shortest move first (by id without short_move).

        A move is weighed by what it costs now less what it would cost later: when each of the
        group's jobs ends at one place (a bin) and the arm is elsewhere, every job left after this
        one will start from there, so the part worth taking now is the one that saves most against
        being reached from there (near the arm, far from the bin). From that place itself every
        part costs the same later, and the nearest goes first. Only the WEIGHED_NEAREST parts
        nearest the arm are weighed so (all of them in a device of usual size); the rest follow
        nearest first, so a decision among thousands of parts stays short. Parts whose template
        needs another tool than the arm carries come after those that do not."""
        here = self.pose[arm]
        if self.policy.short_move and job_end is not None and math.dist(here, job_end) > ON_THE_SPOT:
            ordered: Iterable[tuple[float, str]] = self._weighed(grid, here, job_end)
        elif self.policy.short_move:
            ordered = grid.nearest_first(here)
        else:
            ordered = ((0.0, p) for p in sorted(grid))
        change = TOOL_CHANGE_PENALTY if tool is not None and tool != self.tools[arm] else 0.0
        base, reach, point = self.arms[arm].base, self.arms[arm].reach, grid.point
        # _reaches, with the arm's base and reach read once for the whole stream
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
        every key again when the critical path may have changed."""
        changed = self.graph.take_ready_changes() | self.dirty
        self.dirty = set()
        if self.queued_with != self.work.version:
            changed |= set(self.queue.group_of) | set(self.graph.ready)
            self.queued_with = self.work.version
        running = {job.part for job in (*self.running.values(), *self.holding.values())}  # a queued job's too
        ready = self.graph.ready
        for part_id in changed:
            if part_id in ready and part_id not in running:
                self._enqueue(part_id)
            else:
                self.queue.drop(part_id)

    def _enqueue(self, part_id: str) -> None:
        part = self.graph.instance(part_id)
        progress = self.progress.get(part_id)
        if progress is None:
            progress = self.progress[part_id] = _Progress()
        template_name = self.pack.labels[part.label].actions[progress.index]
        target = part.position if progress.attempt == 0 else add(part.position, rotate(
            part.orientation, self.pack.templates[template_name].retry.offset_for(progress.attempt)))
        key = self._part_key(part.label, self.work(part_id))
        self.queue.put(part_id, (key, progress.attempt, template_name, self._job_end(part.label, progress.index)),
                       target)

    def _part_key(self, label: str, work: int) -> tuple[int, ...]:
        """The queue's key of a part of ``label`` that starts a chain of ``work`` parts: the pack's
        keys, then what it unlocks (the longer chain first); made once per (label, work)."""
        key = self.part_keys.get((label, work))
        if key is None:
            key = self.part_keys[(label, work)] = (*self.policy.part_key(label, work), -work)
        return key

    def _job_end(self, label: str, index: int) -> Vec3 | None:
        """Where the job that starts at the label's ``index``-th action leaves the arm, when that is
        a bin (the same for every part of the label); None when it ends at the part."""
        if (label, index) not in self.job_ends:
            names = self.pack.labels[label].actions[index:]
            capability = self.pack.templates[names[0]].capability
            job = (*names[:1], *itertools.takewhile(
                lambda n: self.pack.templates[n].capability == capability and self.pack.templates[n].hold is None,
                names[1:]))
            last = next((step for step in reversed(self.pack.templates[job[-1]].steps)
                         if step.primitive in _MOVES), None)
            bin_name = last.params.get("bin") if last is not None and last.primitive == "place" else None
            self.job_ends[(label, index)] = self.cell.bins.get(bin_name) if bin_name else None
        return self.job_ends[(label, index)]

    def _next_job(self, part_id: str) -> tuple[Action, ...]:
        """The part's next actions that need one capability, resolved once per (step, try)."""
        progress = self.progress[part_id]
        step = (progress.index, progress.attempt)
        cached = self.jobs.get(part_id)
        if cached is None or cached[0] != step:
            chain = self.factory.for_part(self.graph, part_id, progress.attempt, progress.index)
            # one arm, back to back; an action that needs a hold starts a job of its own
            job = chain[:1] + tuple(itertools.takewhile(
                lambda a: a.capability == chain[0].capability and a.hold is None
                and a.tool in (None, chain[0].tool), chain[1:]))
            cached = self.jobs[part_id] = (step, job)
        return cached[1]

    def _reaches(self, arm: str, target: Vec3) -> bool:
        return _travel(self.arms[arm].base, target) <= self.arms[arm].reach

    def _spaces(self, arm: str, actions: Iterable[Action], here: Vec3 | None = None) -> Spaces:
        """Each action's space when ``arm`` runs them back to back from where it is now (or ``here``).
        Kept for the same actions (these very objects) from the same place: an arm that waits is
        offered the same jobs decision after decision."""
        actions, here = tuple(actions), here or self.pose[arm]
        key = (arm, here, tuple(map(id, actions)))
        kept = self.space_memo.get(key)
        if kept is not None and all(map(operator.is_, kept[0], actions)):  # the ids matched: these very actions
            return kept[1]
        tool, spaces = self.arms[arm].tool, []
        for action in actions:
            spaces.append(action_space(action, here, tool, self.cell.margin, self._own_boxes(arm, action)))
            here = end_pose(action, here)
        if len(self.space_memo) >= SPACE_MEMO:
            self.space_memo.clear()
        kept = self.space_memo[key] = (actions, tuple(spaces))
        return kept[1]

    def _hold_pair(self, action: Action) -> tuple[Action, Action]:
        """The holding arm's take-hold and let-go around ``action``, made once for that very action
        (so their spaces are kept too, ``_spaces``)."""
        kept = self.hold_pairs.get(id(action))
        if kept is None or kept[0] is not action:
            if len(self.hold_pairs) >= SPACE_MEMO:
                self.hold_pairs.clear()
            kept = self.hold_pairs[id(action)] = (action, self.factory.hold_pair(action))
        return kept[1]

    def _own_boxes(self, arm: str, action: Action) -> tuple[Box, ...]:
        """The box round ``action``'s own poses on ``arm`` (an action id always resolves alike)."""
        key = (arm, action.id)
        boxes = self.own_boxes.get(key)
        if boxes is None:
            boxes = self.own_boxes[key] = action_boxes((action,), self.arms[arm].tool, self.cell.margin)
        return boxes

    def _busy(self, claims: bool = True) -> list[Box]:
        """The space every arm has reserved (what its running and owed actions sweep), and (with
        ``claims``) the space an arm waits for at the rack and the space the later actions of a
        deferring job will take when due (so no new job takes it first)."""
        queued = {arm: spaces for arm, (_, spaces) in self.queued.items()}
        owed = (self.reserved, self.claimed, self.deferred, queued) if claims else (self.reserved, queued)
        return [box for kept in owed for spaces in kept.values() for space in spaces for box in space]

    def _decide(self, free: list[str], finishing: list[str] | None = None,
                rejections: float = SPACE_REJECTIONS) -> list[_Start]:
        """The best jobs, one per arm, whose workspaces stay clear of every running job.

        First the greedy choice: candidates best first, each arm its best job whose space is clear.
        If that leaves a free arm idle, the decision looks one step further: it tries each of the
        first few candidates that would employ that arm as the first choice, the rest greedy after
        it, and keeps the choice whose parts unlock longer chains of work, then the one that employs
        more arms (a fastener that gates nothing waits while a part that opens the device goes; a
        held screw waits for a screw that opens more).
        """
        busy = self._busy()
        self.finishing = finishing or []
        self.held_back: list[tuple[str, set[str]]] = []
        # (arm, part, holder, actions reserved) -> a taken box its space met, and the idle arms it
        # stood clear of (None: its own box met the taken one, before they were looked at)
        self.turned_down: dict[tuple[str, str, str | None, int], tuple[Box, frozenset[str] | None]] = {}
        planned = self._planned_first(free)
        self.awaited = self._awaited(free)  # the same for every try of this decision
        best = self._assign(free, busy, planned, rejections)
        if planned is not None and not any((s.arm, s.part) == planned[:2] for s in best):
            self.held_back, planned = [], None  # the planned job's space is taken: decide as if unplanned
            best = self._assign(free, busy, None, rejections)
        held_back = self.held_back
        idle = set(free) - {a for start in best for a in (start.arm, start.holder) if a}
        if idle and planned is None and len(self.queue.group_of) <= LOOKAHEAD_MAX_READY:
            value = self._value(best)
            for candidate in itertools.islice(self._candidates(free, set(), employing=idle, finishing=self.finishing),
                                              LOOKAHEAD_CANDIDATES):
                other = self._assign(free, busy, candidate, rejections)
                if self._value(other) > value:
                    best, value = other, self._value(other)
        best = self._give_way(best, held_back)
        employed = {a for start in best for a in (start.arm, start.holder) if a}
        return best + self._retreats(free, best, {a for a in free if a not in employed})

    def _planned_first(self, free: list[str]) -> tuple[str, str, str | None] | None:
        """Of the first PLANNED_CANDIDATES candidates, the one the planned order ranks first."""
        if not self.order:
            return None
        ranked = ((self.order.get(candidate[:2]), candidate) for candidate in itertools.islice(
            self._candidates(free, set(), finishing=self.finishing), PLANNED_CANDIDATES))
        return min(((rank, candidate) for rank, candidate in ranked if rank is not None),
                   key=operator.itemgetter(0), default=(None, None))[1]

    def _give_way(self, decided: list[_Start], held_back: list[tuple[str, set[str]]]) -> list[_Start]:
        """An arm standing where a better job (by the pack's keys) of another arm would go, on a part
        that lies on the part of its own job, gives way: it goes home instead (left idle), and does
        not lift a part with another still on it (a screw on the case, though no rule of the pack
        says so)."""
        loiterers = set()
        for waiting, blockers in held_back:
            on = self.graph.instance(waiting).xy
            for start in decided:
                if start.arm in blockers and start.holder is None and start.part is not None \
                        and self._level(start.part) > self._level(waiting) \
                        and self.graph.instance(start.part).footprint.distance_outside(on) == 0.0:
                    loiterers.add(start.arm)
        return [start for start in decided if start.arm not in loiterers]

    def _level(self, part_id: str) -> Level:
        group = self.queue.group_of.get(part_id)
        return (group[0], group[1]) if group is not None else ((math.inf,), 0)  # type: ignore[return-value]

    def _standing(self) -> dict[str, Box]:
        """Where each arm that runs no action and holds nothing stands: its tool's space at its pose
        (an idle arm, or one waiting at the rack). No other arm's job may sweep through it."""
        return {a: standing_box(self.pose[a], self.arms[a].tool, self.cell.margin) for a in self.arms
                if a not in self.in_flight and a not in self.holding}

    def _retreats(self, free: list[str], decided: list[_Start], idle: set[str]) -> list[_Start]:
        """The free arms of ``idle`` that this decision gives nothing go home (unless they are
        there), where their move home is clear of every reserved space (the space a job waiting at
        the rack claims aside: that job waits for this arm to leave it, so it may cross it) and of
        where the other arms stand: out of the other arm's way, and nearer their next job than a bin
        at the edge of the cell."""
        self.in_the_way = set()
        moving = {a for start in decided for a in (start.arm, start.holder) if a}
        taken = [*self._busy(claims=False), *(box for start in decided for box in start.boxes)]
        later = self._deferred_space(decided, "")
        retreats = []
        for arm in sorted(idle):
            if arm not in free or arm in moving or math.dist(self.pose[arm], self.arms[arm].home) <= AT_HOME:
                continue
            self.retreats += 1
            retreat = self.factory.retreat(self.arms[arm], self.retreats)
            spaces = self._spaces(arm, (retreat,))
            boxes = [box for space in spaces for box in space]
            if not any_overlap(boxes, taken) and not self._home_crosses(arm, boxes, moving) \
                    and not any_overlap(self._stops(arm, (retreat,)), later):
                retreats.append(_Start(arm, None, (retreat,), None, spaces))
                taken.extend(boxes)
        return retreats

    def _home_crosses(self, arm: str, boxes: list[Box], apart: Iterable[str]) -> set[str]:
        """The arms standing still (but ``apart``) that ``arm``'s straight move home, whose space is
        ``boxes``, would pass too close to: where their boxes meet, the tools themselves are tested
        (``move_passes``), so two idle arms whose boxes each meet the other's move home do not both
        wait for ever when one of them can pass."""
        here, home, tool, margin = self.pose[arm], self.arms[arm].home, self.arms[arm].tool, self.cell.margin
        return {other for other, box in self._standing().items()
                if other != arm and other not in apart and box_overlaps(box, boxes)
                and not move_passes(here, home, tool, self.pose[other], self.arms[other].tool, margin)}

    def _value(self, decided: list[_Start]) -> tuple[int, int]:
        """How good a decision is: the chains of work its parts unlock, then the arms it employs. A
        job that keeps both arms on one part (a hold) is worth no more than a job of one arm that
        opens more of the device: holding first would leave that work, and the other arm, waiting."""
        arms = sum(1 + (start.holder is not None) for start in decided)
        return sum(self.work(start.part) for start in decided if start.part is not None), arms

    def _assign(self, free: list[str], busy: list[Box], first: tuple[str, str, str | None] | None,
                rejections: float = SPACE_REJECTIONS) -> list[_Start]:
        """Greedy: ``first`` (if its space is clear), then for every arm left its best clear job.
        An arm whose best SPACE_REJECTIONS candidates all lie in taken space waits for the next
        decision (an arm comes free or the space does), so a decision stays short at any size."""
        taken_arms: set[str] = set()  # arms with a job, or that wait
        taken_parts: set[str] = set()
        decided: list[_Start] = []
        rejected: dict[str, int] = {}
        busy = list(busy)
        standing, in_the_way = self._standing(), set[str]()
        awaited = self.awaited
        candidates = self._candidates(free, taken_arms, finishing=self.finishing)
        for arm, part_id, holder in itertools.chain([first] if first else [], candidates):
            if len(taken_arms) >= len(free):
                break  # every free arm has its job, or waits
            if part_id in taken_parts or arm in taken_arms or holder in taken_arms:
                continue
            job = self._next_job(part_id)
            if awaited is not None and self.order.get((arm, part_id), math.inf) > awaited[0] \
                    and any_overlap([box for action in job for box in self._own_boxes(arm, action)], awaited[1]):
                continue  # the plan has a busy arm's job go first here
            if arm in self.finishing and (holder is None or job[0].tool not in (None, self.tools[arm])):
                continue  # an arm still at work is given a held job only, with its tool on
            if job[0].tool is not None and job[0].tool != self.tools[arm]:
                change = self.factory.tool_change(job[0], job[0].tool)
                # the change and the work it is for go together, so the arm does not change back; a
                # held operation's change is a job of its own (the hold wraps the operation alone)
                job, holder = ((change,), None) if holder is not None else ((change, *job), None)
            before = set(in_the_way)
            start = self._clear_start(arm, part_id, job, holder, busy, len(job), standing, in_the_way, decided)
            if start is None and in_the_way - before:
                self.held_back.append((part_id, in_the_way - before))
            if start is None and job[0].role is Role.TOOL_CHANGE and len(job) > 1 and not rejected.get(arm):
                start = self._clear_start(arm, part_id, job, holder, busy, 1,  # the rest waits at the rack
                                          standing, in_the_way, decided)
            if start is None and holder is None:
                start = self._overtaking(arm, part_id, job, busy, standing, decided)
            if start is None:  # another arm works (or stands) in that space now
                rejected[arm] = rejected.get(arm, 0) + 1
                if rejected[arm] >= rejections:
                    taken_arms.add(arm)
                continue
            boxes = start.boxes
            decided.append(start)
            busy.extend(boxes)
            taken_arms.update(a for a in (arm, holder) if a)
            taken_parts.add(part_id)
            for moved in (arm, holder):
                standing.pop(moved or "", None)  # it leaves where it stands: its move is in its space
        return decided

    def _awaited(self, free: list[str]) -> tuple[int, list[Box]] | None:
        """The planned job ranked first among the ready jobs of arms at work now, its rank and the
        boxes round its own poses: a free arm leaves that space to it rather than start a job the
        plan ranks later there (the plan has the other arm go first, the free arm waits)."""
        if not self.order:
            return None
        busy = [arm for arm in self.arms if arm not in free]
        ranked = [(rank, arm, part_id) for part_id in self.queue.group_of for arm in busy
                  if (rank := self.order.get((arm, part_id))) is not None]
        if not ranked:
            return None
        rank, arm, part_id = min(ranked)
        return rank, [box for action in self._next_job(part_id) for box in self._own_boxes(arm, action)]

    def _clear_start(self, arm: str, part_id: str, job: tuple[Action, ...], holder: str | None,
                     busy: list[Box], reserve: int, standing: Mapping[str, Box],
                     in_the_way: set[str], decided: Sequence[_Start]) -> _Start | None:
        """The job as a start reserving the space of its first ``reserve`` actions (and its holder's),
        if that space is clear of ``busy`` and of where the other arms stand; else None (an arm
        standing in a space otherwise clear is added to ``in_the_way``). A job of one arm with no
        hold defers its later actions (``_deferral``): only its first action's space must be clear."""
        key, stands = (arm, part_id, holder, reserve), {a for a in standing if a not in (arm, holder)}
        if self._still_turned_down(key, busy, stands):
            return None
        here, others = None, busy
        if arm in self.finishing:  # its job starts where its last action ends; its own space is no bar
            here = end_pose(self.in_flight[arm], self.pose[arm])
            mine = {id(box) for space in self.reserved.get(arm, ()) for box in space}
            others = [box for box in busy if id(box) not in mine]
        deferring = self._may_defer(job, holder, reserve, here, decided)
        checked = 1 if deferring else reserve
        own = [box for action in job[:checked] for box in self._own_boxes(arm, action)]
        met = first_overlap(own, others)
        if met is not None:
            self.turned_down[key] = (met, None)
            return None
        blocking = {a for a in stands if box_overlaps(standing[a], own)}
        if blocking:  # an idle arm stands right where the job works: no need to work out its moves
            in_the_way |= blocking
            return None
        spaces = self._spaces(arm, job[:reserve], here)
        moves = [box for space in spaces[:checked] for box in space]
        met = first_overlap(moves, others)
        hold_spaces: Spaces = ()
        holds: list[Box] = []
        if met is None and holder:  # the holder's space matters only once the operating arm's is clear
            hold_spaces = self._spaces(holder, self._hold_pair(job[0]))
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
            return _Start(arm, part_id, job, holder, spaces, defers=True)
        if deferring:  # it may not defer: all of its space is reserved now, as for any other job
            rest = [box for space in spaces[1:] for box in space]
            blocking = {a for a in stands if box_overlaps(standing[a], rest)}
            in_the_way |= blocking
            if blocking or any_overlap(rest, others):
                return None
        return _Start(arm, part_id, job, holder, spaces, hold_spaces, queued=here is not None)

    def _may_defer(self, job: tuple[Action, ...], holder: str | None, reserve: int, here: Vec3 | None,
                   decided: Sequence[_Start] = ()) -> bool:
        """Whether a job could reserve its later actions' space only when each is due: a job of one
        arm (no hold, here or elsewhere in the cell, no job queued behind a hold) of several actions
        on its part, none of them a tool change, decided for an arm that is free while no other arm
        changes tools, or is decided to (an arm waiting at the rack could wait for it in turn)."""
        under_way = (*(j.actions for j in self.running.values()), *(d.actions for d in decided))
        return (holder is None and here is None and reserve == len(job) > 1 and not self.holding
                and not self.queued and not self.claimed and all(action.role is Role.OPERATE for action in job)
                and not any(actions[0].role is Role.TOOL_CHANGE for actions in under_way))

    def _stops(self, arm: str, actions: Iterable[Action], here: Vec3 | None = None) -> list[Box]:
        """Where ``arm`` may stand still after each of ``actions`` (run from ``here``, else from where
        it is): its tool's box at each action's end, the last where it waits idle after them."""
        here, tool, stops = here or self.pose[arm], self.arms[arm].tool, []
        for action in actions:
            here = end_pose(action, here)
            stops.append(standing_box(here, tool, self.cell.margin))
        return stops

    def _deferred_space(self, decided: Sequence[_Start], but: str, passed: Iterable[str] = ()) -> list[Box]:
        """The later actions' space of the deferring jobs of every arm but ``but`` (running, or
        decided before in this decision): they were decided first, so they go first (the running
        ones of ``passed`` aside: the job in question goes ahead of them, ``_overtaking``)."""
        passed = set(passed)
        owed = [*((a, spaces) for a, spaces in self.deferred.items() if a not in passed),
                *((start.arm, start.spaces[1:]) for start in decided if start.defers)]
        return [box for a, spaces in owed if a != but for space in spaces for box in space]

    def _stops_in_the_way(self, arm: str, job: tuple[Action, ...], holder: str | None,
                          decided: Sequence[_Start], here: Vec3 | None = None, passed: Iterable[str] = ()) -> bool:
        """Whether the job would leave its arm (or its holder) standing, between its actions, after
        them or where a failed step stops it, where a deferring job decided before it has yet to go:
        that job would wait for an arm that waits for it, or for an idle arm that has nowhere else
        to be."""
        later = self._deferred_space(decided, arm, passed)
        if not later:
            return False
        stops = [*self._stops(arm, job, here), *self._failure_stops(arm, job)]
        if holder is not None:
            pair = self._hold_pair(job[0])
            stops += [*self._stops(holder, pair), *self._failure_stops(holder, pair)]
        return any_overlap(stops, later)

    def _overtaking(self, arm: str, part_id: str, job: tuple[Action, ...], busy: list[Box],
                    standing: Mapping[str, Box], decided: Sequence[_Start]) -> _Start | None:
        """The job as a start that goes ahead of deferring jobs whose arms are still on their
        current action: it reserves all its space now, clear of everything but their later
        actions' space, and their next action waits for it (``_take_turn``). Only where that wait
        ends: every place the job may leave its arm standing in their later space (a step pose,
        where a failure stops it, or its end) has a move home that crosses none of the places
        they may wait at, and home is clear of that space. None where it may not go ahead (a job
        with a tool change, or for an arm still at work, never does)."""
        if not self.deferred or arm in self.finishing or any(action.role is not Role.OPERATE for action in job):
            return None
        ahead = {other: [box for space in later for box in space] for other, later in self.deferred.items()
                 if other != arm and other in self.in_flight}
        if not ahead:
            return None
        theirs = {id(box) for boxes in ahead.values() for box in boxes}
        others = [box for box in busy if id(box) not in theirs]
        spaces = self._spaces(arm, job)
        boxes = [box for space in spaces for box in space]
        passed = [other for other, later in ahead.items() if any_overlap(boxes, later)]
        if not passed or any_overlap(boxes, others) \
                or any(box_overlaps(box, boxes) for a, box in standing.items() if a != arm) \
                or self._stops_in_the_way(arm, job, None, decided, passed=ahead):
            return None  # not in their way at all (nothing to go ahead of), or in another's
        places = _step_poses(job)
        for other in passed:
            waits = self._stops(other, self.running[other].actions[len(self.running[other].outcomes):-1])
            if not self._gets_out(arm, places, ahead[other], waits):
                return None
        return _Start(arm, part_id, job, None, spaces)

    def _failure_stops(self, arm: str, actions: Iterable[Action]) -> list[Box]:
        """Where a failure may leave ``arm`` standing: its tool's box at every step pose of
        ``actions`` (a step that fails stops the tool where it took it)."""
        tool = self.arms[arm].tool
        return [standing_box(pose, tool, self.cell.margin) for pose in _step_poses(actions)]

    def _deferral(self, arm: str, job: tuple[Action, ...], spaces: Spaces, decided: Sequence[_Start]) -> bool:
        """Whether the job may defer its later actions' space (taken when each is due, the arm
        waiting where the action before left it while another arm has it): only if every other arm
        that may stand idle in that space (where its job ends, where a failed step of it would stop
        it, or where it is now) can get out of it, by a move home that crosses none of the places
        this job may wait at and ends clear of its space. Else it could wait there for ever."""
        later = [box for space in spaces[1:] for box in space]
        waits = self._stops(arm, job[:-1])
        return all(self._gets_out(other, places, later, waits)
                   for other, places in self._idle_places(decided).items() if other != arm)

    def _gets_out(self, arm: str, places: Iterable[Vec3], space: list[Box], waits: list[Box]) -> bool:
        """Whether ``arm``, left standing at any of ``places`` inside ``space``, can get out of it:
        its home lies clear of that space, and its move home from each such place crosses none of
        ``waits`` (where an arm that waits for that space may stand)."""
        tool, home, margin = self.arms[arm].tool, self.arms[arm].home, self.cell.margin
        inside = [place for place in places if box_overlaps(standing_box(place, tool, margin), space)]
        if not inside:
            return True
        if box_overlaps(standing_box(home, tool, margin), space):
            return False
        retreat = self.factory.retreat(self.arms[arm], self.retreats + 1)
        return not any(any_overlap([box for kept in self._spaces(arm, (retreat,), place) for box in kept], waits)
                       for place in inside)

    def _idle_places(self, decided: Sequence[_Start]) -> dict[str, list[Vec3]]:
        """Where each arm may stand idle once what it runs, or was decided to run, now is over: where
        that work ends, and every step pose of it (a failed step stops the tool there)."""
        work = [*((arm, job.actions[len(job.outcomes):]) for arm, job in self.running.items()),
                *((start.arm, start.actions) for start in decided)]
        places: dict[str, list[Vec3]] = {}
        for arm, actions in work:
            places.setdefault(arm, []).extend(_step_poses(actions))
        return {arm: places.get(arm) or [pose] for arm, pose in self.pose.items()}

    def _still_turned_down(self, key: tuple[str, str, str | None, int], busy: list[Box], stands: set[str]) -> bool:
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

    def _decide_reorientation(self, free: list[str]) -> list[_Start]:
        """Turn the device once every arm is free, if another side has parts waiting."""
        turn_to = next_side(self.pack, self.side, self.pending)
        if turn_to is None or self.turn_stopped or len(free) < len(self.arms):
            return []
        name = Turn(self.side, turn_to).name
        if self.pack.reorientation(self.side, turn_to) is None:
            self.turn_stopped = (name, f"pack '{self.pack.name}' has no reorientation from '{self.side}' "
                                       f"to '{turn_to}'")
            return []
        (flip,) = self.factory.for_reorientation(self.side, turn_to, centroid(self.visible, self.cell.holder),
                                                 self.turn_attempt)
        arm = min((a for a in free if flip.capability in self.arms[a].capabilities),
                  key=lambda a: _travel(self.pose[a], flip.target), default=None)
        if arm is None:
            self.turn_stopped = (name, f"no arm of cell '{self.cell.name}' has '{flip.capability}'")
            return []
        if flip.tool is not None and flip.tool != self.tools[arm]:
            change = self.factory.tool_change(flip, flip.tool)
            return [_Start(arm, None, (change,), None, self._spaces(arm, (change,)))]
        start = _Start(arm, None, (flip,), None, self._spaces(arm, (flip,)), to_side=turn_to)
        in_the_way = {a for a, box in self._standing().items() if a != arm and box_overlaps(box, start.boxes)}
        retreats = self._retreats(free, [], in_the_way)
        return retreats or [start]  # with an arm in the way, the turn waits for it to be home

    # -- running a job ---------------------------------------------------------------------------
    def _start(self, start: _Start) -> None:
        """Reserve the arms and the space, then start the job's first action (or the grip); a job
        a safety rule forbids now stops the run instead."""
        if self.stopped is not None:
            return
        breach = next((b for b in map(self._safety_breach, start.actions) if b is not None), None)
        if breach is not None:
            self._safety_halt(*breach)
            return
        record = _Job(start.arm, start.part, start.actions, start.to_side)
        if start.part is not None:
            self.queue.drop(start.part)
            self.started.append((start.arm, start.part))
        if start.queued:  # the arm finishes its job first; its space is kept for it meanwhile
            self.queued[start.arm] = (record, list(start.spaces))
        else:
            self.running[start.arm] = record
            self.reserved[start.arm] = list(start.spaces[:1] if start.defers else start.spaces)
        if start.defers:  # the later actions' space is taken when each is due (_take_turn)
            self.deferred[start.arm], self.rank[start.arm] = list(start.spaces[1:]), next(self.ranks)
        if start.holder is None:
            self._launch(start.arm, start.actions[0])
            return
        take, record.let_go = self._hold_pair(start.actions[0])
        record.holder = start.holder
        self.holding[start.holder] = record
        self.reserved[start.holder] = list(start.hold_spaces)
        self._launch(start.holder, take)

    def _launch(self, arm: str, action: Action) -> None:
        self.in_flight[arm] = action
        self.listener.started(arm, action, self.executor.clock())
        try:
            self.executor.start(self.arms[arm], action, self.pose[arm])
        except ExecutorStopped as exc:  # stopped between an outcome and this start: nothing is sent
            self.refused.append(Outcome(action.id, arm, False, 0.0, None, FailureReason.STOPPED, str(exc),
                                        started_at=self.executor.clock()))

    def _safety_breach(self, action: Action) -> tuple[str, str] | None:
        """Why a safety rule forbids ``action`` now: a part it guards would be touched while a part
        that must be gone first is still in the device (on any side); None when none does."""
        if action.part is None or action.role is Role.TOOL_CHANGE:
            return None
        label = self.pack.labels[action.label or ""]
        for rule in self.pack.safety_rules:
            if not rule.after.matches(label):
                continue
            left = sorted(name for name, count in self.present.items()
                          if count - (name == label.name) > 0 and rule.before.matches(self.pack.labels[name]))
            if left:
                count = sum(self.present[n] for n in left)
                shown = ", ".join(f"{self.present[n] - (n == label.name)} {n}" for n in left)
                return rule.name, (f"safety rule '{rule.name}': {action.id} would touch {action.part} "
                                   f"({label.name}) while {shown} {'is' if count == 1 else 'are'} still in the "
                                   f"device; the run stops rather than wait")
        return None

    def _safety_halt(self, rule: str, why: str) -> None:
        """Stop every arm and start nothing more: a safety rule does not wait, it stops the run."""
        self.safety_stop = self.stopped = why
        self.blocked[f"safety:{rule}"] = why
        self.executor.stop_all(why)

    def _take(self, outcome: Outcome) -> bool:
        """Record an outcome and start what follows in its job; True when an arm came free."""
        arm = outcome.arm
        action = self.in_flight.pop(arm)
        self.moves.append((action, self.pose[arm]))
        self.pose[arm] = outcome.end_pose or self.pose[arm]
        self.intervals.append(Interval.ran(action, outcome, outcome.started_at, outcome.finished_at))
        self.listener.finished(action, outcome)
        if outcome.reason is FailureReason.STOPPED and self.stopped is None:
            self.stopped = outcome.detail or "the executor stopped every arm"
        if outcome.success:
            self._mount(arm, action)
        owed = self.reserved.get(arm)
        if owed:
            owed.pop(0)  # that action is over: the space it swept is free again
        if action.role is Role.LET_GO:
            held = self.holding.pop(arm)
            del self.reserved[arm]
            if held.part is not None:
                self.dirty.add(held.part)  # no longer worked on: back in the queue if still ready
            return True
        if action.role is Role.TRANSIT:
            return self._arrived(arm, outcome)
        if action.role is Role.RETREAT:
            if self.running[arm].holder is not None:  # it got clear of a held part after a failure
                self._cleared(arm, outcome)
                return True
            if arm in self.making_way:
                return self._made_way(arm, outcome)
            del self.running[arm]
            self.reserved.pop(arm, None)
            self._start_queued(arm)
            return True
        if action.role is Role.TAKE_HOLD:
            job = self.holding[arm]
            if outcome.success and self.stopped is None:
                job.held_since = outcome.finished_at
                if self.running.get(job.arm) is job:  # else its arm is finishing a job: it starts then
                    self._launch(job.arm, job.actions[0])
                return self._space_freed()
            job.outcomes.append((action, outcome))
            self._let_go(job)
            if self.running.get(job.arm) is job:
                self._finish(job.arm)
            else:
                del self.queued[job.arm]
                self._close(job)
            return True
        job = self.running[arm]
        job.outcomes.append((action, outcome))
        more = outcome.success and len(job.outcomes) < len(job.actions) and self.stopped is None
        if job.holder is not None and not job.let_go_sent and not outcome.success \
                and outcome.reason is not FailureReason.STOPPED and self.stopped is None:
            return self._get_clear(arm)  # it stopped beside the holding arm: home first, then the holder lets go
        if job.holder is not None and not job.let_go_sent and (len(job.outcomes) > 1 or not more
                                                              or self._lets_go_apart(job)):
            self._let_go(job)  # the operating arm has moved off the part (or stops here): let go
        if more:
            if owed and action.role is Role.TOOL_CHANGE:  # its space was kept: the move onto the rest goes alone
                rest = job.actions[len(job.outcomes):]
                self.reserved[arm] = list(self._spaces(arm, (self.factory.transit(rest[0]), *rest)))
                self._launch(arm, self.factory.transit(rest[0]))
            elif owed:
                self._launch(arm, job.actions[len(job.outcomes)])
            elif arm in self.deferred:
                self._take_turn(arm)
            else:  # after a tool change: the rest of the job reserves its space now
                self._go_on(arm)
            return self._space_freed()
        self._finish(arm)
        return True

    def _made_way(self, arm: str, outcome: Outcome) -> bool:
        """A waiting arm's move home (``_make_way``) ended: its job waits there for its next action's
        space again. A move that failed leaves it, part in hand, somewhere on its way: the run stops
        there and the part is blocked with why. True: the other arms may go on."""
        self.making_way.discard(arm)
        self.reserved[arm] = []
        if outcome.success or self.stopped is not None:
            self.waiting.add(arm)
            return True
        job = self.running[arm]
        why = (f"{arm} could not go home with {job.part} to make way "
               f"({outcome.reason.value}: {outcome.detail}); the run stops")  # type: ignore[union-attr]
        self.stopped = why
        self.executor.stop_all(why)
        self._finish(arm)
        self.blocked[job.part or job.actions[0].id] = why
        if job.part is not None:
            self.graph.mark_blocked(job.part, why)
        return True

    def _go_on(self, arm: str) -> None:
        """After a tool change, the rest of the arm's job reserves its space (from the rack) and
        starts, or, where another arm's reservation overlaps it, the arm waits at the rack with that
        space claimed until it is clear. The move from the rack onto the rest goes alone (a
        transit), so its space is given back once the arm is there. A deferring job of another arm
        goes first: the rest neither crosses its later actions' space nor leaves the arm standing
        in it."""
        job = self.running[arm]
        rest = job.actions[len(job.outcomes):]
        transit = self.factory.transit(rest[0])
        spaces = self._spaces(arm, (transit, *rest))
        others = [box for other, owed in self.reserved.items() if other != arm for space in owed for box in space]
        later = self._deferred_space((), arm)
        boxes = [box for space in spaces for box in space]
        in_the_way = {a for a, box in self._standing().items() if a != arm and box_overlaps(box, boxes)}
        if in_the_way or any_overlap(boxes, [*others, *later]) or any_overlap(self._stops(arm, rest), later):
            self.claimed[arm] = list(spaces)
            self.in_the_way |= in_the_way
            return
        self.claimed.pop(arm, None)
        self.reserved[arm] = list(spaces)
        self._launch(arm, transit)

    def _take_turn(self, arm: str) -> None:
        """The next action of a deferring job, now due, reserves its space and starts, if that space
        (its move from where the arm is included) is clear of every other arm's reserved space, of
        the later actions of deferring jobs decided before it, and of where other arms stand; else
        the arm waits where it is (other jobs keep clear of its tool there) and an idle arm in the
        way goes home."""
        job = self.running[arm]
        action = job.actions[len(job.outcomes)]
        space = self._spaces(arm, (action,))[0]
        rank = self.rank[arm]
        owed = [*(spaces for other, spaces in self.reserved.items() if other != arm),
                *(spaces for other, (_, spaces) in self.queued.items() if other != arm),
                *(spaces for other, spaces in self.deferred.items() if other != arm and self.rank[other] < rank)]
        in_the_way = {a for a, box in self._standing().items() if a != arm and box_overlaps(box, space)}
        if in_the_way or any_overlap(space, [box for spaces in owed for kept in spaces for box in kept]):
            self.waiting.add(arm)
            self.in_the_way |= in_the_way
            return
        self.waiting.discard(arm)
        later = self.deferred[arm]
        later.pop(0)
        if not later:
            del self.deferred[arm], self.rank[arm]
        self.reserved[arm] = [space]
        self._launch(arm, action)

    def _arrived(self, arm: str, outcome: Outcome) -> bool:
        """A transit ended: the job's next action starts where it left the arm (its space is
        reserved already); a transit stopped, or stopped on its way, ends the job there (its part
        back in the queue, or blocked by the stop). True when the arm came free."""
        job = self.running[arm]
        if outcome.success and self.stopped is None:
            self._launch(arm, job.actions[len(job.outcomes)])
            return self._space_freed()
        self._finish(arm)
        if outcome.reason is FailureReason.STOPPED and job.part is not None:
            self.blocked[job.part] = f"{TRANSIT} stopped: {outcome.detail}"
            self.graph.mark_blocked(job.part, self.blocked[job.part])
        return True

    def _go_on_waiting(self) -> bool:
        """Start the jobs waiting at the rack and the next actions of deferring jobs, where their
        space is clear now (none once the executor has stopped: those jobs end there), and the moves
        home of arms waiting to get clear of a held part; True when a job ended or an idle arm
        stands in the way."""
        ended = False
        for arm in sorted(self.clearing):
            ended = self._get_clear(arm) or ended
        for arm in sorted(self.waiting, key=self.rank.__getitem__):
            if self.stopped is not None:  # the job ends where it waits
                self._finish(arm)
                ended = True
            else:
                self._take_turn(arm)
        for arm in list(self.claimed):
            if self.stopped is not None:
                del self.claimed[arm]
                self._finish(arm)
                ended = True
            else:
                self._go_on(arm)
        return ended or bool(self.in_the_way)

    def _mount(self, arm: str, action: Action) -> None:
        """What the arm carries after a successful tool change (inserted, or a step of a template)."""
        for step in action.steps:
            if step.tool is not None:
                self.tools[arm] = step.tool

    def _get_clear(self, arm: str) -> bool:
        """After an action of a held job failed, its arm goes home before the holding arm lets go:
        its tool stands wherever the failure left it (beside the hold: a bit lifted off a screw
        head), where the let-go would sweep past it. The move home goes once it is clear of every
        other arm's reserved space and of where idle arms stand (the holder aside: the move leaves
        the part they share); until then the arm waits there and the holder holds. An arm home
        already, or a run the executor has stopped, lets go now and the job ends (True)."""
        job = self.running[arm]
        if self.stopped is not None or math.dist(self.pose[arm], self.arms[arm].home) <= AT_HOME:
            self.clearing.discard(arm)
            self._let_go(job)
            self._finish(arm)
            return True
        retreat = self.factory.retreat(self.arms[arm], self.retreats + 1, job.part)
        spaces = self._spaces(arm, (retreat,))
        mine, apart = [box for space in spaces for box in space], {arm, job.holder or arm}
        owed = [*self.reserved.items(), *((other, kept) for other, (_, kept) in self.queued.items())]
        others = [box for other, kept in owed if other not in apart for space in kept for box in space]
        in_the_way = self._home_crosses(arm, mine, apart)
        if in_the_way or any_overlap(mine, others):
            self.clearing.add(arm)
            self.in_the_way |= in_the_way
            self.reserved[arm] = []  # it stands where it stopped (the other arms' decisions see that)
            return False
        self.clearing.discard(arm)
        self.retreats += 1
        self.reserved[arm] = list(spaces)
        self._launch(arm, retreat)
        return False

    def _cleared(self, arm: str, outcome: Outcome) -> None:
        """The move home after a failed held action ended: the holder lets go and the job ends. A
        move home that failed leaves the arm somewhere on its way, where letting go may not be
        safe: the run stops there, the holder keeps its hold, the part is blocked with why."""
        job = self.running[arm]
        why = f"{RETREAT} stopped: {outcome.detail}"
        if not outcome.success and self.stopped is None:
            why = (f"{arm} could not get clear of {job.part} after {job.outcomes[-1][0].id} failed "
                   f"({outcome.reason.value}: {outcome.detail}); the holding arm keeps its hold")  # type: ignore[union-attr]
            self.stopped = why
            self.executor.stop_all(why)
        self._let_go(job)
        self._finish(arm)
        if not outcome.success:
            self.blocked[job.part or job.actions[0].id] = why
            if job.part is not None:
                self.graph.mark_blocked(job.part, why)

    def _space_freed(self) -> bool:
        """An action ended inside a job and gave back its space: worth a decision if an arm is free."""
        return bool(self._free_arms())

    def _lets_go_apart(self, job: _Job) -> bool:
        """Whether the holder may let go as the held operation ends, while the operating arm goes
        on with the job (the screw carried to its bin): the let-go's space is clear of what that
        arm still has reserved."""
        rest, hold = self.reserved.get(job.arm, []), self.reserved.get(job.holder or "", [])
        return bool(rest and hold) and not any_overlap([box for space in hold for box in space],
                                                       [box for space in rest for box in space])

    def _let_go(self, job: _Job) -> None:
        """Record the holding interval (if the hold was taken), then let go."""
        holder, let_go = job.holder, job.let_go
        assert holder is not None and let_go is not None  # only a held job lets go
        job.let_go_sent = True
        if job.held_since is not None and self.now > job.held_since:
            self.intervals.append(Interval.holding(holder, job.actions[0], job.held_since, self.now))
            self.moves.append(None)
            self.listener.held(self.intervals[-1])
        if self.stopped is None:
            self._launch(holder, let_go)
        else:
            del self.holding[holder]
            self.reserved.pop(holder, None)

    def _finish(self, arm: str) -> None:
        job = self.running.pop(arm)
        self.reserved.pop(arm, None)  # what the job still owed is not run
        self.deferred.pop(arm, None)
        self.rank.pop(arm, None)
        self.waiting.discard(arm)
        self._close(job)
        self._start_queued(arm)

    def _start_queued(self, arm: str) -> None:
        """The held job decided while the arm finished a job (or its move home): on now, once the
        hold is taken."""
        if arm in self.queued:
            queued, spaces = self.queued.pop(arm)
            self.running[arm], self.reserved[arm] = queued, spaces
            if queued.held_since is not None and self.stopped is None:
                self._launch(arm, queued.actions[0])

    def _close(self, job: _Job) -> None:
        """What a job that ended leaves: its part's progress, a failure's retry or block, a re-scan."""
        if job.part is not None:
            self.dirty.add(job.part)
        for _, outcome in job.outcomes:
            self._observe(outcome.observations)
        action, outcome = job.outcomes[-1]
        if self.scanner is not None and not outcome.success and outcome.reason is not FailureReason.STOPPED \
                and job.part is not None:
            self._rescan(job.part)  # a failure: look again before deciding what it means
        if outcome.reason is FailureReason.STOPPED:
            self.blocked[job.part or action.id] = f"{action.template} stopped: {outcome.detail}"
            if job.part is not None:
                self.graph.mark_blocked(job.part, self.blocked[job.part])
        elif action.role is Role.TOOL_CHANGE:
            if not outcome.success:
                self._tool_change_failed(job.part, action, outcome)
        elif job.part is None:
            self._finish_reorientation(job, action, outcome)
        elif outcome.success:
            self._advance(job.part, job.operations_done)
        elif action.role is Role.TAKE_HOLD:
            self._hold_failed(job.part, job.actions[0], outcome)
        else:
            self._failed(job.part, action, outcome, succeeded=job.operations_done)
        if self.scanner is not None and outcome.success and self.stopped is None and not self._ready_left():
            self._rescan()  # out of ready work: what is there to see now?

    def _ready_left(self) -> bool:
        working = {job.part for job in (*self.running.values(), *self.holding.values())}
        return any(p not in working for p in self.graph.ready)

    def _rescan(self, failed: str | None = None) -> None:
        """Scan the side that is up and reconcile: new parts enter the graph, a part reported done
        but still seen is re-opened, an untouched part that moved is replaced at its new pose, an
        untouched part no longer seen leaves. Parts an arm works on now are left alone; ``failed``, the
        part whose failure the scan is for, does not leave unseen (its failure is decided on next).
        A scan the executor's stop cut short (or found stopped) is no view of the device: nothing is
        reconciled from it, and the run stops."""
        assert self.scanner is not None
        at = self.executor.clock()
        view = {p.id: p for p in self.scanner.scan(self.side)}
        self.scans += 1
        if self.executor.stopped:
            self.stopped = self.stopped or f"stopped during a scan: {self.executor.stop_reason}"
            return
        working = {job.part for job in (*self.running.values(), *self.holding.values())}
        done = set(self.removed)
        fresh: list[PartInstance] = []
        for part in view.values():
            if part.id in working:
                continue
            if part.id in self.graph:
                if self._untouched(part.id) and math.dist(part.position, self.graph.instance(part.id).position) > MOVED:
                    self.graph.remove([part.id])  # it moved (a slip): replaced where it is now
                    self.graph.add([part])
                    self.jobs.pop(part.id, None)
                    self.dirty.add(part.id)
                continue
            if part.id in done:
                why = "still in the device after its removal was reported"
                self.removed.remove(part.id)
                self.progress.pop(part.id, None)
                self.reopened.append((part.id, why))
                self.listener.reopened(part.id, why, at)
            fresh.append(part)
        for part_id in [p for p in self.graph.ready
                        if p not in view and p not in working and p != failed and self._untouched(p)]:
            self.present[self.graph.instance(part_id).label] -= 1
            self.graph.remove([part_id])
            self.progress.pop(part_id, None)
            self.vanished.append(part_id)
            self.listener.vanished(part_id, at)
        if fresh:
            first = [p for p in fresh if p.id not in self.seen]
            self.seen.update((p.id, p) for p in fresh)
            self.visible.extend(fresh)
            self._observe(fresh)
            if first:
                self.listener.seen(first, at)

    def _untouched(self, part_id: str) -> bool:
        """No action of the part's chain has succeeded yet (it still lies where the scan sees it)."""
        return self.progress.get(part_id, _Progress()).index == 0

    def _recover(self, part_id: str, reason: str) -> bool:
        """A failure that a re-scan explains, tried again without counting as a try: the part now
        waits for a part found since it started (a fastener that still holds it), or it slipped
        from the cup and is picked again, once, at the pose the re-scan gives."""
        if self.scanner is None or not self.recovery or self.recovered[part_id] >= MAX_RECOVERIES:
            return False
        waits = [e.source for e in self.graph.predecessors(part_id)]
        if waits:
            how = f"{reason}: re-scan found {', '.join(waits)} still in the way; {part_id} waits and is tried again"
        elif reason in REPICK_ON and not self.repicked[part_id]:
            self.repicked[part_id] += 1  # once: the policy's offsets are for a pick that missed
            how = f"{reason}: re-scan; {part_id} is picked again where it is seen now"
        else:
            return False
        self.recovered[part_id] += 1
        self.recoveries.append((part_id, how))
        self.listener.recovered(part_id, how, self.executor.clock())
        self.graph.mark_failed(part_id, reason)
        return True

    def _tool_change_failed(self, part_id: str | None, action: Action, outcome: Outcome) -> None:
        """A tool change that fails blocks what it was for (a part, or the turn of the device)."""
        why = f"{action.id} failed: {outcome.reason.value}"  # type: ignore[union-attr]
        if part_id is None:
            self.turn_stopped = (Turn(self.side, next_side(self.pack, self.side, self.pending) or self.side).name, why)
            return
        self.blocked[part_id] = why
        self.graph.mark_blocked(part_id, why)

    def _observe(self, parts: Iterable[PartInstance]) -> None:
        """Parts seen for the first time: into the graph if their side is up, else held back."""
        parts = list(parts)
        self.present.update(p.label for p in parts)
        for side, seen in split_by_side(self.pack, parts).items():
            if side == self.side:
                self.graph.add(seen)
            else:
                self.pending.setdefault(side, []).extend(seen)

    def _advance(self, part_id: str, done: int) -> None:
        progress = self.progress[part_id]
        progress.index += done
        progress.attempt = 0
        label = self.graph.instance(part_id).label
        if progress.index >= len(self.pack.labels[label].actions):
            self.present[label] -= 1
            self.graph.remove([part_id])
            self.removed.append(part_id)
            del self.progress[part_id]
            self.jobs.pop(part_id, None)
            self.listener.removed(part_id, self.executor.clock())

    def _failed(self, part_id: str, action: Action, outcome: Outcome, succeeded: int) -> None:
        """Re-queue with the next pose offset while tries remain; else block the part."""
        progress = self.progress[part_id]
        progress.index += succeeded
        reason = outcome.reason.value  # type: ignore[union-attr]
        if self._recover(part_id, reason):
            return
        if self.recovery and action.retry.may_retry(reason, action.attempt):
            progress.attempt = action.attempt + 1
            self.graph.mark_failed(part_id, reason)
            return
        why = action.retry.gave_up(action.template, reason, action.attempt)
        self.blocked[part_id] = why
        self.graph.mark_blocked(part_id, why)

    def _hold_failed(self, part_id: str, held: Action, outcome: Outcome) -> None:
        """The other arm could not take hold: try again (same pose) as often as the operation may."""
        count = self.hold_failures[part_id] = self.hold_failures.get(part_id, 0) + 1
        reason = outcome.reason.value  # type: ignore[union-attr]
        if self.recovery and held.retry.has_try_after(count - 1):  # a grip is retried at the same pose, for any reason
            self.graph.mark_failed(part_id, f"hold: {reason}")
            return
        why = f"hold for {held.template} failed: {reason}, {count} time{'s' * (count != 1)}"
        self.blocked[part_id] = why
        self.graph.mark_blocked(part_id, why)

    def _finish_reorientation(self, job: _Job, action: Action, outcome: Outcome) -> None:
        if not outcome.success:
            reason = outcome.reason.value  # type: ignore[union-attr]
            if self.recovery and action.retry.may_retry(reason, action.attempt):
                self.turn_attempt = action.attempt + 1
            else:
                self.turn_stopped = (action.turn.name,  # type: ignore[union-attr]
                                     action.retry.gave_up(action.template, reason, action.attempt))
            return
        self.side, self.turn_attempt = job.to_side, 0  # type: ignore[assignment]
        self.visible = self.pending.pop(self.side, [])
        self.graph.add(self.visible)
        self.listener.turned(self.side, self.executor.clock())
        if self.scanner is not None:
            self._rescan()

    # -- the end ---------------------------------------------------------------------------------
    def _why_waiting(self, part: PartInstance) -> str:
        why = self.graph.why_not_ready(part.id)
        if why:
            return why
        progress = self.progress.get(part.id, _Progress())
        capability = self.pack.templates[self.pack.labels[part.label].actions[progress.index]].capability
        if not any(self._reaches(a.name, part.position) for a in self.cell.arms_with(capability)):
            return f"out of reach of every arm with '{capability}'"
        return "never started"

    def _result(self) -> RunResult:
        waiting: dict[str, str] = {}
        for part in sorted(self.graph.instances(), key=lambda p: p.id):
            if part.id not in self.blocked:
                waiting[part.id] = self._why_waiting(part)
        blocked = dict(self.blocked)
        if self.turn_stopped:
            blocked[self.turn_stopped[0]] = self.turn_stopped[1]
        why_not_turned = ", ".join(sorted(blocked)) or f"parts left on side '{self.side}'"
        for side, parts in self.pending.items():
            for part in parts:
                waiting[part.id] = f"on side '{side}'; the device was not turned over ({why_not_turned})"
            if not parts:  # a perceived run: what that side holds is seen only once it is up
                waiting[f"side:{side}"] = f"side '{side}' was never turned up ({why_not_turned})"
        return RunResult(tuple(self.intervals), tuple(self.removed), blocked, waiting,
                         tuple(self.graph.edge_record()), tuple(self.decisions), self.executor.simulated,
                         self.safety_stop, tuple(self.moves), tuple(self.seen.values()), self.scans,
                         tuple(self.reopened), tuple(self.recoveries), tuple(self.vanished), tuple(self.started))
