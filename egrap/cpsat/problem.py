"""The model's data, read off a run: its pieces (the intervals), units (what an arm does with no
choice in between), retreats, precedences and fixed workspace conflicts.

Every fact here is re-derived from the run's timeline, moves and edges and the scene; nothing is
taken from the scheduler's own reasoning (``egrap.cpsat`` says what the model keeps of the rules).
"""
from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from graphlib import TopologicalSorter

from engine.actions.factory import Action, ActionFactory
from engine.actions.roles import Role
from engine.actions.travel import arrival_time, end_pose, first_move
from engine.actions.workspace import Box, action_boxes, action_space, any_overlap, standing_box, transit_boxes
from engine.cell.model import Cell
from engine.geometry import Vec3
from engine.pack.model import Pack
from engine.records import Interval, RunResult
from engine.scene.model import Scene

SAME_PLACE = 1e-6  # m: two poses this close are one place an arm can stand


@dataclass
class Piece:
    """One interval of the run: an action (or the holder's wait), its place in its unit."""

    name: str
    arm: str
    part: str | None
    side: str | None
    role: Role
    duration: float   # as run (simulated)
    start: float      # as run
    boxes: tuple[Box, ...]
    interval: Interval  # as run
    own: float = 0.0  # the duration less the arrival, for the first action of a unit
    rest: Vec3 | None = None  # where it leaves its arm's tool (an action's end pose; None: the holder's wait)
    stops: tuple[Vec3, ...] = ()  # its step poses: where a failed step would leave its arm's tool standing


@dataclass
class Unit:
    """What one arm does with no choice in between; ``pieces`` in order, the first one arrives."""

    name: str
    arm: str
    pieces: list[Piece]
    first: Action | None       # the action whose move onto it depends on the order
    end: Vec3                  # where the arm is when the unit ends
    held_operation: str | None = None  # for a holder's unit: the operation it holds for

    @property
    def start(self) -> float:
        """When its first piece started, as run."""
        return self.pieces[0].start

    @property
    def part(self) -> str | None:
        """The part its first piece works on (None: the flip)."""
        return self.pieces[0].part

    @property
    def holds(self) -> bool:
        """Whether it is a holder's take / hold / let-go."""
        return self.held_operation is not None

    @property
    def may_wait(self) -> bool:
        """Whether its arm may wait between two of its pieces, its tool standing where the piece
        before left it: a job of one arm with no hold (a scheduler that reserves each later action's
        space only when it is due would wait so). A holder's take / holding / let-go and a held
        operation's job run back to back."""
        return (self.first is not None and self.first.hold is None and not self.holds
                and all(p.role is Role.OPERATE for p in self.pieces))


@dataclass(frozen=True)
class Retreat:
    """The scheduler's move home after a unit, as run."""

    after: str     # the unit it follows
    start: float
    duration: float


@dataclass
class Problem:
    """The model's data for one run: its units and pieces, what must follow what, the fixed
    workspace conflicts, the scheduler's own retreats and makespan, and the cell's geometry."""

    name: str
    cell: Cell
    units: dict[str, Unit]
    pieces: dict[str, Piece]
    after: list[tuple[str, str]]        # (a, b): piece b starts after piece a ends
    conflicts: list[tuple[str, str]]    # pieces whose fixed boxes overlap: they must not overlap in time
    actions: int                        # part actions (flips and holds not counted)
    flips: int
    scheduler_makespan: float
    unit_of: dict[str, str] = field(default_factory=dict)  # piece -> its unit
    retreats: dict[str, Retreat] = field(default_factory=dict)  # the scheduler's, by the unit they follow
    reach: dict[str, set[str]] = field(default_factory=dict)    # piece -> pieces that start after it ends

    def travel(self, unit: Unit, start: Vec3) -> float:
        """The arrival of ``unit`` when its arm comes from ``start``."""
        if unit.first is None:
            return 0.0
        return arrival_time(self.cell, self.cell.arms[unit.arm], unit.first, start)

    def home(self, arm: str) -> Vec3:
        """Where ``arm`` starts, ends and retreats to."""
        return self.cell.arms[arm].home

    def may_retreat(self, unit: Unit) -> bool:
        """An arm that is not home after ``unit`` may go home."""
        return not same_place(unit.end, self.home(unit.arm))

    def retreat_time(self, unit: Unit) -> float:
        """The move home from where ``unit`` leaves its arm (the scheduler's retreat)."""
        arm = self.cell.arms[unit.arm]
        return arrival_time(self.cell, arm, ActionFactory.retreat(arm, 0), unit.end)

    def retreat_boxes(self, unit: Unit) -> tuple[Box, ...]:
        """What the move home after ``unit`` sweeps."""
        arm = self.cell.arms[unit.arm]
        return action_space(ActionFactory.retreat(arm, 0), unit.end, arm.tool, self.cell.margin)

    def transit(self, unit: Unit, start: Vec3) -> tuple[Box, ...]:
        """What the move onto ``unit``'s first action sweeps when its arm comes from ``start``."""
        step = first_move(unit.first) if unit.first is not None else None
        if step is None or step.pose is None:
            return ()
        tool = self.cell.arms[unit.arm].tool
        return transit_boxes(start, step.pose, tool, self.cell.margin)

    def standing(self, arm: str, pose: Vec3) -> tuple[Box, ...]:
        """What ``arm``'s tool takes standing at ``pose``."""
        return (standing_box(pose, self.cell.arms[arm].tool, self.cell.margin),)

    def gets_out(self, arm: str, places: Sequence[Vec3], space: Sequence[Box], waits: Sequence[Box]) -> bool:
        """Whether ``arm``, its tool left standing at any of ``places`` inside ``space``, can get out:
        its home lies clear of that space and its straight move home from each such place crosses
        none of ``waits``."""
        inside = [place for place in places if any_overlap(self.standing(arm, place), space)]
        if not inside:
            return True
        if any_overlap(self.standing(arm, self.home(arm)), space):
            return False
        retreat = ActionFactory.retreat(self.cell.arms[arm], 0)
        tool, margin = self.cell.arms[arm].tool, self.cell.margin
        return not any(any_overlap(action_space(retreat, place, tool, margin), waits) for place in inside)


def same_place(a: Vec3, b: Vec3) -> bool:
    """Whether two poses are one place an arm can stand."""
    return max(abs(x - y) for x, y in zip(a, b, strict=True)) <= SAME_PLACE


def _continues(previous: Interval, interval: Interval, action: Action, previous_action: Action) -> bool:
    """The scheduler's job rule, read on its own: the same part's next action, same capability, no
    hold, right after a success; a move off a held part onto that action (a transit) and the action
    it moved onto go with it."""
    if previous.outcome != "success" or previous.part is None or previous.part != interval.part \
            or action.hold is not None or action.capability != previous_action.capability:
        return False
    if previous.role is Role.TRANSIT:
        return interval.role is Role.OPERATE and previous_action.held == action.id
    return previous.role is Role.OPERATE and interval.role in (Role.OPERATE, Role.TRANSIT)


def build_problem(name: str, pack: Pack, cell: Cell, scene: Scene, run: RunResult) -> Problem:
    """The model's data, read off the run (durations, arms, edges, poses) and the scene (sides)."""
    if any(i.outcome != "success" for i in run.intervals):
        raise RuntimeError("the run has failed tries: not modelled")
    if len(run.moves) != len(run.intervals):
        raise RuntimeError("the run carries no moves")
    parts = {p.id: p for p in scene.instances}
    order = sorted(range(len(run.intervals)), key=lambda k: (run.intervals[k].start, run.intervals[k].arm))
    pieces: dict[str, Piece] = {}
    units: dict[str, Unit] = {}
    unit_of: dict[str, str] = {}
    retreats: dict[str, Retreat] = {}
    last: dict[str, tuple[Interval, Action, Unit]] = {}  # arm -> its last action, and its unit
    holds_open: dict[str, Unit] = {}  # held operation -> the holder's unit
    for k in order:
        iv, move = run.intervals[k], run.moves[k]
        side = pack.side_of(parts[iv.part].label) if iv.part is not None else None
        name_k = f"{iv.action}@{iv.start:.6f}"
        if move is None:  # the holder's wait
            unit = holds_open[iv.held]  # type: ignore[index]
            piece = Piece(name_k, iv.arm, iv.part, side, iv.role, iv.duration, iv.start, unit.pieces[0].boxes, iv)
            unit.pieces.append(piece)
            pieces[name_k], unit_of[name_k] = piece, unit.name
            continue
        action, start_pose = move
        tool = cell.arms[iv.arm].tool
        arm = cell.arms[iv.arm]
        previous = last.get(iv.arm)
        if iv.role is Role.RETREAT:  # not a unit: the model decides on its own where an arm goes home
            if previous is None or previous[2].name in retreats:
                raise RuntimeError(f"{iv.action}: a retreat that follows no unit of its arm: not modelled")
            retreats[previous[2].name] = Retreat(previous[2].name, iv.start, iv.duration)
            last[iv.arm] = (iv, action, previous[2])
            continue
        rest = end_pose(action, start_pose)
        stops = tuple(step.pose for step in action.steps if step.pose is not None)
        if iv.role is Role.LET_GO:
            unit = holds_open.pop(iv.held)  # type: ignore[arg-type]
            piece = Piece(name_k, iv.arm, iv.part, side, iv.role, iv.duration, iv.start,
                          action_space(action, start_pose, tool, cell.margin), iv, rest=rest, stops=stops)
            unit.end = rest
        elif previous is not None and _continues(previous[0], iv, action, previous[1]):
            unit = previous[2]
            piece = Piece(name_k, iv.arm, iv.part, side, iv.role, iv.duration, iv.start,
                          action_space(action, start_pose, tool, cell.margin), iv, rest=rest, stops=stops)
            unit.end = rest
        else:
            own = iv.duration - arrival_time(cell, arm, action, start_pose)
            piece = Piece(name_k, iv.arm, iv.part, side, iv.role, iv.duration, iv.start,
                          action_boxes((action,), tool, cell.margin), iv, own, rest, stops)
            unit = Unit(name_k, iv.arm, [], action, rest)
            units[unit.name] = unit
            if iv.role is Role.TAKE_HOLD:
                unit.held_operation = iv.held
                holds_open[iv.held] = unit  # type: ignore[index]
        unit.pieces.append(piece)
        pieces[name_k], unit_of[name_k] = piece, unit.name
        last[iv.arm] = (iv, action, unit)

    by_action = {p.name.split("@")[0]: p.name for p in pieces.values() if p.role is Role.OPERATE}
    chains: dict[str, list[Piece]] = {}
    for piece in pieces.values():
        if piece.part is not None and piece.role is not Role.HOLDING:
            chains.setdefault(piece.part, []).append(piece)
    after: list[tuple[str, str]] = []
    for unit in units.values():
        for a, b in itertools.pairwise(unit.pieces):
            after.append((a.name, b.name))
        if unit.held_operation is not None:
            take, op = unit.pieces[0].name, by_action[unit.held_operation]
            after.append((take, op))
    for chain in chains.values():
        chain.sort(key=lambda p: p.start)
        operations = [p for p in chain if p.role is Role.OPERATE]
        for a, b in itertools.pairwise(operations):
            after.append((a.name, b.name))
    for edge in run.edges:
        source = [p for p in chains[edge.source] if p.role is Role.OPERATE][-1]
        for target in chains[edge.target]:
            after.append((source.name, target.name))
    flips = [p for p in pieces.values() if p.role is Role.REORIENT]
    if len(flips) > 1:
        raise RuntimeError("more than one reorientation: not modelled")
    first_side = scene.side or pack.layers[0].side
    for flip in flips:
        for piece in pieces.values():
            if piece.side is not None:
                after.append((piece.name, flip.name) if piece.side == first_side else (flip.name, piece.name))

    reach = _closure(pieces, after)
    names = sorted(n for n in pieces if pieces[n].boxes)
    conflicts = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
                 if may_meet(pieces[a], pieces[b], reach) and any_overlap(pieces[a].boxes, pieces[b].boxes)]
    actions = sum(1 for p in pieces.values() if p.role is Role.OPERATE)
    return Problem(name, cell, units, pieces, after, conflicts, actions, len(flips), run.makespan, unit_of,
                   retreats, reach)


def _together(a: Piece, b: Piece) -> bool:
    """The holder and the operating arm work one part together (hold-operate), as ``engine.audit.checks``
    has it: the holder's wait with that part's actions, its take and let-go with the held operation
    (or a move home after it). A let-go beside the part's next action is kept apart like any other."""
    if a.part is None or a.part != b.part:
        return False
    for piece, other in ((a, b), (b, a)):
        if piece.role.is_hold:
            return (piece.role is Role.HOLDING or other.interval.action == piece.interval.held
                    or other.role is Role.RETREAT)
    return False


def may_meet(a: Piece, b: Piece, reach: dict[str, set[str]]) -> bool:
    """Two pieces of different arms that the precedences do not keep apart, and not worked together."""
    return a.arm != b.arm and b.name not in reach[a.name] and a.name not in reach[b.name] and not _together(a, b)


def stands_by(neighbour: Unit | None, piece: Piece) -> bool:
    """An arm standing next to ``neighbour`` (the unit before or after the stretch) is not kept out
    of ``piece`` when the two work one held part together (as ``engine.audit.checks`` has it)."""
    return (neighbour is not None and piece.part is not None and neighbour.part == piece.part
            and (piece.role.is_hold or neighbour.holds))


def _closure(pieces: dict[str, Piece], after: Sequence[tuple[str, str]]) -> dict[str, set[str]]:
    """For each piece, every piece the precedences keep from starting before it ends."""
    successors: dict[str, set[str]] = {name: set() for name in pieces}
    for a, b in after:
        successors[a].add(b)
    reach: dict[str, set[str]] = {}
    for name in TopologicalSorter(successors).static_order():  # successors come first
        reach[name] = set().union(*({nxt} | reach[nxt] for nxt in successors[name]))
    return reach
