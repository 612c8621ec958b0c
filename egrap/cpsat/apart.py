"""Which pieces can never run at once, pairwise and as sets: for the redundant constraints and the
bounds (each forbids nothing the rules allow)."""
from __future__ import annotations

from collections.abc import Callable

from egrap.cpsat.arcs import hold_of, node_place, travel_ticks
from egrap.cpsat.problem import Problem, same_place
from egrap.cpsat.sweeps import Sweep, clash
from engine.geometry import Vec3

MAX_CLIQUES = 8  # redundant no-overlaps over pieces that can never run at once


def apart_test(problem: Problem, moves: bool = True) -> Callable[[str, str], bool]:
    """Whether two pieces can never run at once: one arm's; one before the other; boxes that clash;
    with ``moves``, a unit's first action and a piece that clashes with the move onto it from every
    place its arm may come from (``_always_crossed``); or a held operation and any piece of its
    holder's arm but the holder's wait (the wait covers the operation, and an arm does one thing at
    a time)."""
    pieces = problem.pieces
    conflicts = {frozenset(pair) for pair in problem.conflicts} | (_always_crossed(problem) if moves else set())
    holder = {operation: wait for wait, operation in (hold_of(problem, u) for u in problem.units.values() if u.holds)}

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
    for u, v in travel_ticks(problem):
        place = node_place(problem, u, problem.units[v].arm)
        if not any(same_place(place, p) for p in sources.setdefault(v, [])):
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


def apart_cliques(problem: Problem) -> list[list[str]]:
    """Sets of pieces no two of which can ever run at once (``apart_test``), found greedily from
    the longest piece, once with the moves onto actions and once without (the greedy choice differs):
    one no-overlap over each gives the solver the load it must run one after another, which pairwise
    constraints do not."""
    cliques: list[list[str]] = []
    for moves in (False, True):
        cliques += [c for c in _greedy_cliques(problem, apart_test(problem, moves)) if c not in cliques]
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
