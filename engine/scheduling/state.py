"""The shared state of one run, and the records its layers pass each other (a decision, a job,
a part's progress, the ready parts' index)."""
from __future__ import annotations

import itertools
import math
from collections import Counter, deque
from collections.abc import Iterable
from dataclasses import dataclass, field

from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.actions.workspace import Box
from engine.cell.model import Arm, Cell
from engine.geometry import Vec3
from engine.graph.part_graph import PartGraph
from engine.order.sequencer import WorkCache
from engine.pack.model import Pack
from engine.protocols.executor import Executor
from engine.protocols.scanner import RunListener
from engine.records import Interval, Outcome
from engine.scene.model import PartInstance, Scene
from engine.scene.sides import split_by_side, starting_side
from engine.spatial import PointGrid

# (the part's key: OrderingPolicy.part_key then what it unlocks; try; template of the next job;
#  where that job leaves the arm when it ends at a bin, else None)
Group = tuple[tuple[int, ...], int, str, Vec3 | None]
Level = tuple[tuple[int, ...], int]
Spaces = tuple[tuple[Box, ...], ...]  # each action's space, in order
ON_THE_SPOT = 1e-3  # m: an arm this close to where a job ends is there
AT_HOME = 5e-3  # m: an arm this close to its home is home (a move home in the sim ends within millimetres)


@dataclass
class Progress:
    """How far a part is along its chain of actions."""

    index: int = 0    # the next action of the part's chain
    attempt: int = 0  # which try of that action comes next
    fallback: str | None = None  # the template tried in that action's place after a failure (None: its own)

    def template(self, chain: tuple[str, ...]) -> str:
        """The template of the next try: the fallback that took over, else the chain's own action."""
        return self.fallback or chain[self.index]


@dataclass(frozen=True)
class Kept:
    """An arm kept for a time window: ``part``'s ``end``-th action must start within it, and
    ``opener``'s ``opening``-th action opens it (``opener`` is the part itself or a related part)."""

    arm: str
    part: str
    opener: str
    opening: int
    end: int


@dataclass(frozen=True)
class Start:
    """A decision: which arm runs which actions, with which holding arm, in which space."""

    arm: str
    part: str | None
    actions: tuple[Action, ...]
    holder: str | None
    spaces: Spaces       # each action's space, the move onto it included
    hold_spaces: Spaces = ()  # the holder's: take hold, then hold and let go
    to_side: str | None = None  # the side a reorientation (or the tool change made for it) turns up
    queued: bool = False  # decided while its arm finishes a job: the holder takes hold meanwhile
    defers: bool = False  # it reserves its first action's space alone, each later action's when due
    keeps: Kept | None = None  # the arm kept for the time window this job opens (engine.scheduling.windows)

    @property
    def boxes(self) -> tuple[Box, ...]:
        return tuple(box for space in (*self.spaces, *self.hold_spaces) for box in space)


@dataclass
class Job:
    """A job under way: its arm's actions on one part (or the turn), their outcomes so far, its hold."""

    arm: str
    part: str | None
    actions: tuple[Action, ...]
    to_side: str | None = None  # set for a reorientation, and for the tool change made for one
    outcomes: list[tuple[Action, Outcome]] = field(default_factory=list)
    holder: str | None = None         # the arm holding for the first action, if it needs a hold
    let_go: Action | None = None      # the holder's release
    held_since: float | None = None   # when the holder had taken hold
    let_go_sent: bool = False          # the holder was told to let go

    @property
    def operations_done(self) -> int:
        """How many of the part's own actions (not tool changes, not holds) succeeded in this job."""
        return sum(1 for a, o in self.outcomes if a.role is Role.OPERATE and o.success)


class ReadyParts:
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

    def level(self, part_id: str) -> Level:
        """The part's (key, try), worst of all when it is not queued."""
        group = self.group_of.get(part_id)
        return (group[0], group[1]) if group is not None else ((math.inf,), 0)  # type: ignore[return-value]

    def levels(self) -> list[tuple[Level, list[tuple[str, Vec3 | None, PointGrid[str]]]]]:
        """(part key, try) levels, best first, each with its groups' templates, job ends and grids."""
        by_level: dict[Level, list[tuple[str, Vec3 | None, PointGrid[str]]]] = {}
        for (key, attempt, template, end), grid in self.groups.items():
            by_level.setdefault((key, attempt), []).append((template, end, grid))
        return sorted(by_level.items(), key=lambda item: item[0])


class RunState:
    """What one run of a scene holds, shared by every layer: the device's graph and sides, where
    each arm is and what it carries, the jobs under way and the space each arm owes, the record."""

    def __init__(self, pack: Pack, cell: Cell, executor: Executor, scene: Scene, listener: RunListener,
                 recovery: bool):
        self.pack, self.cell, self.executor, self.listener = pack, cell, executor, listener
        self.recovery = recovery  # False: a failure is final, no retry and no re-scan recovery
        self.arms: dict[str, Arm] = dict(cell.arms)
        self.graph = PartGraph(pack)
        self.graph.track_ready_changes()
        self.work = WorkCache(self.graph)
        self.queue = ReadyParts()
        self.dirty: set[str] = set()  # parts whose place in the queue may have changed
        # part -> its job, with the (step, try, fallback) it was made for
        self.next_jobs: dict[str, tuple[tuple[int, int, str | None], tuple[Action, ...]]] = {}
        self.side = starting_side(pack, scene.side)
        self.pending = split_by_side(pack, scene.instances)
        self.visible = self.pending.pop(self.side, [])
        self.graph.add(self.visible)
        self.turn_attempt = 0
        self.turn_stopped: tuple[str, str] | None = None  # (reorientation, why) once it cannot go on
        self.turn_held: str | None = None  # why the turn waits: parts the pack expects up here, unseen
        self.hold_failures: dict[str, int] = {}
        self.now = executor.clock()
        self.pose = {name: arm.home for name, arm in self.arms.items()}
        self.tools = {name: arm.mounted_tool for name, arm in self.arms.items()}  # what each arm carries
        self.present = Counter(p.label for p in scene.instances)  # parts in the device, every side
        self.seen = Counter(p.label for p in scene.instances)  # parts seen so far, removed or not
        self.hazard_holds: dict[str, str] = {}  # part -> why a hazard or an unseen guard holds its job back
        self.safety_stop: str | None = None
        self.running: dict[str, Job] = {}   # arm -> job it is operating
        self.holding: dict[str, Job] = {}   # holding arm -> job it holds for
        self.in_flight: dict[str, Action] = {}  # arm -> the action the executor runs on it now
        self.reserved: dict[str, list[tuple[Box, ...]]] = {}  # arm -> spaces of the actions it owes, in order
        self.claimed: dict[str, list[tuple[Box, ...]]] = {}  # arm at the rack -> the space its job waits for
        self.deferred: dict[str, list[tuple[Box, ...]]] = {}  # arm -> its job's later actions' spaces, taken when due
        self.kept_for: dict[str, Kept] = {}  # arm -> the time window it is kept for
        self.jammed: set[tuple[str, str | None]] = set()  # (arm, tool) whose change ahead of need failed
        self.rank: dict[str, int] = {}  # arm -> when its deferring job was decided: earlier jobs go first
        self.ranks = itertools.count()
        self.waiting: set[str] = set()  # arms waiting in a job for the space of its next action
        self.making_way: set[str] = set()  # arms of such jobs going home first (Scheduler._make_way)
        self.in_the_way: set[str] = set()  # idle arms standing where a job waiting at the rack must go
        self.queued: dict[str, tuple[Job, list[tuple[Box, ...]]]] = {}  # arm -> held job (and its space) next
        self.clearing: set[str] = set()  # arms waiting for a clear move home after a held job's failure
        self.retreats = 0
        self.refused: deque[Outcome] = deque()  # starts the executor refused after a stop
        self.stopped: str | None = None  # why the executor stopped every arm, once it has
        self.progress: dict[str, Progress] = {}
        self.intervals: list[Interval] = []
        self.moves: list[tuple[Action, Vec3] | None] = []
        self.removed: list[str] = []
        self.blocked: dict[str, str] = {}
        self.decision_seconds: list[float] = []
        self.started: list[tuple[str, str]] = []

    def block_in_graph(self) -> None:
        """Mark each ``blocked`` part the graph holds (the side up's) blocked there too."""
        for part_id, why in self.blocked.items():
            if part_id in self.graph and part_id not in self.graph.blocked:
                self.graph.mark_blocked(part_id, why)

    def free_arms(self) -> list[str]:
        """The arms that neither run a job nor hold for one."""
        return [a for a in self.arms if a not in self.running and a not in self.holding]

    def worked_on(self) -> set[str | None]:
        """The parts of every job under way (a queued job's too)."""
        return {job.part for job in (*self.running.values(), *self.holding.values())}

    def ready_left(self) -> bool:
        """Whether a ready part is left that no arm works on."""
        working = self.worked_on()
        return any(p not in working for p in self.graph.ready)

    def observe(self, parts: Iterable[PartInstance]) -> None:
        """Parts seen for the first time: into the graph if their side is up, else held back."""
        parts = list(parts)
        self.present.update(p.label for p in parts)
        self.seen.update(p.label for p in parts)
        for side, seen in split_by_side(self.pack, parts).items():
            if side == self.side:
                self.graph.add(seen)
            else:
                self.pending.setdefault(side, []).extend(seen)
