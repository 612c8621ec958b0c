"""An exact CP-SAT model of a dual-arm run, with travel and idle arms, read off the run's own data.

Not a benchmark itself: ``bench_schedule_optimality.py`` and ``tests/test_lower_bound.py`` share it.
Importable as ``_schedule_model`` (from a benchmark) and as ``benchmarks._schedule_model`` (tests).

What it keeps of the cell's rules (``docs/benchmarks.md`` says the same, and where it differs from
the scheduler):

* every action on the arm that ran it; each action's time is its *arrival* (the move from where
  the arm was, ``engine.travel``: the kinematic executor's own motion model) plus the rest, which
  no order changes;
* a *unit* is what an arm does without a choice in between: a job (a part's next actions on one
  arm: unscrew, then drop the screw held on the bit) or the holding arm's take / hold / let-go
  round a held operation, or the flip. In a job of one arm with no hold (``Unit.may_wait``) the arm
  may wait between two actions, its tool standing where the action before left it (the cell's
  rules allow it; today's scheduler never does, it reserves a job's space from its start);
  anything else in a unit runs back to back. Per arm, the units form one sequence (a
  CP-SAT circuit from the arm's home); between two units the arm either stands where the unit
  before left it, or *retreats* (an optional move home, on the same motion model, the scheduler's
  ``retreat``) and stands at home; a unit's arrival is the travel from where the arm stands;
* a part's actions run in order; part edges (``RunResult.edges``): the target's first activity
  (for a held action, the take) starts after the source's last action ends;
* hold-operate: the take ends before the operation starts, the holder lets go when it ends or
  later (its let-go kept apart from the part's next action, as any two pieces);
* workspaces, the boxes of ``engine.workspace`` (the tool's radius and length, the cell's margin):
  two things on different arms whose boxes overlap do not overlap in time. Each action sweeps its
  own box and the move onto it (``action_space``; for a unit's first action, the move from where
  its arm stood, so it depends on the order), a retreat its move home, and an idle arm the box of
  its tool where it stands, from the end of its unit until it leaves (to the end of the run after
  its last), and an arm waiting inside a job the box of its tool where the action before left it,
  while it waits (a wait of no length takes nothing). As in ``engine.audit``: a held part's
  actions and the holder's wait are not kept apart, nor its take and let-go from the held
  operation, nor an arm standing next to a unit of its own on a held part from that part's work;
* the flip: after everything of the first side, before everything of the second; an arm standing
  in its way must leave first, as the scheduler's does;
* failures, as the scheduler guards against them though the model has none: no part's action on
  one arm runs while a job of the other arm that may wait has started and not yet reached a later
  action, where a failed step of the first (its tool stopped at a step pose) would leave that arm
  in the later action's space with no way home past the waiting arm (``trapping``): each arm
  would wait for the other.

For the solver's bound it adds what follows from these rules and forbids nothing they allow: arcs
of a circuit that no schedule can take (the precedences put the later unit first) are left out; a
unit's arrival is the travel of its one arc in, as a sum over the arcs; each arm's pieces and
retreats fit in the run; with two arms, the run lasts both arms' pieces less their pairwise
overlaps, and only pieces that may run at once overlap (a holder's wait all of its operation);
no-overlaps over sets of pieces that can never run at once; and the heads, tails and makespan
bound of ``ImpliedBounds``. None of these needs a unit's pieces back to back: each rests on the
pieces' least lengths, their order and what can never run at once, and a wait inside a job only
adds time between two of its pieces (an arm's pieces still run one at a time, a unit's first one
still holds its arrival). ``schedule_violations`` checks the run's own schedule against these
bounds too, and ``solve`` reports whether the model, all of it, took the run's schedule.
"""
from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from graphlib import TopologicalSorter
from typing import Any

from engine.actions import Action, ActionFactory
from engine.cell import Cell
from engine.geometry import Vec3
from engine.pack_model import Pack
from engine.records import Interval, RunResult
from engine.roles import Role
from engine.scene import Scene
from engine.travel import arrival_time, end_pose, first_move
from engine.workspace import Box, action_boxes, action_space, any_overlap, standing_box, transit_boxes

SCALE = 1000  # CP-SAT time unit: 1 ms
TOLERANCE = 1e-6  # s, when checking the scheduler's own schedule against the model
MAX_CLIQUES = 8  # redundant no-overlaps over pieces that can never run at once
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
        return self.pieces[0].start

    @property
    def part(self) -> str | None:
        return self.pieces[0].part

    @property
    def holds(self) -> bool:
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
        return self.cell.arms[arm].home

    def may_retreat(self, unit: Unit) -> bool:
        """An arm that is not home after ``unit`` may go home."""
        return not _same_place(unit.end, self.home(unit.arm))

    def retreat_time(self, unit: Unit) -> float:
        """The move home from where ``unit`` leaves its arm (the scheduler's retreat)."""
        arm = self.cell.arms[unit.arm]
        return arrival_time(self.cell, arm, ActionFactory.retreat(arm, 0), unit.end)

    def retreat_boxes(self, unit: Unit) -> tuple[Box, ...]:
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


def _same_place(a: Vec3, b: Vec3) -> bool:
    return max(abs(x - y) for x, y in zip(a, b, strict=True)) <= SAME_PLACE


def _continues(previous: Interval, interval: Interval, action: Action, previous_action: Action) -> bool:
    """The scheduler's job rule, read on its own: the same part's next action, same capability, no
    hold, right after a success."""
    return (previous.outcome == "success" and previous.part is not None and previous.part == interval.part
            and previous.role is Role.OPERATE and interval.role is Role.OPERATE and action.hold is None
            and action.capability == previous_action.capability)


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
                 if _may_meet(pieces[a], pieces[b], reach) and any_overlap(pieces[a].boxes, pieces[b].boxes)]
    actions = sum(1 for p in pieces.values() if p.role is Role.OPERATE)
    return Problem(name, cell, units, pieces, after, conflicts, actions, len(flips), run.makespan, unit_of,
                   retreats, reach)


def _together(a: Piece, b: Piece) -> bool:
    """The holder and the operating arm work one part together (hold-operate), as ``engine.audit``
    has it: the holder's wait with that part's actions, its take and let-go with the held operation
    (or a move home after it). A let-go beside the part's next action is kept apart like any other."""
    if a.part is None or a.part != b.part:
        return False
    for piece, other in ((a, b), (b, a)):
        if piece.role.is_hold:
            return (piece.role is Role.HOLDING or other.interval.action == piece.interval.held
                    or other.role is Role.RETREAT)
    return False


def _may_meet(a: Piece, b: Piece, reach: dict[str, set[str]]) -> bool:
    """Two pieces of different arms that the precedences do not keep apart, and not worked together."""
    return a.arm != b.arm and b.name not in reach[a.name] and a.name not in reach[b.name] and not _together(a, b)


def _stands_by(neighbour: Unit | None, piece: Piece) -> bool:
    """An arm standing next to ``neighbour`` (the unit before or after the stretch) is not kept out
    of ``piece`` when the two work one held part together (as ``engine.audit`` has it)."""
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


# -- what sweeps where: the same for the scheduler's schedule and the model ---------------------
@dataclass(frozen=True)
class Sweep:
    """Something of one arm that takes space for a stretch of time: a piece's own boxes
    (``piece``), the move onto a unit's first action from one place (``unit``, ``start``), a
    retreat after a unit (``unit``), or an arm standing idle (the unit and its neighbours are
    given where it is checked)."""

    kind: str                  # "piece", "transit", "retreat", "standing"
    arm: str
    boxes: tuple[Box, ...]
    piece: Piece | None = None
    unit: Unit | None = None
    start: Vec3 | None = None

    @property
    def part_piece(self) -> Piece | None:
        """The piece whose part and role decide what it may share space with."""
        if self.piece is not None:
            return self.piece
        return self.unit.pieces[0] if self.kind == "transit" and self.unit is not None else None


def moving_sweeps(problem: Problem) -> Iterator[Sweep]:
    """Every piece's own boxes; every unit's move from each place its arm may stand (home, or where
    a unit of its arm ends); every retreat the model may make."""
    for piece in problem.pieces.values():
        if piece.boxes:
            yield Sweep("piece", piece.arm, piece.boxes, piece=piece)
    for arm, places in _places(problem).items():
        for unit in (u for u in problem.units.values() if u.arm == arm):
            for place in places:
                boxes = problem.transit(unit, place)
                if boxes:
                    yield Sweep("transit", arm, boxes, unit=unit, start=place)
            if problem.may_retreat(unit):
                yield Sweep("retreat", arm, problem.retreat_boxes(unit), unit=unit)


def _places(problem: Problem) -> dict[str, list[Vec3]]:
    """Where each arm may stand between two units: home, and where each of its units ends."""
    places: dict[str, list[Vec3]] = {arm: [problem.home(arm)] for arm in problem.cell.arms}
    for unit in problem.units.values():
        if not any(_same_place(unit.end, p) for p in places[unit.arm]):
            places[unit.arm].append(unit.end)
    return places


def clash(problem: Problem, mover: Sweep, other: Sweep) -> bool:
    """Whether two moving sweeps of different arms take one space (so may not overlap in time)."""
    a, b = mover.part_piece, other.part_piece
    if mover.arm == other.arm:
        return False
    if a is not None and b is not None and not _may_meet(a, b, problem.reach):
        return False
    return any_overlap(mover.boxes, other.boxes)


def waits(problem: Problem, arm: str) -> Iterator[tuple[Unit, Piece, Piece]]:
    """Every place ``arm`` may wait inside a unit of its own (``Unit.may_wait``): the unit, the
    piece before (where the arm's tool stands, at its ``rest``) and the piece after."""
    for unit in problem.units.values():
        if unit.arm == arm and unit.may_wait:
            yield from ((unit, one, two) for one, two in itertools.pairwise(unit.pieces))


def waiting_sweep(problem: Problem, piece: Piece) -> Sweep:
    """An arm waiting after ``piece`` inside its unit: its tool standing where the piece left it."""
    assert piece.rest is not None
    return Sweep("standing", piece.arm, problem.standing(piece.arm, piece.rest))


def standing_clash(standing: Sweep, before: Unit | None, after: Unit | None, mover: Sweep) -> bool:
    """Whether ``mover`` (of another arm) sweeps where an arm stands idle between ``before`` and
    ``after`` (either None: the start or the end of its run, or a retreat between)."""
    piece = mover.part_piece
    if mover.arm == standing.arm:
        return False
    if piece is not None and (_stands_by(before, piece) or _stands_by(after, piece)):
        return False
    return any_overlap(standing.boxes, mover.boxes)


def trapping(problem: Problem) -> Iterator[tuple[Piece, Piece, Piece]]:
    """The scheduler's guard against an arm waiting for ever, read on its own: (``first``,
    ``later``, ``trap``) where ``later`` is a piece of a unit that may wait (``Unit.may_wait``)
    whose first piece is ``first``, and ``trap`` a part's action on the other arm that may leave
    that arm's tool standing (a failed step stops it at a step pose) in ``later``'s space, from
    where the arm cannot get home while the first arm waits before ``later``: its home is in that
    space, or its straight move home crosses where the first arm's tool then stands. A run where
    ``trap`` ran while the first arm had started its unit and not yet ``later`` could end with each
    arm waiting for the other after such a failure, so the scheduler never runs one (a unit
    reserving its later space only when due may not be decided while such a piece is still to run,
    and such a piece may not be decided while that space is still to be taken)."""
    for unit in problem.units.values():
        if not unit.may_wait:
            continue
        first = unit.pieces[0]
        for before, later in itertools.pairwise(unit.pieces):
            assert before.rest is not None
            waits = problem.standing(unit.arm, before.rest)
            for trap in problem.pieces.values():
                if trap.arm != unit.arm and trap.role is Role.OPERATE \
                        and first.name not in problem.reach[trap.name] and trap.name not in problem.reach[later.name] \
                        and not problem.gets_out(trap.arm, trap.stops, later.boxes, waits):
                    yield first, later, trap


# -- the scheduler's own schedule against the model ---------------------------------------------
def schedule_violations(problem: Problem) -> list[str]:
    """Where the scheduler's own schedule breaks the model (empty: the model admits it)."""
    found = []
    pieces = problem.pieces
    for unit in problem.units.values():
        if unit.may_wait:
            continue  # its arm may wait between two pieces: each wait is a standing stretch, below
        for one, two in itertools.pairwise(unit.pieces):
            if abs(two.start - (one.start + one.duration)) > TOLERANCE:
                found.append(f"{two.name} does not follow {one.name} at once")
    # each arm's standing stretches as run: (start, end, sweep, before, after, what the arm does)
    spans: list[tuple[float, float, Sweep, Unit | None, Unit | None, str]] = []
    moving: list[tuple[float, float, Sweep]] = []
    for piece in pieces.values():
        if piece.boxes:
            moving.append((piece.start, piece.start + piece.duration, Sweep("piece", piece.arm, piece.boxes,
                                                                            piece=piece)))
    end_of_run = problem.scheduler_makespan
    for arm in problem.cell.arms:
        mine = sorted((u for u in problem.units.values() if u.arm == arm), key=lambda u: u.start)
        here, free_since, before = problem.home(arm), 0.0, None
        for nxt in [*mine, None]:  # the next unit, None after the last
            until = nxt.start if nxt is not None else end_of_run
            if until < free_since - TOLERANCE:
                found.append(f"{nxt.name if nxt else arm} starts before its arm is free")
            spans.append((free_since, until, Sweep("standing", arm, problem.standing(arm, here)), before, nxt,
                          "stands idle"))
            if nxt is None:
                break
            first = nxt.pieces[0]
            if abs(first.own + problem.travel(nxt, here) - first.duration) > TOLERANCE:
                found.append(f"{first.name}: its arrival from where its arm stood is not the one it had")
            transit = problem.transit(nxt, here)
            if transit:
                moving.append((first.start, first.start + first.duration,
                               Sweep("transit", arm, transit, unit=nxt, start=here)))
            last = nxt.pieces[-1]
            here, free_since, before = nxt.end, last.start + last.duration, nxt
            retreat = problem.retreats.get(nxt.name)
            if retreat is not None:
                if abs(retreat.duration - problem.retreat_time(nxt)) > TOLERANCE:
                    found.append(f"the retreat after {nxt.name} takes {retreat.duration:.3f} s, not the "
                                 f"model's {problem.retreat_time(nxt):.3f} s")
                spans.append((free_since, retreat.start, Sweep("standing", arm, problem.standing(arm, here)),
                              nxt, None, "stands idle"))
                moving.append((retreat.start, retreat.start + retreat.duration,
                               Sweep("retreat", arm, problem.retreat_boxes(nxt), unit=nxt)))
                here, free_since, before = problem.home(arm), retreat.start + retreat.duration, None
        for unit, one, two in waits(problem, arm):
            spans.append((one.start + one.duration, two.start, waiting_sweep(problem, one), unit, unit,
                          f"waits after {one.name}"))
    bounds = implied_bounds(problem)
    for name, piece in pieces.items():  # the redundant bounds hold for it too
        if _ticks(piece.start) < bounds.head[name]:
            found.append(f"{name} starts at {piece.start:.3f} s, before its implied earliest start "
                         f"{bounds.head[name] / SCALE:.3f} s")
        if _ticks(piece.start + piece.duration) + bounds.tail[name] > _ticks(end_of_run):
            found.append(f"{name} ends {end_of_run - piece.start - piece.duration:.3f} s before the run does, "
                         f"less than its implied tail {bounds.tail[name] / SCALE:.3f} s")
    if bounds.makespan > _ticks(end_of_run):
        found.append(f"the run lasts {end_of_run:.3f} s, less than the implied bound {bounds.makespan / SCALE:.3f} s")
    for a, b in problem.after:
        gap = pieces[b].start - (pieces[a].start + pieces[a].duration)
        if gap < -TOLERANCE:
            found.append(f"{b} starts {gap:+.3f} s after {a} ends")
    for unit in problem.units.values():
        if unit.holds:
            wait, operation = (pieces[n] for n in _hold_of(problem, unit))
            if wait.start > operation.start + TOLERANCE or \
                    wait.start + wait.duration < operation.start + operation.duration - TOLERANCE:
                found.append(f"{wait.name} does not cover {operation.name}")
    for first, later, trap in trapping(problem):
        if _overlap(trap.start, trap.start + trap.duration, first.start, later.start):
            found.append(f"{trap.name} runs after {first.name} starts and before {later.name} does, though a "
                         f"failure of it could leave its arm where neither arm can go on")
    for a, b in problem.conflicts:
        x, y = pieces[a], pieces[b]
        if _overlap(x.start, x.start + x.duration, y.start, y.start + y.duration):
            found.append(f"{a} and {b} share workspace and overlap in time")
    for (s1, e1, m1), (s2, e2, m2) in itertools.combinations(moving, 2):
        if m1.kind == m2.kind == "piece":
            continue  # the fixed conflicts, above
        if _overlap(s1, e1, s2, e2) and clash(problem, m1, m2):
            found.append(f"{_label(m1)} and {_label(m2)} share workspace and overlap in time")
    for s1, e1, stand, before, after, what in spans:
        for s2, e2, mover in moving:
            if _overlap(s1, e1, s2, e2) and standing_clash(stand, before, after, mover):
                found.append(f"{_label(mover)} sweeps where arm '{stand.arm}' {what} ({s1:.3f}-{e1:.3f} s)")
    return found


def _in_the_way(stand: Sweep, before: Unit | None, after: Unit | None,
                movers: list[tuple[Sweep, Any]]) -> list[tuple[Sweep, Any]]:
    """The ``movers`` (sweeps of other arms, each with its interval) that sweep where an arm stands
    between ``before`` and ``after`` (``standing_clash``), less the moves onto an action whose own
    boxes clash already (the move is part of that action's interval, kept apart as it is)."""
    clashing = [(m, iv) for m, iv in movers if standing_clash(stand, before, after, m)]
    clashing_pieces = {m.piece.name for m, _ in clashing if m.piece is not None}
    return [(m, iv) for m, iv in clashing
            if m.kind != "transit" or m.unit.pieces[0].name not in clashing_pieces]  # type: ignore[union-attr]


def _covered(problem: Problem, one: Sweep, two: Sweep, own: dict[str, Sweep]) -> bool:
    """Whether a clash of two sweeps needs no constraint of its own: a move onto a unit's first action
    takes the time of that action, so where the action's own boxes clash already, so does its move."""
    def own_of(sweep: Sweep) -> Sweep:
        if sweep.kind != "transit":
            return sweep
        assert sweep.unit is not None
        return own.get(sweep.unit.pieces[0].name, sweep)

    pairs = [(own_of(one), two), (one, own_of(two)), (own_of(one), own_of(two))]
    return any((a, b) != (one, two) and clash(problem, a, b) for a, b in pairs)


def _apart_test(problem: Problem, moves: bool = True) -> Callable[[str, str], bool]:
    """Whether two pieces can never run at once: one arm's; one before the other; boxes that clash;
    with ``moves``, a unit's first action and a piece that clashes with the move onto it from every
    place its arm may come from (``_always_crossed``); or a held operation and any piece of its
    holder's arm but the holder's wait (the wait covers the operation, and an arm does one thing at
    a time)."""
    pieces = problem.pieces
    conflicts = {frozenset(pair) for pair in problem.conflicts} | (_always_crossed(problem) if moves else set())
    holder = {operation: wait for wait, operation in (_hold_of(problem, u) for u in problem.units.values() if u.holds)}

    def held_apart(operation: str, other: str) -> bool:
        wait = holder.get(operation)
        return wait is not None and wait != other and pieces[wait].arm == pieces[other].arm

    def apart(a: str, b: str) -> bool:
        return (pieces[a].arm == pieces[b].arm or b in problem.reach[a] or a in problem.reach[b]
                or frozenset((a, b)) in conflicts or held_apart(a, b) or held_apart(b, a))

    return apart


def _always_crossed(problem: Problem) -> set[frozenset[str]]:
    """Pairs (a unit's first piece, a piece of another arm) where the move onto the first piece,
    from every place its arm may come from by an arc of its circuit, clashes with the other piece's
    boxes: the move is part of the piece's interval, so the two never run at once."""
    sources: dict[str, list[Vec3]] = {}
    for u, v in _travel_ticks(problem):
        place = _place(problem, u, problem.units[v].arm)
        if not any(_same_place(place, p) for p in sources.setdefault(v, [])):
            sources[v].append(place)
    crossed: set[frozenset[str]] = set()
    for v, places in sources.items():
        unit = problem.units[v]
        moves = [Sweep("transit", unit.arm, problem.transit(unit, place), unit=unit, start=place) for place in places]
        if not all(move.boxes for move in moves):
            continue
        for name, piece in problem.pieces.items():
            if piece.arm != unit.arm and piece.boxes:
                other = Sweep("piece", piece.arm, piece.boxes, piece=piece)
                if all(clash(problem, move, other) for move in moves):
                    crossed.add(frozenset((unit.pieces[0].name, name)))
    return crossed


def _apart_cliques(problem: Problem) -> list[list[str]]:
    """Sets of pieces no two of which can ever run at once (``_apart_test``), found greedily from
    the longest piece, once with the moves onto actions and once without (the greedy choice differs):
    one no-overlap over each gives the solver the load it must run one after another, which pairwise
    constraints do not."""
    cliques: list[list[str]] = []
    for moves in (False, True):
        cliques += [c for c in _greedy_cliques(problem, _apart_test(problem, moves)) if c not in cliques]
    return cliques


def _greedy_cliques(problem: Problem, apart: Callable[[str, str], bool]) -> list[list[str]]:
    """Up to ``MAX_CLIQUES`` sets of pieces pairwise ``apart`` and of more than one arm, each grown
    from the longest piece no set holds yet."""
    pieces = problem.pieces
    by_length = sorted(pieces, key=lambda n: -pieces[n].duration)
    covered: set[str] = set()
    cliques: list[list[str]] = []
    for seed in by_length:
        if seed in covered or len(cliques) >= MAX_CLIQUES:
            continue
        clique = [seed]
        for other in by_length:
            if other != seed and all(apart(other, member) for member in clique):
                clique.append(other)
        covered.update(clique)
        if len({pieces[n].arm for n in clique}) > 1:  # one arm's pieces are kept apart already
            cliques.append(clique)
    return cliques


# -- bounds every schedule of the model obeys (redundant: they forbid nothing the rules allow) ---
@dataclass(frozen=True)
class ImpliedBounds:
    """In ticks: each piece's earliest start (``head``) and the least time from its end to the end
    of the run (``tail``), and a lower bound of the makespan.

    Each rests on facts of the model alone, true of every schedule it admits: a piece lasts at
    least its least length (a unit's first action: the rest of the action and its cheapest arrival
    over the arcs some schedule may take; the holder's wait: the operation it covers; anything else:
    its length as run); a precedence ``(a, b)`` of ``Problem.after`` starts ``b`` after ``a`` ends
    (so does the closure ``reach``), and a holder's wait ends no sooner than the operation it covers;
    the pieces of one *group* never run at once: one arm's pieces and retreats (its units form one
    sequence, a unit's pieces one after another: back to back, or with waits between that only add
    time, so every bound here is a least span, never an exact one), or a set of pieces no two of
    which may meet (``_apart_cliques``); and no two units of an arm arrive from the same place in its sequence
    (``_Arrivals``). From these:

    * a piece starts after the longest chain of least lengths before it, and after every set of
      one group's pieces that must all end before it: their least head plus their lengths (for one
      arm's, plus what their arrivals cost beyond the cheapest, the retreats between them included);
    * likewise, after a piece ends, the longest chain after it, or a group's later pieces one after
      another, must still run;
    * the run lasts at least a piece's earliest end plus its tail, and for every group and every
      set of its pieces, the least head among them, plus their lengths, plus the least tail
      (Carlier's one-machine bound: the set runs one piece after another, none before the least
      head, and after the last ends at least the least tail remains);
    * the run lasts at least one arm's load (with its arrivals' assignment) plus the pieces of
      another arm that can never run beside any of its pieces (with the retreats the assignment
      needs: plus those that can never run beside its retreats either).
    """

    head: dict[str, int]
    tail: dict[str, int]
    makespan: int


def least_lengths(problem: Problem, travel: dict[tuple[Node, str], int]) -> dict[str, int]:
    """Each piece's least length in ticks, as the model's own lengths (``travel``: its arrivals) have it."""
    came_from = {b: a for arm in problem.cell.arms for a, b in _run_arcs(problem, arm) if isinstance(b, str)}
    least: dict[str, int] = {}
    for name, unit in problem.units.items():
        cheapest = min(t for (u, w), t in travel.items() if w == name)
        for n, piece in enumerate(unit.pieces):
            as_run = _as_run(piece.start, piece.duration)
            least[piece.name] = as_run - travel[(came_from[name], name)] + cheapest if n == 0 else as_run
    for unit in problem.units.values():
        if unit.holds:
            wait, operation = _hold_of(problem, unit)
            least[wait] = least[operation]  # it covers the operation
    return least


class _Arrivals:
    """What a set of one arm's units pays in arrivals beyond each one's cheapest: each unit of the
    arm enters its circuit by its own arc, so no two units arrive from the same unit (or both from
    the start). Coming home by a retreat after a unit counts as coming from that unit; with
    ``retreats``, where that unit is in the set too, its retreat is paid as well (the arm makes it
    between the two, inside any stretch that holds both). The least total is an assignment of units
    to distinct places they come from."""

    def __init__(self, problem: Problem, travel: dict[tuple[Node, str], int], retreat: dict[str, int]):
        self.direct: dict[str, dict[Node, int]] = {v: {} for v in problem.units}
        self.via_home: dict[str, dict[str, int]] = {v: {} for v in problem.units}
        for (source, v), ticks in travel.items():
            if isinstance(source, tuple):
                self.via_home[v][source[1]] = ticks
            else:
                self.direct[v][source] = ticks
        self.retreat = retreat
        self.cheapest = {v: min([*self.direct[v].values(), *self.via_home[v].values()]) for v in problem.units}
        self.memo: dict[tuple[frozenset[str], bool], int] = {}

    def cost(self, v: str, source: Node, units: frozenset[str], retreats: bool) -> int | None:
        """The least arrival of ``v`` from ``source`` (None: it cannot come from there)."""
        options = [self.direct[v][source]] if source in self.direct[v] else []
        if isinstance(source, str) and source in self.via_home[v]:
            paid = self.retreat[source] if retreats and source in units else 0
            options.append(self.via_home[v][source] + paid)
        return min(options) if options else None

    def surplus(self, units: frozenset[str], retreats: bool = False) -> int:
        """The least total arrival of ``units`` (all of one arm) less the sum of their cheapest."""
        if len(units) < 2:
            return 0
        key = (units, retreats)
        if key not in self.memo:
            from ortools.graph.python import linear_sum_assignment

            rows = sorted(units)
            columns = sorted({s for v in rows for s in (*self.direct[v], *self.via_home[v])}, key=repr)
            solver = linear_sum_assignment.SimpleLinearSumAssignment()
            for i, v in enumerate(rows):
                for j, source in enumerate(columns):
                    cost = self.cost(v, source, units, retreats)
                    if cost is not None:
                        solver.add_arc_with_cost(i, j, cost)
            for i in range(len(rows), len(columns)):  # the places no unit of the set comes from
                for j in range(len(columns)):
                    solver.add_arc_with_cost(i, j, 0)
            if solver.solve() != solver.OPTIMAL:
                raise RuntimeError(f"no assignment of arrivals to {rows}")
            self.memo[key] = solver.optimal_cost() - sum(self.cheapest[v] for v in rows)
        return self.memo[key]


def implied_bounds(problem: Problem) -> ImpliedBounds:
    """The heads, tails and makespan bound of ``ImpliedBounds`` (in ticks)."""
    travel = _travel_ticks(problem)
    least = least_lengths(problem, travel)
    retreat = _retreat_ticks(problem)
    arrivals = _Arrivals(problem, travel, retreat)
    arm_groups = [[n for n, p in problem.pieces.items() if p.arm == arm] for arm in problem.cell.arms]
    groups = [(g, True) for g in arm_groups] + [(g, False) for g in _apart_cliques(problem)]
    arriving = {u.pieces[0].name: n for n, u in problem.units.items()}  # a unit's first piece -> the unit

    def span(jobs: list[tuple[int, int, int, str]], one_arm: bool) -> int:
        def surplus(names: Sequence[str]) -> int:
            return arrivals.surplus(frozenset(arriving[n] for n in names if n in arriving), True) if one_arm else 0
        return _one_after_another(jobs, surplus)

    covers = {_hold_of(problem, u) for u in problem.units.values() if u.holds}  # (wait, operation)
    before: dict[str, set[str]] = {n: set() for n in problem.pieces}
    following: dict[str, set[str]] = {n: set() for n in problem.pieces}
    for a, b in problem.after:
        before[b].add(a)
        following[a].add(b)
    order = list(TopologicalSorter(before).static_order())  # predecessors first
    head = dict.fromkeys(problem.pieces, 0)
    tail = dict.fromkeys(problem.pieces, 0)
    end = dict.fromkeys(problem.pieces, 0)
    for _ in range(len(covers) + 2):  # a cover may lift a wait's end, and so what follows it
        changed = False
        for name in order:
            start = max([head[name], *(end[a] for a in before[name])])
            for group, one_arm in groups:
                start = max(start, span([(head[p], least[p], 0, p) for p in group if name in problem.reach[p]],
                                        one_arm))
            finish = max([start + least[name], *(end[op] for w, op in covers if w == name)])
            changed |= (start, finish) != (head[name], end[name])
            head[name], end[name] = start, finish
        if not changed:
            break
    for _ in range(len(covers) + 2):
        changed = False
        for name in reversed(order):
            after = max([tail[name], *(least[b] + tail[b] for b in following[name]),
                         *(tail[w] for w, op in covers if op == name)])
            for group, one_arm in groups:
                after = max(after, span([(0, least[p], tail[p], p) for p in group if p in problem.reach[name]],
                                        one_arm))
            changed |= after != tail[name]
            tail[name] = after
        if not changed:
            break
    makespan = max(end[n] + tail[n] for n in problem.pieces)
    for group, one_arm in groups:
        makespan = max(makespan, span([(head[p], least[p], tail[p], p) for p in group], one_arm))
    apart = _apart_test(problem)
    for group, other in itertools.permutations(arm_groups, 2):
        mine = frozenset(arriving[p] for p in group if p in arriving)
        alone = [x for x in other if all(apart(x, p) for p in group)]  # one arm's: one at a time too
        load = sum(least[p] for p in group)
        makespan = max(makespan, load + arrivals.surplus(mine) + sum(least[x] for x in alone))
        away = [x for x in alone if all(_kept_from_retreat(problem, x, u) for u in mine if u in retreat)]
        makespan = max(makespan, load + arrivals.surplus(mine, True) + sum(least[x] for x in away))
    return ImpliedBounds(head, tail, makespan)


def _kept_from_retreat(problem: Problem, piece: str, unit: str) -> bool:
    """Whether ``piece`` (of another arm) never runs while the arm retreats after ``unit``: it ends
    before the unit starts, or its boxes clash with the retreat's."""
    x = problem.pieces[piece]
    if problem.units[unit].pieces[0].name in problem.reach[piece]:
        return True
    after = problem.units[unit]
    retreat = Sweep("retreat", after.arm, problem.retreat_boxes(after), unit=after)
    return clash(problem, retreat, Sweep("piece", x.arm, x.boxes, piece=x))


def _one_after_another(jobs: Sequence[tuple[int, int, int, str]],
                       surplus: Callable[[Sequence[str]], int]) -> int:
    """The least span of ``(head, length, tail, name)`` jobs run one at a time: for every set of
    them, the least head, plus their lengths, plus the least tail (Carlier's one-machine bound);
    the sets tried are those of every head threshold, taken by falling tails; the whole set of each
    threshold also pays ``surplus`` (what its arrivals cost beyond the lengths' cheapest)."""
    best = 0
    for threshold in {h for h, _, _, _ in jobs}:
        chosen = sorted((j for j in jobs if j[0] >= threshold), key=lambda j: -j[2])
        total = 0
        for _, length, tail, _ in chosen:
            total += length
            best = max(best, threshold + total + tail)
        best = max(best, threshold + total + surplus([j[3] for j in chosen]) + chosen[-1][2])
    return best


def _hold_of(problem: Problem, unit: Unit) -> tuple[str, str]:
    """The holder's wait in ``unit`` and the operation it holds for."""
    operation = next(p.name for p in problem.pieces.values()
                     if p.role is Role.OPERATE and p.name.split("@")[0] == unit.held_operation)
    return next(p.name for p in unit.pieces if p.role is Role.HOLDING), operation


def _overlap(s1: float, e1: float, s2: float, e2: float) -> bool:
    return s1 < e2 - TOLERANCE and s2 < e1 - TOLERANCE


def _label(sweep: Sweep) -> str:
    if sweep.piece is not None:
        return sweep.piece.name
    assert sweep.unit is not None
    return f"the {sweep.kind} of {sweep.unit.name}"


# -- the exact model ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Solution:
    status: str
    best: float | None   # s: the best makespan found
    bound: float         # s: the best proven lower bound
    seconds: float       # solver wall time
    schedule: tuple[Interval, ...] = ()  # the best schedule found, as intervals (retreats included)
    admits_run: bool = True  # whether the model, redundant constraints and all, took the run's own schedule

    @property
    def optimal(self) -> bool:
        return self.status == "OPTIMAL"


def _ticks(seconds: float) -> int:
    return round(seconds * SCALE)


def _as_run(start: float, duration: float) -> int:
    """A length as run, in ticks between its rounded ends (so the run's own times fit the model)."""
    return _ticks(start + duration) - _ticks(start)


# a circuit's node: a unit; ("home after", unit): the retreat after it; None: the arm's home at the start and end
Node = str | tuple[str, str] | None


def _run_arcs(problem: Problem, arm: str) -> set[tuple[Node, Node]]:
    """The arcs of ``arm``'s circuit that the scheduler's own schedule takes (for the solver's hint)."""
    arcs: set[tuple[Node, Node]] = set()
    here: Node = None
    for unit in sorted((u for u in problem.units.values() if u.arm == arm), key=lambda u: u.start):
        arcs.add((here, unit.name))
        here = unit.name
        if unit.name in problem.retreats:
            arcs.add((here, ("home after", unit.name)))
            here = ("home after", unit.name)
    arcs.add((here, None))
    return arcs


def _place(problem: Problem, node: Node, arm: str) -> Vec3:
    """Where an arm stands at a node of its circuit."""
    return problem.units[node].end if isinstance(node, str) else problem.home(arm)


def _must_start_before(problem: Problem, v: str, u: str) -> bool:
    """Whether a piece of unit ``u`` waits for a piece of unit ``v`` to end (so ``u`` cannot run
    wholly before ``v``: every piece lasts a while). A unit's first piece comes before its others,
    so what follows any of them follows the first."""
    after_v = problem.reach[problem.units[v].pieces[0].name]
    return any(p.name in after_v for p in problem.units[u].pieces)


def _travel_ticks(problem: Problem) -> dict[tuple[Node, str], int]:
    """(where the arm comes from, unit) -> the unit's arrival in ticks, for every arc into it that
    some schedule may take: not from a unit (or the retreat after it) that must wait for it, and not
    from the start where another unit of its arm must go first."""
    travel: dict[tuple[Node, str], int] = {}
    for arm in problem.cell.arms:
        mine = [n for n, u in problem.units.items() if u.arm == arm]
        sources: list[Node] = [None, *mine, *(("home after", u) for u in mine if problem.may_retreat(problem.units[u]))]
        for v in mine:
            for u in sources:
                before = u[1] if isinstance(u, tuple) else u
                if before == v:
                    continue
                if before is None and any(_must_start_before(problem, w, v) for w in mine if w != v):
                    continue
                if before is not None and _must_start_before(problem, v, before):
                    continue
                travel[(u, v)] = _ticks(problem.travel(problem.units[v], _place(problem, u, arm)))
    return travel


def _retreat_ticks(problem: Problem) -> dict[str, int]:
    """unit -> the length of the retreat after it, in ticks (the run's own, as run, so its schedule fits)."""
    units = problem.units
    ticks = {u: _ticks(problem.retreat_time(units[u])) for u in units if problem.may_retreat(units[u])}
    return ticks | {u: _as_run(r.start, r.duration) for u, r in problem.retreats.items()}


def _may_end(problem: Problem, u: str) -> bool:
    """Whether unit ``u`` may be its arm's last: no other unit of its arm waits for it."""
    arm = problem.units[u].arm
    return not any(_must_start_before(problem, u, w) for w, unit in problem.units.items() if unit.arm == arm and w != u)


def solve(problem: Problem, time_limit: float, workers: int, seed: int) -> Solution:
    """Minimise the makespan of ``problem`` with CP-SAT (times rounded to 1 ms)."""
    return _CpModel(problem).solve(time_limit, workers, seed)


class _CpModel:
    """The CP-SAT model of a problem, built in parts: timing, circuits, workspaces, idle arms."""

    def __init__(self, problem: Problem):
        from ortools.sat.python import cp_model

        self.cp_model = cp_model
        self.problem = problem
        self.model = model = cp_model.CpModel()
        self.units = units = problem.units
        self.by_arm: dict[str, list[str]] = {arm: [] for arm in problem.cell.arms}
        for name, unit in units.items():
            self.by_arm[unit.arm].append(name)
        self.travel = _travel_ticks(problem)
        # the run's own schedule, in ticks, is one the model admits: each fixed length is as run, rounded
        self.retreat_ticks = _retreat_ticks(problem)
        longest_arrivals = sum(max(t for (u, w), t in self.travel.items() if w == v) for v in units)
        self.horizon = max(sum(_ticks(p.duration) for p in problem.pieces.values()) + sum(self.retreat_ticks.values())
                           + longest_arrivals + 1, _ticks(problem.scheduler_makespan) + 1)  # a run with waits fits
        self.start: dict[str, Any] = {}
        self.end: dict[str, Any] = {}
        self.size: dict[str, Any] = {}
        self.interval: dict[str, Any] = {}
        self.arrival: dict[str, Any] = {}
        self.lit: dict[tuple[Node, Node], Any] = {}
        self.retreat: dict[str, Any] = {}      # unit -> the retreat's interval (present when it is made)
        self.r_start: dict[str, Any] = {}
        self.r_end: dict[str, Any] = {}
        self.makespan = model.new_int_var(0, self.horizon, "makespan")
        self._timing()
        for arm, mine in self.by_arm.items():
            if mine:
                self._circuit(arm, mine)
        self._implied()
        moving = self._moving()
        self._workspaces(moving)
        for arm, mine in self.by_arm.items():
            others = [(sweep, iv) for sweep, iv in moving if sweep.arm != arm]
            self._idle(arm, mine, others)
            self._waiting(arm, others)
        self._guarded()
        model.minimize(self.makespan)

    def place(self, node: Node, arm: str) -> Vec3:
        """Where an arm stands at a node of its circuit."""
        return _place(self.problem, node, arm)

    def _timing(self) -> None:
        """Every piece's interval (a unit's pieces back to back, or with waits between where it
        ``may_wait``; its first one arriving), the holds, the precedences and the makespan."""
        model, problem, horizon = self.model, self.problem, self.horizon
        came_from = {b: a for arm in self.by_arm for a, b in _run_arcs(problem, arm) if isinstance(b, str)}
        for name, unit in self.units.items():
            options = [t for (u, w), t in self.travel.items() if w == name]
            self.arrival[name] = model.new_int_var(min(options), max(options), f"arrival {name}")
            previous_end = None
            for n, piece in enumerate(unit.pieces):
                s = model.new_int_var(0, horizon, f"s {piece.name}")
                if n == 0:
                    d: Any = model.new_int_var(0, horizon, f"d {piece.name}")
                    own = _as_run(piece.start, piece.duration) - self.travel[(came_from[name], name)]
                    model.add(d == self.arrival[name] + own)
                elif piece.role is Role.HOLDING:
                    d = model.new_int_var(0, horizon, f"d {piece.name}")
                else:
                    d = _as_run(piece.start, piece.duration)
                e = model.new_int_var(0, horizon, f"e {piece.name}")
                if previous_end is not None and not unit.may_wait:  # (else: after it ends, by Problem.after)
                    model.add(s == previous_end)
                self.start[piece.name], self.end[piece.name], self.size[piece.name] = s, e, d
                self.interval[piece.name] = model.new_interval_var(s, d, e, f"i {piece.name}")
                model.add_hint(s, _ticks(piece.start))
                previous_end = e
                model.add(self.makespan >= e)
        for unit in self.units.values():
            if unit.held_operation is not None:  # the holder holds from before the operation to its end, or later
                wait, operation = _hold_of(problem, unit)
                model.add(self.end[wait] >= self.end[operation])
                model.add(self.start[wait] <= self.start[operation])
        for a, b in problem.after:
            model.add(self.start[b] >= self.end[a])

    def _circuit(self, arm: str, mine: list[str]) -> None:
        """The arm's circuit: home -> units, each maybe followed by its retreat -> home."""
        model, problem, units, travel = self.model, self.problem, self.units, self.travel
        start, end, arrival, lit = self.start, self.end, self.arrival, self.lit
        hinted = _run_arcs(problem, arm)
        index: dict[Node, int] = {None: 0}
        for k, u in enumerate(mine):
            index[u] = k + 1
            if u in self.retreat_ticks:
                index[("home after", u)] = len(mine) + 1 + k
        arcs: list[tuple[int, int, Any]] = []

        def arc(a: Node, b: Node) -> Any:
            literal = lit[(a, b)] = model.new_bool_var(f"{a}->{b}")
            arcs.append((index[a], index[b], literal))
            model.add_hint(literal, (a, b) in hinted)
            return literal

        for v in mine:  # the arcs no schedule can take (see _travel_ticks, _may_end) are left out
            first = units[v].pieces[0].name
            if (None, v) in travel:
                model.add(arrival[v] == travel[(None, v)]).only_enforce_if(arc(None, v))
            if _may_end(problem, v):
                arc(v, None)
            for u in mine:
                if (u, v) in travel:
                    literal = arc(u, v)
                    model.add(start[first] >= end[units[u].pieces[-1].name]).only_enforce_if(literal)
                    model.add(arrival[v] == travel[(u, v)]).only_enforce_if(literal)
        for u in mine:
            if u not in self.retreat_ticks:
                continue
            home_after: Node = ("home after", u)
            r_start = self.r_start[u] = model.new_int_var(0, self.horizon, f"s retreat {u}")
            r_end = self.r_end[u] = model.new_int_var(0, self.horizon, f"e retreat {u}")
            goes = arc(u, home_after)
            self.retreat[u] = model.new_optional_interval_var(r_start, self.retreat_ticks[u], r_end, goes,
                                                              f"retreat {u}")
            model.add(r_start >= end[units[u].pieces[-1].name]).only_enforce_if(goes)
            model.add(self.makespan >= r_end).only_enforce_if(goes)
            if u in problem.retreats:
                model.add_hint(r_start, _ticks(problem.retreats[u].start))
            literal = model.new_bool_var(f"no retreat after {u}")
            arcs.append((index[home_after], index[home_after], literal))
            model.add_hint(literal, u not in problem.retreats)
            if _may_end(problem, u):
                arc(home_after, None)
            for v in mine:
                if (home_after, v) in travel:
                    literal = arc(home_after, v)
                    model.add(start[units[v].pieces[0].name] >= r_end).only_enforce_if(literal)
                    model.add(arrival[v] == travel[(home_after, v)]).only_enforce_if(literal)
        model.add_circuit(arcs)
        spans = []
        for u in mine:
            first, last = start[units[u].pieces[0].name], end[units[u].pieces[-1].name]
            span = model.new_int_var(0, self.horizon, f"span {u}")
            spans.append(model.new_interval_var(first, span, last, f"span {u}"))
        model.add_no_overlap([*spans, *(self.retreat[u] for u in mine if u in self.retreat)])

    def _implied(self) -> None:
        """Redundant constraints for the bound (they forbid nothing the rest allows): a unit's
        arrival is the travel of the one arc its circuit enters it by, as a sum over those arcs (the
        linear relaxation then pays each unit one arrival from its own predecessor); an arm's pieces
        and retreats fit one after another in the run (its waits inside jobs, and where it stands,
        only add to them); the heads, tails and makespan bound of ``implied_bounds``."""
        model, problem = self.model, self.problem
        for v in self.units:
            entries = [(literal, self.travel[(a, b)]) for (a, b), literal in self.lit.items() if b == v]
            model.add(self.arrival[v] == sum(t * literal for literal, t in entries))
        for mine in self.by_arm.values():
            sizes = [self.size[p.name] for u in mine for p in self.units[u].pieces]
            retreats = [self.retreat_ticks[u] * self.lit[(u, ("home after", u))] for u in mine if u in self.retreat]
            model.add(self.makespan >= sum(sizes) + sum(retreats))
        self._overlaps()
        bounds = implied_bounds(problem)
        for name in problem.pieces:
            model.add(self.start[name] >= bounds.head[name])
            model.add(self.makespan >= self.end[name] + bounds.tail[name])
        model.add(self.makespan >= bounds.makespan)

    def _overlaps(self) -> None:
        """With two arms, the run lasts at least both arms' pieces less the time they overlap, and
        that is the sum of each pair's overlap (one arm's pieces never overlap each other; a wait
        inside a job is no piece and only leaves more of the run uncovered): a piece
        overlaps the other arm's pieces for at most its own length, and only pieces that may run at
        once (not ordered, boxes apart) overlap at all. A variable per such pair lets the linear
        relaxation bound the time both arms work at once (a flow from one arm's pieces to the other's)."""
        problem, model = self.problem, self.model
        arms = sorted(self.by_arm)
        if len(arms) != 2:
            return
        apart = _apart_test(problem)
        covers = {frozenset(_hold_of(problem, u)) for u in problem.units.values() if u.holds}
        ones = [n for n, p in problem.pieces.items() if p.arm == arms[0]]
        twos = [n for n, p in problem.pieces.items() if p.arm == arms[1]]
        shared: dict[str, list[Any]] = {n: [] for n in problem.pieces}
        for x in ones:
            for y in twos:
                if apart(x, y):
                    continue
                overlap = model.new_int_var(0, self.horizon, f"overlap {x} {y}")
                if frozenset((x, y)) in covers:  # the wait covers the operation: they overlap all of it
                    model.add(overlap == self.size[x if problem.pieces[x].role is not Role.HOLDING else y])
                hint = max(0, min(_ticks(problem.pieces[x].interval.end), _ticks(problem.pieces[y].interval.end))
                           - max(_ticks(problem.pieces[x].start), _ticks(problem.pieces[y].start)))
                model.add_hint(overlap, hint)
                shared[x].append(overlap)
                shared[y].append(overlap)
        for name, overlaps in shared.items():
            if overlaps:
                model.add(sum(overlaps) <= self.size[name])
        both = [o for x in ones for o in shared[x]]
        model.add(self.makespan >= sum(self.size[n] for n in problem.pieces) - sum(both))

    def _any_of(self, literals: list[Any], label: str) -> Any:
        if len(literals) == 1:
            return literals[0]
        either = self.model.new_bool_var(label)
        self.model.add_bool_or(literals).only_enforce_if(either)
        for literal in literals:
            self.model.add_implication(literal, either)
        return either

    def _moving(self) -> list[tuple[Sweep, Any]]:
        """Each moving sweep with its interval, present when the sweep happens (a move onto a unit
        from one place: when its arm comes from there)."""
        moving: list[tuple[Sweep, Any]] = []
        for sweep in moving_sweeps(self.problem):
            if sweep.kind == "piece":
                assert sweep.piece is not None
                moving.append((sweep, self.interval[sweep.piece.name]))
                continue
            assert sweep.unit is not None
            u = sweep.unit.name
            if sweep.kind == "retreat":
                moving.append((sweep, self.retreat[u]))
                continue
            assert sweep.start is not None
            sources = [a for (a, b) in self.lit if b == u and _same_place(self.place(a, sweep.arm), sweep.start)]
            if not sources:
                continue
            first = sweep.unit.pieces[0].name
            present = self._any_of([self.lit[(a, u)] for a in sources], f"{u} from {sweep.start}")
            moving.append((sweep, self.model.new_optional_interval_var(
                self.start[first], self.size[first], self.end[first], present, f"transit {u} from {sweep.start}")))
        return moving

    def _workspaces(self, moving: list[tuple[Sweep, Any]]) -> None:
        """Moving sweeps of two arms that clash never run at once."""
        model, problem = self.model, self.problem
        for a, b in problem.conflicts:
            model.add_no_overlap([self.interval[a], self.interval[b]])
        for clique in _apart_cliques(problem):  # redundant, for the bound: what can never run at once, together
            model.add_no_overlap([self.interval[n] for n in clique])
        first_sweep = {sweep.piece.name: sweep for sweep, _ in moving if sweep.piece is not None}
        for (one, x), (two, y) in itertools.combinations(moving, 2):
            if one.kind == two.kind == "piece":
                continue  # the fixed conflicts, above
            if clash(problem, one, two) and not _covered(problem, one, two, first_sweep):
                model.add_no_overlap([x, y])

    def _idle(self, arm: str, mine: list[str], others: list[tuple[Sweep, Any]]) -> None:
        """Where the arm stands idle, from the end of a unit (or its retreat, or the start) until it
        leaves, no moving sweep of another arm that clashes with its tool there may run."""
        model, units, lit = self.model, self.units, self.lit
        stands: list[tuple[Node, Vec3]] = [(None, self.problem.home(arm))]
        stands += [(u, units[u].end) for u in mine]
        stands += [(("home after", u), self.problem.home(arm)) for u in mine if u in self.retreat]
        for node, pose in stands:
            stand = Sweep("standing", arm, self.problem.standing(arm, pose))
            before = units[node] if isinstance(node, str) else None
            clashing = _in_the_way(stand, before, None, others)
            if not clashing:
                continue
            leave = model.new_int_var(0, self.horizon, f"leave {node}")
            since: Any
            alive: Any = None  # whether the arm stands there at all (after a retreat: if it is made)
            if node is None:
                since = 0
                if not mine:
                    model.add(leave >= self.makespan)
            elif isinstance(node, str):
                since = self.end[units[node].pieces[-1].name]
                if node in self.retreat:
                    model.add(leave >= self.r_start[node]).only_enforce_if(lit[(node, ("home after", node))])
            else:
                since, alive = self.r_end[node[1]], lit[(node[1], node)]
            if node is not None and (node, None) in lit:
                model.add(leave >= self.makespan).only_enforce_if(lit[(node, None)])
            for v in mine:
                if (node, v) in lit:
                    model.add(leave >= self.start[units[v].pieces[0].name]).only_enforce_if(lit[(node, v)])
            length = model.new_int_var(0, self.horizon, f"stand {node}")
            model.add(length == leave - since)
            for mover, iv in clashing:
                excused = [lit[(node, w)] for w in mine if (node, w) in lit
                           and not standing_clash(stand, before, units[w], mover)]
                conditions = [alive] if alive is not None else []
                if excused or conditions:
                    on = model.new_bool_var(f"stands {node} against {mover.kind}")
                    model.add_bool_or([*excused, *(c.Not() for c in conditions), on])
                    standing_iv = model.new_optional_interval_var(since, length, leave, on, f"standing {node}")
                else:
                    standing_iv = model.new_interval_var(since, length, leave, f"standing {node}")
                model.add_no_overlap([standing_iv, iv])

    def _guarded(self) -> None:
        """No piece that could trap its arm (``trapping``) runs while the unit it could trap has
        started and not reached the piece in whose space it would stand."""
        model = self.model
        for first, later, trap in trapping(self.problem):
            before = model.new_bool_var(f"{trap.name} before {first.name}")
            model.add(self.end[trap.name] <= self.start[first.name]).only_enforce_if(before)
            model.add(self.start[trap.name] >= self.start[later.name]).only_enforce_if(before.Not())

    def _waiting(self, arm: str, others: list[tuple[Sweep, Any]]) -> None:
        """Where the arm waits inside a unit (``waits``), from one piece's end to the next one's
        start, its tool standing where the piece before left it: no moving sweep of another arm
        that clashes with it there may run then (as for an idle arm). A wait of no length
        constrains nothing: its interval is present only when it lasts."""
        model = self.model
        for unit, one, two in waits(self.problem, arm):
            clashing = _in_the_way(waiting_sweep(self.problem, one), unit, unit, others)
            if not clashing:
                continue
            since, until = self.end[one.name], self.start[two.name]
            length = model.new_int_var(0, self.horizon, f"wait {two.name}")
            model.add(length == until - since)
            lasts = model.new_bool_var(f"waits before {two.name}")
            model.add(length >= 1).only_enforce_if(lasts)
            model.add(length == 0).only_enforce_if(lasts.Not())
            model.add_hint(lasts, _ticks(two.start) > _ticks(one.start + one.duration))
            wait = model.new_optional_interval_var(since, length, until, lasts, f"waiting {two.name}")
            for _, iv in clashing:
                model.add_no_overlap([wait, iv])

    def solve(self, time_limit: float, workers: int, seed: int) -> Solution:
        """First the run's own schedule, completed to every variable of the model, as the solver's
        start; then the search."""
        cp_model, model = self.cp_model, self.model
        solver = cp_model.CpSolver()
        solver.parameters.fix_variables_to_their_hinted_value = True
        solver.parameters.num_workers = 1
        solver.parameters.max_time_in_seconds = time_limit
        first: Any = None  # the solve that completed the run's schedule, if it did
        if solver.solve(model) in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            first = solver
            values = [solver.value(model.get_int_var_from_proto_index(k)) for k in range(len(model.proto.variables))]
            model.clear_hints()
            for k, value in enumerate(values):
                model.add_hint(model.get_int_var_from_proto_index(k), value)
        spent = solver.wall_time
        solver = cp_model.CpSolver()
        solver.parameters.max_time_in_seconds = max(time_limit - spent, 0.01)
        solver.parameters.num_workers = workers
        solver.parameters.random_seed = seed
        solver.parameters.cp_model_probing_level = 0  # probing the many optional intervals costs most of a short solve
        solver.parameters.interleave_search = True  # the whole portfolio (LNS and all) in turn on few workers
        status = solver.solve(model)
        if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            if first is None:
                return Solution(solver.status_name(status), None, solver.best_objective_bound / SCALE,
                                solver.wall_time + spent, admits_run=False)
            # out of time before the search found one: the completed run's schedule is the best found
            return Solution("FEASIBLE", first.objective_value / SCALE, solver.best_objective_bound / SCALE,
                            solver.wall_time + spent, self._schedule(first))
        return Solution(solver.status_name(status), solver.objective_value / SCALE,
                        solver.best_objective_bound / SCALE, solver.wall_time + spent, self._schedule(solver),
                        first is not None)

    def _schedule(self, solver: Any) -> tuple[Interval, ...]:
        """The solver's schedule as intervals: the run's, re-timed, and the retreats it makes."""
        schedule = [dataclasses.replace(p.interval, start=solver.value(self.start[n]) / SCALE,
                                        end=solver.value(self.end[n]) / SCALE)
                    for n, p in self.problem.pieces.items()]
        made = [u for u in self.retreat if solver.boolean_value(self.lit[(u, ("home after", u))])]
        for count, u in enumerate(made):
            arm = self.problem.cell.arms[self.units[u].arm]
            schedule.append(Interval.of(arm.name, ActionFactory.retreat(arm, count + 1),
                                        solver.value(self.r_start[u]) / SCALE, solver.value(self.r_end[u]) / SCALE,
                                        "success"))
        return tuple(sorted(schedule, key=lambda i: (i.start, i.arm)))
