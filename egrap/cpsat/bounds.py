"""Bounds every schedule of the model obeys: each piece's earliest start and least tail, and the
makespan's lower bound (redundant: they forbid nothing the rules allow)."""
from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from graphlib import TopologicalSorter

from egrap.cpsat.apart import apart_cliques, apart_test
from egrap.cpsat.arcs import Node, as_run, hold_of, retreat_ticks, run_arcs, travel_ticks
from egrap.cpsat.problem import Problem
from egrap.cpsat.sweeps import Sweep, clash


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
    which may meet (``apart_cliques``); and no two units of an arm arrive from the same place in its sequence
    (``Arrivals``). From these:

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
    came_from = {b: a for arm in problem.cell.arms for a, b in run_arcs(problem, arm) if isinstance(b, str)}
    least: dict[str, int] = {}
    for name, unit in problem.units.items():
        cheapest = min(t for (u, w), t in travel.items() if w == name)
        for n, piece in enumerate(unit.pieces):
            length = as_run(piece.start, piece.duration)
            least[piece.name] = length - travel[(came_from[name], name)] + cheapest if n == 0 else length
    for unit in problem.units.values():
        if unit.holds:
            wait, operation = hold_of(problem, unit)
            least[wait] = least[operation]  # it covers the operation
    return least


class Arrivals:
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
    travel = travel_ticks(problem)
    least = least_lengths(problem, travel)
    retreat = retreat_ticks(problem)
    arrivals = Arrivals(problem, travel, retreat)
    arm_groups = [[n for n, p in problem.pieces.items() if p.arm == arm] for arm in problem.cell.arms]
    groups = [(g, True) for g in arm_groups] + [(g, False) for g in apart_cliques(problem)]
    arriving = {u.pieces[0].name: n for n, u in problem.units.items()}  # a unit's first piece -> the unit

    def span(jobs: list[tuple[int, int, int, str]], one_arm: bool) -> int:
        def surplus(names: Sequence[str]) -> int:
            return arrivals.surplus(frozenset(arriving[n] for n in names if n in arriving), True) if one_arm else 0
        return one_after_another(jobs, surplus)

    covers = {hold_of(problem, u) for u in problem.units.values() if u.holds}  # (wait, operation)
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
    apart = apart_test(problem)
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


def one_after_another(jobs: Sequence[tuple[int, int, int, str]],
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
