"""What sweeps where: the space each piece, move, retreat and standing arm takes, and which of them
clash. The same for the scheduler's own schedule (``check``) and the model (``constraints``)."""
from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from egrap.cpsat.problem import Piece, Problem, Unit, may_meet, same_place, stands_by
from engine.actions.roles import Role
from engine.actions.workspace import Box, any_overlap
from engine.geometry import Vec3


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
        if not any(same_place(unit.end, p) for p in places[unit.arm]):
            places[unit.arm].append(unit.end)
    return places


def clash(problem: Problem, mover: Sweep, other: Sweep) -> bool:
    """Whether two moving sweeps of different arms take one space (so may not overlap in time)."""
    a, b = mover.part_piece, other.part_piece
    if mover.arm == other.arm:
        return False
    if a is not None and b is not None and not may_meet(a, b, problem.reach):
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
    if piece is not None and (stands_by(before, piece) or stands_by(after, piece)):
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


def in_the_way(stand: Sweep, before: Unit | None, after: Unit | None,
                movers: list[tuple[Sweep, Any]]) -> list[tuple[Sweep, Any]]:
    """The ``movers`` (sweeps of other arms, each with its interval) that sweep where an arm stands
    between ``before`` and ``after`` (``standing_clash``), less the moves onto an action whose own
    boxes clash already (the move is part of that action's interval, kept apart as it is)."""
    clashing = [(m, iv) for m, iv in movers if standing_clash(stand, before, after, m)]
    clashing_pieces = {m.piece.name for m, _ in clashing if m.piece is not None}
    return [(m, iv) for m, iv in clashing
            if m.kind != "transit" or m.unit.pieces[0].name not in clashing_pieces]  # type: ignore[union-attr]


def covered(problem: Problem, one: Sweep, two: Sweep, own: dict[str, Sweep]) -> bool:
    """Whether a clash of two sweeps needs no constraint of its own: a move onto a unit's first action
    takes the time of that action, so where the action's own boxes clash already, so does its move."""
    def own_of(sweep: Sweep) -> Sweep:
        if sweep.kind != "transit":
            return sweep
        assert sweep.unit is not None
        return own.get(sweep.unit.pieces[0].name, sweep)

    pairs = [(own_of(one), two), (one, own_of(two)), (own_of(one), own_of(two))]
    return any((a, b) != (one, two) and clash(problem, a, b) for a, b in pairs)
